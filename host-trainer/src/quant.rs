//! Post-training int8 quantisation and the model-blob writer (host side, std).
//!
//! Input: the trained f32 layers, `(w, b)` with `w` row-major `[out][in]`, ReLU on every
//! layer but the last, plus calibration observations. Everything the device needs is
//! folded here (microflow-rs style), so the device does an i32 dot product and one
//! fixed-point requantisation per output:
//!
//! 1. Input steps: feature `i` is coded as `round(x * k_i) - 128` (zero point -128, codes
//!    for [0, 1]); `k_i` is given by the caller, normally the largest multiple of the
//!    feature's denominator up to 255 (`export::input_steps`), which codes every
//!    observation exactly at a scale near 1/255 for every feature.
//! 2. Activation maxima: the f32 network runs over the calibration set; each hidden layer's
//!    maximum post-ReLU output `A_l` (or a percentile, [`QuantConfig::act_percentile`]) and
//!    each channel's own maximum `a_l[o]` give the channel's scale
//!    `s_l[o] = A_l^(1 - alpha) a_l[o]^alpha / 255` (zero point -128, so the 256 codes span
//!    `[0, s_l[o] * 255]`; `alpha` = [`QuantConfig::act_channel_alpha`], 0.5 by default).
//!    The default `A_l` is the maximum: nothing seen in calibration is clipped, which
//!    matters more for the argmax than resolution near 0.
//! 3. Weights: each row as it multiplies the integer inputs, `w~[o][i] = w[o][i] s_in[i]`
//!    (the input scales folded in), per output channel `s_acc[o] = max_i |w~[o][i]| / 127`,
//!    `w_q` in [-127, 127]. By default the rounding is error feedback (GPTQ): the inputs of
//!    a row are rounded one at a time and each rounding error is spread over the inputs
//!    not yet rounded, weighted by how they co-vary on the calibration set as the int8
//!    network sees it ([`QuantConfig::error_feedback`]); otherwise to nearest.
//! 4. Biases in accumulator scale: `b_q[o] = round(b'[o] / s_acc[o]) + 128 sum_i w_q[o][i]`
//!    (the zero point's term), where `b'` is the bias less the mean output shift that
//!    rounding the row causes on the calibration inputs, `sum_i (w_hat - w)[o][i] * E[x_i]`
//!    (bias correction; optional, default on).
//! 5. Hidden multipliers: `M[o] = s_acc[o] / s_out[o]`, as a Q31 mantissa and shift
//!    ([`quantize_multiplier`]).
//! 6. Output: one scale `s_q` common to all actions, chosen so that the largest possible
//!    accumulator of any channel (`|b_q| + 128 * sum |w_q|`) maps to 2^24: the integer
//!    Q-values can never saturate and keep ~24 bits of resolution. `M[o] = s_acc[o] / s_q`.
//!
//! All scale arithmetic is f64; the blob stores the folded integers and two f32 scales.

use std::fmt;

use policy_core::blob::{Blob, BlobError, BlobRepr, Fingerprint, LayerRecord, ModelKind};
use policy_core::nn::{
    quantize_input, Activation, LayerF32View, LayerI8View, Network, NnError, ACT_ZERO_POINT,
    SHIFT_MAX, SHIFT_MIN,
};

/// One trained f32 layer: weights row-major `[out][in]`, biases `[out]`.
pub type FloatLayer = (Vec<f32>, Vec<f32>);

/// The output accumulator bound is mapped to this many integer steps.
const OUTPUT_RANGE: f64 = (1u32 << 24) as f64;

/// Why quantisation or writing failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QuantError {
    /// The layers do not chain, or do not match the fingerprint's observation and action
    /// sizes, or a calibration observation has the wrong length.
    ShapeMismatch,
    /// No calibration observations.
    EmptyCalibration,
    /// A weight, bias, calibration value or scale is NaN or infinite.
    NonFinite,
    /// A multiplier is negative or at least 2^30 (not representable).
    MultiplierOutOfRange,
    /// Observations and legality masks differ in number ([`argmax_agreement`]).
    MaskCount,
    /// An input step is 0 ([`quantise`]).
    BadInputSteps,
    /// Building or running a network failed.
    Nn(NnError),
    /// The written blob does not parse back.
    Blob(BlobError),
}

impl fmt::Display for QuantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            QuantError::ShapeMismatch => f.write_str("layer shapes do not chain or match"),
            QuantError::EmptyCalibration => f.write_str("no calibration observations"),
            QuantError::NonFinite => f.write_str("non-finite weight, bias or observation"),
            QuantError::MultiplierOutOfRange => f.write_str("multiplier not representable"),
            QuantError::MaskCount => f.write_str("observation and mask counts differ"),
            QuantError::BadInputSteps => f.write_str("an input step is 0 (steps are 1..=255)"),
            QuantError::Nn(e) => write!(f, "network: {e}"),
            QuantError::Blob(e) => write!(f, "blob: {e}"),
        }
    }
}

impl std::error::Error for QuantError {}

impl From<NnError> for QuantError {
    fn from(e: NnError) -> Self {
        QuantError::Nn(e)
    }
}

impl From<BlobError> for QuantError {
    fn from(e: BlobError) -> Self {
        QuantError::Blob(e)
    }
}

/// Quantisation choices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantConfig {
    /// Which quantile of each hidden layer's calibration activations sets its scale:
    /// 1.0 (default) takes the maximum; e.g. 0.9999 clips the top 0.01 %.
    pub act_percentile: f64,
    /// Bias correction (Nagel et al. 2019): subtract from each bias the mean output shift
    /// that rounding its weight row causes on the calibration inputs. Default on.
    pub bias_correction: bool,
    /// Per-channel activation scales, folded into the next layer's weights: hidden channel
    /// `o` of layer `l` gets `s_l[o] = A_l^(1 - alpha) * a_l[o]^alpha / 255`, with `A_l` the
    /// layer's calibration maximum (or percentile) and `a_l[o]` the channel's own maximum.
    /// The next layer reads `x_q[i] = x[i] / s_l[i]`, so its weight row is quantised as
    /// `w[o][i] * s_l[i]` (per output channel, as always); the device kernels do not change,
    /// only the folded integers. 0 = one scale per layer; 1 = every channel uses all 256
    /// codes (a channel that never exceeds a tenth of the layer's maximum is no longer
    /// resolved in 26 steps, but the next layer's folded rows then span larger ranges);
    /// 0.5 (default, the geometric mean) measured best (`test_agreement_paper_net`).
    pub act_channel_alpha: f64,
    /// Error-feedback weight rounding (GPTQ, Frantar et al. 2023; step 3 of the module
    /// docs) on the int8 inputs each layer really receives in calibration. Default on.
    pub error_feedback: bool,
    /// Diagonal damping of the error-feedback rounding, relative to the mean diagonal of
    /// the inputs' second moments. Default 0.01.
    pub damping: f64,
}

