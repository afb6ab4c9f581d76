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
    quantize_input_code, Activation, Code, LayerF32View, LayerQView, Network, NnError, SHIFT_MAX,
    SHIFT_MIN,
};

/// One trained f32 layer: weights row-major `[out][in]`, biases `[out]`.
pub type FloatLayer = (Vec<f32>, Vec<f32>);

/// The integer scheme of the blob: int8 weights with int8 or 16-bit activations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Scheme {
    /// int8 activations, zero point -128 ([`policy_core::nn::MlpI8View`]).
    #[serde(rename = "int8")]
    Int8,
    /// 16-bit activations, zero point 0 ([`policy_core::nn::MlpI16x8View`]).
    #[serde(rename = "16x8")]
    Int16x8,
}

impl Scheme {
    /// Both schemes, int8 first.
    pub const ALL: [Scheme; 2] = [Scheme::Int8, Scheme::Int16x8];

    /// `int8` or `16x8` (what `--scheme` takes and the blob's kind prints).
    pub fn name(self) -> &'static str {
        self.kind().name()
    }

    /// The blob kind.
    pub fn kind(self) -> ModelKind {
        match self {
            Scheme::Int8 => ModelKind::Int8,
            Scheme::Int16x8 => ModelKind::Int16x8,
        }
    }

    /// The scheme named `s`.
    pub fn parse(s: &str) -> Result<Scheme, String> {
        Scheme::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown scheme `{s}` (expected int8 or 16x8)"))
    }

    /// Largest activation value (codes above the zero point): 255 or 32767.
    fn max_value(self) -> f64 {
        f64::from(match self {
            Scheme::Int8 => <i8 as Code>::MAX_VALUE,
            Scheme::Int16x8 => <i16 as Code>::MAX_VALUE,
        })
    }

    /// The code of real 0: -128 or 0.
    fn zero_point(self) -> i32 {
        match self {
            Scheme::Int8 => <i8 as Code>::ZERO_POINT,
            Scheme::Int16x8 => <i16 as Code>::ZERO_POINT,
        }
    }

    /// Input codes per unit per input step: 1 or 128.
    fn input_factor(self) -> f64 {
        f64::from(match self {
            Scheme::Int8 => <i8 as Code>::INPUT_FACTOR,
            Scheme::Int16x8 => <i16 as Code>::INPUT_FACTOR,
        })
    }

    /// Largest magnitude of an activation code: 128 or 32767.
    fn max_code_abs(self) -> i64 {
        let zp = i64::from(self.zero_point());
        zp.abs().max(self.max_value() as i64 + zp)
    }

    /// The activation value (code less the zero point) of observation feature `x` with
    /// `steps` codes per unit.
    fn input_value(self, x: f32, steps: u8) -> i32 {
        let k = f32::from(steps);
        match self {
            Scheme::Int8 => quantize_input_code::<i8>(x, k).value(),
            Scheme::Int16x8 => quantize_input_code::<i16>(x, k).value(),
        }
    }

    /// Runs the hidden layer `layer` of this scheme on activation values `xs` in place.
    fn forward_hidden(self, layer: &OwnedLayer, xs: &mut [Vec<i32>]) -> Result<(), QuantError> {
        match self {
            Scheme::Int8 => forward_hidden_values::<i8>(layer, xs),
            Scheme::Int16x8 => forward_hidden_values::<i16>(layer, xs),
        }
    }
}

impl std::fmt::Display for Scheme {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// [`Scheme::forward_hidden`] for codes `C`: values to codes, the device's layer kernel,
/// codes back to values.
fn forward_hidden_values<C: Code>(
    layer: &OwnedLayer,
    xs: &mut [Vec<i32>],
) -> Result<(), QuantError> {
    let view = LayerQView::<C>::new(
        layer.in_dim,
        layer.out_dim,
        &layer.weights,
        &layer.bias,
        &layer.multiplier,
        &layer.shift,
    )?;
    let mut codes = vec![C::default(); layer.in_dim];
    let mut out = vec![C::default(); layer.out_dim];
    for x in xs.iter_mut() {
        for (c, &v) in codes.iter_mut().zip(x.iter()) {
            *c = C::from_value(i64::from(v));
        }
        view.forward_hidden(&codes, &mut out)?;
        *x = out.iter().map(|c| c.value()).collect();
    }
    Ok(())
}

mod rounding;
use rounding::{gptq, input_gram, round_nearest};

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
    /// The integer scheme. Default 16x8: int8 activations cannot reach 99.5 % decision
    /// agreement on near-ties (docs/RESULTS.md, "int8 and 16x8").
    pub scheme: Scheme,
}

