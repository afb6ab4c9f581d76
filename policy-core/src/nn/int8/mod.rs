//! Integer-only inference with int8 weights: two activation schemes.
//!
//! Quantisation scheme (all constants folded on the host, see host-trainer's `quant`):
//!
//! - Weights (both schemes): per-output-channel symmetric int8, `w ≈ s_w[o] * w_q`,
//!   row-major `[out][in]`.
//! - Activations, by scheme ([`Code`]):
//!   - **int8** (`i8` codes): zero point [`ACT_ZERO_POINT`] (-128), so the 256 codes cover
//!     the non-negative range: `x ≈ s * (x_q + 128)`.
//!   - **16x8** (`i16` codes): zero point 0 and codes `0..=32767`, `x ≈ s * x_q`: 128 times
//!     finer than int8 (the TFLite / CMSIS-NN 16x8 scheme, with the sign bit unused because
//!     every activation follows a ReLU). With `|w_q| <= 128`, `x_q <= 32767` and at most
//!     [`MAX_IN_16X8`] inputs, every dot product is exact in i32.
//! - The observation (features in [0, 1]) is quantised per feature by [`quantize_input`] /
//!   [`quantize_input_i16`], the only float operation: feature `i` has `steps[i]` (1..=255)
//!   codes per unit in int8, `128 * steps[i]` in 16x8. A feature that is an integer over a
//!   denominator up to 255 (a cell index, a battery level, an age, a flag) is then
//!   represented exactly. Hidden activations follow a ReLU, so the requantised value is
//!   clamped to `[0, max]` (255 or 32767) and offset by the zero point.
//! - Accumulator: `acc[o] = b_q[o] + sum_i w_q[o][i] * x_q[i]` in i32, with the bias in
//!   accumulator scale and (int8) the zero point's term `128 * sum_i w_q[o][i]` folded in.
//! - Requantisation: `round(acc * m * 2^-(31 + shift))` with a Q31 mantissa `m` and a shift
//!   per output channel ([`requantize`], TFLite's single-rounding form with an i64 product).
//!   Hidden layers clamp it as above (the ReLU); the output layer saturates it to i32 on
//!   one scale common to all actions, so the masked argmax compares integers.
//!
//! One generic implementation ([`LayerQView`], [`MlpQView`]) serves both schemes; the
//! aliases [`LayerI8View`] / [`MlpI8View`] and [`LayerI16View`] / [`MlpI16x8View`] name them.

#[cfg(policy_core_dsp)]
#[allow(unsafe_code)]
mod dsp;
mod portable;
#[cfg(any(policy_core_small, test))]
#[cfg_attr(policy_core_small, allow(unsafe_code))]
mod small;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[allow(unsafe_code)]
mod x86;

use core::marker::PhantomData;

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
/// Largest code of a 16x8 activation (zero point 0): 2^15 - 1.
pub const ACT16_MAX: i32 = 32_767;
/// Most inputs a 16x8 layer may have: `512 * 128 * 32767 < 2^31`, so its dot products are
/// exact in i32 whatever the build's `MAX_WIDTH`.
pub const MAX_IN_16X8: usize = 512;

