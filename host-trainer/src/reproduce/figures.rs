//! The report's figures: Fig. 2 (trajectories), Fig. 3 (metrics vs lambda), Fig. 4
//! (achievable region) and the learning curves.

use super::*;

/// Trailing moving average over `w` rows.
pub(super) fn smooth(v: &[f64], w: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    let mut q = VecDeque::new();
    for &x in v {
        q.push_back(x);
        sum += x;
        if q.len() > w {
            sum -= q.pop_front().unwrap_or(0.0);
        }
        out.push(sum / q.len() as f64);
    }
    out
}

/// Reads a run's `metrics.csv`: `(episode, reward, age, power)` per row.
pub(super) fn read_metrics(path: &Path) -> Result<Vec<[f64; 4]>> {
    let rows: Vec<crate::rows::MetricsRow> =
        crate::rows::read_all(path, crate::training::METRICS_HEADER)?;
    Ok(rows
        .iter()
        .map(|r| [r.episode as f64, r.reward, r.age, r.power])
        .collect())
}

pub(super) fn display_name(policy: &str) -> String {
    match policy {
        "dqn" => "DQN".into(),
        "rw" => "RW".into(),
        "ga" => "GA".into(),
        "nn" => "NN".into(),
        "tour" => "Tour".into(),
        "rollout" => format!(
            "rollout (Tour base, H = {})",
            crate::rollout::DEFAULT_HORIZON
        ),
        p if p.starts_with("blob:") && p.ends_with(".f32.bin") => "DQN f32 blob".into(),
        p if p.starts_with("blob:") => "DQN blob".into(),
        p => p.into(),
    }
}

/// The fixed colour and marker of each policy in every chart.
pub(super) fn policy_style(policy: &str) -> (RGBColor, Marker) {
    match policy {
        "dqn" => (PALETTE[0], Marker::Circle),
        "ga" => (PALETTE[1], Marker::Square),
        "nn" => (PALETTE[2], Marker::Triangle),
        "rw" => (PALETTE[8], Marker::Cross),
        "tour" => (PALETTE[4], Marker::Ring),
        "rollout" => (PALETTE[5], Marker::Square),
        _ => (PALETTE[3], Marker::Circle),
    }
}

/// The figure files of a report.
pub const FIGURES: [&str; 4] = [
    "fig2_trajectories.png",
    "fig3_vs_lambda.png",
    "fig4_region.png",
    "learning_curves.png",
];