impl Default for QuantConfig {
    fn default() -> Self {
        QuantConfig {
            act_percentile: 1.0,
            bias_correction: true,
            act_channel_alpha: 0.5,
            error_feedback: true,
            damping: 0.01,
        }
    }
}

/// One layer of a blob in owned form, bytes as in the blob's layer table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OwnedLayer {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Weight bytes.
    pub weights: Vec<u8>,
    /// Bias bytes.
    pub bias: Vec<u8>,
    /// Multiplier bytes (empty for f32).
    pub multiplier: Vec<u8>,
    /// Shift bytes (empty for f32).
    pub shift: Vec<u8>,
}

/// What quantisation chose for one layer.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LayerReport {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Scale of the layer's int8 input (the largest, with per-channel activation scales).
    pub in_scale: f64,
    /// Smallest per-channel weight scale.
    pub weight_scale_min: f64,
    /// Largest per-channel weight scale.
    pub weight_scale_max: f64,
    /// Hidden layers: the calibrated activation maximum (after the percentile); `None` for
    /// the output layer.
    pub act_max: Option<f64>,
    /// Scale of the layer's output (the largest channel's int8 activation scale, or the
    /// common i32 Q scale).
    pub out_scale: f64,
    /// Smallest and largest shift used.
    pub shift_range: (i8, i8),
}

/// What [`quantise`] did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct QuantReport {
    /// Codes per unit of each observation feature.
    pub input_steps: Vec<u8>,
    /// Scale of the i32 Q-values.
    pub output_scale: f32,
    /// The percentile used for activation maxima.
    pub act_percentile: f64,
    /// Number of calibration observations.
    pub calibration_len: usize,
    /// Per layer, input first.
    pub layers: Vec<LayerReport>,
    /// Weights plus biases.
    pub n_params: usize,
    /// Size of the int8 blob in bytes.
    pub blob_len: usize,
}

impl QuantReport {
    /// Blob bytes per network parameter.
    pub fn bytes_per_param(&self) -> f64 {
        self.blob_len as f64 / self.n_params.max(1) as f64
    }
}

/// An int8 blob and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantised {
    /// The blob bytes.
    pub blob: Vec<u8>,
    /// The choices made.
    pub report: QuantReport,
}

/// Argmax agreement between a reference network and a candidate (e.g. f32 and int8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agreement {
    /// Observations compared.
    pub compared: usize,
    /// Observations on which both chose the same action (or both none).
    pub agreed: usize,
    /// Observations whose reference decision is not a near tie: the reference's two best
    /// legal Q-values differ by more than `near_tie` times its legal Q range.
    pub decisive: usize,
    /// Decisive observations on which both agreed.
    pub decisive_agreed: usize,
    /// Largest regret of the candidate's choice under the reference Q-values
    /// (`max_legal q_ref - q_ref[candidate]`), relative to the legal Q range.
    pub max_rel_regret: f64,
    /// Mean of the same relative regret.
    pub mean_rel_regret: f64,
}

impl Agreement {
    /// `agreed / compared` (1.0 when nothing was compared).
    pub fn fraction(&self) -> f64 {
        ratio(self.agreed, self.compared)
    }

    /// `decisive_agreed / decisive` (1.0 when no decision was decisive).
    pub fn decisive_fraction(&self) -> f64 {
        ratio(self.decisive_agreed, self.decisive)
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        1.0
    } else {
        a as f64 / b as f64
    }
}

/// Writes a blob from owned layers and checks that it parses back.
pub fn write_blob(
    fingerprint: &Fingerprint,
    kind: ModelKind,
    input_steps: &[u8],
    output_scale: f32,
    layers: &[OwnedLayer],
) -> Result<Vec<u8>, QuantError> {
    let dim = |d: usize| u16::try_from(d).map_err(|_| BlobError::CapacityExceeded);
    let records = layers
        .iter()
        .map(|l| {
            Ok(LayerRecord {
                in_dim: dim(l.in_dim)?,
                out_dim: dim(l.out_dim)?,
                weights: &l.weights,
                bias: &l.bias,
                multiplier: &l.multiplier,
                shift: &l.shift,
            })
        })
        .collect::<Result<Vec<_>, BlobError>>()?;
    let repr = BlobRepr {
        fingerprint: *fingerprint,
        kind,
        output_scale,
        input_steps,
        layers: &records,
    };
    let mut buf = vec![0u8; repr.buffer_len()?];
    let n = repr.emit(&mut buf)?;
    buf.truncate(n);
    Blob::parse(&buf)?;
    Ok(buf)
}

/// Writes the f32 network as a blob.
pub fn write_f32_blob(
    fingerprint: &Fingerprint,
    layers: &[FloatLayer],
) -> Result<Vec<u8>, QuantError> {
    let dims = layer_dims(fingerprint, layers)?;
    let owned: Vec<OwnedLayer> = layers
        .iter()
        .zip(&dims)
        .map(|((w, b), &(i, o))| OwnedLayer {
            in_dim: i,
            out_dim: o,
            weights: f32_bytes(w),
            bias: f32_bytes(b),
            multiplier: Vec::new(),
            shift: Vec::new(),
        })
        .collect();
    write_blob(fingerprint, ModelKind::F32, &[], 1.0, &owned)
}

/// `(in, out)` of each layer, checked: `in` of layer 0 is the fingerprint's `obs_dim`, `out`
/// of the last is its `n_actions`, `w.len() == in * out`, and all values are finite.
pub fn layer_dims(
    fingerprint: &Fingerprint,
    layers: &[FloatLayer],
) -> Result<Vec<(usize, usize)>, QuantError> {
    let mut dims = Vec::with_capacity(layers.len());
    let mut in_dim = usize::from(fingerprint.obs_dim);
    for (w, b) in layers {
        let out_dim = b.len();
        if out_dim == 0 || w.len() != in_dim * out_dim {
            return Err(QuantError::ShapeMismatch);
        }
        if !w.iter().chain(b).all(|v| v.is_finite()) {
            return Err(QuantError::NonFinite);
        }
        dims.push((in_dim, out_dim));
        in_dim = out_dim;
    }
    if dims.last().map(|d| d.1) != Some(usize::from(fingerprint.n_actions)) {
        return Err(QuantError::ShapeMismatch);
    }
    Ok(dims)
}

