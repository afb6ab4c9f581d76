//! The checksum by carry-less multiplication on x86-64 CPUs with PCLMULQDQ, chosen at run time
//! (feature `std`, which the host crates enable, only for the detection): 16 bytes a step
//! for two multiplications, where the tables take 16 lookups. The same value as the tables
//! for every input (tested against the bitwise update).
//!
//! The algebra, in the reflected order of this CRC (the first byte's low bit is the
//! message's highest power of `x`): 16 bytes loaded little-endian are a polynomial of degree
//! below 128 whose bit `k` is the coefficient of `x^(127 - k)`. Carry-less multiplication of
//! a 64-bit half `h` (bit `j` the coefficient of `x^(63 - j)`) by the reflected
//! `x^(m - 1) mod P` gives, in the same order over 128 bits, a polynomial congruent to
//! `h · x^m` modulo `P` (the product of two reflected values comes out one power short,
//! which the `m - 1` makes up), of degree below 80. So
//!
//! - a step folds the running 128 bits `H x^64 + L` forward over the next block `B`:
//!   `H · x^192 + L · x^128 + B`, with the constants of 192 and 128;
//! - at the end the checksum is `F · x^16 mod P` of the last `F = H x^64 + L`: the constant
//!   of 80 folds it to 80 bits, and Barrett's reduction (two more multiplications) to 16.
//!
//! The running checksum enters as the tables' does, XORed into the first two bytes. A
//! message whose length is not a multiple of 16 is padded in front with zeros (which do not
//! change its polynomial): its first block is its first 16 bytes shifted up by the padding.
//! A length of one more than a multiple of 16 would leave the second of those two bytes
//! outside the first block, so its first byte goes through the tables first.

use core::arch::x86_64::{
    __m128i, _mm_clmulepi64_si128, _mm_extract_epi16, _mm_loadu_si128, _mm_set_epi64x,
    _mm_slli_epi64, _mm_slli_si128, _mm_srli_epi64, _mm_srli_si128, _mm_xor_si128,
};

/// The reflected `x^(m - 1) mod P` that multiplies a 64-bit half by `x^m` (module docs),
/// computed at compile time.
const fn fold_constant(m: u32) -> u64 {
    // x^(m-1) mod P in the normal order (P = x^16 + 0x1021), then reflected into 64 bits.
    let mut r: u32 = 1;
    let mut i = 0;
    while i < m - 1 {
        r <<= 1;
        if r & 0x1_0000 != 0 {
            r ^= 0x1_1021;
        }
        i += 1;
    }
    (r as u64).reverse_bits()
}

const K192: u64 = fold_constant(192);
const K128: u64 = fold_constant(128);
const K80: u64 = fold_constant(80);
/// `floor(x^80 / P) - x^64`, reflected into 64 bits (Barrett's constant).
const MU: u64 = {
    // Long division of x^80 by P in the normal order; the quotient has degree 64.
    let mut rem: u128 = 1 << 80;
    let mut q: u128 = 0;
    let mut d = 80;
    while d >= 16 {
        if rem & (1 << d) != 0 {
            rem ^= 0x1_1021 << (d - 16);
            q |= 1 << (d - 16);
        }
        d -= 1;
    }
    (q as u64).reverse_bits()
};
/// `P` reflected into 17 bits.
const P_REFLECTED: u64 = (0x1_1021u64.reverse_bits()) >> 47;

/// The checksum of `data` folded into `crc` when the CPU has PCLMULQDQ and `data` is at
/// least 16 bytes long; `None` otherwise (the tables take it).
#[inline]
pub fn accumulate_slice(crc: u16, data: &[u8]) -> Option<u16> {
    if data.len() < 16 || !std::is_x86_feature_detected!("pclmulqdq") {
        return None;
    }
    // SAFETY: the CPU supports PCLMULQDQ (checked just above); SSE2 is part of x86-64.
    Some(unsafe { fold(crc, data) })
}

/// 16 bytes as a vector.
#[inline(always)]
fn load(block: &[u8; 16]) -> __m128i {
    // SAFETY: `block` is 16 readable bytes; the load is unaligned.
    unsafe { _mm_loadu_si128(block.as_ptr().cast()) }
}

