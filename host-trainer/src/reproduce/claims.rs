//! The paper's claims, each checked against the reproduction's numbers with a verdict.

use super::*;

pub(super) fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        0.0
    } else {
        (a - b) / b
    }
}

pub(super) fn spread(v: &[f64]) -> f64 {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    if v.is_empty() || mean == 0.0 {
        0.0
    } else {
        (hi - lo) / mean.abs()
    }
}

/// The paper's qualitative claims against our numbers.
pub fn claims(plan: &Plan, points: &[PointResult]) -> Vec<Claim> {
    let base: Vec<&PointResult> = points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    let mut out = Vec::new();

    out.extend(claim_reward(&base));
    out.extend(claims_lambda(plan, &base));
    out.extend(claim_variants(plan, points));
    out.extend(claim_tour(&base));
    out
}

/// `a`'s reward is significantly above `b`'s (paired over the same episodes).
fn reward_above(a: &PolicyResult, b: &PolicyResult) -> bool {
    a.paired(b, host_common::result::Figure::Reward)
        .is_ok_and(|p| p.significant && p.diff.mean > 0.0)
}

/// DRL above RW on reward at every lambda (Fig. 3a).
fn claim_reward(base: &[&PointResult]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 1. DRL beats RW on reward at every lambda: a paired test on the same episodes.
    let mut wins = 0;
    let mut ev = Vec::new();
    for p in base {
        if let (Some(d), Some(r)) = (p.get("dqn"), p.get("rw")) {
            wins += usize::from(reward_above(d, r));
            ev.push(format!(
                "λ={}: {} vs {}",
                p.lambda,
                host_common::result::pm(d.reward_per_episode, d.ci95.reward_per_episode, 1),
                host_common::result::pm(r.reward_per_episode, r.ci95.reward_per_episode, 1)
            ));
        }
    }
    out.push(Claim {
        claim: "DRL has a higher accumulated reward than RW for every λ (Fig. 3a)".into(),
        verdict: if wins == base.len() && !base.is_empty() {
            "agrees".into()
        } else if wins > 0 {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "DQN significantly above RW (paired t test, 5 %) at {wins} of {} λ (DQN vs RW: {})",
            base.len(),
            ev.join("; "),
        ),
    });
    out
}