/// What the f32 network does on the calibration set.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationStats {
    /// Per hidden layer: the `percentile` quantile of all its post-ReLU outputs
    /// (1.0 = the maximum).
    pub act_max: Vec<f64>,
    /// Per hidden layer, per channel: the maximum post-ReLU output.
    pub channel_max: Vec<Vec<f64>>,
    /// Per layer (input first): the mean of each of its input features.
    pub input_mean: Vec<Vec<f64>>,
}

/// Runs the f32 reference kernels over `calibration` and collects [`CalibrationStats`].
pub fn calibrate(
    fingerprint: &Fingerprint,
    layers: &[FloatLayer],
    calibration: &[Vec<f32>],
    percentile: f64,
) -> Result<CalibrationStats, QuantError> {
    let dims = layer_dims(fingerprint, layers)?;
    if calibration.is_empty() {
        return Err(QuantError::EmptyCalibration);
    }
    let bytes: Vec<(Vec<u8>, Vec<u8>)> = layers
        .iter()
        .map(|(w, b)| (f32_bytes(w), f32_bytes(b)))
        .collect();
    let views = bytes
        .iter()
        .zip(&dims)
        .map(|((w, b), &(i, o))| LayerF32View::new(i, o, w, b))
        .collect::<Result<Vec<_>, NnError>>()?;
    let hidden = views.len().saturating_sub(1);
    let keep_all = percentile < 1.0;
    let mut act_max = vec![0.0f64; hidden];
    let mut channel_max: Vec<Vec<f64>> =
        dims[..hidden].iter().map(|&(_, o)| vec![0.0; o]).collect();
    let mut sums: Vec<Vec<f64>> = dims.iter().map(|&(i, _)| vec![0.0; i]).collect();
    let mut values: Vec<Vec<f32>> = vec![Vec::new(); if keep_all { hidden } else { 0 }];
    for obs in calibration {
        if obs.len() != usize::from(fingerprint.obs_dim) {
            return Err(QuantError::ShapeMismatch);
        }
        if !obs.iter().all(|v| v.is_finite()) {
            return Err(QuantError::NonFinite);
        }
        let mut x = obs.clone();
        for (l, view) in views.iter().enumerate() {
            for (s, &v) in sums[l].iter_mut().zip(&x) {
                *s += f64::from(v);
            }
            if l == hidden {
                break;
            }
            let mut y = vec![0.0f32; view.out_dim()];
            view.forward(&x, &mut y, Activation::Relu)?;
            let m = y.iter().fold(0.0f32, |a, &v| a.max(v));
            act_max[l] = act_max[l].max(f64::from(m));
            for (c, &v) in channel_max[l].iter_mut().zip(&y) {
                *c = c.max(f64::from(v));
            }
            if keep_all {
                values[l].extend_from_slice(&y);
            }
            x = y;
        }
    }
    if keep_all {
        for (m, v) in act_max.iter_mut().zip(values.iter_mut()) {
            v.sort_by(f32::total_cmp);
            let k = ((percentile.max(0.0) * v.len() as f64).ceil() as usize).clamp(1, v.len());
            *m = f64::from(v[k - 1]);
        }
    }
    let n = calibration.len() as f64;
    let input_mean = sums
        .into_iter()
        .map(|s| s.into_iter().map(|v| v / n).collect())
        .collect();
    Ok(CalibrationStats {
        act_max,
        channel_max,
        input_mean,
    })
}

/// `real` as a Q31 mantissa and shift: `real ≈ m * 2^-(31 + shift)`, `m` in
/// `[2^30, 2^31)` (0 for 0). Multipliers below 2^-62 lose mantissa bits (they round to 0
/// eventually); `real >= 2^30`, negative or non-finite is an error.
pub fn quantize_multiplier(real: f64) -> Result<(i32, i8), QuantError> {
    if !real.is_finite() || real < 0.0 {
        return Err(QuantError::MultiplierOutOfRange);
    }
    if real == 0.0 {
        return Ok((0, 0));
    }
    // real = q * 2^e, q in [0.5, 1).
    let (mut q, mut e) = (real, 0i32);
    while q >= 1.0 {
        q /= 2.0;
        e += 1;
    }
    while q < 0.5 {
        q *= 2.0;
        e -= 1;
    }
    let mut m = (q * f64::from(1u32 << 31)).round() as i64;
    if m == 1i64 << 31 {
        m >>= 1;
        e += 1;
    }
    let mut shift = -e;
    if shift < i32::from(SHIFT_MIN) {
        return Err(QuantError::MultiplierOutOfRange);
    }
    if shift > i32::from(SHIFT_MAX) {
        let extra = (shift - i32::from(SHIFT_MAX)).min(62) as u32;
        m = (m + (1i64 << (extra - 1))) >> extra;
        shift = i32::from(SHIFT_MAX);
    }
    Ok((m as i32, shift as i8))
}

