//! Integer-only int8 inference.
//!
//! Quantisation scheme (all constants folded on the host, see `quant.rs`):
//!
//! - Weights: per-output-channel symmetric int8, `w ≈ s_w[o] * w_q`, row-major `[out][in]`.
//! - Activations: int8 with zero point [`ACT_ZERO_POINT`] (-128), so the 256 codes cover
//!   the non-negative range: `x ≈ s * (x_q + 128)`. The observation (features in [0, 1])
//!   is quantised per feature by [`quantize_input`], the only float operation: feature `i`
//!   has `steps[i]` (1..=255) codes per unit, `x_q = round(x * steps[i]) - 128`. A feature
//!   that is an integer over a denominator up to 255 (a cell index, a battery level, an age,
//!   a flag) is then represented exactly. Hidden activations follow a ReLU, so the
//!   requantised value is clamped to `[0, 255]` and offset to `[-128, 127]`.
//! - Accumulator: `acc[o] = b_q[o] + sum_i w_q[o][i] * x_q[i]` in i32, with the bias in
//!   accumulator scale and the zero point's term `128 * sum_i w_q[o][i]` folded into it.
//! - Requantisation: `round(acc * m * 2^-(31 + shift))` with a Q31 mantissa `m` and a shift
//!   per output channel ([`requantize`], TFLite's single-rounding form with an i64 product).
//!   Hidden layers clamp it as above (the ReLU); the output layer saturates it to i32 on
//!   one scale common to all actions, so the masked argmax compares integers.

#[cfg(policy_core_dsp)]
#[allow(unsafe_code)]
mod dsp;
mod portable;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[allow(unsafe_code)]
mod x86;

use super::{
    check_chain, check_dims, check_len, masked_argmax_i32, rows, words, NnError, MAX_LAYERS,
    MAX_WIDTH,
};

/// Smallest per-channel shift (a left shift by 30: multipliers up to 2^30).
pub const SHIFT_MIN: i8 = -30;
/// Largest per-channel shift (multipliers down to 2^-63).
pub const SHIFT_MAX: i8 = 31;
/// Zero point of every int8 activation (observation and hidden layers): code -128 is 0.
pub const ACT_ZERO_POINT: i32 = -128;

mod sealed {
    pub trait Sealed {}
    impl Sealed for i8 {}
    impl Sealed for u8 {}
}

/// An int8 weight as stored: `i8`, or its two's-complement byte (`u8`), which is what a
/// borrowed blob holds (a `&[u8]` cannot be viewed as `&[i8]` without `unsafe`).
pub trait Int8: Copy + sealed::Sealed {
    /// The signed value.
    fn to_i8(self) -> i8;
}

impl Int8 for i8 {
    #[inline(always)]
    fn to_i8(self) -> i8 {
        self
    }
}

impl Int8 for u8 {
    #[inline(always)]
    fn to_i8(self) -> i8 {
        i8::from_ne_bytes([self])
    }
}

/// `sum_i w[i] * x[i]` over `min(w.len(), x.len())` terms, in i32 (wrapping; it cannot
/// overflow below 2^17 terms, far above [`MAX_WIDTH`]).
///
/// The one inner kernel of the int8 network. Each product of two int8 values fits an i16;
/// blocks of 32 are summed in i32, which x86-64 vectorises (`pmaddwd`-style widening
/// multiply-add). On ARMv7E-M (`cfg(policy_core_dsp)`, set by `build.rs` for
/// `thumbv7em-*`) the body is the DSP kernel `dsp::dot_i8` (`SXTB16` + `SMLAD`, two
/// multiply-accumulates per instruction). Integer sums are exact, so every body gives the
/// same result for every input.
#[inline]
pub fn dot_i8<W: Int8>(w: &[W], x: &[i8]) -> i32 {
    #[cfg(policy_core_dsp)]
    {
        dsp::dot_i8(w, x)
    }
    #[cfg(not(policy_core_dsp))]
    {
        portable::dot_i8(w, x)
    }
}

