//! Tests of the quantiser: scales, multipliers, GPTQ rounding, blob round trips and agreement with the float network.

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
        scheme: Scheme::Int8,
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

    // The same net in 16x8: the same weight codes, inputs coded 128 per unit with no zero
    // point, so the biases carry no zero-point term: b_q = round(0.5 / (1/127 * 1/128)) =
    // 8128 and 0. obs [1, 0] = codes [128, 0]: acc_0 = 8128 + 127 * 128 = 24384, i.e.
    // 24384 / 16256 = 1.5 exactly.
    let cfg16 = QuantConfig {
        scheme: Scheme::Int16x8,
        ..cfg
    };
    let q = quantise(&fp, &layers, &calib, &[1, 1], &cfg16).unwrap();
    let blob = Blob::parse(&q.blob).unwrap();
    let Network::Int16x8(net) = blob.network() else {
        panic!("kind")
    };
    let l0 = net.layers()[0];
    assert_eq!(l0.weights(), &[127, (-64i8) as u8, 64, 127]);
    assert_eq!(&l0.bias()[..4], &8128i32.to_le_bytes());
    assert_eq!(&l0.bias()[4..], &0i32.to_le_bytes());
    assert_eq!(l0.accumulator(&[128, 0], 0), Some(24384));
    // The hidden scale is 1.5 / 32767: channel 0 of [1, 0] is 1.5, code 32767.
    let mut h = [0i16; 2];
    l0.forward_hidden(&[128, 0], &mut h).unwrap();
    assert_eq!(h[0], 32767);
    // One scale per layer (alpha 0): [1, 1] gives h = [1, 0.75] unclipped.
    for (x, want) in [([1.0, 0.0], 1.75), ([0.0, 1.0], 0.5), ([1.0, 1.0], 1.75)] {
        net.q_values_f32(&x, &mut qf).unwrap();
        assert!((qf[0] - want).abs() < 0.002, "{x:?}: {}", qf[0]);
    }
}

/// Error-feedback rounding gives smaller Q errors than rounding to nearest on held-out
/// observations (random paper-size net; both errors in the test output).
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
    assert!(
        feedback < nearest,
        "error feedback {feedback:e} vs nearest {nearest:e}"
    );
}