/// Post-training quantisation of `layers` (see the module docs) into an int8 blob.
///
/// `input_steps`: codes per unit of each observation feature (1..=255; the feature's
/// denominator where it is an integer over one up to 255, e.g. from
/// `World::observation_denominators`, so that it is represented exactly); empty: 255 for
/// every feature (features in [0, 1] in 255 steps).
pub fn quantise(
    fingerprint: &Fingerprint,
    layers: &[FloatLayer],
    calibration: &[Vec<f32>],
    input_steps: &[u8],
    cfg: &QuantConfig,
) -> Result<Quantised, QuantError> {
    let dims = layer_dims(fingerprint, layers)?;
    let input_steps: Vec<u8> = if input_steps.is_empty() {
        vec![255; dims[0].0]
    } else if input_steps.len() != dims[0].0 {
        return Err(QuantError::ShapeMismatch);
    } else if input_steps.contains(&0) {
        return Err(QuantError::BadInputSteps);
    } else {
        input_steps.to_vec()
    };
    if !(cfg.act_channel_alpha.is_finite() && (0.0..=1.0).contains(&cfg.act_channel_alpha)) {
        return Err(QuantError::NonFinite);
    }
    let stats = calibrate(fingerprint, layers, calibration, cfg.act_percentile)?;
    let last = layers.len() - 1;
    // Scale of each input feature of the current layer (real value of one code).
    let mut s_in: Vec<f64> = input_steps.iter().map(|&k| 1.0 / f64::from(k)).collect();
    // The calibration set as the current layer of the int8 network sees it (the quantised
    // layers so far run by the device kernels), for the error-feedback rounding.
    let mut x_q: Vec<Vec<i8>> = calibration
        .iter()
        .map(|o| {
            o.iter()
                .zip(&input_steps)
                .map(|(&v, &k)| quantize_input(v, f32::from(k)))
                .collect()
        })
        .collect();
    let mut owned = Vec::with_capacity(layers.len());
    let mut reports = Vec::with_capacity(layers.len());
    let mut output_scale = 1.0f64;
    for (l, ((w, b), &(in_dim, out_dim))) in layers.iter().zip(&dims).enumerate() {
        let mut w_q = Vec::with_capacity(w.len());
        let mut s_acc = Vec::with_capacity(out_dim);
        let mut b_q = Vec::with_capacity(out_dim);
        let mut bound = Vec::with_capacity(out_dim);
        let mean = &stats.input_mean[l];
        let s_ref = s_in.iter().copied().fold(0.0f64, f64::max);
        // Each row as it multiplies the integer inputs, w[o][i] * s_in[i], in units of the
        // largest input scale (so that one scale per layer gives the row itself, exactly),
        // and its per-channel grid step.
        let folded: Vec<f64> = w
            .chunks_exact(in_dim)
            .flat_map(|row| {
                row.iter()
                    .zip(&s_in)
                    .map(|(&v, &s)| f64::from(v) * (s / s_ref))
            })
            .collect();
        let steps: Vec<f64> = folded
            .chunks_exact(in_dim)
            .map(|row| {
                let wmax = row.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if wmax > 0.0 {
                    wmax / 127.0
                } else {
                    1.0
                }
            })
            .collect();
        let rounded: Vec<i8> = if cfg.error_feedback {
            let h = input_gram(&x_q, in_dim);
            gptq(&folded, &steps, &h, in_dim, cfg.damping)
        } else {
            round_nearest(&folded, &steps, in_dim)
        };
        for (o, ((row, &bias), &s_w)) in folded.chunks_exact(in_dim).zip(b).zip(&steps).enumerate()
        {
            let q_row = &rounded[o * in_dim..(o + 1) * in_dim];
            // Accumulator scale of the channel (real = acc * acc_scale).
            let acc_scale = s_w * s_ref;
            let mut abs_sum = 0i64;
            // Mean output shift caused by rounding this row: sum_i (w_hat - w) * E[x_i].
            let mut shift_mean = 0.0f64;
            for (((&f, &q), &s), &mu) in row.iter().zip(q_row).zip(&s_in).zip(mean) {
                abs_sum += i64::from(q).abs();
                shift_mean += (f64::from(q) * s_w - f) * (s_ref / s) * mu;
                w_q.push(q);
            }
            let corrected = if cfg.bias_correction {
                f64::from(bias) - shift_mean
            } else {
                f64::from(bias)
            };
            // The inputs are codes `x_q = x / s - 128`: `sum_i w_q x / s = sum_i w_q x_q +
            // 128 sum_i w_q`, the zero point's term, folded into the bias.
            let zero_point_term =
                -f64::from(ACT_ZERO_POINT) * q_row.iter().map(|&q| f64::from(q)).sum::<f64>();
            let bq = (corrected / acc_scale + zero_point_term)
                .round()
                .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
            // |x_q| <= 128.
            bound.push(i64::from(bq).abs() + 128 * abs_sum);
            s_acc.push(acc_scale);
            b_q.push(bq);
        }
        // Output scale of every channel.
        let (act_max, s_out): (Option<f64>, Vec<f64>) = if l == last {
            let worst = bound
                .iter()
                .zip(&s_acc)
                .map(|(&n, &s)| n as f64 * s)
                .fold(0.0f64, f64::max);
            let s_q = if worst > 0.0 {
                worst / OUTPUT_RANGE
            } else {
                1.0
            };
            (None, vec![s_q; out_dim])
        } else {
            let layer_max = stats.act_max[l];
            let alpha = cfg.act_channel_alpha;
            let scales = stats.channel_max[l]
                .iter()
                .map(|&c| {
                    // A channel never active in calibration keeps the layer's scale.
                    let c = if c > 0.0 { c.min(layer_max) } else { layer_max };
                    let m = layer_max.powf(1.0 - alpha) * c.powf(alpha);
                    if m > 0.0 {
                        m / 255.0
                    } else {
                        1.0 / 255.0
                    }
                })
                .collect();
            (Some(layer_max), scales)
        };
        let mut mult = Vec::with_capacity(out_dim);
        let mut shift = Vec::with_capacity(out_dim);
        for ((&sa, &n), &so) in s_acc.iter().zip(&bound).zip(&s_out) {
            // A channel whose accumulator is always 0 needs no multiplier.
            let (m, s) = if n == 0 {
                (0, 0)
            } else {
                quantize_multiplier(sa / so)?
            };
            mult.push(m);
            shift.push(s);
        }
        // Weight scales in the real domain: acc_scale / s_in of the row's largest term.
        let ws = w.chunks_exact(in_dim).zip(&s_acc).map(|(row, &sa)| {
            let wmax = row.iter().fold(0.0f64, |a, &v| a.max(f64::from(v).abs()));
            if wmax > 0.0 {
                wmax / 127.0
            } else {
                sa
            }
        });
        let fold = |v: &[f64], f: fn(f64, f64) -> f64, init: f64| v.iter().copied().fold(init, f);
        reports.push(LayerReport {
            in_dim,
            out_dim,
            in_scale: fold(&s_in, f64::max, 0.0),
            weight_scale_min: ws.clone().fold(f64::INFINITY, f64::min),
            weight_scale_max: ws.fold(0.0, f64::max),
            act_max,
            out_scale: fold(&s_out, f64::max, 0.0),
            shift_range: (
                shift.iter().copied().min().unwrap_or(0),
                shift.iter().copied().max().unwrap_or(0),
            ),
        });
        owned.push(OwnedLayer {
            in_dim,
            out_dim,
            weights: w_q.iter().flat_map(|v| v.to_le_bytes()).collect(),
            bias: b_q.iter().flat_map(|v| v.to_le_bytes()).collect(),
            multiplier: mult.iter().flat_map(|v| v.to_le_bytes()).collect(),
            shift: shift.iter().flat_map(|v| v.to_le_bytes()).collect(),
        });
        if l == last {
            output_scale = s_out[0];
        } else if cfg.error_feedback {
            let layer = owned.last().ok_or(QuantError::ShapeMismatch)?;
            let view = LayerI8View::new(
                in_dim,
                out_dim,
                &layer.weights,
                &layer.bias,
                &layer.multiplier,
                &layer.shift,
            )?;
            for xq in x_q.iter_mut() {
                let mut yq = vec![0i8; out_dim];
                view.forward_hidden(xq, &mut yq)?;
                *xq = yq;
            }
        }
        s_in = s_out;
    }
    let output_scale = output_scale as f32;
    if !(output_scale.is_finite() && output_scale > 0.0) {
        return Err(QuantError::NonFinite);
    }
    let blob = write_blob(
        fingerprint,
        ModelKind::Int8,
        &input_steps,
        output_scale,
        &owned,
    )?;
    let n_params = dims.iter().map(|&(i, o)| i * o + o).sum();
    Ok(Quantised {
        report: QuantReport {
            input_steps,
            output_scale,
            act_percentile: cfg.act_percentile,
            calibration_len: calibration.len(),
            layers: reports,
            n_params,
            blob_len: blob.len(),
        },
        blob,
    })
}

