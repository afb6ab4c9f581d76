//! Tests of the int8 kernels, requantisation and views.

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
        if !x86::dots_i8(&w, n, &x, &mut acc) {
            // No AVX2 on this CPU: the portable kernel is the only one.
            let var = "POLICY_CORE_AVX2_REQUIRED";
            assert!(
                !std::env::var(var).is_ok_and(|v| v == "1"),
                "test_avx2_layer_kernel_equals_portable: {var}=1 but the CPU has no AVX2"
            );
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr().lock(),
                "SKIPPED: test_avx2_layer_kernel_equals_portable because the CPU has no AVX2; set {var}=1 to require it"
            );
            return;
        }
        for (o, row) in w.chunks(n).enumerate() {
            assert_eq!(acc[o], portable::dot_i8(row, &x), "n {n} row {o}");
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

// ---- The 16x8 scheme ----

#[test]
fn test_dot_i16_extremes_and_lengths() {
    assert_eq!(dot_i16::<i8>(&[], &[]), 0);
    assert_eq!(
        dot_i16(&[1i8, -2, 3], &[4i16, 5, 32767]),
        4 - 10 + 3 * 32767
    );
    assert_eq!(dot_i16(&[0xffu8, 0x80], &[3i16, 1]), -3 - 128);
    // The worst case of the widest 16x8 layer is exact in i32: 512 * (-128) * 32767.
    let w = [-128i8; MAX_IN_16X8];
    let x = [ACT16_MAX as i16; MAX_IN_16X8];
    assert_eq!(
        i64::from(dot_i16(&w, &x)),
        -(MAX_IN_16X8 as i64) * 128 * i64::from(ACT16_MAX)
    );
    for n in [1usize, 3, 4, 5, 15, 16, 17, 31, 33, 64, 65, 130] {
        let w: Vec<i8> = (0..n).map(|i| (i as i32 * 37 % 255 - 127) as i8).collect();
        let x: Vec<i16> = (0..n).map(|i| (i as i32 * 9173 % 32768) as i16).collect();
        let naive: i64 = w
            .iter()
            .zip(&x)
            .map(|(&a, &b)| i64::from(a) * i64::from(b))
            .sum();
        assert_eq!(i64::from(dot_i16(&w, &x)), naive, "n = {n}");
        assert_eq!(portable::dot_i16(&w, &x), dot_i16(&w, &x), "n = {n}");
    }
}

/// The AVX2 16x8 layer kernel equals the portable one (skipped, said so, without AVX2).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[test]
fn test_avx2_16x8_kernel_equals_portable() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for n in [1usize, 15, 16, 17, 31, 32, 33, 57, 64, 130, MAX_IN_16X8] {
        let out = 7;
        let mut w: Vec<u8> = (0..n * out).map(|_| (next() >> 24) as u8).collect();
        let mut x: Vec<i16> = (0..n).map(|_| ((next() >> 20) & 0x7fff) as i16).collect();
        if n == MAX_IN_16X8 {
            w.fill(0x80);
            x.fill(ACT16_MAX as i16);
        }
        let mut acc = [0i32; MAX_WIDTH];
        if !x86::dots_i16(&w, n, &x, &mut acc) {
            let var = "POLICY_CORE_AVX2_REQUIRED";
            assert!(
                !std::env::var(var).is_ok_and(|v| v == "1"),
                "test_avx2_16x8_kernel_equals_portable: {var}=1 but the CPU has no AVX2"
            );
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr().lock(),
                "SKIPPED: test_avx2_16x8_kernel_equals_portable because the CPU has no AVX2; set {var}=1 to require it"
            );
            return;
        }
        for (o, row) in w.chunks(n).enumerate() {
            assert_eq!(acc[o], portable::dot_i16(row, &x), "n {n} row {o}");
        }
    }
}

#[test]
fn test_quantize_input_i16() {
    assert_eq!(quantize_input_i16(0.0, 255.0), 0);
    assert_eq!(quantize_input_i16(1.0, 255.0), 255 * 128);
    assert_eq!(quantize_input_i16(2.0, 255.0), ACT16_MAX as i16); // clamp
    assert_eq!(quantize_input_i16(-1.0, 255.0), 0);
    assert_eq!(quantize_input_i16(f32::NAN, 255.0), 0);
    assert_eq!(quantize_input_i16(f32::INFINITY, 1.0), ACT16_MAX as i16);
    // 128 codes per step: finer than int8 between the steps.
    assert_eq!(quantize_input_i16(0.5 / 255.0, 255.0), 64);
    // A feature k / d comes back as exactly 128 k, for every d <= 255.
    for d in 1..=255u16 {
        for k in 0..=d {
            let x = f32::from(k) / f32::from(d);
            let q = quantize_input_i16(x, f32::from(d));
            assert_eq!(i32::from(q), 128 * i32::from(k), "{k} / {d}");
        }
    }
    // The generic form is each scheme's own.
    for x in [0.0f32, 0.1, 0.37, 0.5, 0.999, 1.0, 3.0, f32::NAN] {
        assert_eq!(
            quantize_input_code::<i8>(x, 200.0),
            quantize_input(x, 200.0)
        );
        assert_eq!(
            quantize_input_code::<i16>(x, 200.0),
            quantize_input_i16(x, 200.0)
        );
    }
}