/// `round(acc * multiplier * 2^-(31 + shift))`, rounding half toward +inf, exact in i64.
///
/// `multiplier` is a Q31 mantissa (normally in `[2^30, 2^31)`), `shift` a right shift
/// (negative: left). The total shift `31 + shift` is clamped to 1..=62, i.e. `shift` to
/// [`SHIFT_MIN`]..=[`SHIFT_MAX`], so no input overflows or panics:
/// `|acc * multiplier| <= 2^62` and the rounding term is at most 2^61.
#[inline(always)]
pub fn requantize(acc: i32, multiplier: i32, shift: i8) -> i64 {
    let total = (31 + i32::from(shift)).clamp(1, 62).unsigned_abs();
    let prod = i64::from(acc) * i64::from(multiplier);
    // `(prod + 2^(total-1)) >> total`, as `((prod >> (total-1)) + 1) >> 1`: the same value
    // (floor((floor(y) + 1) / 2) = floor((y + 1) / 2) for y = prod / 2^(total-1)), with one
    // variable 64-bit shift instead of two and no 64-bit constant.
    ((prod >> (total - 1)) + 1) >> 1
}

/// [`requantize`] clamped to `[0, 255]` and offset by [`ACT_ZERO_POINT`]: a hidden
/// layer's int8 activation after its ReLU.
#[inline(always)]
pub fn requantize_relu_i8(acc: i32, multiplier: i32, shift: i8) -> i8 {
    // A product <= 0 requantises to <= 0, which the ReLU clamps to 0 (about half the
    // channels of a hidden layer).
    if acc == 0 || (acc < 0) != (multiplier < 0) {
        return i8::MIN;
    }
    let v = requantize_fast(acc, multiplier, shift).clamp(0, 255) + i64::from(ACT_ZERO_POINT);
    i8::try_from(v).unwrap_or(i8::MAX)
}

/// [`requantize`] with the usual case in 32-bit arithmetic: for a total shift of 33 or more
/// (`shift >= 2`, all hidden layers in practice), `prod >> (total - 1)` is the high word of
/// `prod` shifted by `total - 33`. The same value for every input.
#[inline(always)]
fn requantize_fast(acc: i32, multiplier: i32, shift: i8) -> i64 {
    let total = (31 + i32::from(shift)).clamp(1, 62).unsigned_abs();
    let prod = i64::from(acc) * i64::from(multiplier);
    if total >= 33 {
        // |prod| <= 2^62, so the high word is within +-2^30 and `+ 1` cannot overflow.
        let hi = (prod >> 32) as i32;
        i64::from(((hi >> (total - 33)) + 1) >> 1)
    } else {
        ((prod >> (total - 1)) + 1) >> 1
    }
}

/// [`requantize`] saturated to i32: an output Q-value on the common output scale.
#[inline(always)]
pub fn requantize_i32(acc: i32, multiplier: i32, shift: i8) -> i32 {
    let v = requantize_fast(acc, multiplier, shift).clamp(i64::from(i32::MIN), i64::from(i32::MAX));
    i32::try_from(v).unwrap_or(0)
}

/// One observation feature to int8: `x * steps` rounded to nearest (ties to even),
/// clamped to `[0, 255]`, offset by [`ACT_ZERO_POINT`]; NaN gives 0 (code -128).
///
/// One f32 multiply, compares, and an add/subtract of `1.5 * 2^23` that rounds to an
/// integer under IEEE round-to-nearest-even: the same bits on every target, soft-float
/// included.
#[inline(always)]
pub fn quantize_input(x: f32, steps: f32) -> i8 {
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23
    let v = x * steps;
    // Constant, ordered bounds: `clamp` cannot panic here.
    let c = if v.is_nan() { 0.0 } else { v.clamp(0.0, 255.0) };
    // `as` from f32 saturates and is exact here: (c + ROUND) - ROUND is an integer in
    // [0, 255], so the difference to 128 fits an i8.
    (((c + ROUND) - ROUND) as i32 + ACT_ZERO_POINT) as i8
}

/// One fully connected int8 layer over borrowed bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerI8View<'a> {
    in_dim: usize,
    out_dim: usize,
    weights: &'a [u8],
    bias: &'a [u8],
    multiplier: &'a [u8],
    shift: &'a [u8],
}