fn round_i8(v: f64) -> i8 {
    v.round().clamp(-127.0, 127.0) as i8
}

/// The rows of `w` (`out x dim`, row-major) rounded to nearest on the grids `q * step[o]`.
fn round_nearest(w: &[f64], step: &[f64], dim: usize) -> Vec<i8> {
    w.chunks_exact(dim)
        .zip(step)
        .flat_map(|(row, &s)| row.iter().map(move |&f| round_i8(f / s)))
        .collect()
}

/// `X^T X / n` of the int8 inputs `x` (n rows of `dim`) as the non-negative values they
/// stand for (codes less the zero point), row-major `dim x dim`.
fn input_gram(x: &[Vec<i8>], dim: usize) -> Vec<f64> {
    let mut h = vec![0.0f64; dim * dim];
    for row in x {
        let v: Vec<f64> = row
            .iter()
            .map(|&q| f64::from(i32::from(q) - ACT_ZERO_POINT))
            .collect();
        for (i, &a) in v.iter().enumerate() {
            if a == 0.0 {
                continue;
            }
            for (hij, &c) in h[i * dim..(i + 1) * dim].iter_mut().zip(&v) {
                *hij += a * c;
            }
        }
    }
    let n = x.len().max(1) as f64;
    h.iter_mut().for_each(|v| *v /= n);
    h
}

/// Lower Cholesky factor of the symmetric positive definite `a` (`n x n`, row-major), or
/// `None` if a pivot is not positive.
fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let dot: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            let v = a[i * n + j] - dot;
            if i == j {
                if !(v > 0.0 && v.is_finite()) {
                    return None;
                }
                l[i * n + i] = v.sqrt();
            } else {
                l[i * n + j] = v / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Inverse of the symmetric positive definite `a` from its lower Cholesky factor `l`.
fn spd_inverse(l: &[f64], n: usize) -> Vec<f64> {
    // L^-1 by forward substitution, then A^-1 = L^-T L^-1.
    let mut li = vec![0.0f64; n * n];
    for c in 0..n {
        for i in c..n {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                v -= l[i * n + k] * li[k * n + c];
            }
            li[i * n + c] = v / l[i * n + i];
        }
    }
    let mut inv = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let v: f64 = (i..n).map(|k| li[k * n + i] * li[k * n + j]).sum();
            inv[i * n + j] = v;
            inv[j * n + i] = v;
        }
    }
    inv
}

/// Error-feedback rounding of the rows of `w` (`out x dim`, row-major) onto the grids
/// `q * step[o]`, `q` in [-127, 127] (GPTQ, Frantar et al. 2023): the inputs are rounded
/// one at a time and each rounding error is spread over the inputs not yet rounded, in
/// proportion to how they co-vary on the calibration set (`h` = `X^T X / n` of the
/// layer's int8 inputs), which minimises the layer's output error `|(W - W_q) X|` far
/// better than rounding each weight to nearest. `damping` (times the mean diagonal) is
/// added to `h`'s diagonal; inputs never non-zero in calibration are rounded to nearest.
/// Falls back to rounding to nearest if `h` is numerically singular.
fn gptq(w: &[f64], step: &[f64], h: &[f64], dim: usize, damping: f64) -> Vec<i8> {
    let nearest = || round_nearest(w, step, dim);
    let mut h = h.to_vec();
    let mean_diag = (0..dim).map(|i| h[i * dim + i]).sum::<f64>() / dim.max(1) as f64;
    if !(mean_diag > 0.0 && mean_diag.is_finite()) {
        return nearest();
    }
    for i in 0..dim {
        if h[i * dim + i] == 0.0 {
            h[i * dim + i] = mean_diag;
        }
        h[i * dim + i] += damping * mean_diag;
    }
    let Some(l) = cholesky(&h, dim) else {
        return nearest();
    };
    let hinv = spd_inverse(&l, dim);
    // Upper factor U of H^-1 = U^T U (the transpose of its lower Cholesky factor).
    let Some(lu) = cholesky(&hinv, dim) else {
        return nearest();
    };
    let mut out = Vec::with_capacity(w.len());
    let mut row = vec![0.0f64; dim];
    for (r, &s) in w.chunks_exact(dim).zip(step) {
        row.copy_from_slice(r);
        for i in 0..dim {
            let q = round_i8(row[i] / s);
            out.push(q);
            let d = lu[i * dim + i];
            let err = (row[i] - f64::from(q) * s) / d;
            for j in i + 1..dim {
                // U[i][j] = L[j][i].
                row[j] -= err * lu[j * dim + i];
            }
        }
    }
    out
}