/// The baselines' figures do not depend on lambda, the DQN's do (Fig. 3b, c), and the DQN reaches GA's age at small lambda and NN's power at large lambda (Fig. 4).
fn claims_lambda(plan: &Plan, base: &[&PointResult]) -> Vec<Claim> {
    let mut out = Vec::new();
    let vals = |pol: &str, m: usize| -> Vec<f64> {
        base.iter()
            .filter_map(|p| p.get(pol).map(|r| metric(r, m)))
            .collect()
    };
    // 2. Baselines' age and power do not depend on lambda; the DQN's do.
    let sp = |pol: &str| (spread(&vals(pol, 1)), spread(&vals(pol, 2)));
    let (ga, nn, rw, tour, dqn) = (sp("ga"), sp("nn"), sp("rw"), sp("tour"), sp("dqn"));
    let fixed = [ga, nn, rw].iter().all(|s| s.0 < 1e-9 && s.1 < 1e-9);
    let dqn_p = vals("dqn", 2);
    let dqn_a = vals("dqn", 1);
    let (p_first, p_last) = (
        dqn_p.first().copied().unwrap_or(f64::NAN),
        dqn_p.last().copied().unwrap_or(f64::NAN),
    );
    let (a_first, a_last) = (
        dqn_a.first().copied().unwrap_or(f64::NAN),
        dqn_a.last().copied().unwrap_or(f64::NAN),
    );
    let dqn_moves = dqn.0 > 0.05 || dqn.1 > 0.05;
    let steps_down = dqn_p.windows(2).filter(|w| w[1] < w[0]).count();
    let steps_up = dqn_a.windows(2).filter(|w| w[1] > w[0]).count();
    let trade = p_last < p_first && a_last >= a_first;
    out.push(Claim {
        claim: "Age and power of GA, NN and RW do not depend on λ; those of DRL do, trading age for power as λ grows (Fig. 3b, 3c)".into(),
        verdict: if fixed && dqn_moves && trade {
            "agrees".into()
        } else if fixed && dqn_moves {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "spread (max - min) / mean over λ of age / power: GA {:.1}% / {:.1}%, NN {:.1}% / {:.1}%, RW {:.1}% / {:.1}% (same behaviour, common random numbers); DQN {:.1}% / {:.1}%; DQN from λ={} to λ={}: age {:.3} → {:.3}, power {:.4} → {:.4} mW (power falls at {steps_down} and age rises at {steps_up} of the {} steps between neighbouring λ); Tour (uses λ, beyond the paper) {:.1}% / {:.1}%",
            100.0 * ga.0, 100.0 * ga.1, 100.0 * nn.0, 100.0 * nn.1, 100.0 * rw.0, 100.0 * rw.1,
            100.0 * dqn.0, 100.0 * dqn.1,
            plan.lambdas.first().copied().unwrap_or(0.0),
            plan.lambdas.last().copied().unwrap_or(0.0),
            a_first, a_last, p_first, p_last,
            dqn_p.len().saturating_sub(1),
            100.0 * tour.0, 100.0 * tour.1
        ),
    });

    // 3. GA-like age at small lambda, NN-like power at large lambda.
    let ga_age = vals("ga", 1).first().copied().unwrap_or(f64::NAN);
    let nn_power = vals("nn", 2).first().copied().unwrap_or(f64::NAN);
    let best_age_small = dqn_a.iter().take(2).copied().fold(f64::INFINITY, f64::min);
    let age_gap = rel(best_age_small, ga_age);
    let power_gap = rel(p_last, nn_power);
    let ok_age = age_gap <= 0.10;
    let ok_power = power_gap <= 0.25;
    out.push(Claim {
        claim: "DRL reaches GA-like age at small λ and NN-like power at large λ (Figs. 3, 4)".into(),
        verdict: match (ok_age, ok_power) {
            (true, true) => "agrees".into(),
            (true, false) | (false, true) => "partly".into(),
            _ => "differs".into(),
        },
        evidence: format!(
            "best DQN age at the two smallest λ {:.3} vs GA {:.3} ({:+.1}%; within 10% counts as GA-like); DQN power at λ={} {:.4} mW vs NN {:.4} mW ({:+.1}%; within 25% counts as NN-like)",
            best_age_small,
            ga_age,
            100.0 * age_gap,
            plan.lambdas.last().copied().unwrap_or(0.0),
            p_last,
            nn_power,
            100.0 * power_gap
        ),
    });

    out
}

