//! 95 % confidence intervals and paired comparisons for evaluation figures (docs/DESIGN.md §11).
//!
//! - One deployment: the samples are per-episode (or per-mission) values, independent because
//!   every episode starts from its own seed; [`mean_ci`] is Student's t interval.
//! - Several deployments (strata): the pooled figure is the mean of the deployments' means
//!   (each deployment weighs the same), [`stratified_ci`] its t interval with the stratified
//!   standard error and Welch–Satterthwaite degrees of freedom; [`stratified_bootstrap`] is the
//!   percentile interval of the same statistic from resampling within each stratum (the
//!   practice of Agarwal et al., NeurIPS 2021), for comparison.
//! - Two policies on common random numbers: [`paired`] tests the per-episode differences;
//!   [`verdict`] turns the age and power tests into dominates / dominated / trade-off / tie.
//!
//! A sample with no spread (a deterministic policy from the paper's fixed start: one
//! trajectory repeated) has a zero-width interval and is never "significant": nothing was
//! sampled, so nothing can be concluded.

use policy_core::rng::Pcg32;
use serde::Serialize;

/// Two-sided 95 % quantiles of Student's t, `t_{0.975}(df)` for df = 1..=30.
const T975: [f64; 30] = [
    12.706_205, 4.302_653, 3.182_446, 2.776_445, 2.570_582, 2.446_912, 2.364_624, 2.306_004,
    2.262_157, 2.228_139, 2.200_985, 2.178_813, 2.160_369, 2.144_787, 2.131_450, 2.119_905,
    2.109_816, 2.100_922, 2.093_024, 2.085_963, 2.079_614, 2.073_873, 2.068_658, 2.063_899,
    2.059_539, 2.055_529, 2.051_831, 2.048_407, 2.045_230, 2.042_272,
];

/// `t_{0.975}(df)`: the table up to 30, above it the Cornish–Fisher expansion around the
/// normal quantile (error below 1e-5 there). `df` below 1 gives NaN.
pub fn t975(df: f64) -> f64 {
    if df.is_nan() || df < 1.0 {
        return f64::NAN;
    }
    if df <= 30.0 {
        // Non-integer df (Welch): interpolate linearly in 1/df between table entries.
        let lo = df.floor() as usize;
        let hi = df.ceil() as usize;
        let (tl, th) = (T975[lo - 1], T975[hi - 1]);
        if lo == hi {
            return tl;
        }
        let f = (1.0 / df - 1.0 / hi as f64) / (1.0 / lo as f64 - 1.0 / hi as f64);
        return th + f * (tl - th);
    }
    let z: f64 = 1.959_963_984_540_054;
    let (z3, z5, z7, z9) = (z.powi(3), z.powi(5), z.powi(7), z.powi(9));
    z + (z3 + z) / (4.0 * df)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * df * df)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * df.powi(3))
        + (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z) / (92_160.0 * df.powi(4))
}

/// A mean with its 95 % interval `mean ± half_width` (NaN half-width: fewer than two samples).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// The point estimate.
    pub mean: f64,
    /// Half-width of the 95 % confidence interval.
    pub ci95: f64,
    /// Samples it rests on (all strata together).
    pub n: u64,
}

impl Estimate {
    /// Lower end of the interval.
    pub fn lo(&self) -> f64 {
        self.mean - self.ci95
    }

    /// Upper end of the interval.
    pub fn hi(&self) -> f64 {
        self.mean + self.ci95
    }

    /// Half-width relative to `|mean|` (NaN for a zero mean).
    pub fn relative(&self) -> f64 {
        self.ci95 / self.mean.abs()
    }

    /// `12.345 ± 0.067` with `digits` decimals.
    pub fn show(&self, digits: usize) -> String {
        if self.ci95.is_finite() {
            format!("{:.*} ± {:.*}", digits, self.mean, digits, self.ci95)
        } else {
            format!("{:.*} ± n/a", digits, self.mean)
        }
    }
}

fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = if x.len() > 1 {
        x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)
    } else {
        f64::NAN
    };
    (mean, var)
}

/// Mean and Student's t 95 % interval of independent samples.
pub fn mean_ci(x: &[f64]) -> Estimate {
    stratified_ci(&[x])
}

/// The mean of the strata's means, with the t interval of its stratified standard error
/// `sqrt(sum_d s_d^2 / n_d) / D` and Welch–Satterthwaite degrees of freedom. With one
/// stratum this is [`mean_ci`]. Empty strata are skipped.
pub fn stratified_ci(strata: &[&[f64]]) -> Estimate {
    let strata: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
    let n: u64 = strata.iter().map(|s| s.len() as u64).sum();
    if strata.is_empty() {
        return Estimate {
            mean: f64::NAN,
            ci95: f64::NAN,
            n: 0,
        };
    }
    let d = strata.len() as f64;
    let (mut mean, mut var, mut ws_den) = (0.0, 0.0, 0.0);
    for s in &strata {
        let (m, v) = mean_var(s);
        let vd = v / s.len() as f64;
        mean += m / d;
        var += vd;
        ws_den += vd * vd / (s.len() as f64 - 1.0);
    }
    let se = var.sqrt() / d;
    let ci95 = if var == 0.0 {
        0.0
    } else {
        t975(var * var / ws_den) * se
    };
    Estimate { mean, ci95, n }
}

/// The percentile 95 % interval of the mean of strata means from `reps` stratified bootstrap
/// resamples (each stratum resampled with replacement to its own size), seeded. The reported
/// half-width is half the interval's width; `mean` is the sample statistic.
pub fn stratified_bootstrap(strata: &[&[f64]], reps: usize, seed: u64) -> Estimate {
    let point = stratified_ci(strata);
    let strata: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
    if strata.is_empty() || reps < 2 {
        return Estimate {
            ci95: f64::NAN,
            ..point
        };
    }
    let mut rng = Pcg32::new(seed);
    let d = strata.len() as f64;
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            strata
                .iter()
                .map(|s| {
                    let n = s.len() as u32;
                    let sum: f64 = (0..n)
                        .map(|_| s.get(rng.below(n) as usize).copied().unwrap_or(0.0))
                        .sum();
                    sum / f64::from(n)
                })
                .sum::<f64>()
                / d
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let i = ((reps - 1) as f64 * p).round() as usize;
        stats.get(i).copied().unwrap_or(f64::NAN)
    };
    Estimate {
        ci95: (q(0.975) - q(0.025)) / 2.0,
        ..point
    }
}

/// A paired comparison `a - b` on common random numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Paired {
    /// Mean difference `a - b` with its 95 % interval.
    pub diff: Estimate,
    /// The interval excludes zero (two-sided paired t test at 5 %), and has width.
    pub significant: bool,
}

/// Pairs mismatched in count between the two sides of a stratum.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unpaired {
    /// Stratum index.
    pub stratum: usize,
    /// Samples of `a` and `b` there.
    pub lens: (usize, usize),
}

impl std::fmt::Display for Unpaired {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "deployment {} has {} episodes on one side and {} on the other: not paired",
            self.stratum, self.lens.0, self.lens.1
        )
    }
}

impl std::error::Error for Unpaired {}

/// The paired (stratified) t test of `a - b`: episode `i` of stratum `d` of `a` against the
/// same episode of `b`.
pub fn paired(a: &[&[f64]], b: &[&[f64]]) -> Result<Paired, Unpaired> {
    if a.len() != b.len() {
        return Err(Unpaired {
            stratum: a.len().min(b.len()),
            lens: (a.len(), b.len()),
        });
    }
    let mut diffs: Vec<Vec<f64>> = Vec::with_capacity(a.len());
    for (d, (x, y)) in a.iter().zip(b).enumerate() {
        if x.len() != y.len() {
            return Err(Unpaired {
                stratum: d,
                lens: (x.len(), y.len()),
            });
        }
        diffs.push(x.iter().zip(y.iter()).map(|(p, q)| p - q).collect());
    }
    let refs: Vec<&[f64]> = diffs.iter().map(Vec::as_slice).collect();
    let diff = stratified_ci(&refs);
    let significant = diff.ci95.is_finite() && diff.ci95 > 0.0 && diff.mean.abs() > diff.ci95;
    Ok(Paired { diff, significant })
}