/// How often `candidate` picks the same legal action as `reference`; `legal[k][a]` says
/// whether action `a` is legal for `obs[k]` (missing entries are illegal). `near_tie` sets
/// which decisions count as decisive (see [`Agreement::decisive`]), e.g. 0.01.
pub fn argmax_agreement(
    reference: &Network,
    candidate: &Network,
    obs: &[Vec<f32>],
    legal: &[Vec<bool>],
    near_tie: f64,
) -> Result<Agreement, QuantError> {
    if obs.len() != legal.len() {
        return Err(QuantError::MaskCount);
    }
    let mut a = Agreement {
        compared: obs.len(),
        agreed: 0,
        decisive: 0,
        decisive_agreed: 0,
        max_rel_regret: 0.0,
        mean_rel_regret: 0.0,
    };
    let mut q = vec![0.0f32; reference.output_dim()];
    for (o, mask) in obs.iter().zip(legal) {
        let ok = |i: usize| mask.get(i).copied().unwrap_or(false);
        let r = reference.decide(o, ok)?;
        let c = candidate.decide(o, ok)?;
        reference.q_values(o, &mut q)?;
        let mut lq: Vec<f64> = q
            .iter()
            .enumerate()
            .filter(|&(i, v)| ok(i) && !v.is_nan())
            .map(|(_, &v)| f64::from(v))
            .collect();
        lq.sort_by(|x, y| y.total_cmp(x));
        let range = match (lq.first(), lq.last()) {
            (Some(hi), Some(lo)) if hi > lo => hi - lo,
            _ => 0.0,
        };
        let decisive = match (lq.first(), lq.get(1)) {
            (Some(b0), Some(b1)) => b0 - b1 > near_tie * range,
            _ => true,
        };
        let same = r == c;
        a.agreed += usize::from(same);
        a.decisive += usize::from(decisive);
        a.decisive_agreed += usize::from(decisive && same);
        if let (Some(&best), Some(ci)) = (lq.first(), c) {
            let got = q.get(ci).map_or(best, |&v| f64::from(v));
            let rel = if range > 0.0 {
                (best - got) / range
            } else {
                0.0
            };
            a.max_rel_regret = a.max_rel_regret.max(rel);
            a.mean_rel_regret += rel;
        }
    }
    a.mean_rel_regret /= a.compared.max(1) as f64;
    Ok(a)
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A tiny seeded generator for tests, benches and synthetic calibration data: policy-core's
/// SplitMix64 with a float helper.
#[derive(Clone, Debug)]
pub struct SplitMix64(policy_core::rng::SplitMix64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(policy_core::rng::SplitMix64::new(seed))
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u32 << 24) as f32
    }
}