/// More UAVs and fewer devices improve the achievable region (Fig. 4, `--full`).
fn claim_variants(plan: &Plan, points: &[PointResult]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 4. More UAVs and fewer devices improve the region.
    if plan.variants.len() > 1 {
        let (u0, k0) = plan.variants[0];
        // A region summary per variant: the DQN's best age and best power over lambda.
        let summary = |u: u8, k: u16| -> Option<(f64, f64)> {
            let v: Vec<&PolicyResult> = points
                .iter()
                .filter(|p| (p.uavs, p.devices) == (u, k))
                .filter_map(|p| p.dqn.as_ref())
                .collect();
            if v.is_empty() {
                return None;
            }
            Some((
                v.iter()
                    .map(|r| r.ergodic_age)
                    .fold(f64::INFINITY, f64::min),
                v.iter()
                    .map(|r| r.ergodic_power_mw)
                    .fold(f64::INFINITY, f64::min),
            ))
        };
        let mut us: Vec<u8> = plan
            .variants
            .iter()
            .filter(|v| v.1 == k0)
            .map(|v| v.0)
            .collect();
        us.sort_unstable();
        let mut ks: Vec<u16> = plan
            .variants
            .iter()
            .filter(|v| v.0 == u0)
            .map(|v| v.1)
            .collect();
        ks.sort_unstable();
        let su: Vec<(u8, (f64, f64))> = us
            .iter()
            .filter_map(|&u| summary(u, k0).map(|s| (u, s)))
            .collect();
        let sk: Vec<(u16, (f64, f64))> = ks
            .iter()
            .filter_map(|&k| summary(u0, k).map(|s| (k, s)))
            .collect();
        let u_age_better = su.windows(2).all(|w| w[1].1 .0 <= w[0].1 .0);
        let u_pow_better = su.windows(2).all(|w| w[1].1 .1 <= w[0].1 .1);
        let k_age_better = sk.windows(2).all(|w| w[0].1 .0 <= w[1].1 .0);
        let k_pow_better = sk.windows(2).all(|w| w[0].1 .1 <= w[1].1 .1);
        let n_ok = [u_age_better, u_pow_better, k_age_better, k_pow_better]
            .iter()
            .filter(|b| **b)
            .count();
        out.push(Claim {
            claim: "More UAVs and fewer devices improve both age and power of the achievable region (Fig. 4)".into(),
            verdict: match n_ok {
                4 => "agrees".into(),
                0 => "differs".into(),
                _ => "partly".into(),
            },
            evidence: format!(
                "DQN best age / best power over λ: {}; {}. GA for reference (power is per device and slot, so more updates per device cost more of it): {}",
                su.iter()
                    .map(|(u, s)| format!("U={u}: {:.3} / {:.4} mW", s.0, s.1))
                    .collect::<Vec<_>>()
                    .join(", "),
                sk.iter()
                    .map(|(k, s)| format!("K={k}: {:.3} / {:.4} mW", s.0, s.1))
                    .collect::<Vec<_>>()
                    .join(", "),
                plan.variants
                    .iter()
                    .filter_map(|&(u, k)| {
                        points
                            .iter()
                            .find(|p| (p.uavs, p.devices) == (u, k))
                            .and_then(|p| p.get("ga"))
                            .map(|r| {
                                format!(
                                    "U={u} K={k}: {:.3} / {:.4} mW",
                                    r.ergodic_age, r.ergodic_power_mw
                                )
                            })
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    } else {
        out.push(Claim {
            claim: "More UAVs and fewer devices improve both age and power of the achievable region (Fig. 4)".into(),
            verdict: "not run".into(),
            evidence: "the U and K variants run with --full".into(),
        });
    }

    out
}

/// Beyond the paper: the DQN against Tour.
fn claim_tour(base: &[&PointResult]) -> Vec<Claim> {
    let mut out = Vec::new();
    // Beyond the paper: the DQN against the Tour baseline.
    let mut dominated_by_tour = 0;
    let mut beats_tour = 0;
    let mut verdicts = Vec::new();
    for p in base {
        if let (Some(d), Some(t)) = (p.get("dqn"), p.get("tour")) {
            let v = p.verdict("tour").map(|c| c.verdict);
            dominated_by_tour += usize::from(v == Some(host_common::stats::Verdict::Dominated));
            beats_tour += usize::from(reward_above(d, t));
            verdicts.push(format!("λ={}: {}", p.lambda, v.map_or("-", |v| v.word())));
        }
    }
    out.push(Claim {
        claim: "(beyond the paper) A learned policy is credible only against a strong hand-designed baseline: DQN vs Tour".into(),
        verdict: if beats_tour == base.len() {
            "agrees".into()
        } else if beats_tour > 0 {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "DQN reward significantly above Tour's at {beats_tour} of {} λ; Tour dominates the DQN (paired tests: significantly better on one of age and power, no significant loss on the other) at {dominated_by_tour} of {} λ; DQN vs Tour: {}",
            base.len(),
            base.len(),
            verdicts.join(", ")
        ),
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 40 episodes around `(age, power, reward)`, with per-policy noise (so that paired
    /// differences have spread and clear gaps are significant).
    fn result(policy: &str, age: f64, power: f64, reward: f64) -> PolicyResult {
        let salt = policy.bytes().map(f64::from).sum::<f64>();
        let mut s = host_common::result::EpisodeSamples::default();
        for i in 0..40 {
            let e = ((f64::from(i) * 0.37 + salt).sin()) * 0.01;
            s.age.push(age * (1.0 + e));
            s.power_mw.push(power * (1.0 + e));
            s.reward.push(reward * (1.0 + e));
            s.len.push(50.0);
        }
        PolicyResult::from_samples(policy.into(), s, &Metrics::new(), 2)
    }

    fn plan(lambdas: &[f32]) -> Plan {
        let mut p = Plan::new(Fidelity::Test, (2, 100), Some(1), false);
        p.lambdas = lambdas.to_vec();
        p
    }

    /// One point per lambda: GA (age 6.4, 0.05 mW), NN (8.0, 0.01 mW), RW (`rw_reward`) and
    /// Tour (`tour_reward`) the same at every lambda; the DQN's `(age, power, reward)` given.
    fn points(
        plan: &Plan,
        dqn: &[(f64, f64, f64)],
        rw_reward: f64,
        tour_reward: f64,
    ) -> Vec<PointResult> {
        plan.lambdas
            .iter()
            .zip(dqn)
            .map(|(&lambda, &(a, p, r))| {
                let mut pt = PointResult {
                    deployment: None,
                    deployments: 1,
                    uavs: 2,
                    devices: 100,
                    lambda,
                    scenario_hash: None,
                    dqn: Some(result("dqn", a, p, r)),
                    baselines: vec![
                        result("rw", 12.0, 0.05, rw_reward),
                        result("ga", 6.4, 0.05, -300.0),
                        result("nn", 8.0, 0.01, -400.0),
                        result("tour", 6.5, 0.03, tour_reward),
                    ],
                    verdicts: Vec::new(),
                };
                pt.compare().unwrap();
                pt
            })
            .collect()
    }

    fn verdicts(plan: &Plan, points: &[PointResult]) -> Vec<String> {
        claims(plan, points)
            .into_iter()
            .map(|c| c.verdict)
            .collect()
    }

    #[test]
    fn a_clear_win_agrees_with_every_claim_it_is_tested_on() {
        let p = plan(&[0.0, 25.0, 100.0]);
        // Age rises and power falls with lambda; GA's age at small lambda (6.5 vs 6.4, within
        // 10 %), NN's power at the largest (0.011 vs 0.01 mW, within 25 %); reward above RW's and
        // Tour's at every lambda.
        let dqn = [
            (6.5, 0.05, -310.0),
            (7.0, 0.03, -320.0),
            (7.6, 0.011, -330.0),
        ];
        let v = verdicts(&p, &points(&p, &dqn, -600.0, -400.0));
        assert_eq!(v, ["agrees", "agrees", "agrees", "not run", "agrees"]);
    }

    #[test]
    fn a_loss_differs() {
        let p = plan(&[0.0, 25.0, 100.0]);
        // Below RW and Tour everywhere; the same figures at every lambda; far from GA and NN.
        let dqn = [(9.0, 0.05, -700.0); 3];
        let v = verdicts(&p, &points(&p, &dqn, -600.0, -400.0));
        assert_eq!(v, ["differs", "differs", "differs", "not run", "differs"]);
    }

    #[test]
    fn a_mixed_result_is_partly() {
        let p = plan(&[0.0, 25.0, 100.0]);
        // Above RW at one lambda of three; moves with lambda but power rises (no trade-off);
        // GA-like age but power far above NN's; above Tour at one lambda.
        let dqn = [
            (6.5, 0.02, -350.0),
            (7.0, 0.03, -650.0),
            (7.6, 0.05, -700.0),
        ];
        let v = verdicts(&p, &points(&p, &dqn, -600.0, -400.0));
        assert_eq!(v, ["partly", "partly", "partly", "not run", "partly"]);
    }

    #[test]
    fn baselines_that_move_with_lambda_break_the_fixed_baseline_claim() {
        let p = plan(&[0.0, 25.0]);
        let dqn = [(6.5, 0.05, -310.0), (7.0, 0.02, -320.0)];
        let mut pts = points(&p, &dqn, -600.0, -400.0);
        pts[1].baselines[1] = result("ga", 7.0, 0.05, -300.0); // GA differs between the two lambdas.
        assert_eq!(verdicts(&p, &pts)[1], "differs");
    }
}
