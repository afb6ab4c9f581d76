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
        dot_i8_portable(w, x)
    }
}

/// The portable body of [`dot_i8`].
#[inline]
#[cfg_attr(policy_core_dsp, allow(dead_code))]
fn dot_i8_portable<W: Int8>(w: &[W], x: &[i8]) -> i32 {
    const BLOCK: usize = 32;
    let (mut w, mut x) = (w, x);
    let mut acc = 0i32;
    while let (Some((wb, wt)), Some((xb, xt))) = (
        w.split_first_chunk::<BLOCK>(),
        x.split_first_chunk::<BLOCK>(),
    ) {
        let mut s = 0i32;
        for (&a, &b) in wb.iter().zip(xb) {
            s += i32::from(i16::from(a.to_i8()) * i16::from(b));
        }
        acc = acc.wrapping_add(s);
        (w, x) = (wt, xt);
    }
    for (&a, &b) in w.iter().zip(x) {
        acc = acc.wrapping_add(i32::from(i16::from(a.to_i8()) * i16::from(b)));
    }
    acc
}

/// The layer kernel on x86-64 CPUs with AVX2, chosen at run time (feature `std`, which the
/// host crates enable; `std` is only needed for the CPU feature detection). The input is
/// widened to i16 once per layer, then every row is a plain Rust dot product that LLVM
/// compiles, inside `#[target_feature(enable = "avx2")]`, to `vpmovsxbw` + `vpmaddwd`
/// (16 multiply-accumulates per instruction pair). Integer sums are exact: the results equal
/// [`dot_i8`]'s bit for bit (tested).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[allow(unsafe_code)]
mod x86 {
    use super::{rows, MAX_WIDTH};

    /// `acc[o] = dot(w[o], x)` for the rows of `w` (`n` long) when the CPU has AVX2; false
    /// (nothing written) when it does not.
    #[inline]
    pub fn dots(w: &[u8], n: usize, x: &[i8], acc: &mut [i32; MAX_WIDTH]) -> bool {
        if !std::is_x86_feature_detected!("avx2") {
            return false;
        }
        // SAFETY: the CPU supports AVX2 (checked just above); the function is otherwise safe
        // Rust (every access bounds-checked or through iterators).
        unsafe { dots_avx2(w, n, x, acc) };
        true
    }

    #[target_feature(enable = "avx2")]
    fn dots_avx2(w: &[u8], n: usize, x: &[i8], acc: &mut [i32; MAX_WIDTH]) {
        let mut wide = [0i16; MAX_WIDTH];
        let n = n.min(x.len()).min(MAX_WIDTH);
        for (d, &v) in wide.iter_mut().zip(x) {
            *d = i16::from(v);
        }
        let xs = &wide[..n];
        for (a, row) in acc.iter_mut().zip(rows(w, n)) {
            *a = dot(row, xs);
        }
    }

    /// One sum over the whole row (vector accumulators, one horizontal add at the end); it
    /// cannot overflow: `|w x| <= 2^14` and rows are at most `MAX_WIDTH <= 4096` long.
    #[inline(always)]
    fn dot(row: &[u8], xs: &[i16]) -> i32 {
        row.iter()
            .zip(xs)
            .map(|(&a, &b)| i32::from(i8::from_ne_bytes([a])) * i32::from(b))
            .sum()
    }
}

/// The Cortex-M4/M7 DSP kernel: four int8 pairs per 32-bit word, `SXTB16` to split each
/// word into two pairs of sign-extended halfwords (bytes 0, 2 and, rotated by 8, bytes
/// 1, 3), `SMLAD` to multiply both halfword pairs and add them to an accumulator.
#[cfg(policy_core_dsp)]
#[allow(unsafe_code)]
mod dsp {
    use super::Int8;
    use core::arch::asm;

