//! The layer kernel on x86-64 CPUs with AVX2, chosen at run time (feature `std`, which the
//! host crates enable; `std` is only needed for the CPU feature detection). The input is
//! widened to i16 once per layer, then every row is a plain Rust dot product that LLVM
//! compiles, inside `#[target_feature(enable = "avx2")]`, to `vpmovsxbw` + `vpmaddwd`
//! (16 multiply-accumulates per instruction pair). Integer sums are exact: the results equal
//! [`dot_i8`]'s bit for bit (tested).

use super::super::{rows, MAX_WIDTH};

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
