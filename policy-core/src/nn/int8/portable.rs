//! The portable dot products: int8 x int8 in blocks of 32 products summed in i32 (x86-64
//! vectorises it with widening multiply-adds), and int8 x i16 (16x8); any target compiles
//! them.

use super::Int8;

/// The portable body of [`super::dot_i8`].
#[inline]
#[cfg_attr(policy_core_mcu, allow(dead_code))]
pub(super) fn dot_i8<W: Int8>(w: &[W], x: &[i8]) -> i32 {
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

/// The portable body of [`super::dot_i16`]: each product of an int8 weight and a 16-bit
/// activation fits 23 bits, summed in i32 (wrapping, exact for valid 16x8 layers).
#[inline]
#[cfg_attr(policy_core_mcu, allow(dead_code))]
pub(super) fn dot_i16<W: Int8>(w: &[W], x: &[i16]) -> i32 {
    w.iter().zip(x).fold(0i32, |acc, (&a, &b)| {
        acc.wrapping_add(i32::from(a.to_i8()) * i32::from(b))
    })
}