#[test]
fn test_requantize_relu_16x8() {
    assert_eq!(requantize_relu::<i16>(0, 1 << 30, 0), 0);
    assert_eq!(requantize_relu::<i16>(-5, 1 << 30, 0), 0);
    assert_eq!(requantize_relu::<i16>(3, 1 << 30, 0), 2); // 1.5 -> 2
    assert_eq!(requantize_relu::<i16>(65_534, 1 << 30, 0), ACT16_MAX as i16);
    assert_eq!(
        requantize_relu::<i16>(1 << 20, 1 << 30, 0),
        ACT16_MAX as i16
    ); // clamp
    assert_eq!(requantize_relu::<i16>(1000, 1 << 30, 2), 125); // 1000 / 8
}

/// The int8 fixture run as 16x8: the same weights on codes 128 times finer give the same
/// accumulators times 128 (inputs without the zero point), and the layer refuses widths
/// above [`MAX_IN_16X8`].
#[test]
fn test_layer_16x8() {
    let f = fixture();
    let l = LayerI16View::new(4, 3, &f.w, &f.b, &f.m, &f.s).unwrap();
    let x: [i16; 4] = [100, 2000, 0, 32767];
    // Rows [1, -2, 3, 127], [-127, 0, 5, -1], [10, 20, 30, 40]; dots: 100 - 4000 + 0 +
    // 127 * 32767 = 4157509; -12700 + 0 + 0 - 32767 = -45467; 1000 + 40000 + 0 + 40 * 32767
    // = 1351680; plus b = [3, 100, 1000].
    assert_eq!(l.accumulator(&x, 0), Some(4_157_512));
    assert_eq!(l.accumulator(&x, 1), Some(-45_367));
    assert_eq!(l.accumulator(&x, 2), Some(1_352_680));
    let mut h = [0i16; 3];
    l.forward_hidden(&x, &mut h).unwrap();
    // 4157512 / 8 = 519689 -> clamp 32767; ReLU 0; 1352680 -> clamp.
    assert_eq!(h, [32767, 0, 32767]);
    let mut q = [0i32; 3];
    l.forward_output(&x, &mut q).unwrap();
    assert_eq!(q, [519_689, -45_367, 1_352_680]);
    let wide = vec![0u8; MAX_IN_16X8 + 1];
    let one = le(&[0]);
    let m1 = le(&[1 << 30]);
    if MAX_IN_16X8 < MAX_WIDTH {
        assert_eq!(
            LayerI16View::new(MAX_IN_16X8 + 1, 1, &wide, &one, &m1, &[0]),
            Err(NnError::CapacityExceeded)
        );
    }
    assert!(LayerI16View::new(MAX_IN_16X8, 1, &wide[1..], &one, &m1, &[0]).is_ok());
}

/// A 16x8 network end to end: observation codes 128 per step, hidden ReLU clamp, i32 out.
#[test]
fn test_mlp_16x8_tiny() {
    // 2 -> 2 -> 1: W1 = [[1, 0], [0, -1]], W2 = [[1, 2]], unit multipliers.
    let w1 = i8b(&[1, 0, 0, -1]);
    let b1 = le(&[0, 1000]);
    let m = le(&[1 << 30, 1 << 30]);
    let s = i8b(&[-1, -1]);
    let l1 = LayerI16View::new(2, 2, &w1, &b1, &m, &s).unwrap();
    let w2 = i8b(&[1, 2]);
    let (b2, m2, s2) = (le(&[7]), le(&[1 << 30]), i8b(&[-1]));
    let l2 = LayerI16View::new(2, 1, &w2, &b2, &m2, &s2).unwrap();
    let steps = [4u8, 2];
    let net = MlpI16x8View::new(&[l1, l2], &steps, 0.5).unwrap();
    // obs [0.75, 0.5] -> codes [3 * 128, 1 * 128] = [384, 128].
    let mut x = [0i16; 2];
    net.quantize_obs(&[0.75, 0.5], &mut x).unwrap();
    assert_eq!(x, [384, 128]);
    // h = [384, 1000 - 128 = 872]; q = 384 + 1744 + 7 = 2135.
    let mut q = [0i32; 1];
    net.forward(&[0.75, 0.5], &mut q).unwrap();
    assert_eq!(q, [2135]);
    let mut qf = [0.0f32; 1];
    net.q_values_f32(&[0.75, 0.5], &mut qf).unwrap();
    assert_eq!(qf, [1067.5]);
    let n: crate::nn::Network = net.into();
    assert_eq!(n.scheme(), "16x8");
    assert_eq!(n.decide(&[0.75, 0.5], |_| true), Ok(Some(0)));
}