pub(super) fn fig2(
    ctx: &Ctx<'_>,
    base: &ScenarioFile,
    dqn_run: &Path,
) -> Result<Vec<TrajectoryStats>> {
    let dep = &base.deployment;
    let lambda = ctx.plan.export_lambda;
    let seed = host_common::seeds::episode_seed(Stream::Test, ctx.o.seed, 0);
    let specs = [
        (PolicySpec::Nn, "NN"),
        (PolicySpec::Ga, "GA"),
        (PolicySpec::Dqn(dqn_run.to_path_buf()), "DQN"),
    ];
    let mut all_paths = Vec::new();
    let mut stats = Vec::new();
    for (spec, name) in &specs {
        let mut p = eval::make_policy(spec, dep, lambda, ctx.o.seed)?;
        let (paths, m) = record_episode(dep, p.as_mut(), lambda, seed)?;
        stats.push(TrajectoryStats {
            policy: name.to_string(),
            slots: m.slots,
            ergodic_age: m.ergodic_age(),
            ergodic_power_mw: m.ergodic_power_mw(),
            moves: paths.iter().map(|p| p.moves.len()).collect(),
            updates: m.updates,
        });
        all_paths.push(paths);
    }
    let letters = ["(a)", "(b)", "(c)"];
    let panels = specs
        .iter()
        .zip(&all_paths)
        .zip(&stats)
        .zip(letters)
        .map(|(((spec, paths), st), letter)| MapPanel {
            title: format!(
                "{letter} {}{}: {} slots, age {:.2}, power {:.4} mW",
                spec.1,
                if matches!(spec.0, PolicySpec::Dqn(_)) {
                    format!(" (λ = {lambda})")
                } else {
                    String::new()
                },
                st.slots,
                st.ergodic_age,
                st.ergodic_power_mw
            ),
            paths: paths.as_slice(),
            max_slot: None,
        })
        .collect();
    let c = &dep.config;
    let fig = TrajectoryFigure {
        title: Some(format!(
            "Fig. 2: UAV trajectories of one paper-mode episode (K = {}, U = {}, {} clusters; same start and random stream for all three)",
            c.devices, c.uavs, c.clusters
        )),
        panels,
        uav_labels: (0..usize::from(c.uavs))
            .map(|u| format!("UAV {u} path (from depot {})", u % usize::from(c.depots)))
            .collect(),
        notes: {
            let mut n = vec![
                format!("scenario {:08x}, seed {}", base.scenario_hash, ctx.o.seed),
                format!(
                    "{}x{} cells of {} m; slot tau = {} s",
                    c.grid_n,
                    c.grid_n,
                    c.cell_m,
                    c.cell_m / c.physics.speed_mps
                ),
                format!("test episode 0 of seed {}, from the depots", ctx.o.seed),
                "the episode ends when a UAV must recharge".to_string(),
                String::new(),
                "moves per UAV / device updates:".to_string(),
            ];
            for s in &stats {
                n.push(format!("  {}: {:?} / {}", s.policy, s.moves, s.updates));
            }
            n
        },
    };
    plot::draw_trajectories(&ctx.o.out.join(FIGURES[0]), dep, &fig)?;
    Ok(stats)
}

pub(super) fn metric(r: &PolicyResult, m: usize) -> f64 {
    match m {
        0 => r.reward_per_episode,
        1 => r.ergodic_age,
        _ => r.ergodic_power_mw,
    }
}

/// The 95 % half-width of [`metric`] `m`.
pub(super) fn metric_ci(r: &PolicyResult, m: usize) -> f64 {
    match m {
        0 => r.ci95.reward_per_episode,
        1 => r.ci95.ergodic_age,
        _ => r.ci95.ergodic_power_mw,
    }
}

/// "N training slots" per paper-trained run, or the range reached when the wall-clock cap
/// stopped runs.
pub(super) fn training_note(plan: &Plan, training: &[TrainRecord]) -> String {
    let paper = || training.iter().filter(|r| r.mission_slots.is_none());
    let slots: Vec<u64> = paper()
        .filter_map(|r| r.outcome.as_ref().map(|o| o.slots))
        .collect();
    let (lo, hi) = (
        slots.iter().copied().min().unwrap_or(0),
        slots.iter().copied().max().unwrap_or(0),
    );
    if slots.is_empty() || paper().all(|r| !r.stopped_by_cap) {
        format!("{} training slots", plan.train_slots)
    } else {
        format!(
            "{lo}..{hi} training slots (budget {}; the {}-min wall-clock cap stopped {} of {} runs)",
            plan.train_slots,
            plan.train_minutes_cap,
            paper().filter(|r| r.stopped_by_cap).count(),
            paper().count()
        )
    }
}

/// Fig. 3's style of a policy: the DQN solid, the baselines dashed.
fn fig3_style(pol: &str) -> SeriesStyle {
    let (c, mk) = policy_style(pol);
    if pol == "dqn" {
        SeriesStyle::line(c, mk)
    } else {
        SeriesStyle {
            line: Line::Dashed,
            width: 2,
            ..SeriesStyle::line(c, mk)
        }
    }
}