/// How policy `a` compares with `b` on age and power (lower is better for both).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Significantly better on one metric, no significant loss on the other.
    Dominates,
    /// Significantly worse on one metric, no significant gain on the other.
    Dominated,
    /// Significantly better on one and worse on the other.
    TradeOff,
    /// No significant difference.
    Tie,
}

impl Verdict {
    /// The word in tables.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Dominates => "dominates",
            Verdict::Dominated => "dominated",
            Verdict::TradeOff => "trade-off",
            Verdict::Tie => "tie",
        }
    }
}

/// The verdict of `a` against `b` from the paired tests of age and power (`a - b`).
pub fn verdict(age: &Paired, power: &Paired) -> Verdict {
    let better = |p: &Paired| p.significant && p.diff.mean < 0.0;
    let worse = |p: &Paired| p.significant && p.diff.mean > 0.0;
    let (b, w) = (better(age) || better(power), worse(age) || worse(power));
    match (b, w) {
        (true, false) => Verdict::Dominates,
        (false, true) => Verdict::Dominated,
        (true, true) => Verdict::TradeOff,
        (false, false) => Verdict::Tie,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        assert!((t975(1.0) - 12.706).abs() < 1e-3);
        assert!((t975(10.0) - 2.228).abs() < 1e-3);
        // Beyond the table: 2.0003 (df 60), 1.9799 (df 120), 1.9623 (df 1000), z as df grows.
        assert!((t975(60.0) - 2.0003).abs() < 1e-4);
        assert!((t975(120.0) - 1.9799).abs() < 1e-4);
        assert!((t975(1000.0) - 1.9623).abs() < 1e-4);
        assert!((t975(31.0) - 2.0395).abs() < 1e-4);
        // Between table entries (Welch's df): between its neighbours.
        let t = t975(4.5);
        assert!(t < t975(4.0) && t > t975(5.0));
        assert!(t975(0.5).is_nan());
    }

    #[test]
    fn t_interval_matches_a_hand_computed_case() {
        // x = 1..5: mean 3, s^2 = 2.5, se = sqrt(2.5 / 5) = 0.70711, t(4) = 2.77645,
        // half-width 1.96324.
        let e = mean_ci(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(e.n, 5);
        assert!((e.mean - 3.0).abs() < 1e-12);
        assert!((e.ci95 - 1.963_24).abs() < 1e-4, "{}", e.ci95);
        assert!(mean_ci(&[4.0]).ci95.is_nan());
        assert_eq!(mean_ci(&[2.0, 2.0, 2.0]).ci95, 0.0);
    }

    #[test]
    fn stratified_interval_matches_a_hand_computed_case() {
        // Strata {1,2,3} (mean 2, s^2 1, n 3) and {10,14} (mean 12, s^2 8, n 2):
        // pooled mean 7; v = 1/3 + 4 = 4.3333; se = sqrt(v) / 2 = 1.04083;
        // df = v^2 / ((1/3)^2 / 2 + 4^2 / 1) = 18.7778 / 16.0556 = 1.16955;
        // t(1.16955) interpolated in 1/df between t(1) and t(2).
        let e = stratified_ci(&[&[1.0, 2.0, 3.0], &[10.0, 14.0]]);
        assert!((e.mean - 7.0).abs() < 1e-12);
        let df: f64 = (13.0f64 / 3.0).powi(2) / (1.0 / 18.0 + 16.0);
        let f = (1.0 / df - 0.5) / (1.0 - 0.5);
        let t = 4.302_653 + f * (12.706_205 - 4.302_653);
        assert!(
            (e.ci95 - t * 1.040_833).abs() < 1e-4,
            "{} vs {}",
            e.ci95,
            t * 1.040_833
        );
        // One stratum: the plain t interval.
        let x = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        assert_eq!(stratified_ci(&[&x]), mean_ci(&x));
    }

    fn normal_sample(n: usize, mean: f64, sd: f64, seed: u64) -> Vec<f64> {
        // Box–Muller from PCG32 uniforms.
        let mut r = Pcg32::new(seed);
        let mut u = || (f64::from(r.next_u32()) + 0.5) / 4_294_967_296.0;
        (0..n)
            .map(|_| {
                let (a, b) = (u(), u());
                mean + sd * (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
            })
            .collect()
    }

    #[test]
    fn bootstrap_agrees_with_the_t_interval_on_a_large_sample() {
        let a = normal_sample(400, 10.0, 2.0, 1);
        let b = normal_sample(400, 20.0, 4.0, 2);
        let t = stratified_ci(&[&a, &b]);
        let bs = stratified_bootstrap(&[&a, &b], 4000, 3);
        assert_eq!(bs.mean, t.mean);
        assert!(
            (bs.ci95 / t.ci95 - 1.0).abs() < 0.1,
            "{} vs {}",
            bs.ci95,
            t.ci95
        );
        // Seeded: the same resamples again.
        assert_eq!(bs, stratified_bootstrap(&[&a, &b], 4000, 3));
    }

    #[test]
    fn paired_verdicts_on_synthetic_data() {
        let base = normal_sample(200, 10.0, 3.0, 4);
        let noise = normal_sample(200, 0.0, 0.2, 5);
        let power = normal_sample(200, 0.05, 0.01, 6);
        let shift = |x: &[f64], d: f64, n: &[f64]| -> Vec<f64> {
            x.iter().zip(n).map(|(v, e)| v + d + e).collect()
        };
        let same_power: Vec<f64> = power.clone();
        // A clear win: 0.5 lower age on every episode (plus noise), the same power.
        let better = shift(&base, -0.5, &noise);
        let age = paired(&[&better], &[&base]).unwrap();
        let pw = paired(&[&same_power], &[&power]).unwrap();
        assert!(age.significant && age.diff.mean < 0.0);
        assert!(!pw.significant, "identical samples are not different");
        assert_eq!(verdict(&age, &pw), Verdict::Dominates);
        // A tie: differences that are pure noise around zero.
        let centred: Vec<f64> = {
            let m = noise.iter().sum::<f64>() / noise.len() as f64;
            base.iter().zip(&noise).map(|(v, e)| v + e - m).collect()
        };
        let age = paired(&[&centred], &[&base]).unwrap();
        assert!(!age.significant, "{:?}", age.diff);
        assert_eq!(verdict(&age, &pw), Verdict::Tie);
        // A loss: worse age.
        let worse = shift(&base, 0.5, &noise);
        let age = paired(&[&worse], &[&base]).unwrap();
        assert_eq!(verdict(&age, &pw), Verdict::Dominated);
        // Better age at a significantly higher power: a trade-off.
        let dearer: Vec<f64> = power.iter().map(|p| p * 2.0).collect();
        let age = paired(&[&better], &[&base]).unwrap();
        let pw = paired(&[&dearer], &[&power]).unwrap();
        assert_eq!(verdict(&age, &pw), Verdict::TradeOff);
        // Unequal episode counts are refused.
        assert!(paired(&[&base[..10]], &[&base[..9]]).is_err());
    }

    #[test]
    fn a_repeated_trajectory_is_never_significant() {
        // Deterministic policies from the paper's fixed start: every episode the same.
        let a = vec![6.39; 200];
        let b = vec![6.46; 200];
        let p = paired(&[&a], &[&b]).unwrap();
        assert_eq!(p.diff.ci95, 0.0);
        assert!(!p.significant);
    }
}
