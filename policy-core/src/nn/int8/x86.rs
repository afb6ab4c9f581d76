//! The layer kernels on x86-64 CPUs with AVX2, chosen at run time (feature `std`, which the
//! host crates enable; `std` is only needed for the CPU feature detection). An int8 input is
//! widened to i16 once per layer (a 16x8 input already is), then every row is a plain Rust
//! dot product that LLVM
//! compiles, inside `#[target_feature(enable = "avx2")]`, to `vpmovsxbw` + `vpmaddwd`
//! (16 multiply-accumulates per instruction pair). Integer sums are exact: the results equal
//! the portable kernels' bit for bit (tested).

use super::super::{rows, MAX_WIDTH};

/// `acc[o] = dot(w[o], x)` for the rows of `w` (`n` long) and int8 `x` when the CPU has
/// AVX2; false (nothing written) when it does not.
#[inline]
pub fn dots_i8(w: &[u8], n: usize, x: &[i8], acc: &mut [i32; MAX_WIDTH]) -> bool {
    if !std::is_x86_feature_detected!("avx2") {
        return false;
    }
    // SAFETY: the CPU supports AVX2 (checked just above); the function is otherwise safe
    // Rust (every access bounds-checked or through iterators).
    unsafe { dots_i8_avx2(w, n, x, acc) };
    true
}

/// [`dots_i8`] for 16-bit (16x8) activations.
#[inline]
pub fn dots_i16(w: &[u8], n: usize, x: &[i16], acc: &mut [i32; MAX_WIDTH]) -> bool {
    if !std::is_x86_feature_detected!("avx2") {
        return false;
    }
    // SAFETY: as in `dots_i8`.
    unsafe { dots_i16_avx2(w, n, x, acc) };
    true
}

#[target_feature(enable = "avx2")]
fn dots_i8_avx2(w: &[u8], n: usize, x: &[i8], acc: &mut [i32; MAX_WIDTH]) {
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

#[target_feature(enable = "avx2")]
fn dots_i16_avx2(w: &[u8], n: usize, x: &[i16], acc: &mut [i32; MAX_WIDTH]) {
    let n = n.min(x.len()).min(MAX_WIDTH);
    let xs = &x[..n];
    for (a, row) in acc.iter_mut().zip(rows(w, n)) {
        *a = dot(row, xs);
    }
}

/// One sum over the whole row (vector accumulators, one horizontal add at the end), wrapping
/// like the portable kernels; exact: int8 inputs give `|w x| <= 2^14` over at most
/// `MAX_WIDTH <= 4096` terms, 16x8 inputs `|w x| <= 128 * 32767` over at most 512.
#[inline(always)]
fn dot(row: &[u8], xs: &[i16]) -> i32 {
    row.iter()
        .zip(xs)
        .map(|(&a, &b)| i32::from(i8::from_ne_bytes([a])) * i32::from(b))
        .fold(0i32, i32::wrapping_add)
}