/// The integer rounding of the input codes equals the f32 clamp-and-round it replaced, for
/// both schemes' `max`: every bit pattern at a stride of 127 (all signs, exponents, NaNs,
/// infinities), every pattern in the range that rounds to the codes of int8 and near the
/// ties and bounds of both.
#[test]
fn test_round_clamp_bits_equals_float() {
    let maxes = [255.0f32, ACT16_MAX as f32, 1.0, 0.0];
    let check = |v: f32| {
        for &max in &maxes {
            assert_eq!(
                round_clamp_bits(v, max),
                round_clamp_float(v, max),
                "v = {v:e} ({:#010x}), max = {max}",
                v.to_bits()
            );
        }
    };
    let mut b: u32 = 0;
    while let Some(next) = b.checked_add(127) {
        check(f32::from_bits(b));
        b = next;
    }
    // Every pattern from 0 up to 256.0 (the int8 codes), at a stride of 13.
    for b in (0..=256.0f32.to_bits()).step_by(13) {
        check(f32::from_bits(b));
    }
    for k in 0..=40_000u32 {
        let c = k as f32;
        for v in [c, c + 0.5, c - 0.5, c + 0.25, c - 0.25] {
            check(v);
            check(f32::from_bits(v.to_bits().wrapping_add(1)));
            check(f32::from_bits(v.to_bits().wrapping_sub(1)));
        }
    }
    for v in [
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        -0.0,
        0.0,
        f32::MIN_POSITIVE,
        f32::MAX,
        f32::MIN,
        0.5,
        1.5,
        2.5,
        254.5,
        255.5,
        32766.5,
        32767.5,
    ] {
        check(v);
    }
}

/// The small cores' high word of a product equals the i64 product's, at the extremes and
/// for random operands.
#[test]
fn test_mul_hi_i32_equals_i64() {
    let hi = |a: i32, b: i32| ((i64::from(a) * i64::from(b)) >> 32) as i32;
    let edges = [
        0,
        1,
        -1,
        2,
        -2,
        0xFFFF,
        0x1_0000,
        -0x1_0000,
        0x7FFF_FFFF,
        i32::MIN,
        i32::MIN + 1,
        0x4000_0000,
        -0x4000_0000,
        0x1234_5678,
        -0x1234_5678,
    ];
    for &a in &edges {
        for &b in &edges {
            assert_eq!(mul_hi_i32(a, b), hi(a, b), "{a} * {b}");
        }
    }
    let mut rng = crate::rng::Pcg32::new(19);
    for _ in 0..200_000 {
        let (a, b) = (rng.next_u32() as i32, rng.next_u32() as i32);
        assert_eq!(mul_hi_i32(a, b), hi(a, b), "{a} * {b}");
    }
}

/// The small cores' Rust kernel bodies (16x8, and the odd last row) equal the portable ones
/// for every length around the four-column blocks.
#[test]
fn test_small_core_rust_kernels_equal_portable() {
    let mut rng = crate::rng::Pcg32::new(29);
    for n in 0..40usize {
        let pair: Vec<u8> = (0..2 * n).map(|_| rng.next_u32() as u8).collect();
        let x8: Vec<i8> = (0..n).map(|_| rng.next_u32() as i8).collect();
        let x16: Vec<i16> = (0..n).map(|_| (rng.next_u32() % 32768) as i16).collect();
        let (r0, r1) = pair.split_at(n);
        assert_eq!(small::dot(r0, &x8), portable::dot_i8(r0, &x8), "n = {n}");
        assert_eq!(small::dot(r0, &x16), portable::dot_i16(r0, &x16), "n = {n}");
        assert_eq!(
            small::dot2(&pair, n, &x16),
            (portable::dot_i16(r0, &x16), portable::dot_i16(r1, &x16)),
            "n = {n}"
        );
        assert_eq!(
            small::dot2(&pair, n, &x8),
            (portable::dot_i8(r0, &x8), portable::dot_i8(r1, &x8)),
            "n = {n}"
        );
    }
}