    /// The dot products of two consecutive weight rows, `pair[..n]` and `pair[n..2n]`, with
    /// `x`, in one pass over `x` (each word of `x` is loaded and split once for both rows):
    /// 16 terms of both rows per loop iteration, 54 instructions, then 4, then the last
    /// 0..=3 terms in Rust. Rows or `x` shorter than `n` give the dot products over the
    /// common length, as [`super::dot_i8`] does.
    #[inline(always)]
    pub fn dot2_i8(pair: &[u8], n: usize, x: &[i8]) -> (i32, i32) {
        let (r0, r1) = pair.split_at_checked(n).unwrap_or((pair, &[]));
        let len = n.min(r1.len()).min(x.len());
        if len < n {
            // Only for inconsistent slices (never from a validated layer).
            return (super::dot_i8(r0, x), super::dot_i8(r1, x));
        }
        let mut a0: i32 = 0;
        let mut a1: i32 = 0;
        let mut wp = r0.as_ptr();
        let mut xp = x.as_ptr().cast::<u8>();
        let blocks16 = n / 16;
        let blocks4 = (n % 16) / 4;
        if blocks16 > 0 {
            // SAFETY: reads `16 * blocks16 <= n` bytes from `x` and from each row: from
            // `wp` (row 0) and `wp + n` (row 1, the next `n` bytes of `pair`, which holds
            // `2n`: `len == n` above). Writes only registers. Unaligned LDR is allowed
            // (ARMv7E-M, CCR.UNALIGN_TRP 0).
            unsafe {
                asm!(
                    "2:",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {xe}, {x}",
                    "sxtb16 {xo}, {x}, ror #8",
                    "ldr {w}, [{wp}, {n}]",
                    "sxtb16 {x}, {w}",
                    "smlad {a1}, {x}, {xe}, {a1}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a1}, {w}, {xo}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "sxtb16 {x}, {w}",
                    "smlad {a0}, {x}, {xe}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a0}, {w}, {xo}, {a0}",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {xe}, {x}",
                    "sxtb16 {xo}, {x}, ror #8",
                    "ldr {w}, [{wp}, {n}]",
                    "sxtb16 {x}, {w}",
                    "smlad {a1}, {x}, {xe}, {a1}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a1}, {w}, {xo}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "sxtb16 {x}, {w}",
                    "smlad {a0}, {x}, {xe}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a0}, {w}, {xo}, {a0}",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {xe}, {x}",
                    "sxtb16 {xo}, {x}, ror #8",
                    "ldr {w}, [{wp}, {n}]",
                    "sxtb16 {x}, {w}",
                    "smlad {a1}, {x}, {xe}, {a1}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a1}, {w}, {xo}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "sxtb16 {x}, {w}",
                    "smlad {a0}, {x}, {xe}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a0}, {w}, {xo}, {a0}",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {xe}, {x}",
                    "sxtb16 {xo}, {x}, ror #8",
                    "ldr {w}, [{wp}, {n}]",
                    "sxtb16 {x}, {w}",
                    "smlad {a1}, {x}, {xe}, {a1}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a1}, {w}, {xo}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "sxtb16 {x}, {w}",
                    "smlad {a0}, {x}, {xe}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a0}, {w}, {xo}, {a0}",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    wp = inout(reg) wp,
                    xp = inout(reg) xp,
                    n = in(reg) n,
                    k = inout(reg) blocks16 => _,
                    a0 = inout(reg) a0,
                    a1 = inout(reg) a1,
                    x = out(reg) _,
                    xe = out(reg) _,
                    xo = out(reg) _,
                    w = out(reg) _,
                    options(readonly, nostack),
                );
            }
        }
        if blocks4 > 0 {
            // SAFETY: as above, `4 * blocks4` more bytes of each, still within `n`.
            unsafe {
                asm!(
                    "2:",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {xe}, {x}",
                    "sxtb16 {xo}, {x}, ror #8",
                    "ldr {w}, [{wp}, {n}]",
                    "sxtb16 {x}, {w}",
                    "smlad {a1}, {x}, {xe}, {a1}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a1}, {w}, {xo}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "sxtb16 {x}, {w}",
                    "smlad {a0}, {x}, {xe}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "smlad {a0}, {w}, {xo}, {a0}",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    wp = inout(reg) wp,
                    xp = inout(reg) xp,
                    n = in(reg) n,
                    k = inout(reg) blocks4 => _,
                    a0 = inout(reg) a0,
                    a1 = inout(reg) a1,
                    x = out(reg) _,
                    xe = out(reg) _,
                    xo = out(reg) _,
                    w = out(reg) _,
                    options(readonly, nostack),
                );
            }
        }
        let _ = (wp, xp);
        let done = n - n % 4;
        let xt = x.get(done..n).unwrap_or(&[]);
        let t0 = r0.get(done..).unwrap_or(&[]);
        let t1 = r1.get(done..).unwrap_or(&[]);
        for ((&w0, &w1), &xv) in t0.iter().zip(t1).zip(xt) {
            let xv = i16::from(xv);
            a0 = a0.wrapping_add(i32::from(i16::from(w0.to_i8()) * xv));
            a1 = a1.wrapping_add(i32::from(i16::from(w1.to_i8()) * xv));
        }
        (a0, a1)
    }