impl<'a> LayerI8View<'a> {
    /// A zero-sized placeholder (fills unused slots of a network).
    pub const EMPTY: LayerI8View<'static> = LayerI8View {
        in_dim: 0,
        out_dim: 0,
        weights: &[],
        bias: &[],
        multiplier: &[],
        shift: &[],
    };

    /// Checks and wraps a layer. `weights`: `out_dim * in_dim` int8 bytes, row-major
    /// `[out][in]`; `bias`: `out_dim` little-endian i32 in accumulator scale; `multiplier`:
    /// `out_dim` little-endian i32 Q31 mantissas, each `>= 0`; `shift`: `out_dim` i8 bytes,
    /// each in [`SHIFT_MIN`]..=[`SHIFT_MAX`].
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        weights: &'a [u8],
        bias: &'a [u8],
        multiplier: &'a [u8],
        shift: &'a [u8],
    ) -> Result<Self, NnError> {
        check_dims(in_dim, out_dim)?;
        check_len(weights, in_dim * out_dim, 1)?;
        check_len(bias, out_dim, 4)?;
        check_len(multiplier, out_dim, 4)?;
        check_len(shift, out_dim, 1)?;
        if words(multiplier).any(|m| i32::from_le_bytes(m) < 0) {
            return Err(NnError::BadQuantParam);
        }
        if shift
            .iter()
            .map(|&s| i8::from_ne_bytes([s]))
            .any(|s| !(SHIFT_MIN..=SHIFT_MAX).contains(&s))
        {
            return Err(NnError::BadQuantParam);
        }
        Ok(LayerI8View {
            in_dim,
            out_dim,
            weights,
            bias,
            multiplier,
            shift,
        })
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.in_dim
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.out_dim
    }

    /// The int8 weight bytes, row-major `[out][in]`.
    pub fn weights(&self) -> &'a [u8] {
        self.weights
    }

    /// The bias bytes (little-endian i32, accumulator scale).
    pub fn bias(&self) -> &'a [u8] {
        self.bias
    }

    /// The multiplier bytes (little-endian i32, Q31).
    pub fn multiplier(&self) -> &'a [u8] {
        self.multiplier
    }

    /// The shift bytes (i8).
    pub fn shift(&self) -> &'a [u8] {
        self.shift
    }

    /// Accumulator of output channel `o`: `b_q[o] + dot(w_q[o], x)` (saturating add).
    /// `None` if `o >= out_dim`.
    pub fn accumulator(&self, x: &[i8], o: usize) -> Option<i32> {
        let row = rows(self.weights, self.in_dim).nth(o)?;
        let b = i32::from_le_bytes(words(self.bias).nth(o)?);
        Some(b.saturating_add(dot_i8(row, x)))
    }

    /// A hidden layer: `y[o] = requantize_relu_i8(acc[o], m[o], shift[o])`.
    pub fn forward_hidden(&self, x: &[i8], y: &mut [i8]) -> Result<(), NnError> {
        self.check_io(x.len(), y.len())?;
        self.run_hidden(x, y);
        Ok(())
    }

    /// The output layer: `y[o] = requantize_i32(acc[o], m[o], shift[o])`.
    pub fn forward_output(&self, x: &[i8], y: &mut [i32]) -> Result<(), NnError> {
        self.check_io(x.len(), y.len())?;
        self.run_output(x, y);
        Ok(())
    }

    fn check_io(&self, x_len: usize, y_len: usize) -> Result<(), NnError> {
        if x_len != self.in_dim {
            return Err(NnError::InputLength);
        }
        if y_len != self.out_dim {
            return Err(NnError::OutputLength);
        }
        Ok(())
    }

    /// `acc[o] = dot_i8(w_q[o], x)` for every output channel (bias not yet added). One
    /// tight loop of kernel calls, then one of requantisation: faster than interleaving
    /// (on x86-64; the DSP build interleaves, two channels at a time).
    #[cfg(not(policy_core_dsp))]
    #[inline(always)]
    fn dots(&self, x: &[i8], acc: &mut [i32; MAX_WIDTH]) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if x86::dots(self.weights, self.in_dim, x, acc) {
            return;
        }
        for (a, row) in acc.iter_mut().zip(rows(self.weights, self.in_dim)) {
            *a = dot_i8(row, x);
        }
    }

    /// Per output channel: bias, multiplier, shift. Zips stop at the shortest slice, so
    /// unchecked data cannot make this panic.
    #[inline(always)]
    fn params(&self) -> impl Iterator<Item = (i32, i32, i8)> + 'a {
        words(self.bias)
            .zip(words(self.multiplier))
            .zip(self.shift)
            .map(|((b, m), &s)| {
                (
                    i32::from_le_bytes(b),
                    i32::from_le_bytes(m),
                    i8::from_ne_bytes([s]),
                )
            })
    }

    #[cfg(not(policy_core_dsp))]
    #[inline]
    fn run_hidden(&self, x: &[i8], y: &mut [i8]) {
        let mut acc = [0i32; MAX_WIDTH];
        self.dots(x, &mut acc);
        for ((yo, &a), (b, m, s)) in y.iter_mut().zip(acc.iter()).zip(self.params()) {
            *yo = requantize_relu_i8(b.saturating_add(a), m, s);
        }
    }

    #[cfg(not(policy_core_dsp))]
    #[inline]
    fn run_output(&self, x: &[i8], y: &mut [i32]) {
        let mut acc = [0i32; MAX_WIDTH];
        self.dots(x, &mut acc);
        for ((yo, &a), (b, m, s)) in y.iter_mut().zip(acc.iter()).zip(self.params()) {
            *yo = requantize_i32(b.saturating_add(a), m, s);
        }
    }

    /// The MCU form: each channel's dot product requantised at once, no accumulator array
    /// (2 KiB less stack, no clearing it per layer). Same values as the two-pass form.
    #[cfg(policy_core_dsp)]
    #[inline]
    fn run_hidden(&self, x: &[i8], y: &mut [i8]) {
        self.each_acc(x, y, requantize_relu_i8);
    }

    /// See the `policy_core_dsp` [`LayerI8View::run_hidden`].
    #[cfg(policy_core_dsp)]
    #[inline]
    fn run_output(&self, x: &[i8], y: &mut [i32]) {
        self.each_acc(x, y, requantize_i32);
    }

    /// `y[o] = f(b[o] + dot(w[o], x), m[o], shift[o])`, two channels per pass over `x`
    /// ([`dsp::dot2_i8`]), then a last odd channel.
    #[cfg(policy_core_dsp)]
    #[inline(always)]
    fn each_acc<T>(&self, x: &[i8], y: &mut [T], f: impl Fn(i32, i32, i8) -> T) {
        let n = self.in_dim;
        let mut params = self.params();
        let mut ys = y.iter_mut();
        let mut put = |acc: i32| {
            if let (Some(yo), Some((b, m, s))) = (ys.next(), params.next()) {
                *yo = f(b.saturating_add(acc), m, s);
            }
        };
        let pairs = self.out_dim / 2;
        for pair in rows(self.weights, 2 * n).take(pairs) {
            let (d0, d1) = dsp::dot2_i8(pair, n, x);
            put(d0);
            put(d1);
        }
        if self.out_dim % 2 == 1 {
            let last = self.weights.get(2 * pairs * n..).unwrap_or(&[]);
            put(dot_i8(last, x));
        }
    }
}