impl Default for QuantConfig {
    fn default() -> Self {
        QuantConfig {
            act_percentile: 1.0,
            bias_correction: true,
            act_channel_alpha: 0.5,
            error_feedback: true,
            damping: 0.01,
            scheme: Scheme::Int16x8,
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

/// An integer blob and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantised {
    /// The blob bytes.
    pub blob: Vec<u8>,
    /// The blob's own weights and biases as f32 layers (each weight its int8 code times
    /// its channel's accumulator scale over its input's scale; each bias its i32 less the
    /// zero point's term, times the accumulator scale): the float network the integer one
    /// computes up to activation rounding.
    pub dequantised: Vec<FloatLayer>,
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
        ratio(self.agreed as u64, self.compared as u64)
    }

    /// `decisive_agreed / decisive` (1.0 when no decision was decisive).
    pub fn decisive_fraction(&self) -> f64 {
        ratio(self.decisive_agreed as u64, self.decisive as u64)
    }
}

/// `a / b`, 1.0 when `b` is 0 (nothing compared agrees vacuously).
pub(crate) fn ratio(a: u64, b: u64) -> f64 {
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
    let scheme = cfg.scheme;
    let last = layers.len() - 1;
    // Scale of each input feature of the current layer (real value of one code).
    let mut s_in: Vec<f64> = input_steps
        .iter()
        .map(|&k| 1.0 / (f64::from(k) * scheme.input_factor()))
        .collect();
    // The calibration set as the current layer of the integer network sees it (the
    // quantised layers so far run by the device kernels), as activation values (codes less
    // the zero point), for the error-feedback rounding.
    let mut x_q: Vec<Vec<i32>> = calibration
        .iter()
        .map(|o| {
            o.iter()
                .zip(&input_steps)
                .map(|(&v, &k)| scheme.input_value(v, k))
                .collect()
        })
        .collect();
    let mut owned = Vec::with_capacity(layers.len());
    let mut reports = Vec::with_capacity(layers.len());
    let mut dequantised = Vec::with_capacity(layers.len());
    let mut output_scale = 1.0f64;
    for (l, ((w, b), &(in_dim, out_dim))) in layers.iter().zip(&dims).enumerate() {
        let mean = &stats.input_mean[l];
        let q = quantise_weights(w, b, (in_dim, out_dim), &s_in, mean, &x_q, cfg);
        let (act_max, s_out) = output_scales(l == last, &q, &stats, l, cfg, out_dim);
        let (mult, shift) = multipliers(&q, &s_out)?;
        reports.push(layer_report(
            w,
            (in_dim, out_dim),
            &s_in,
            &q.s_acc,
            act_max,
            &s_out,
            &shift,
        ));
        dequantised.push(dequantise(&q, &s_in, in_dim, scheme));
        let QuantisedWeights { w_q, b_q, .. } = q;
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
            scheme.forward_hidden(layer, &mut x_q)?;
        }
        s_in = s_out;
    }
    let output_scale = output_scale as f32;
    if !(output_scale.is_finite() && output_scale > 0.0) {
        return Err(QuantError::NonFinite);
    }
    let blob = write_blob(
        fingerprint,
        scheme.kind(),
        &input_steps,
        output_scale,
        &owned,
    )?;
    let n_params = dims.iter().map(|&(i, o)| i * o + o).sum();
    Ok(Quantised {
        dequantised,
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

/// One layer's integer weights and biases, before its output scale is known.
struct QuantisedWeights {
    /// Weights, row-major.
    w_q: Vec<i8>,
    /// Accumulator scale of each output channel (real = acc * scale).
    s_acc: Vec<f64>,
    /// Biases in accumulator scale, the zero point's term folded in.
    b_q: Vec<i32>,
    /// Largest accumulator magnitude of each channel.
    bound: Vec<i64>,
}

/// The weights of one layer on the integer inputs of scales `s_in`: rows folded with the
/// input scales, per-channel steps, rounded (error feedback over the calibration inputs `x_q`
/// or to nearest), biases corrected for the mean rounding shift (inputs' means `mean`).
fn quantise_weights(
    w: &[f32],
    b: &[f32],
    (in_dim, out_dim): (usize, usize),
    s_in: &[f64],
    mean: &[f64],
    x_q: &[Vec<i32>],
    cfg: &QuantConfig,
) -> QuantisedWeights {
    let mut w_q = Vec::with_capacity(w.len());
    let mut s_acc = Vec::with_capacity(out_dim);
    let mut b_q = Vec::with_capacity(out_dim);
    let mut bound = Vec::with_capacity(out_dim);
    let s_ref = s_in.iter().copied().fold(0.0f64, f64::max);
    // Each row as it multiplies the integer inputs, w[o][i] * s_in[i], in units of the
    // largest input scale (so that one scale per layer gives the row itself, exactly),
    // and its per-channel grid step.
    let folded: Vec<f64> = w
        .chunks_exact(in_dim)
        .flat_map(|row| {
            row.iter()
                .zip(s_in)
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
        let h = input_gram(x_q, in_dim);
        gptq(&folded, &steps, &h, in_dim, cfg.damping)
    } else {
        round_nearest(&folded, &steps, in_dim)
    };
    for (o, ((row, &bias), &s_w)) in folded.chunks_exact(in_dim).zip(b).zip(&steps).enumerate() {
        let q_row = &rounded[o * in_dim..(o + 1) * in_dim];
        // Accumulator scale of the channel (real = acc * acc_scale).
        let acc_scale = s_w * s_ref;
        let mut abs_sum = 0i64;
        // Mean output shift caused by rounding this row: sum_i (w_hat - w) * E[x_i].
        let mut shift_mean = 0.0f64;
        for (((&f, &q), &s), &mu) in row.iter().zip(q_row).zip(s_in).zip(mean) {
            abs_sum += i64::from(q).abs();
            shift_mean += (f64::from(q) * s_w - f) * (s_ref / s) * mu;
            w_q.push(q);
        }
        let corrected = if cfg.bias_correction {
            f64::from(bias) - shift_mean
        } else {
            f64::from(bias)
        };
        // The inputs are codes `x_q = x / s + zp`: `sum_i w_q x / s = sum_i w_q x_q -
        // zp sum_i w_q`, the zero point's term (int8: zp = -128; 16x8: 0), folded into the
        // bias.
        let zero_point_term =
            -f64::from(cfg.scheme.zero_point()) * q_row.iter().map(|&q| f64::from(q)).sum::<f64>();
        let bq = (corrected / acc_scale + zero_point_term)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        // |x_q| <= 128 (int8) or 32767 (16x8).
        bound.push(i64::from(bq).abs() + cfg.scheme.max_code_abs() * abs_sum);
        s_acc.push(acc_scale);
        b_q.push(bq);
    }
    QuantisedWeights {
        w_q,
        s_acc,
        b_q,
        bound,
    }
}

/// The real weights and biases of one quantised layer (see [`Quantised::dequantised`]).
fn dequantise(q: &QuantisedWeights, s_in: &[f64], in_dim: usize, scheme: Scheme) -> FloatLayer {
    let zp = f64::from(scheme.zero_point());
    let mut w = Vec::with_capacity(q.w_q.len());
    let mut b = Vec::with_capacity(q.b_q.len());
    for ((row, &sa), &bq) in q.w_q.chunks_exact(in_dim).zip(&q.s_acc).zip(&q.b_q) {
        w.extend(
            row.iter()
                .zip(s_in)
                .map(|(&c, &si)| (f64::from(c) * sa / si) as f32),
        );
        let sum: f64 = row.iter().map(|&c| f64::from(c)).sum();
        b.push(((f64::from(bq) + zp * sum) * sa) as f32);
    }
    (w, b)
}

/// The output scale of every channel of a layer: one scale for all Q-values (the last layer,
/// from the accumulator bounds), else per-channel activation scales blended with the layer's.
fn output_scales(
    is_last: bool,
    q: &QuantisedWeights,
    stats: &CalibrationStats,
    l: usize,
    cfg: &QuantConfig,
    out_dim: usize,
) -> (Option<f64>, Vec<f64>) {
    // Output scale of every channel.
    if is_last {
        let worst = q
            .bound
            .iter()
            .zip(&q.s_acc)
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
                let levels = cfg.scheme.max_value();
                if m > 0.0 {
                    m / levels
                } else {
                    1.0 / levels
                }
            })
            .collect();
        (Some(layer_max), scales)
    }
}

/// The requantisation multiplier and shift of every channel.
fn multipliers(q: &QuantisedWeights, s_out: &[f64]) -> Result<(Vec<i32>, Vec<i8>), QuantError> {
    let out_dim = s_out.len();
    let mut mult = Vec::with_capacity(out_dim);
    let mut shift = Vec::with_capacity(out_dim);
    for ((&sa, &n), &so) in q.s_acc.iter().zip(&q.bound).zip(s_out) {
        // A channel whose accumulator is always 0 needs no multiplier.
        let (m, s) = if n == 0 {
            (0, 0)
        } else {
            quantize_multiplier(sa / so)?
        };
        mult.push(m);
        shift.push(s);
    }
    Ok((mult, shift))
}

/// What the export report says of one layer.
fn layer_report(
    w: &[f32],
    (in_dim, out_dim): (usize, usize),
    s_in: &[f64],
    s_acc: &[f64],
    act_max: Option<f64>,
    s_out: &[f64],
    shift: &[i8],
) -> LayerReport {
    // Weight scales in the real domain: acc_scale / s_in of the row's largest term.
    let ws = w.chunks_exact(in_dim).zip(s_acc).map(|(row, &sa)| {
        let wmax = row.iter().fold(0.0f64, |a, &v| a.max(f64::from(v).abs()));
        if wmax > 0.0 {
            wmax / 127.0
        } else {
            sa
        }
    });
    let fold = |v: &[f64], f: fn(f64, f64) -> f64, init: f64| v.iter().copied().fold(init, f);
    LayerReport {
        in_dim,
        out_dim,
        in_scale: fold(s_in, f64::max, 0.0),
        weight_scale_min: ws.clone().fold(f64::INFINITY, f64::min),
        weight_scale_max: ws.fold(0.0, f64::max),
        act_max,
        out_scale: fold(s_out, f64::max, 0.0),
        shift_range: (
            shift.iter().copied().min().unwrap_or(0),
            shift.iter().copied().max().unwrap_or(0),
        ),
    }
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
mod tests;