mod sealed {
    pub trait Sealed {}
    impl Sealed for i8 {}
    impl Sealed for u8 {}
    impl Sealed for i16 {}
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

/// An activation code of one integer scheme: `i8` (int8, zero point -128) or `i16` (16x8,
/// zero point 0). Sealed: the two schemes are the only ones, and each brings its kernels.
pub trait Code: Copy + Default + PartialEq + core::fmt::Debug + sealed::Sealed + 'static {
    /// The scheme's name as the blob and the tools print it (`int8`, `16x8`).
    const SCHEME: &'static str;
    /// The name of a Q-network policy of this scheme (`dqn-int8`, `dqn-16x8`).
    const POLICY_NAME: &'static str;
    /// The code of the real value 0.
    const ZERO_POINT: i32;
    /// Largest activation value (`code - ZERO_POINT`): 255 or 32767.
    const MAX_VALUE: i32;
    /// Input codes per unit for each input step: 1 (int8) or 128 (16x8).
    const INPUT_FACTOR: f32;
    /// Most inputs a layer may have (the i32 accumulator stays exact).
    const MAX_IN: usize;
    /// The code of an activation value, clamped to `[0, MAX_VALUE]`.
    fn from_value(v: i64) -> Self;
    /// The activation value of a code, `code - ZERO_POINT`.
    fn value(self) -> i32;
    /// `sum_i w[i] * x[i]` over the common length, in i32 (exact for valid layers).
    fn dot<W: Int8>(w: &[W], x: &[Self]) -> i32;
    /// `acc[o] = dot(w[o], x)` with the x86-64 AVX2 kernel; false if the CPU lacks AVX2.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    fn dots_x86(w: &[u8], n: usize, x: &[Self], acc: &mut [i32; MAX_WIDTH]) -> bool;
    /// The dot products of the two rows `pair[..n]`, `pair[n..2n]` with `x` (the DSP
    /// kernel, or the small cores' one).
    #[cfg(policy_core_mcu)]
    fn dot2(pair: &[u8], n: usize, x: &[Self]) -> (i32, i32);
    /// The dot products of the four rows `quad[k n..(k + 1) n]` with `x` (small cores).
    #[cfg(policy_core_small)]
    fn dot4(quad: &[u8], n: usize, x: &[Self]) -> [i32; 4] {
        let (a, b) = quad.split_at_checked(2 * n).unwrap_or((quad, &[]));
        let ((d0, d1), (d2, d3)) = (Self::dot2(a, n, x), Self::dot2(b, n, x));
        [d0, d1, d2, d3]
    }
}