/// An int8 multilayer perceptron: integer-only hidden layers (ReLU as a clamp), i32
/// Q-values on one common scale.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MlpI8View<'a> {
    layers: [LayerI8View<'a>; MAX_LAYERS],
    n_layers: usize,
    input_steps: &'a [u8],
    output_scale: f32,
}

impl<'a> MlpI8View<'a> {
    /// Checks the layer count (1..=[`MAX_LAYERS`]), that the widths chain, that
    /// `input_steps` has one non-zero byte per input feature (codes per unit of the feature,
    /// see [`quantize_input`]) and that `output_scale` (the real value of one step of the
    /// i32 Q-values, for diagnostics: the decision never uses it) is finite and positive.
    pub fn new(
        layers: &[LayerI8View<'a>],
        input_steps: &'a [u8],
        output_scale: f32,
    ) -> Result<Self, NnError> {
        check_chain(layers.len(), layers.iter().map(|l| (l.in_dim, l.out_dim)))?;
        let in_dim = layers.first().map_or(0, |l| l.in_dim);
        if input_steps.len() != in_dim {
            return Err(NnError::ShapeMismatch);
        }
        if input_steps.contains(&0) || !(output_scale.is_finite() && output_scale > 0.0) {
            return Err(NnError::BadQuantParam);
        }
        let mut slots = [LayerI8View::EMPTY; MAX_LAYERS];
        for (s, l) in slots.iter_mut().zip(layers) {
            *s = *l;
        }
        Ok(MlpI8View {
            layers: slots,
            n_layers: layers.len(),
            input_steps,
            output_scale,
        })
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[LayerI8View<'a>] {
        self.layers.get(..self.n_layers).unwrap_or(&[])
    }

    /// Observation width.
    pub fn input_dim(&self) -> usize {
        self.layers().first().map_or(0, |l| l.in_dim)
    }

    /// Number of Q-values.
    pub fn output_dim(&self) -> usize {
        self.layers().last().map_or(0, |l| l.out_dim)
    }

    /// Codes per unit of each observation feature (feature `i` has the scale
    /// `1 / input_steps()[i]`).
    pub fn input_steps(&self) -> &'a [u8] {
        self.input_steps
    }

    /// Real value of one step of the i32 Q-values.
    pub fn output_scale(&self) -> f32 {
        self.output_scale
    }

    /// The quantised observation (`obs.len()` = `x.len()` = `input_dim`).
    pub fn quantize_obs(&self, obs: &[f32], x: &mut [i8]) -> Result<(), NnError> {
        if obs.len() != self.input_dim() {
            return Err(NnError::InputLength);
        }
        if x.len() != obs.len() {
            return Err(NnError::OutputLength);
        }
        for ((d, &o), &k) in x.iter_mut().zip(obs).zip(self.input_steps) {
            *d = quantize_input(o, f32::from(k));
        }
        Ok(())
    }

    /// Integer Q-values of `obs` into `q_out` (`input_dim` and `output_dim` long).
    pub fn forward(&self, obs: &[f32], q_out: &mut [i32]) -> Result<(), NnError> {
        if q_out.len() != self.output_dim() {
            return Err(NnError::OutputLength);
        }
        let mut p = [0i8; MAX_WIDTH];
        let mut q = [0i8; MAX_WIDTH];
        let x0 = p.get_mut(..obs.len()).ok_or(NnError::InputLength)?;
        self.quantize_obs(obs, x0)?;
        let last = self.n_layers.saturating_sub(1);
        for (i, layer) in self.layers().iter().enumerate() {
            // Layer i reads p and writes q when i is even, the converse when odd.
            let (src, dst) = if i % 2 == 0 {
                (&p, &mut q)
            } else {
                (&q, &mut p)
            };
            let x = src.get(..layer.in_dim).ok_or(NnError::ShapeMismatch)?;
            if i == last {
                layer.run_output(x, q_out);
            } else {
                let y = dst.get_mut(..layer.out_dim).ok_or(NnError::ShapeMismatch)?;
                layer.run_hidden(x, y);
            }
        }
        Ok(())
    }

    /// Approximate f32 Q-values (`q_i32 * output_scale`), for diagnostics and comparison with
    /// the f32 network; decisions use [`MlpI8View::decide`].
    pub fn q_values_f32(&self, obs: &[f32], q_out: &mut [f32]) -> Result<(), NnError> {
        let mut q = [0i32; MAX_WIDTH];
        let qi = q.get_mut(..q_out.len()).ok_or(NnError::OutputLength)?;
        self.forward(obs, qi)?;
        for (d, &v) in q_out.iter_mut().zip(qi.iter()) {
            *d = v as f32 * self.output_scale;
        }
        Ok(())
    }

    /// The highest-Q legal action on the integer Q-values (see [`masked_argmax_i32`]).
    // Not inlined: the f32 and int8 paths' buffers then never share one frame (the stack
    // high-water mark is the larger of the two, not their sum).
    #[inline(never)]
    pub fn decide(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        let mut q = [0i32; MAX_WIDTH];
        let q = q
            .get_mut(..self.output_dim())
            .ok_or(NnError::CapacityExceeded)?;
        self.forward(obs, q)?;
        Ok(masked_argmax_i32(q, legal))
    }
}

#[cfg(test)]
mod tests;