#[target_feature(enable = "pclmulqdq")]
fn fold(crc: u16, data: &[u8]) -> u16 {
    // A length of 16 n + 1: its first byte through the tables (module docs).
    let (crc, data) = match data.split_first() {
        Some((&b, rest)) if data.len() % 16 == 1 => (super::accumulate(crc, b), rest),
        _ => (crc, data),
    };
    let Some((head, _)) = data.split_first_chunk::<16>() else {
        return super::tables(crc, data);
    };
    // Zeros in front up to a multiple of 16 bytes; the first block is the first 16 - pad
    // bytes of the message, the checksum XORed into the first two of them.
    let pad = (16 - data.len() % 16) % 16;
    let first = (u128::from_le_bytes(*head) ^ u128::from(crc)) << (8 * pad as u32);
    let mut acc = _mm_set_epi64x((first >> 64) as i64, first as i64);
    let k = _mm_set_epi64x(K128 as i64, K192 as i64);
    let rest = data.get(16 - pad..).unwrap_or(&[]);
    for block in rest.chunks_exact(16) {
        let Some(block) = block.first_chunk::<16>() else {
            break;
        };
        let h = _mm_clmulepi64_si128::<0x00>(acc, k);
        let l = _mm_clmulepi64_si128::<0x11>(acc, k);
        acc = _mm_xor_si128(_mm_xor_si128(h, l), load(block));
    }
    // F = H x^64 + L: T = H · (x^80 mod P) + L · x^16, congruent to F · x^16 and of
    // degree below 80 (bits 48..127), then T mod P by Barrett's reduction.
    let t = _mm_xor_si128(
        _mm_clmulepi64_si128::<0x00>(acc, _mm_set_epi64x(0, K80 as i64)),
        _mm_slli_si128::<6>(_mm_srli_si128::<8>(acc)),
    );
    // The quotient: q = floor(T / x^16) + floor(floor(T / x^16) · mu' / x^64), where
    // floor(x^80 / P) = x^64 + mu'. floor(T / x^16) is bits 48..111; the product's floor is
    // its low half shifted up by one (the product of reflected values is one power short).
    let u = _mm_srli_si128::<6>(t);
    let s = _mm_clmulepi64_si128::<0x00>(u, _mm_set_epi64x(0, MU as i64));
    let q = _mm_xor_si128(u, _mm_slli_epi64::<1>(s));
    // T mod P = (T mod x^16) + (q · P mod x^16): bits 64..79 of the product, and T's top 16.
    let r = _mm_clmulepi64_si128::<0x00>(q, _mm_set_epi64x(0, P_REFLECTED as i64));
    _mm_extract_epi16::<4>(_mm_xor_si128(r, _mm_srli_epi64::<48>(t))) as u16
}

#[cfg(test)]
mod tests {
    use super::super::accumulate;

    #[test]
    fn constants_are_the_reflected_powers() {
        // Independent values, computed outside by long division: x^191, x^127 and x^79
        // modulo 0x11021, reflected; Barrett's constant; P reflected.
        assert_eq!(super::K192, 0xa95d_0000_0000_0000);
        assert_eq!(super::K128, 0x7eea_0000_0000_0000);
        assert_eq!(super::K80, 0x81bf_0000_0000_0000);
        assert_eq!(super::MU, 0xc2cd_8205_8e2c_0c88);
        assert_eq!(super::P_REFLECTED, 0x1_0811);
    }

    #[test]
    fn folding_equals_the_bitwise_update() {
        if !std::is_x86_feature_detected!("pclmulqdq") {
            // The tables take every input on such a CPU; nothing here to compare.
            assert_eq!(super::accumulate_slice(0, &[0; 32]), None);
            return;
        }
        let mut data = [0u8; 300];
        let mut x = 0x9E37_79B9u32;
        for step in 0..6_000u32 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            data[step as usize % data.len()] = x as u8;
            let n = step as usize % (data.len() + 1);
            let c = (x >> 8) as u16;
            let bitwise = data[..n].iter().fold(c, |c, &b| accumulate(c, b));
            let got = super::accumulate_slice(c, &data[..n]);
            if n < 16 {
                assert_eq!(got, None, "length {n}");
            } else {
                assert_eq!(got, Some(bitwise), "length {n}, crc {c:#06x}");
            }
        }
        // Every length from 16 to 64 from every corner of the checksum.
        for c in [0u16, 0xFFFF, 0x8408, 0x0001, 0x8000] {
            for n in 16..=64 {
                let bitwise = data[..n].iter().fold(c, |c, &b| accumulate(c, b));
                assert_eq!(super::accumulate_slice(c, &data[..n]), Some(bitwise));
            }
        }
    }
}