impl Code for i8 {
    const SCHEME: &'static str = "int8";
    const POLICY_NAME: &'static str = "dqn-int8";
    const ZERO_POINT: i32 = ACT_ZERO_POINT;
    const MAX_VALUE: i32 = 255;
    const INPUT_FACTOR: f32 = 1.0;
    const MAX_IN: usize = 1 << 17;
    #[inline(always)]
    fn from_value(v: i64) -> Self {
        // clamp(0, 255) - 128 is in [-128, 127].
        (v.clamp(0, 255) as i32 + ACT_ZERO_POINT) as i8
    }
    #[inline(always)]
    fn value(self) -> i32 {
        i32::from(self) - ACT_ZERO_POINT
    }
    #[inline(always)]
    fn dot<W: Int8>(w: &[W], x: &[Self]) -> i32 {
        dot_i8(w, x)
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn dots_x86(w: &[u8], n: usize, x: &[Self], acc: &mut [i32; MAX_WIDTH]) -> bool {
        x86::dots_i8(w, n, x, acc)
    }
    #[cfg(policy_core_dsp)]
    #[inline(always)]
    fn dot2(pair: &[u8], n: usize, x: &[Self]) -> (i32, i32) {
        dsp::dot2_i8(pair, n, x)
    }
    #[cfg(policy_core_small)]
    #[inline(always)]
    fn dot2(pair: &[u8], n: usize, x: &[Self]) -> (i32, i32) {
        small::dot2_i8(pair, n, x)
    }
    #[cfg(policy_core_small)]
    #[inline(always)]
    fn dot4(quad: &[u8], n: usize, x: &[Self]) -> [i32; 4] {
        small::dot4_i8(quad, n, x)
    }
}

impl Code for i16 {
    const SCHEME: &'static str = "16x8";
    const POLICY_NAME: &'static str = "dqn-16x8";
    const ZERO_POINT: i32 = 0;
    const MAX_VALUE: i32 = ACT16_MAX;
    const INPUT_FACTOR: f32 = 128.0;
    const MAX_IN: usize = MAX_IN_16X8;
    #[inline(always)]
    fn from_value(v: i64) -> Self {
        v.clamp(0, i64::from(ACT16_MAX)) as i16
    }
    #[inline(always)]
    fn value(self) -> i32 {
        i32::from(self)
    }
    #[inline(always)]
    fn dot<W: Int8>(w: &[W], x: &[Self]) -> i32 {
        dot_i16(w, x)
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn dots_x86(w: &[u8], n: usize, x: &[Self], acc: &mut [i32; MAX_WIDTH]) -> bool {
        x86::dots_i16(w, n, x, acc)
    }
    #[cfg(policy_core_dsp)]
    #[inline(always)]
    fn dot2(pair: &[u8], n: usize, x: &[Self]) -> (i32, i32) {
        dsp::dot2_i16(pair, n, x)
    }
    #[cfg(policy_core_small)]
    #[inline(always)]
    fn dot2(pair: &[u8], n: usize, x: &[Self]) -> (i32, i32) {
        small::dot2(pair, n, x)
    }
}

/// `sum_i w[i] * x[i]` over `min(w.len(), x.len())` terms, in i32 (wrapping; it cannot
/// overflow below 2^17 terms, far above [`MAX_WIDTH`]).
///
/// The inner kernel of the int8 network. Each product of two int8 values fits an i16;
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
    #[cfg(policy_core_small)]
    {
        small::dot(w, x)
    }
    #[cfg(not(policy_core_mcu))]
    {
        portable::dot_i8(w, x)
    }
}

/// `sum_i w[i] * x[i]` of int8 weights and 16-bit activations over `min(w.len(), x.len())`
/// terms, in i32 (wrapping; exact for activations in `0..=32767` and up to
/// [`MAX_IN_16X8`] terms). The inner kernel of the 16x8 network: portable, AVX2 on x86-64
/// (`vpmaddwd` on the activations as they are) and `SXTB16` + `PKHBT`/`PKHTB` + `SMLAD` on
/// ARMv7E-M. Every body gives the same result for every input.
#[inline]
pub fn dot_i16<W: Int8>(w: &[W], x: &[i16]) -> i32 {
    #[cfg(policy_core_dsp)]
    {
        dsp::dot_i16(w, x)
    }
    #[cfg(policy_core_small)]
    {
        small::dot(w, x)
    }
    #[cfg(not(policy_core_mcu))]
    {
        portable::dot_i16(w, x)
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

/// [`requantize`] clamped to `[0, C::MAX_VALUE]` and offset by the zero point: a hidden
/// layer's activation code after its ReLU.
#[inline(always)]
pub fn requantize_relu<C: Code>(acc: i32, multiplier: i32, shift: i8) -> C {
    // A product <= 0 requantises to <= 0, which the ReLU clamps to 0 (about half the
    // channels of a hidden layer).
    if acc == 0 || (acc < 0) != (multiplier < 0) {
        return C::from_value(0);
    }
    C::from_value(requantize_fast(acc, multiplier, shift))
}

/// [`requantize_relu`] for the int8 scheme: clamped to `[0, 255]`, offset by
/// [`ACT_ZERO_POINT`].
#[inline(always)]
pub fn requantize_relu_i8(acc: i32, multiplier: i32, shift: i8) -> i8 {
    requantize_relu::<i8>(acc, multiplier, shift)
}

/// [`requantize`] with the usual case in 32-bit arithmetic: for a total shift of 33 or more
/// (`shift >= 2`, all hidden layers in practice), `prod >> (total - 1)` is the high word of
/// `prod` shifted by `total - 33`. The same value for every input.
#[inline(always)]
fn requantize_fast(acc: i32, multiplier: i32, shift: i8) -> i64 {
    let total = (31 + i32::from(shift)).clamp(1, 62).unsigned_abs();
    // ARMv6-M has no 32 x 32 -> 64 multiply: the high word from four 16-bit products.
    #[cfg(policy_core_isa = "v6m")]
    if total >= 33 {
        let hi = mul_hi_i32(acc, multiplier);
        return i64::from(((hi >> (total - 33)) + 1) >> 1);
    }
    let prod = i64::from(acc) * i64::from(multiplier);
    if total >= 33 {
        // |prod| <= 2^62, so the high word is within +-2^30 and `+ 1` cannot overflow.
        let hi = (prod >> 32) as i32;
        i64::from(((hi >> (total - 33)) + 1) >> 1)
    } else {
        ((prod >> (total - 1)) + 1) >> 1
    }
}

/// The high word of the 64-bit product `a * b`, `((a as i64 * b as i64) >> 32) as i32`, from
/// four 32-bit multiplies of 16-bit halves (for cores without `SMULL`, where the i64 product
/// is a library call). With `a = ah 2^16 + al` (`al` unsigned): `ab = ah bh 2^32 +
/// (ah bl + al bh) 2^16 + al bl`; each cross product fits an i32, and the carry out of the
/// low 32 bits comes from their low halves and the top half of `al bl`.
#[inline(always)]
#[cfg_attr(not(policy_core_isa = "v6m"), allow(dead_code))]
fn mul_hi_i32(a: i32, b: i32) -> i32 {
    let (ah, al) = (a >> 16, a & 0xFFFF);
    let (bh, bl) = (b >> 16, b & 0xFFFF);
    // |ah| <= 2^15 and bl < 2^16: each cross product is within (-2^31, 2^31).
    let hl = ah * bl;
    let lh = al * bh;
    let ll = (al as u32).wrapping_mul(bl as u32);
    let carry = ((hl & 0xFFFF) + (lh & 0xFFFF) + (ll >> 16) as i32) >> 16;
    (ah * bh)
        .wrapping_add(hl >> 16)
        .wrapping_add(lh >> 16)
        .wrapping_add(carry)
}

/// [`requantize`] saturated to i32: an output Q-value on the common output scale.
#[inline(always)]
pub fn requantize_i32(acc: i32, multiplier: i32, shift: i8) -> i32 {
    let v = requantize_fast(acc, multiplier, shift).clamp(i64::from(i32::MIN), i64::from(i32::MAX));
    i32::try_from(v).unwrap_or(0)
}

/// `x * codes` rounded to nearest (ties to even) and clamped to `[0, max]`; NaN gives 0.
///
/// One f32 multiply, then the rounding on the product's bits in integer arithmetic
/// ([`round_clamp_bits`]): the same value as clamping in f32 and adding and subtracting
/// `1.5 * 2^23`, on every target, without the soft-float compares and adds that cost a core
/// without an FPU about 400 instructions per feature.
#[inline(always)]
fn round_code(x: f32, codes: f32, max: f32) -> i32 {
    round_clamp_bits(x * codes, max)
}

/// `v` clamped to `[0, max]` and rounded to the nearest integer, ties to even; NaN and every
/// negative value (-0 included) give 0. `max` must be a whole number in `[0, 2^22)`.
///
/// Ordered as integers, the bits of non-negative floats follow their values, so the clamp is
/// a compare of bit patterns; below `max` (under 2^22) the value is `m * 2^(e - 23)` with the
/// 24-bit significand `m`, and rounding is a shift with the dropped bits against half.
#[inline(always)]
fn round_clamp_bits(v: f32, max: f32) -> i32 {
    let bits = v.to_bits();
    if bits >> 31 != 0 || bits > 0x7F80_0000 {
        return 0; // negative (or -0, or a NaN with the sign set), or a positive NaN
    }
    if bits >= max.to_bits() {
        return max as i32; // `max` itself, above it, or +inf
    }
    let exp = (bits >> 23) as i32 - 127;
    if exp < -1 {
        return 0; // below 0.5 (subnormals and 0 included)
    }
    // 0.5 <= v < max < 2^22: exp in -1..=21, so the shift is 2..=24.
    let m = (bits & 0x007F_FFFF) | 0x0080_0000;
    let shift = (23 - exp) as u32;
    let int = m >> shift;
    let rest = m & ((1 << shift) - 1);
    let half = 1 << (shift - 1);
    let up = rest > half || (rest == half && int & 1 == 1);
    (int + u32::from(up)) as i32
}

/// The f32 form of [`round_clamp_bits`] (what it replaced), for its tests.
#[cfg(test)]
fn round_clamp_float(v: f32, max: f32) -> i32 {
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23
    let c = if v.is_nan() { 0.0 } else { v.clamp(0.0, max) };
    ((c + ROUND) - ROUND) as i32
}

/// One observation feature to int8: `x * steps` rounded to nearest (ties to even),
/// clamped to `[0, 255]`, offset by [`ACT_ZERO_POINT`]; NaN gives 0 (code -128).
#[inline(always)]
pub fn quantize_input(x: f32, steps: f32) -> i8 {
    // round_code is in [0, 255], so the difference to 128 fits an i8.
    (round_code(x, steps, 255.0) + ACT_ZERO_POINT) as i8
}

/// One observation feature to a 16x8 code: `x * 128 * steps` rounded to nearest (ties to
/// even), clamped to `[0, 32767]`; NaN gives 0. `128 * steps` is exact in f32, so a feature
/// that is an integer over `steps` is coded exactly, 128 codes per step.
#[inline(always)]
pub fn quantize_input_i16(x: f32, steps: f32) -> i16 {
    // round_code is in [0, 32767].
    round_code(x, steps * 128.0, ACT16_MAX as f32) as i16
}

/// One observation feature as scheme `C` codes it ([`quantize_input`] or
/// [`quantize_input_i16`]).
#[inline(always)]
pub fn quantize_input_code<C: Code>(x: f32, steps: f32) -> C {
    C::from_value(i64::from(round_code(
        x,
        steps * C::INPUT_FACTOR,
        C::MAX_VALUE as f32,
    )))
}

/// One fully connected layer with int8 weights over borrowed bytes, reading activation
/// codes `C` (see [`Code`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerQView<'a, C: Code> {
    in_dim: usize,
    out_dim: usize,
    weights: &'a [u8],
    bias: &'a [u8],
    multiplier: &'a [u8],
    shift: &'a [u8],
    code: PhantomData<C>,
}

/// A layer of the int8 scheme.
pub type LayerI8View<'a> = LayerQView<'a, i8>;
/// A layer of the 16x8 scheme.
pub type LayerI16View<'a> = LayerQView<'a, i16>;

impl<'a, C: Code> LayerQView<'a, C> {
    /// A zero-sized placeholder (fills unused slots of a network).
    pub const EMPTY: LayerQView<'static, C> = LayerQView {
        in_dim: 0,
        out_dim: 0,
        weights: &[],
        bias: &[],
        multiplier: &[],
        shift: &[],
        code: PhantomData,
    };

    /// Checks and wraps a layer. `weights`: `out_dim * in_dim` int8 bytes, row-major
    /// `[out][in]`; `bias`: `out_dim` little-endian i32 in accumulator scale; `multiplier`:
    /// `out_dim` little-endian i32 Q31 mantissas, each `>= 0`; `shift`: `out_dim` i8 bytes,
    /// each in [`SHIFT_MIN`]..=[`SHIFT_MAX`]. A 16x8 layer has at most [`MAX_IN_16X8`]
    /// inputs ([`NnError::CapacityExceeded`]).
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        weights: &'a [u8],
        bias: &'a [u8],
        multiplier: &'a [u8],
        shift: &'a [u8],
    ) -> Result<Self, NnError> {
        check_dims(in_dim, out_dim)?;
        if in_dim > C::MAX_IN {
            return Err(NnError::CapacityExceeded);
        }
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
        Ok(LayerQView {
            in_dim,
            out_dim,
            weights,
            bias,
            multiplier,
            shift,
            code: PhantomData,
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
    pub fn accumulator(&self, x: &[C], o: usize) -> Option<i32> {
        let row = rows(self.weights, self.in_dim).nth(o)?;
        let b = i32::from_le_bytes(words(self.bias).nth(o)?);
        Some(b.saturating_add(C::dot(row, x)))
    }

    /// A hidden layer: `y[o] = requantize_relu(acc[o], m[o], shift[o])`.
    pub fn forward_hidden(&self, x: &[C], y: &mut [C]) -> Result<(), NnError> {
        self.check_io(x.len(), y.len())?;
        self.run_hidden(x, y);
        Ok(())
    }

    /// The output layer: `y[o] = requantize_i32(acc[o], m[o], shift[o])`.
    pub fn forward_output(&self, x: &[C], y: &mut [i32]) -> Result<(), NnError> {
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

    /// `acc[o] = dot(w_q[o], x)` for every output channel (bias not yet added). One
    /// tight loop of kernel calls, then one of requantisation: faster than interleaving
    /// (on x86-64; the DSP build interleaves, two channels at a time).
    #[cfg(not(policy_core_mcu))]
    #[inline(always)]
    fn dots(&self, x: &[C], acc: &mut [i32; MAX_WIDTH]) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if C::dots_x86(self.weights, self.in_dim, x, acc) {
            return;
        }
        for (a, row) in acc.iter_mut().zip(rows(self.weights, self.in_dim)) {
            *a = C::dot(row, x);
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

    #[cfg(not(policy_core_mcu))]
    #[inline]
    fn run_hidden(&self, x: &[C], y: &mut [C]) {
        let mut acc = [0i32; MAX_WIDTH];
        self.dots(x, &mut acc);
        for ((yo, &a), (b, m, s)) in y.iter_mut().zip(acc.iter()).zip(self.params()) {
            *yo = requantize_relu::<C>(b.saturating_add(a), m, s);
        }
    }

    #[cfg(not(policy_core_mcu))]
    #[inline]
    fn run_output(&self, x: &[C], y: &mut [i32]) {
        let mut acc = [0i32; MAX_WIDTH];
        self.dots(x, &mut acc);
        for ((yo, &a), (b, m, s)) in y.iter_mut().zip(acc.iter()).zip(self.params()) {
            *yo = requantize_i32(b.saturating_add(a), m, s);
        }
    }

    /// The MCU form: each channel's dot product requantised at once, no accumulator array
    /// (2 KiB less stack, no clearing it per layer). Same values as the two-pass form.
    #[cfg(policy_core_mcu)]
    #[inline]
    fn run_hidden(&self, x: &[C], y: &mut [C]) {
        self.each_acc(x, y, requantize_relu::<C>);
    }

    /// See the `policy_core_mcu` [`LayerQView::run_hidden`].
    #[cfg(policy_core_mcu)]
    #[inline]
    fn run_output(&self, x: &[C], y: &mut [i32]) {
        self.each_acc(x, y, requantize_i32);
    }

    /// `y[o] = f(b[o] + dot(w[o], x), m[o], shift[o])`: on the small cores four channels per
    /// pass over `x` first (`Code::dot4`), then two per pass ([`Code::dot2`]), then a last
    /// odd channel.
    #[cfg(policy_core_mcu)]
    #[inline(always)]
    fn each_acc<T>(&self, x: &[C], y: &mut [T], f: impl Fn(i32, i32, i8) -> T) {
        let n = self.in_dim;
        let mut params = self.params();
        let mut ys = y.iter_mut();
        let mut put = |acc: i32| {
            if let (Some(yo), Some((b, m, s))) = (ys.next(), params.next()) {
                *yo = f(b.saturating_add(acc), m, s);
            }
        };
        // The small cores: four channels per pass first.
        #[cfg(policy_core_small)]
        let (weights, left) = {
            let quads = self.out_dim / 4;
            for quad in rows(self.weights, 4 * n).take(quads) {
                for d in C::dot4(quad, n, x) {
                    put(d);
                }
            }
            (
                self.weights.get(4 * quads * n..).unwrap_or(&[]),
                self.out_dim % 4,
            )
        };
        #[cfg(not(policy_core_small))]
        let (weights, left) = (self.weights, self.out_dim);
        let pairs = left / 2;
        for pair in rows(weights, 2 * n).take(pairs) {
            let (d0, d1) = C::dot2(pair, n, x);
            put(d0);
            put(d1);
        }
        if left % 2 == 1 {
            let last = weights.get(2 * pairs * n..).unwrap_or(&[]);
            put(C::dot(last, x));
        }
    }
}

/// A multilayer perceptron with int8 weights and activation codes `C`: integer-only hidden
/// layers (ReLU as a clamp), i32 Q-values on one common scale.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MlpQView<'a, C: Code> {
    layers: [LayerQView<'a, C>; MAX_LAYERS],
    n_layers: usize,
    input_steps: &'a [u8],
    output_scale: f32,
}

/// The int8 network: int8 weights, int8 activations (zero point -128).
pub type MlpI8View<'a> = MlpQView<'a, i8>;
/// The 16x8 network: int8 weights, 16-bit activations (zero point 0).
pub type MlpI16x8View<'a> = MlpQView<'a, i16>;

impl<'a, C: Code> MlpQView<'a, C> {
    /// Checks the layer count (1..=[`MAX_LAYERS`]), that the widths chain, that
    /// `input_steps` has one non-zero byte per input feature (codes per unit of the feature,
    /// see [`quantize_input`]) and that `output_scale` (the real value of one step of the
    /// i32 Q-values, for diagnostics: the decision never uses it) is finite and positive.
    pub fn new(
        layers: &[LayerQView<'a, C>],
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
        let mut slots = [LayerQView::<C>::EMPTY; MAX_LAYERS];
        for (s, l) in slots.iter_mut().zip(layers) {
            *s = *l;
        }
        Ok(MlpQView {
            layers: slots,
            n_layers: layers.len(),
            input_steps,
            output_scale,
        })
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[LayerQView<'a, C>] {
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

    /// Codes per unit of each observation feature, per [`Code::INPUT_FACTOR`] (feature `i`
    /// has the scale `1 / (input_steps()[i] * INPUT_FACTOR)`).
    pub fn input_steps(&self) -> &'a [u8] {
        self.input_steps
    }

    /// Real value of one step of the i32 Q-values.
    pub fn output_scale(&self) -> f32 {
        self.output_scale
    }

    /// The quantised observation (`obs.len()` = `x.len()` = `input_dim`).
    pub fn quantize_obs(&self, obs: &[f32], x: &mut [C]) -> Result<(), NnError> {
        if obs.len() != self.input_dim() {
            return Err(NnError::InputLength);
        }
        if x.len() != obs.len() {
            return Err(NnError::OutputLength);
        }
        for ((d, &o), &k) in x.iter_mut().zip(obs).zip(self.input_steps) {
            *d = quantize_input_code::<C>(o, f32::from(k));
        }
        Ok(())
    }

    /// The quantised observation from its features' integer numerators `num` over the
    /// denominators `den` ([`World::observe_fractions`](crate::world::World::observe_fractions),
    /// [`World::observation_denominators`](crate::world::World::observation_denominators)):
    /// the same codes as [`MlpQView::quantize_obs`] of the f32 features `num / den`.
    ///
    /// Where a feature's steps are a multiple `q d` of its denominator (the exporter's choice,
    /// so every feature of an exported blob) and `k <= d`, its code is `k q` times the
    /// scheme's input factor, in integers: `f32(k / d) * (q d)` is within
    /// `255 * 128 * 2^-23 < 0.5` of the integer `k q` (times 128 for 16x8), so the float path
    /// rounds to it too. Any other feature takes the float path itself (`k as f32 / d as f32`,
    /// exactly the f32 feature `World::observe` writes).
    pub fn quantize_fractions(&self, num: &[u16], den: &[u16], x: &mut [C]) -> Result<(), NnError> {
        if num.len() != self.input_dim() || den.len() != num.len() {
            return Err(NnError::InputLength);
        }
        if x.len() != num.len() {
            return Err(NnError::OutputLength);
        }
        let factor = C::INPUT_FACTOR as u32;
        for ((o, (&k, &d)), &s) in x.iter_mut().zip(num.iter().zip(den)).zip(self.input_steps) {
            let (k32, d32, s32) = (u32::from(k), u32::from(d), u32::from(s));
            *o = if d32 != 0 && k32 <= d32 && s32 % d32 == 0 {
                C::from_value(i64::from(k32 * (s32 / d32) * factor))
            } else {
                quantize_input_code::<C>(f32::from(k) / f32::from(d), f32::from(s))
            };
        }
        Ok(())
    }

    /// Integer Q-values of `obs` into `q_out` (`input_dim` and `output_dim` long).
    pub fn forward(&self, obs: &[f32], q_out: &mut [i32]) -> Result<(), NnError> {
        self.forward_with(obs.len(), q_out, |x0| self.quantize_obs(obs, x0))
    }

    /// [`MlpQView::forward`] of the observation `num / den` (see
    /// [`MlpQView::quantize_fractions`]): the same Q-values, no float division.
    pub fn forward_fractions(
        &self,
        num: &[u16],
        den: &[u16],
        q_out: &mut [i32],
    ) -> Result<(), NnError> {
        self.forward_with(num.len(), q_out, |x0| self.quantize_fractions(num, den, x0))
    }

    /// The layers over the input codes that `quantize` writes (`n_in` of them).
    #[inline(always)]
    fn forward_with(
        &self,
        n_in: usize,
        q_out: &mut [i32],
        quantize: impl FnOnce(&mut [C]) -> Result<(), NnError>,
    ) -> Result<(), NnError> {
        if q_out.len() != self.output_dim() {
            return Err(NnError::OutputLength);
        }
        let mut p = [C::default(); MAX_WIDTH];
        let mut q = [C::default(); MAX_WIDTH];
        let x0 = p.get_mut(..n_in).ok_or(NnError::InputLength)?;
        quantize(x0)?;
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
    /// the f32 network; decisions use [`MlpQView::decide`].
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
    // Not inlined: the f32 and integer paths' buffers then never share one frame (the stack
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

    /// [`MlpQView::decide`] on the observation `num / den` ([`MlpQView::forward_fractions`]):
    /// the same action, no float division (the flight controller's path).
    #[inline(never)]
    pub fn decide_fractions(
        &self,
        num: &[u16],
        den: &[u16],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        let mut q = [0i32; MAX_WIDTH];
        let q = q
            .get_mut(..self.output_dim())
            .ok_or(NnError::CapacityExceeded)?;
        self.forward_fractions(num, den, q)?;
        Ok(masked_argmax_i32(q, legal))
    }
}

#[cfg(test)]
mod tests;