/// int8 vs f32 argmax agreement on the paper-size network: He-uniform random weights
/// (seed 42), 1000 calibration and 5000 test observations uniform in [0, 1], each action
/// legal with probability 1/2 (and, separately, all legal). Checked as properties, no tuned
/// bound: int8 never picks an illegal action; every disagreement is a near tie within the two
/// Q errors (a theorem, see `disagreements_are_within_the_q_error`); the defaults agree at
/// least as often as the plain quantiser (rounding to nearest, one activation scale per
/// layer); the blob's size is the layout's. The figures are printed.
#[test]
fn test_agreement_paper_net() {
    let net = random_mlp(&PAPER_DIMS, 42);
    let calib = observations(1000, 57, 7);
    let int8 = QuantConfig {
        scheme: Scheme::Int8,
        ..QuantConfig::default()
    };
    let q = quantise(&FP, &net, &calib, &[], &int8).unwrap();
    let q16 = quantise(&FP, &net, &calib, &[], &QuantConfig::default()).unwrap();
    let f = write_f32_blob(&FP, &net).unwrap();
    let fb = Blob::parse(&f).unwrap();
    let ib = Blob::parse(&q.blob).unwrap();
    let ib16 = Blob::parse(&q16.blob).unwrap();
    let obs = observations(5000, 57, 11);
    let mut rng = SplitMix64::new(13);
    let masks: Vec<Vec<bool>> = (0..obs.len())
        .map(|_| (0..130).map(|_| rng.next_u64() & 1 == 0).collect())
        .collect();
    let all: Vec<Vec<bool>> = vec![vec![true; 130]; obs.len()];
    let plain_cfg = QuantConfig {
        error_feedback: false,
        act_channel_alpha: 0.0,
        ..int8
    };
    let plain = quantise(&FP, &net, &calib, &[], &plain_cfg).unwrap();
    let pb = Blob::parse(&plain.blob).unwrap();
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
        let n = disagreements_are_within_the_q_error(fb.network(), ib.network(), &obs, m);
        assert_eq!(n, a.compared - a.agreed, "{name}: argmax_agreement's count");
        let p = argmax_agreement(fb.network(), pb.network(), &obs, m, 0.01).unwrap();
        println!("{name}: plain quantiser exact {:.4}", p.fraction());
        assert!(a.agreed >= p.agreed, "{name}: default {a:?} vs plain {p:?}");
        // 16x8: activations 128 times finer, the same weights' rounding. Its disagreements
        // are near ties too, and it agrees at least as often as int8.
        let a16 = argmax_agreement(fb.network(), ib16.network(), &obs, m, 0.01).unwrap();
        println!(
            "{name}: 16x8 exact {:.4}, regret max {:.4}",
            a16.fraction(),
            a16.max_rel_regret
        );
        let n16 = disagreements_are_within_the_q_error(fb.network(), ib16.network(), &obs, m);
        assert_eq!(n16, a16.compared - a16.agreed, "{name}: 16x8 count");
        assert!(a16.agreed >= a.agreed, "{name}: 16x8 {a16:?} vs int8 {a:?}");
    }
    println!(
        "blob {} B for {} parameters: {:.4} B/param",
        q.report.blob_len,
        q.report.n_params,
        q.report.bytes_per_param()
    );
    assert_eq!(q.report.n_params, 111_234);
    // Exact size window from the layout (policy-core/src/blob/mod.rs): per layer out*in
    // weight bytes + out*(4 bias + 4 multiplier + 1 shift), one input step per feature;
    // framing = magic+version 6 + CRC 4, postcard header <= 26 (fingerprint varints <= 17,
    // kind 1, layer count 1, output scale 4, steps length <= 3), per layer <= 18 (two u16
    // varints, four slice lengths < 2^21).
    let data: usize = PAPER_DIMS
        .windows(2)
        .map(|d| d[0] * d[1] + 9 * d[1])
        .sum::<usize>()
        + PAPER_DIMS[0];
    let layers = PAPER_DIMS.len() - 1;
    assert_eq!(q.report.blob_len, q.blob.len());
    assert!(
        (data + 10..=data + 10 + 26 + 18 * layers).contains(&q.blob.len()),
        "{} bytes for {data} data bytes",
        q.blob.len()
    );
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

/// Checks every observation: both networks see the same legal set, int8's choice is legal, and
/// where they disagree the f32 regret of int8's choice is within the two Q errors (int8
/// maximises its own Q: `q_i[c] >= q_i[r]`, so `q_f[r] - q_f[c] <= |q_f[r] - q_i[r]| +
/// |q_i[c] - q_f[c]|`). Returns the number of disagreements.
fn disagreements_are_within_the_q_error(
    fb: &Network<'_>,
    ib: &Network<'_>,
    obs: &[Vec<f32>],
    masks: &[Vec<bool>],
) -> usize {
    let n = fb.output_dim();
    let (mut qf, mut qi) = (vec![0.0f32; n], vec![0.0f32; n]);
    let mut disagreements = 0;
    for (o, m) in obs.iter().zip(masks) {
        let legal = |a: usize| m.get(a).copied().unwrap_or(false);
        let (r, c) = (fb.decide(o, legal).unwrap(), ib.decide(o, legal).unwrap());
        assert_eq!(r.is_some(), m.iter().any(|&l| l));
        assert_eq!(c.is_some(), r.is_some());
        let (Some(r), Some(c)) = (r, c) else { continue };
        assert!(m[c], "int8 picked illegal action {c}");
        if r == c {
            continue;
        }
        disagreements += 1;
        fb.q_values(o, &mut qf).unwrap();
        ib.q_values(o, &mut qi).unwrap();
        let at = |v: &[f32], a: usize| f64::from(v[a]);
        assert!(
            at(&qi, c) >= at(&qi, r),
            "int8 did not pick its own maximum"
        );
        let regret = at(&qf, r) - at(&qf, c);
        let error = (at(&qf, r) - at(&qi, r)).abs() + (at(&qi, c) - at(&qf, c)).abs();
        // f32 values, differences in f64: exact up to one f64 rounding.
        assert!(
            regret <= error * (1.0 + 1e-12),
            "regret {regret} above the Q error {error}"
        );
    }
    disagreements
}