    /// [`super::dot_i8`] with SMLAD: 16 terms per loop iteration (4 words of each operand,
    /// 34 instructions), then 4 per iteration, then the last 0..=3 terms in Rust.
    #[inline]
    pub fn dot_i8<W: Int8>(w: &[W], x: &[i8]) -> i32 {
        let n = w.len().min(x.len());
        let mut a0: i32 = 0;
        let mut a1: i32 = 0;
        let mut wp = w.as_ptr().cast::<u8>();
        let mut xp = x.as_ptr().cast::<u8>();
        let blocks16 = n / 16;
        let blocks4 = (n % 16) / 4;
        if blocks16 > 0 {
            // SAFETY: reads `16 * blocks16 <= n` bytes from each of `w` and `x` (an `Int8`
            // is one byte), through the pointers it advances; writes only registers. The
            // word loads may be unaligned, which ARMv7E-M allows for LDR (CCR.UNALIGN_TRP
            // is 0 out of reset and nothing here sets it).
            unsafe {
                asm!(
                    "2:",
                    "ldr {w}, [{wp}], #4",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {t}, {w}",
                    "sxtb16 {u}, {x}",
                    "smlad {a0}, {t}, {u}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "sxtb16 {x}, {x}, ror #8",
                    "smlad {a1}, {w}, {x}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {t}, {w}",
                    "sxtb16 {u}, {x}",
                    "smlad {a0}, {t}, {u}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "sxtb16 {x}, {x}, ror #8",
                    "smlad {a1}, {w}, {x}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {t}, {w}",
                    "sxtb16 {u}, {x}",
                    "smlad {a0}, {t}, {u}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "sxtb16 {x}, {x}, ror #8",
                    "smlad {a1}, {w}, {x}, {a1}",
                    "ldr {w}, [{wp}], #4",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {t}, {w}",
                    "sxtb16 {u}, {x}",
                    "smlad {a0}, {t}, {u}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "sxtb16 {x}, {x}, ror #8",
                    "smlad {a1}, {w}, {x}, {a1}",
                    "subs {n}, {n}, #1",
                    "bne 2b",
                    wp = inout(reg) wp,
                    xp = inout(reg) xp,
                    n = inout(reg) blocks16 => _,
                    a0 = inout(reg) a0,
                    a1 = inout(reg) a1,
                    w = out(reg) _,
                    x = out(reg) _,
                    t = out(reg) _,
                    u = out(reg) _,
                    options(readonly, nostack),
                );
            }
        }
        if blocks4 > 0 {
            // SAFETY: as above, `4 * blocks4` more bytes, still within `n`.
            unsafe {
                asm!(
                    "2:",
                    "ldr {w}, [{wp}], #4",
                    "ldr {x}, [{xp}], #4",
                    "sxtb16 {t}, {w}",
                    "sxtb16 {u}, {x}",
                    "smlad {a0}, {t}, {u}, {a0}",
                    "sxtb16 {w}, {w}, ror #8",
                    "sxtb16 {x}, {x}, ror #8",
                    "smlad {a1}, {w}, {x}, {a1}",
                    "subs {n}, {n}, #1",
                    "bne 2b",
                    wp = inout(reg) wp,
                    xp = inout(reg) xp,
                    n = inout(reg) blocks4 => _,
                    a0 = inout(reg) a0,
                    a1 = inout(reg) a1,
                    w = out(reg) _,
                    x = out(reg) _,
                    t = out(reg) _,
                    u = out(reg) _,
                    options(readonly, nostack),
                );
            }
        }
        let _ = (wp, xp);
        let done = n - n % 4;
        let mut s = a0.wrapping_add(a1);
        let (wt, xt) = (w.get(done..).unwrap_or(&[]), x.get(done..).unwrap_or(&[]));
        for (&a, &b) in wt.iter().zip(xt) {
            s = s.wrapping_add(i32::from(i16::from(a.to_i8()) * i16::from(b)));
        }
        s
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
mod tests {
    use super::*;
    use std::vec::Vec;

    fn le(v: &[i32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    fn i8b(v: &[i8]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn test_dot_i8_small() {
        assert_eq!(dot_i8::<i8>(&[], &[]), 0);
        assert_eq!(dot_i8(&[1i8, -2, 3], &[4i8, 5, -6]), 4 - 10 - 18);
        // Mismatched lengths: the shorter wins.
        assert_eq!(dot_i8(&[1i8, 1, 1], &[2i8]), 2);
        // u8 bytes read as two's complement.
        assert_eq!(dot_i8(&[0xffu8, 0x80], &[3i8, 1]), -3 - 128);
    }

    /// The run-time-selected AVX2 layer kernel equals the portable one on every row, for
    /// widths around its block size and extreme values.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[test]
    fn test_avx2_layer_kernel_equals_portable() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        };
        for n in [1usize, 15, 16, 17, 31, 32, 33, 57, 64, 130, MAX_WIDTH] {
            let out = 9;
            let mut w: Vec<u8> = (0..n * out).map(|_| next()).collect();
            let mut x: Vec<i8> = (0..n).map(|_| next() as i8).collect();
            if n == MAX_WIDTH {
                // Worst case: every product (-128) * (-128).
                w.fill(0x80);
                x.fill(-128);
            }
            let mut acc = [0i32; MAX_WIDTH];
            if !x86::dots(&w, n, &x, &mut acc) {
                return; // No AVX2 on this CPU: the portable kernel is the only one.
            }
            for (o, row) in w.chunks(n).enumerate() {
                assert_eq!(acc[o], dot_i8_portable(row, &x), "n {n} row {o}");
            }
        }
    }

    #[test]
    fn test_dot_i8_blocks_and_extremes() {
        // MAX_WIDTH terms of (-128) * (-128): the worst case of the widest layer.
        let n = MAX_WIDTH as i32;
        let w = [-128i8; MAX_WIDTH];
        assert_eq!(dot_i8(&w, &w), n * 16384);
        let x = [127i8; MAX_WIDTH];
        assert_eq!(dot_i8(&w, &x), -n * 16256);
        // Lengths around the block size agree with a naive sum.
        for n in [1usize, 15, 16, 17, 31, 32, 33, 63, 64, 65, 100] {
            let w: Vec<i8> = (0..n).map(|i| (i as i32 * 37 % 255 - 127) as i8).collect();
            let x: Vec<i8> = (0..n).map(|i| (i as i32 * 91 % 256 - 128) as i8).collect();
            let naive: i32 = w.iter().zip(&x).map(|(&a, &b)| a as i32 * b as i32).sum();
            assert_eq!(dot_i8(&w, &x), naive, "n = {n}");
        }
    }

    #[test]
    fn test_requantize_rounding() {
        let half = 1 << 30; // 0.5 in Q31
                            // shift 0: real multiplier 0.5.
        assert_eq!(requantize(4, half, 0), 2);
        assert_eq!(requantize(5, half, 0), 3); // 2.5 -> 3 (half toward +inf)
        assert_eq!(requantize(-5, half, 0), -2); // -2.5 -> -2
        assert_eq!(requantize(-7, half, 0), -3); // -3.5 -> -3
                                                 // shift 1: 0.25.
        assert_eq!(requantize(7, half, 1), 2); // 1.75
        assert_eq!(requantize(-7, half, 1), -2); // -1.75
        assert_eq!(requantize(6, half, 1), 2); // 1.5 -> 2
        assert_eq!(requantize(-6, half, 1), -1); // -1.5 -> -1
                                                 // shift -1: 1.0; shift -11: 1024.
        assert_eq!(requantize(1000, half, -1), 1000);
        assert_eq!(requantize(-3, half, -11), -3072);
        // Non-power-of-two mantissa: round(0.70710678 * 2^31) = 1518500250.
        assert_eq!(requantize(100, 1_518_500_250, 0), 71); // 70.71
        assert_eq!(requantize(-100, 1_518_500_250, 0), -71);
        assert_eq!(requantize(99, 1_518_500_250, 2), 18); // 17.5009 -> 18
        assert_eq!(requantize(0, i32::MAX, SHIFT_MIN), 0);
    }

    #[test]
    fn test_requantize_extremes() {
        // No overflow at the i32 extremes, for every shift, in or out of range.
        for s in i8::MIN..=i8::MAX {
            for &a in &[i32::MIN, -1, 0, 1, i32::MAX] {
                for &m in &[0, 1, 1 << 30, i32::MAX, i32::MIN] {
                    let _ = requantize(a, m, s);
                    let _ = requantize_i32(a, m, s);
                    let _ = requantize_relu_i8(a, m, s);
                }
            }
        }
        // Out-of-range shifts are clamped to the valid range.
        assert_eq!(
            requantize(1 << 20, 1 << 30, 100),
            requantize(1 << 20, 1 << 30, 31)
        );
        assert_eq!(requantize(3, 1 << 30, -100), requantize(3, 1 << 30, -30));
        // Saturation.
        assert_eq!(requantize_i32(i32::MAX, i32::MAX, SHIFT_MIN), i32::MAX);
        assert_eq!(requantize_i32(i32::MIN, i32::MAX, SHIFT_MIN), i32::MIN);
        // ReLU: [0, 255] offset by the zero point -128.
        assert_eq!(requantize_relu_i8(1000, 1 << 30, -1), 127);
        assert_eq!(requantize_relu_i8(-1000, 1 << 30, -1), -128);
        assert_eq!(requantize_relu_i8(510, 1 << 30, 0), 127); // 255
        assert_eq!(requantize_relu_i8(509, 1 << 30, 0), 127); // 254.5 -> 255
        assert_eq!(requantize_relu_i8(508, 1 << 30, 0), 126); // 254
        assert_eq!(requantize_relu_i8(2, 1 << 30, 0), -127); // 1
        assert_eq!(requantize_relu_i8(1, 1 << 30, 0), -127); // 0.5 -> 1
        assert_eq!(requantize_relu_i8(0, 1 << 30, 0), -128);
        assert_eq!(requantize_relu_i8(-1, 1 << 30, 0), -128); // -0.5 -> 0
    }

    #[test]
    fn test_quantize_input() {
        assert_eq!(quantize_input(1.0, 255.0), 127);
        assert_eq!(quantize_input(0.0, 255.0), -128);
        assert_eq!(quantize_input(0.25, 255.0), -64); // 63.75 -> 64
        assert_eq!(quantize_input(2.0, 255.0), 127); // clamp
        assert_eq!(quantize_input(-1.0, 255.0), -128); // clamp at 0
        assert_eq!(quantize_input(f32::NAN, 255.0), -128);
        assert_eq!(quantize_input(f32::INFINITY, 255.0), 127);
        assert_eq!(quantize_input(f32::NEG_INFINITY, 255.0), -128);
        // Ties to even.
        assert_eq!(quantize_input(0.25, 2.0), -128); // 0.5 -> 0
        assert_eq!(quantize_input(0.75, 2.0), -126); // 1.5 -> 2
        assert_eq!(quantize_input(1.25, 2.0), -126); // 2.5 -> 2
                                                     // Just below a half rounds down (the naive +0.5 trick would give 1 here).
        assert_eq!(quantize_input(0.499_999_97, 1.0), -128);
        // A feature k / d (f32) with d steps comes back as exactly k, for every d <= 255.
        for d in 1..=255u16 {
            for k in 0..=d {
                let x = f32::from(k) / f32::from(d);
                let q = quantize_input(x, f32::from(d));
                assert_eq!(i32::from(q) + 128, i32::from(k), "{k} / {d}");
            }
        }
    }

    /// The 3x4 fixture: W, x, b and the parameters chosen so that the three channels show
    /// a half rounded up, a negative accumulator, and saturation.
    struct Fixture {
        w: Vec<u8>,
        b: Vec<u8>,
        m: Vec<u8>,
        s: Vec<u8>,
    }

    fn fixture() -> Fixture {
        Fixture {
            w: i8b(&[1, -2, 3, 127, -127, 0, 5, -1, 10, 20, 30, 40]),
            b: le(&[3, 100, 1000]),
            m: le(&[1 << 30, 1 << 30, 1 << 30]),
            s: i8b(&[2, -1, -1]),
        }
    }

    const X: [i8; 4] = [10, 20, -5, 2];

    #[test]
    fn test_layer_3x4() {
        let f = fixture();
        let l = LayerI8View::new(4, 3, &f.w, &f.b, &f.m, &f.s).unwrap();
        // dots: 10 - 40 - 15 + 254 = 209; -1270 - 25 - 2 = -1297; 100 + 400 - 150 + 80 = 430
        // acc = dots + b = [212, -1197, 1430]
        assert_eq!(l.accumulator(&X, 0), Some(212));
        assert_eq!(l.accumulator(&X, 1), Some(-1197));
        assert_eq!(l.accumulator(&X, 2), Some(1430));
        assert_eq!(l.accumulator(&X, 3), None);
        // Hidden: 212 * 0.125 = 26.5 -> 27; -1197 -> ReLU 0; 1430 * 1.0 -> saturates 255;
        // offset by the zero point -128.
        let mut h = [0i8; 3];
        l.forward_hidden(&X, &mut h).unwrap();
        assert_eq!(h, [-101, -128, 127]);
        // Output: no clamp beyond i32.
        let mut q = [0i32; 3];
        l.forward_output(&X, &mut q).unwrap();
        assert_eq!(q, [27, -1197, 1430]);
        // Length errors.
        assert_eq!(l.forward_hidden(&X[..3], &mut h), Err(NnError::InputLength));
        assert_eq!(
            l.forward_output(&X, &mut [0i32; 2]),
            Err(NnError::OutputLength)
        );
    }

    #[test]
    fn test_layer_bias_saturates() {
        let w = i8b(&[127; 4]);
        let b = le(&[i32::MAX]);
        let m = le(&[1 << 30]);
        let s = i8b(&[-1]);
        let l = LayerI8View::new(4, 1, &w, &b, &m, &s).unwrap();
        assert_eq!(l.accumulator(&[127; 4], 0), Some(i32::MAX));
        let mut q = [0i32; 1];
        l.forward_output(&[127; 4], &mut q).unwrap();
        assert_eq!(q, [i32::MAX]);
    }

    #[test]
    fn test_layer_new_checks() {
        let f = fixture();
        let new =
            |w: &[u8], b: &[u8], m: &[u8], s: &[u8]| LayerI8View::new(4, 3, w, b, m, s).map(|_| ());
        assert_eq!(new(&f.w, &f.b, &f.m, &f.s), Ok(()));
        assert_eq!(
            new(&f.w[..11], &f.b, &f.m, &f.s),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            new(&f.w, &f.b[..11], &f.m, &f.s),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            new(&f.w, &f.b, &f.m[..8], &f.s),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            new(&f.w, &f.b, &f.m, &f.s[..2]),
            Err(NnError::ShapeMismatch)
        );
        let neg = le(&[1, -1, 1]);
        assert_eq!(new(&f.w, &f.b, &neg, &f.s), Err(NnError::BadQuantParam));
        assert_eq!(
            new(&f.w, &f.b, &f.m, &i8b(&[0, 32, 0])),
            Err(NnError::BadQuantParam)
        );
        assert_eq!(
            new(&f.w, &f.b, &f.m, &i8b(&[-31, 0, 0])),
            Err(NnError::BadQuantParam)
        );
        assert_eq!(new(&f.w, &f.b, &f.m, &i8b(&[-30, 31, 0])), Ok(()));
        assert_eq!(
            LayerI8View::new(MAX_WIDTH + 1, 1, &[], &[], &[], &[]),
            Err(NnError::CapacityExceeded)
        );
    }

    /// 4 -> 3 (the fixture, hidden) -> 2, run end to end from an f32 observation.
    #[test]
    fn test_mlp_tiny() {
        let f = fixture();
        let l1 = LayerI8View::new(4, 3, &f.w, &f.b, &f.m, &f.s).unwrap();
        // Output: W2 = [[1, 1, 1], [2, 0, -1]], b2 = [0, 5], multipliers 1.0 and 0.5.
        let w2 = i8b(&[1, 1, 1, 2, 0, -1]);
        let b2 = le(&[0, 5]);
        let m2 = le(&[1 << 30, 1 << 30]);
        let s2 = i8b(&[-1, 0]);
        let l2 = LayerI8View::new(3, 2, &w2, &b2, &m2, &s2).unwrap();
        // Steps [255, 200, 150, 130]: obs [138/255, 0.74, 0.82, 1] quantises to
        // [138, 148, 123, 130] - 128 = X = [10, 20, -5, 2].
        let steps = [255u8, 200, 150, 130];
        let net = MlpI8View::new(&[l1, l2], &steps, 0.25).unwrap();
        let obs = [138.0 / 255.0, 0.74, 0.82, 1.0];
        let mut x = [0i8; 4];
        net.quantize_obs(&obs, &mut x).unwrap();
        assert_eq!(x, X);
        // h = [-101, -128, 127]; acc2 = [-101 - 128 + 127 = -102, -202 - 127 + 5 = -324];
        // q = [-102 * 1.0, -324 * 0.5] = [-102, -162]
        let mut q = [0i32; 2];
        net.forward(&obs, &mut q).unwrap();
        assert_eq!(q, [-102, -162]);
        let mut qf = [0.0f32; 2];
        net.q_values_f32(&obs, &mut qf).unwrap();
        assert_eq!(qf, [-25.5, -40.5]);
        assert_eq!(net.decide(&obs, |_| true), Ok(Some(0)));
        assert_eq!(net.decide(&obs, |a| a == 1), Ok(Some(1)));
        assert_eq!(net.decide(&obs, |_| false), Ok(None));
        assert_eq!(net.forward(&obs[..3], &mut q), Err(NnError::InputLength));
        assert_eq!(net.forward(&obs, &mut [0; 3]), Err(NnError::OutputLength));
        // Bad quantisation parameters: an output scale, a zero step, a step per feature.
        for s in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(
                MlpI8View::new(&[l1, l2], &steps, s),
                Err(NnError::BadQuantParam)
            );
        }
        assert_eq!(
            MlpI8View::new(&[l1, l2], &[255, 0, 1, 1], 1.0),
            Err(NnError::BadQuantParam)
        );
        assert_eq!(
            MlpI8View::new(&[l1, l2], &steps[..3], 1.0),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            MlpI8View::new(&[l1, l1], &steps, 1.0),
            Err(NnError::ShapeMismatch)
        );
    }
}