pub(super) fn fig3(ctx: &Ctx<'_>, points: &[&PointResult], slots_note: &str) -> Result<()> {
    let titles = [
        (
            "(a) Accumulated reward per episode",
            "reward per episode (eq. 12, summed over the slots)",
        ),
        ("(b) Ergodic age", "ergodic age Σ δ_k A_k (slots)"),
        ("(c) Ergodic power", "ergodic power (1/K) Σ P_k (mW)"),
    ];
    let panels = titles
        .iter()
        .enumerate()
        .map(|(m, (title, y))| ChartPanel {
            title: title.to_string(),
            x_desc: "λ (weight of power in the reward, slots/mW)".into(),
            y_desc: y.to_string(),
            series: POLICIES
                .iter()
                .map(|&pol| {
                    let rs: Vec<(f64, &PolicyResult)> = points
                        .iter()
                        .filter_map(|p| p.get(pol).map(|r| (f64::from(p.lambda), r)))
                        .collect();
                    Series::new(
                        display_name(pol),
                        fig3_style(pol),
                        rs.iter().map(|(l, r)| (*l, metric(r, m))).collect(),
                    )
                    .with_errors(rs.iter().map(|(_, r)| (0.0, metric_ci(r, m))).collect())
                })
                .collect(),
            x_range: None,
            y_range: None,
            own_legend: false,
        })
        .collect();
    let plan = ctx.plan;
    let fig = ChartFigure {
        title: format!(
            "Fig. 3: reward, age and power vs λ (paper mode, U = {}, K = {})",
            plan.variants[0].0, plan.variants[0].1
        ),
        panels,
        columns: 3,
        panel_size: (760, 600),
        legend: POLICIES
            .iter()
            .map(|&p| {
                let st = fig3_style(p);
                (
                    match p {
                        "dqn" => "DQN (one run per λ and deployment)".to_string(),
                        "tour" => "Tour (uses λ)".to_string(),
                        p => display_name(p),
                    },
                    st,
                )
            })
            .collect(),
        footnote: Some(format!(
            "{} randomised test episodes per policy, λ and deployment, {} deployments pooled (mean of their means), seed {}, common random numbers; error bars: 95 % stratified bootstrap intervals; DQN: one run per λ and deployment, {} each ({} run)",
            plan.eval_episodes,
            plan.deployments,
            ctx.o.seed,
            slots_note,
            plan.fidelity.name()
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[1]), &fig)
}

/// The colour of scenario variant `v` in Fig. 4 (by its place in the plan).
pub(super) fn variant_colour(plan: &Plan, v: (u8, u16)) -> RGBColor {
    let i = plan.variants.iter().position(|&x| x == v).unwrap_or(0);
    [PALETTE[0], PALETTE[1], PALETTE[2], PALETTE[3], PALETTE[4]][i % 5]
}

/// One region panel. `colour`: `None` colours by policy (one scenario), `Some` by scenario
/// variant (policies then differ by marker only).
pub(super) fn region_panel(
    title: String,
    points: &[PointResult],
    variants: &[(u8, u16)],
    colour: Option<&dyn Fn((u8, u16)) -> RGBColor>,
) -> ChartPanel {
    let mut series = Vec::new();
    for &(u, k) in variants {
        let pts: Vec<&PointResult> = points
            .iter()
            .filter(|p| (p.uavs, p.devices) == (u, k))
            .collect();
        let pick = |pol: &str| colour.map_or_else(|| policy_style(pol).0, |f| f((u, k)));
        let dqn: Vec<(f64, f64, String)> = pts
            .iter()
            .filter_map(|p| {
                p.dqn
                    .as_ref()
                    .map(|r| (r.ergodic_power_mw, r.ergodic_age, format!("λ={}", p.lambda)))
            })
            .collect();
        let both = |r: &PolicyResult| (r.ci95.ergodic_power_mw, r.ci95.ergodic_age);
        let dqn_err: Vec<(f64, f64)> = pts
            .iter()
            .filter_map(|p| p.dqn.as_ref().map(both))
            .collect();
        series.push(Series {
            label: "DQN over λ".into(),
            style: SeriesStyle::line(pick("dqn"), Marker::Circle),
            points: dqn.iter().map(|d| (d.0, d.1)).collect(),
            annotations: dqn.iter().map(|d| d.2.clone()).collect(),
            errors: dqn_err,
        });
        for pol in ["ga", "nn", "rw"] {
            // lambda does not change these baselines' behaviour: one point.
            if let Some(r) = pts.first().and_then(|p| p.get(pol)) {
                series.push(
                    Series::new(
                        display_name(pol),
                        SeriesStyle::points(pick(pol), policy_style(pol).1),
                        vec![(r.ergodic_power_mw, r.ergodic_age)],
                    )
                    .with_errors(vec![both(r)]),
                );
            }
        }
        series.push(
            Series::new(
                "Tour over λ",
                SeriesStyle {
                    line: Line::Dashed,
                    width: 2,
                    ..SeriesStyle::line(pick("tour"), Marker::Ring)
                },
                pts.iter()
                    .filter_map(|p| p.get("tour").map(|r| (r.ergodic_power_mw, r.ergodic_age)))
                    .collect(),
            )
            .with_errors(pts.iter().filter_map(|p| p.get("tour").map(both)).collect()),
        );
        series.push(
            Series::new(
                "rollout over λ",
                SeriesStyle {
                    line: Line::Dashed,
                    width: 2,
                    ..SeriesStyle::line(pick("rollout"), policy_style("rollout").1)
                },
                pts.iter()
                    .filter_map(|p| {
                        p.get("rollout")
                            .map(|r| (r.ergodic_power_mw, r.ergodic_age))
                    })
                    .collect(),
            )
            .with_errors(
                pts.iter()
                    .filter_map(|p| p.get("rollout").map(both))
                    .collect(),
            ),
        );
    }
    ChartPanel {
        title,
        x_desc: "ergodic power (1/K) Σ P_k (mW)".into(),
        y_desc: "ergodic age Σ δ_k A_k (slots)".into(),
        series,
        x_range: None,
        y_range: None,
        own_legend: false,
    }
}

pub(super) fn fig4(ctx: &Ctx<'_>, points: &[PointResult], slots_note: &str) -> Result<()> {
    let plan = ctx.plan;
    let (u0, k0) = plan.variants[0];
    let by_variant = |v: (u8, u16)| variant_colour(plan, v);
    let colour: Option<&dyn Fn((u8, u16)) -> RGBColor> = if plan.variants.len() > 1 {
        Some(&by_variant)
    } else {
        None
    };
    let mut panels = vec![region_panel(
        format!("(a) U = {u0}, K = {k0}: DQN over λ, baselines"),
        points,
        &plan.variants[..1],
        colour,
    )];
    if plan.variants.len() > 1 {
        let mut by_u: Vec<(u8, u16)> = plan
            .variants
            .iter()
            .copied()
            .filter(|v| v.1 == k0)
            .collect();
        by_u.sort_unstable();
        let mut by_k: Vec<(u8, u16)> = plan
            .variants
            .iter()
            .copied()
            .filter(|v| v.0 == u0)
            .collect();
        by_k.sort_unstable();
        panels.push(region_panel(
            format!(
                "(b) U ∈ {{{}}} at K = {k0}",
                by_u.iter()
                    .map(|v| v.0.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            points,
            &by_u,
            colour,
        ));
        panels.push(region_panel(
            format!(
                "(c) K ∈ {{{}}} at U = {u0}",
                by_k.iter()
                    .map(|v| v.1.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            points,
            &by_k,
            colour,
        ));
    }
    let n = panels.len();
    let mut legend: Vec<(String, SeriesStyle)> = Vec::new();
    for p in &panels {
        for s in &p.series {
            if !s.label.is_empty() && !legend.iter().any(|l| l.0 == s.label) {
                let mut st = s.style;
                if colour.is_some() {
                    // Marker and line tell the policy; the colour tells the scenario.
                    st.colour = RGBColor(70, 70, 70);
                }
                legend.push((s.label.clone(), st));
            }
        }
    }
    if colour.is_some() {
        for &v in &plan.variants {
            legend.push((
                format!("U = {}, K = {}", v.0, v.1),
                SeriesStyle {
                    colour: variant_colour(plan, v),
                    marker: Marker::None,
                    line: Line::Solid,
                    width: 8,
                },
            ));
        }
    }
    let fig = ChartFigure {
        title: "Fig. 4: achievable region of ergodic age and power (paper mode; lower left is better)"
            .into(),
        panels,
        columns: n,
        panel_size: if n == 1 { (1100, 800) } else { (900, 760) },
        legend,
        footnote: Some(format!(
            "DQN: one run per λ ∈ {{{}}} and deployment, {} each; GA, NN, RW do not depend on λ (one point each); Tour and rollout use λ; {} randomised test episodes x {} deployments pooled, seed {}; error bars: 95 % intervals",
            plan.lambdas.iter().map(|l| l.to_string()).collect::<Vec<_>>().join(", "),
            slots_note,
            plan.eval_episodes,
            plan.deployments,
            ctx.o.seed
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[2]), &fig)
}

pub(super) fn learning_curves(
    ctx: &Ctx<'_>,
    data: &[(f32, Vec<[f64; 4]>)],
    cfg: &crate::dqn::DqnConfig,
    slots_note: &str,
) -> Result<()> {
    let (u0, k0) = ctx.plan.variants[0];
    let longest = data.iter().map(|d| d.1.len()).max().unwrap_or(0);
    let window = (longest / 40).clamp(1, 100);
    let titles = [
        ("(a) Reward per training episode", "reward per episode"),
        (
            "(b) Ergodic age per training episode",
            "ergodic age (slots)",
        ),
        (
            "(c) Ergodic power per training episode",
            "ergodic power (mW)",
        ),
    ];
    let panels = titles
        .iter()
        .enumerate()
        .map(|(m, (title, y))| ChartPanel {
            title: title.to_string(),
            x_desc: "training episode (ε-greedy actions)".into(),
            y_desc: y.to_string(),
            series: data
                .iter()
                .enumerate()
                .map(|(i, (lambda, rows))| {
                    let ys: Vec<f64> = rows.iter().map(|r| r[m + 1]).collect();
                    let sm = smooth(&ys, window);
                    Series::new(
                        format!("λ = {lambda}"),
                        SeriesStyle {
                            colour: PALETTE[i % PALETTE.len()],
                            marker: Marker::None,
                            line: Line::Solid,
                            width: 2,
                        },
                        rows.iter().zip(sm).map(|(r, s)| (r[0], s)).collect(),
                    )
                })
                .collect(),
            x_range: None,
            y_range: None,
            own_legend: false,
        })
        .collect();
    let fig = ChartFigure {
        title: format!(
            "Learning curves of the DQN runs (deployment 0, U = {u0}, K = {k0}){}",
            if window > 1 {
                format!(": moving average over {window} episodes")
            } else {
                String::new()
            }
        ),
        panels,
        columns: 3,
        panel_size: (760, 560),
        legend: data
            .iter()
            .enumerate()
            .map(|(i, (lambda, _))| {
                (
                    format!("λ = {lambda}"),
                    SeriesStyle {
                        colour: PALETTE[i % PALETTE.len()],
                        marker: Marker::None,
                        line: Line::Solid,
                        width: 3,
                    },
                )
            })
            .collect(),
        footnote: Some(format!(
            "from each run's metrics.csv; {slots_note}, seed {}; ε falls linearly from {} to {} over the first {} slots, learning starts at slot {}",
            ctx.o.seed,
            cfg.start_e,
            cfg.end_e,
            cfg.exploration_slots,
            cfg.learning_starts
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[3]), &fig)
}