/// A randomly initialised MLP with widths `dims` (input first): He-uniform weights
/// `U(-sqrt(6 / in), sqrt(6 / in))`, biases `U(-0.1, 0.1)`.
pub fn random_mlp(dims: &[usize], seed: u64) -> Vec<FloatLayer> {
    let mut rng = SplitMix64::new(seed);
    dims.windows(2)
        .map(|d| {
            let (i, o) = (d[0], d[1]);
            let a = (6.0 / i as f32).sqrt();
            let w = (0..i * o)
                .map(|_| (2.0 * rng.next_f32() - 1.0) * a)
                .collect();
            let b = (0..o).map(|_| (2.0 * rng.next_f32() - 1.0) * 0.1).collect();
            (w, b)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper-size network: 57 inputs, hidden (64, 128, 256, 128, 128), 130 actions.
    const PAPER_DIMS: [usize; 7] = [57, 64, 128, 256, 128, 128, 130];

    const FP: Fingerprint = Fingerprint {
        grid_n: 11,
        devices: 100,
        uavs: 2,
        clusters: 25,
        obs_dim: 57,
        n_actions: 130,
        preset_hash: 0x1234_5678,
    };

    fn observations(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|_| (0..dim).map(|_| rng.next_f32()).collect())
            .collect()
    }

    #[test]
    fn test_quantize_multiplier() {
        assert_eq!(quantize_multiplier(0.5), Ok((1 << 30, 0)));
        assert_eq!(quantize_multiplier(0.25), Ok((1 << 30, 1)));
        assert_eq!(quantize_multiplier(1.0), Ok((1 << 30, -1)));
        assert_eq!(quantize_multiplier(0.0), Ok((0, 0)));
        assert_eq!(
            quantize_multiplier(0.707_106_781_186_547_5),
            Ok((1_518_500_250, 0))
        );
        // Rounds up to 2^31: renormalised.
        assert_eq!(quantize_multiplier(1.0 - 1e-12), Ok((1 << 30, -1)));
        assert_eq!(
            quantize_multiplier(-1.0),
            Err(QuantError::MultiplierOutOfRange)
        );
        assert_eq!(
            quantize_multiplier(f64::NAN),
            Err(QuantError::MultiplierOutOfRange)
        );
        assert_eq!(
            quantize_multiplier(2f64.powi(30)),
            Err(QuantError::MultiplierOutOfRange)
        );
        let (m, s) = quantize_multiplier(2f64.powi(30) * 0.99).unwrap();
        assert_eq!(s, SHIFT_MIN);
        assert!(m > 1 << 30);
        // Tiny multipliers keep a shift in range and lose mantissa bits.
        assert_eq!(
            quantize_multiplier(2f64.powi(-34)),
            Ok((1 << 28, SHIFT_MAX))
        );
        assert_eq!(quantize_multiplier(1e-30), Ok((0, SHIFT_MAX)));
        // Applying the pair reproduces the real multiplier.
        for &r in &[0.001, 0.0371, 0.9, 3.7, 1234.5] {
            let (m, s) = quantize_multiplier(r).unwrap();
            let acc = 1_000_000;
            let got = policy_core::nn::requantize(acc, m, s);
            assert!((got as f64 - acc as f64 * r).abs() <= 0.5 + 1e-9 * acc as f64 * r);
        }
    }

    #[test]
    fn test_layer_dims_checks() {
        let net = random_mlp(&PAPER_DIMS, 1);
        assert_eq!(layer_dims(&FP, &net).unwrap().len(), 6);
        let fp = Fingerprint { obs_dim: 58, ..FP };
        assert_eq!(layer_dims(&fp, &net), Err(QuantError::ShapeMismatch));
        let fp = Fingerprint {
            n_actions: 131,
            ..FP
        };
        assert_eq!(layer_dims(&fp, &net), Err(QuantError::ShapeMismatch));
        let mut bad = net.clone();
        bad[2].0[5] = f32::NAN;
        assert_eq!(layer_dims(&FP, &bad), Err(QuantError::NonFinite));
        assert_eq!(
            quantise(&FP, &net, &[], &[], &QuantConfig::default()).map(|_| ()),
            Err(QuantError::EmptyCalibration)
        );
        let calib = observations(10, 57, 1);
        assert_eq!(
            quantise(&FP, &net, &calib, &[255; 56], &QuantConfig::default()).map(|_| ()),
            Err(QuantError::ShapeMismatch)
        );
        let mut steps = [255u8; 57];
        steps[3] = 0;
        assert_eq!(
            quantise(&FP, &net, &calib, &steps, &QuantConfig::default()).map(|_| ()),
            Err(QuantError::BadInputSteps)
        );
    }

    #[test]
    fn test_activation_percentile() {
        let net = random_mlp(&PAPER_DIMS, 2);
        let calib = observations(200, 57, 3);
        let max = calibrate(&FP, &net, &calib, 1.0).unwrap();
        let p = calibrate(&FP, &net, &calib, 0.999).unwrap();
        assert_eq!(max.act_max.len(), 5);
        assert_eq!(max.input_mean.len(), 6);
        assert_eq!(max.input_mean[0].len(), 57);
        assert_eq!(max.input_mean, p.input_mean);
        // Uniform [0, 1] observations: means near 0.5.
        assert!(max.input_mean[0].iter().all(|m| (m - 0.5).abs() < 0.06));
        for (a, b) in max.act_max.iter().zip(&p.act_max) {
            assert!(b <= a && *b > 0.0);
        }
    }

    /// A tiny net quantised by hand: 2 -> 2 -> 1, inputs in {0, 1} with one step per unit.
    #[test]
    fn test_quantise_tiny_by_hand() {
        let fp = Fingerprint {
            obs_dim: 2,
            n_actions: 1,
            ..FP
        };
        // Hidden: w = [[1, -0.5], [0.25, 0.5]], b = [0.5, 0]; output: w = [[1, 1]], b = [0].
        let layers = vec![
            (vec![1.0, -0.5, 0.25, 0.5], vec![0.5, 0.0]),
            (vec![1.0, 1.0], vec![0.0]),
        ];
        // Calibration obs [1, 0] and [0, 1]: hidden maxima = max(1.5, 0.25, 0, 0.5) = 1.5.
        let calib = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let cfg = QuantConfig {
            bias_correction: false,
            act_channel_alpha: 0.0,
            error_feedback: false,
            ..QuantConfig::default()
        };
        let q = quantise(&fp, &layers, &calib, &[1, 1], &cfg).unwrap();
        let r = &q.report;
        assert_eq!(r.layers[0].act_max, Some(1.5));
        assert_eq!(r.input_steps, vec![1, 1]);
        assert_eq!(r.n_params, 9);
        assert!((r.layers[0].weight_scale_max - 1.0 / 127.0).abs() < 1e-12);
        assert!((r.layers[0].weight_scale_min - 0.5 / 127.0).abs() < 1e-12);
        let blob = Blob::parse(&q.blob).unwrap();
        let Network::Int8(net) = blob.network() else {
            panic!("kind")
        };
        assert_eq!(net.input_steps(), &[1, 1]);
        let l0 = net.layers()[0];
        // w_q = [[127, -64 (-63.5 rounds away)], [64, 127]], accumulator scales 1/127 and
        // 0.5/127; b_q = round(b / acc_scale) + 128 * sum(w_q): 64 + 128 * 63 = 8128 and
        // 0 + 128 * 191 = 24448.
        assert_eq!(l0.weights(), &[127, (-64i8) as u8, 64, 127]);
        assert_eq!(&l0.bias()[..4], &8128i32.to_le_bytes());
        assert_eq!(&l0.bias()[4..], &24448i32.to_le_bytes());
        // obs [1, 0] = codes [-127, -128]: acc_0 = 8128 - 127 * 127 + 64 * 128 = 191, i.e.
        // 191 / 127 = 1.504 (f32: 1.5).
        assert_eq!(l0.accumulator(&[-127, -128], 0), Some(191));
        let mut qf = [0.0f32];
        net.q_values_f32(&[1.0, 0.0], &mut qf).unwrap();
        assert!((qf[0] - 1.75).abs() < 0.02, "{}", qf[0]);
        // One scale per layer: the output row [1, 1] quantises to [127, 127].
        assert_eq!(net.layers()[1].weights(), &[127, 127]);

        // Per-channel scales (alpha = 1): the hidden channels' maxima are 1.5 and 0.5, so
        // their scales are 1.5/255 and 0.5/255, and the output row as it multiplies them,
        // [1.5, 0.5] / 255, quantises to [127, round(127 / 3) = 42].
        let per_channel = QuantConfig {
            act_channel_alpha: 1.0,
            ..cfg
        };
        let q = quantise(&fp, &layers, &calib, &[1, 1], &per_channel).unwrap();
        let blob = Blob::parse(&q.blob).unwrap();
        let Network::Int8(net) = blob.network() else {
            panic!("kind")
        };
        assert_eq!(net.layers()[0].weights(), &[127, (-64i8) as u8, 64, 127]);
        assert_eq!(net.layers()[1].weights(), &[127, 42]);
        // [1, 1]: h = [1, 0.75] in f32, but channel 1 saturates at its calibrated 0.5.
        for (x, want) in [([1.0, 0.0], 1.75), ([0.0, 1.0], 0.5), ([1.0, 1.0], 1.5)] {
            net.q_values_f32(&x, &mut qf).unwrap();
            assert!((qf[0] - want).abs() < 0.02, "{x:?}: {}", qf[0]);
        }
        let bad = QuantConfig {
            act_channel_alpha: 1.5,
            ..cfg
        };
        assert!(quantise(&fp, &layers, &calib, &[1, 1], &bad).is_err());
    }

    /// Error-feedback rounding gives smaller Q errors than rounding to nearest on held-out
    /// observations (random paper-size net; measured in the test output).
    #[test]
    fn test_error_feedback_reduces_q_error() {
        let net = random_mlp(&PAPER_DIMS, 42);
        let calib = observations(1000, 57, 7);
        let test = observations(500, 57, 11);
        let f = write_f32_blob(&FP, &net).unwrap();
        let fb = Blob::parse(&f).unwrap();
        let mse = |error_feedback: bool| {
            let cfg = QuantConfig {
                error_feedback,
                ..QuantConfig::default()
            };
            let q = quantise(&FP, &net, &calib, &[], &cfg).unwrap();
            let ib = Blob::parse(&q.blob).unwrap();
            let (mut qf, mut qi) = (vec![0.0f32; 130], vec![0.0f32; 130]);
            let mut sum = 0.0f64;
            for o in &test {
                fb.network().q_values(o, &mut qf).unwrap();
                ib.network().q_values(o, &mut qi).unwrap();
                sum += qf
                    .iter()
                    .zip(&qi)
                    .map(|(a, b)| f64::from(a - b).powi(2))
                    .sum::<f64>();
            }
            sum / (test.len() * 130) as f64
        };
        let (nearest, feedback) = (mse(false), mse(true));
        println!("Q mean squared error: nearest {nearest:.3e}, error feedback {feedback:.3e}");
        assert!(feedback < 0.9 * nearest, "{feedback} vs {nearest}");
    }

    /// int8 vs f32 argmax agreement on the paper-size network: He-uniform random weights
    /// (seed 42), 1000 calibration and 5000 test observations uniform in [0, 1], each
    /// action legal with probability 1/2 (and, separately, all legal).
    ///
    /// Measured (defaults: 256-code activations, error-feedback rounding, per-channel
    /// activation scales): exact agreement 0.9900 masked / 0.9834 all legal (format version
    /// 1, 128-code activations and rounding to nearest: 0.9752 / 0.9692); on decisive
    /// decisions (f32 top-two gap above 1 % of the legal Q range; 87 % / 79 % of them)
    /// 1.0000 / 1.0000; max regret 0.5 % of the Q range, mean 0.002 %. A random deep ReLU
    /// net on uniform inputs picks among a handful of near-tied actions (8 distinct argmaxes
    /// over 2000 inputs), so exact agreement is dominated by ties.
    #[test]
    fn test_agreement_paper_net() {
        let net = random_mlp(&PAPER_DIMS, 42);
        let calib = observations(1000, 57, 7);
        let q = quantise(&FP, &net, &calib, &[], &QuantConfig::default()).unwrap();
        let f = write_f32_blob(&FP, &net).unwrap();
        let fb = Blob::parse(&f).unwrap();
        let ib = Blob::parse(&q.blob).unwrap();
        let obs = observations(5000, 57, 11);
        let mut rng = SplitMix64::new(13);
        let masks: Vec<Vec<bool>> = (0..obs.len())
            .map(|_| (0..130).map(|_| rng.next_u64() & 1 == 0).collect())
            .collect();
        let all: Vec<Vec<bool>> = vec![vec![true; 130]; obs.len()];
        for (name, m) in [("masked", &masks), ("all legal", &all)] {
            let a = argmax_agreement(fb.network(), ib.network(), &obs, m, 0.01).unwrap();
            println!(
                "{name}: exact {:.4}, decisive {:.4} ({} of {}), regret max {:.4} mean {:.6}",
                a.fraction(),
                a.decisive_fraction(),
                a.decisive,
                a.compared,
                a.max_rel_regret,
                a.mean_rel_regret
            );
            assert!(a.fraction() >= 0.98, "{a:?}");
            assert!(a.decisive_fraction() >= 0.99, "{a:?}");
            assert!(a.max_rel_regret <= 0.05, "{a:?}");
            assert!(a.mean_rel_regret <= 1e-3, "{a:?}");
        }
        println!(
            "blob {} B for {} parameters: {:.4} B/param",
            q.report.blob_len,
            q.report.n_params,
            q.report.bytes_per_param()
        );
        assert_eq!(q.report.n_params, 111_234);
        assert!(q.report.bytes_per_param() <= 1.1);
        // Dequantised Q-values stay close to the f32 ones.
        let mut qf = vec![0.0f32; 130];
        let mut qi = vec![0.0f32; 130];
        let mut worst = 0.0f32;
        let mut spread = 0.0f32;
        for o in obs.iter().take(200) {
            fb.network().q_values(o, &mut qf).unwrap();
            ib.network().q_values(o, &mut qi).unwrap();
            for (a, b) in qf.iter().zip(&qi) {
                worst = worst.max((a - b).abs());
                spread = spread.max(a.abs());
            }
        }
        println!("max |q_f32 - q_int8| = {worst:.4} (max |q| = {spread:.3})");
        assert!(worst < 0.05 * spread);
    }

    #[test]
    fn test_write_blob_checks() {
        let net = random_mlp(&[3, 4, 2], 5);
        let fp = Fingerprint {
            obs_dim: 3,
            n_actions: 2,
            ..FP
        };
        let f = write_f32_blob(&fp, &net).unwrap();
        assert_eq!(Blob::parse(&f).unwrap().kind(), ModelKind::F32);
        // An f32 blob's byte size: 4 bytes per parameter plus framing.
        assert!(f.len() >= 4 * (3 * 4 + 4 + 4 * 2 + 2));
        let bad = OwnedLayer {
            in_dim: 3,
            out_dim: 2,
            weights: vec![0; 5],
            bias: vec![0; 8],
            multiplier: vec![],
            shift: vec![],
        };
        assert_eq!(
            write_blob(&fp, ModelKind::F32, &[], 1.0, &[bad]),
            Err(QuantError::Blob(BlobError::ShapeMismatch))
        );
        let huge = OwnedLayer {
            in_dim: 70_000,
            out_dim: 1,
            weights: vec![],
            bias: vec![],
            multiplier: vec![],
            shift: vec![],
        };
        assert_eq!(
            write_blob(&fp, ModelKind::F32, &[], 1.0, &[huge]),
            Err(QuantError::Blob(BlobError::CapacityExceeded))
        );
        let obs = vec![vec![0.5; 3]];
        let fb = Blob::parse(&f).unwrap();
        assert_eq!(
            argmax_agreement(fb.network(), fb.network(), &obs, &[], 0.01),
            Err(QuantError::MaskCount)
        );
        let a = argmax_agreement(
            fb.network(),
            fb.network(),
            &obs,
            &[vec![false, false]],
            0.01,
        );
        assert_eq!(
            a.map(|a| (a.compared, a.agreed, a.fraction())),
            Ok((1, 1, 1.0))
        );
    }
}
