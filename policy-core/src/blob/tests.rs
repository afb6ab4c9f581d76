//! Tests of the model-blob format: round trips, every refusal by name, CRC and fingerprint checks.

use super::*;
use crate::nn::MAX_WIDTH;
use std::vec;
use std::vec::Vec;

const FP: Fingerprint = Fingerprint {
    grid_n: 11,
    devices: 100,
    uavs: 2,
    clusters: 25,
    obs_dim: 4,
    n_actions: 2,
    preset_hash: 0xDEAD_BEEF,
};

/// Input steps of the small int8 network (the nn::int8 tiny-network test's).
const STEPS: [u8; 4] = [255, 200, 150, 130];
/// An observation that quantises to that test's X = [10, 20, -5, 2].
const OBS: [f32; 4] = [138.0 / 255.0, 0.74, 0.82, 1.0];

fn le_i32(v: &[i32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn le_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn i8b(v: &[i8]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn emit(repr: &BlobRepr) -> Vec<u8> {
    let n = repr.buffer_len().unwrap();
    let mut buf = vec![0u8; n];
    assert_eq!(repr.emit(&mut buf), Ok(n));
    buf
}

/// Owned bytes of a 4 -> 3 -> 2 int8 network (the nn::int8 fixture plus an output layer).
struct I8Net {
    w1: Vec<u8>,
    b1: Vec<u8>,
    m1: Vec<u8>,
    s1: Vec<u8>,
    w2: Vec<u8>,
    b2: Vec<u8>,
    m2: Vec<u8>,
    s2: Vec<u8>,
}

fn i8_net() -> I8Net {
    I8Net {
        w1: i8b(&[1, -2, 3, 127, -127, 0, 5, -1, 10, 20, 30, 40]),
        b1: le_i32(&[3, 100, 1000]),
        m1: le_i32(&[1 << 30; 3]),
        s1: i8b(&[2, -1, -1]),
        w2: i8b(&[1, 1, 1, 2, 0, -1]),
        b2: le_i32(&[0, 5]),
        m2: le_i32(&[1 << 30; 2]),
        s2: i8b(&[-1, 0]),
    }
}

fn i8_records(n: &I8Net) -> [LayerRecord<'_>; 2] {
    [
        LayerRecord {
            in_dim: 4,
            out_dim: 3,
            weights: &n.w1,
            bias: &n.b1,
            multiplier: &n.m1,
            shift: &n.s1,
        },
        LayerRecord {
            in_dim: 3,
            out_dim: 2,
            weights: &n.w2,
            bias: &n.b2,
            multiplier: &n.m2,
            shift: &n.s2,
        },
    ]
}

fn i8_repr<'r, 'a>(layers: &'r [LayerRecord<'a>]) -> BlobRepr<'r, 'a> {
    BlobRepr {
        fingerprint: FP,
        kind: ModelKind::Int8,
        output_scale: 0.25,
        input_steps: &STEPS,
        layers,
    }
}

fn small_i8_blob() -> Vec<u8> {
    let n = i8_net();
    emit(&i8_repr(&i8_records(&n)))
}

fn small_f32_blob() -> Vec<u8> {
    let w1 = le_f32(&[1.0, 2.0, -1.0, 0.5, 0.0, -3.0, 0.5, 0.5]);
    let b1 = le_f32(&[0.5, 0.0]);
    let w2 = le_f32(&[1.0, -1.0, 0.25, 1.0]);
    let b2 = le_f32(&[0.0, -1.0]);
    let layers = [
        LayerRecord {
            in_dim: 4,
            out_dim: 2,
            weights: &w1,
            bias: &b1,
            multiplier: &[],
            shift: &[],
        },
        LayerRecord {
            in_dim: 2,
            out_dim: 2,
            weights: &w2,
            bias: &b2,
            multiplier: &[],
            shift: &[],
        },
    ];
    emit(&BlobRepr {
        fingerprint: FP,
        kind: ModelKind::F32,
        output_scale: 1.0,
        input_steps: &[],
        layers: &layers,
    })
}

/// The first bytes of the small int8 blob, decoded by hand.
#[test]
fn test_emit_layout() {
    let b = small_i8_blob();
    assert_eq!(&b[..4], b"UAVQ");
    assert_eq!(&b[4..6], &[3, 0]);
    // Fingerprint: grid_n 11, devices 100, uavs 2, clusters 25, obs 4, actions 2,
    // preset_hash 0xDEADBEEF as a 5-byte varint; kind Int8 = variant 1; n_layers 2;
    // output_scale 0.25 as f32 LE; input_steps: length 4, then the bytes.
    let mut expect = vec![11, 100, 2, 25, 4, 2, 0xEF, 0xFD, 0xB6, 0xF5, 0x0D, 1, 2];
    expect.extend(0.25f32.to_le_bytes());
    expect.push(4);
    expect.extend(STEPS);
    // Layer 0: in 4, out 3, weights (12 bytes), bias (12), multiplier (12), shift (3).
    expect.extend([4, 3, 12]);
    assert_eq!(&b[6..6 + expect.len()], &expect[..]);
    let n = b.len();
    let crc = crc32(&b[..n - 4]);
    assert_eq!(&b[n - 4..], &crc.to_le_bytes());
}

#[test]
fn test_round_trip_i8() {
    let bytes = small_i8_blob();
    let blob = Blob::parse(&bytes).unwrap();
    assert_eq!(blob.kind(), ModelKind::Int8);
    assert_eq!(blob.fingerprint(), &FP);
    assert_eq!(blob.byte_len(), bytes.len());
    assert_eq!(blob.header().n_layers, 2);
    let net = blob.network();
    assert_eq!((net.input_dim(), net.output_dim()), (4, 2));
    // Same numbers as the nn::int8 tiny-network test: q = [-102, -162] * 0.25.
    let obs = OBS;
    let mut q = [0.0; 2];
    net.q_values(&obs, &mut q).unwrap();
    assert_eq!(q, [-25.5, -40.5]);
    assert_eq!(net.decide(&obs, |_| true), Ok(Some(0)));
    assert_eq!(net.decide(&obs, |a| a == 1), Ok(Some(1)));
    // Zero copy: the weights are the input's bytes.
    let Network::Int8(mlp) = net else {
        panic!("kind")
    };
    let w = mlp.layers()[0].weights();
    let range = bytes.as_ptr_range();
    assert!(range.contains(&w.as_ptr()));
    // Emitting the parsed layers again gives the same bytes.
    let n = i8_net();
    assert_eq!(emit(&i8_repr(&i8_records(&n))), bytes);
}

/// The same records as a 16x8 blob: kind variant 2, the 16x8 network (the tiny int8 net's
/// weights, now read against 16-bit codes), zero copy, and emitted back byte for byte.
#[test]
fn test_round_trip_16x8() {
    let n = i8_net();
    let records = i8_records(&n);
    let repr = BlobRepr {
        kind: ModelKind::Int16x8,
        ..i8_repr(&records)
    };
    let bytes = emit(&repr);
    let blob = Blob::parse(&bytes).unwrap();
    assert_eq!(blob.kind(), ModelKind::Int16x8);
    assert_eq!(blob.kind().name(), "16x8");
    let Network::Int16x8(mlp) = blob.network() else {
        panic!("kind")
    };
    assert_eq!(blob.network().scheme(), "16x8");
    assert!(bytes
        .as_ptr_range()
        .contains(&mlp.layers()[0].weights().as_ptr()));
    // The observation is coded 128 per step, with no zero point.
    let mut x = [0i16; 4];
    mlp.quantize_obs(&OBS, &mut x).unwrap();
    for ((&c, &o), &k) in x.iter().zip(&OBS).zip(&STEPS) {
        assert_eq!(c, crate::nn::quantize_input_i16(o, f32::from(k)));
    }
    assert!(blob.network().decide(&OBS, |_| true).unwrap().is_some());
    // The kind byte is the only difference from the int8 blob before the layers.
    let i8b = small_i8_blob();
    assert_eq!(bytes.len(), i8b.len());
    let differ: Vec<usize> = (0..bytes.len() - 4)
        .filter(|&i| bytes[i] != i8b[i])
        .collect();
    assert_eq!(differ, [6 + 11]);
}

#[test]
fn test_round_trip_f32() {
    let bytes = small_f32_blob();
    let blob = Blob::parse(&bytes).unwrap();
    assert_eq!(blob.kind(), ModelKind::F32);
    let net = blob.network();
    // obs = [1, 0.5, 0.5, 0.5]: h0 = 1 + 1 - 0.5 + 0.25 + 0.5 = 2.25,
    // h1 = 0 - 1.5 + 0.25 + 0.25 + 0 = -1 -> 0; q = [2.25, 0.5625 - 1].
    let mut q = [0.0; 2];
    net.q_values(&[1.0, 0.5, 0.5, 0.5], &mut q).unwrap();
    assert_eq!(q, [2.25, -0.4375]);
    assert_eq!(net.decide(&[1.0, 0.5, 0.5, 0.5], |_| true), Ok(Some(0)));
}

#[test]
fn test_header_errors() {
    let good = small_i8_blob();
    assert_eq!(Blob::parse(&[]), Err(BlobError::Truncated));
    assert_eq!(Blob::parse(b"UAV"), Err(BlobError::Truncated));
    assert_eq!(Blob::parse(b"UAVX\x03\x00"), Err(BlobError::BadMagic));
    assert_eq!(Blob::parse(b"UAVQ\x03"), Err(BlobError::Truncated));
    // A newer version is named when its CRC verifies; when it does not (a flipped version
    // byte), the blob is damaged, not newer.
    let mut newer = good.clone();
    newer[4] = 4;
    let n = newer.len() - 4;
    let crc = crc32(&newer[..n]).to_le_bytes();
    newer[n..].copy_from_slice(&crc);
    assert_eq!(Blob::parse(&newer), Err(BlobError::UnsupportedVersion(4)));
    let mut flipped = good.clone();
    flipped[5] ^= 0xFF;
    assert_eq!(Blob::parse(&flipped), Err(BlobError::ChecksumMismatch));
    assert_eq!(
        Blob::parse(b"UAVQ\x04\x00rest"),
        Err(BlobError::ChecksumMismatch)
    );
    // Versions 1 (zero-point-0 activations) and 2 (no 16x8 kind) are refused, not misread.
    for old in [1u8, 2] {
        let mut v = good.clone();
        v[4] = old;
        assert_eq!(
            Blob::parse(&v),
            Err(BlobError::UnsupportedVersion(u16::from(old)))
        );
    }
    assert_eq!(Blob::parse(b"UAVQ\x03\x00abc"), Err(BlobError::Truncated));
    let mut bad = good.clone();
    bad[0] = b'X';
    assert_eq!(Blob::parse(&bad), Err(BlobError::BadMagic));
    let mut bad = good.clone();
    *bad.last_mut().unwrap() ^= 1;
    assert_eq!(Blob::parse(&bad), Err(BlobError::ChecksumMismatch));
    let mut bad = good.clone();
    bad[20] ^= 0x40;
    assert_eq!(Blob::parse(&bad), Err(BlobError::ChecksumMismatch));
    // A valid CRC over an empty payload.
    let mut empty = b"UAVQ\x03\x00".to_vec();
    let crc = crc32(&empty);
    empty.extend(crc.to_le_bytes());
    assert_eq!(Blob::parse(&empty), Err(BlobError::Truncated));
}

/// Appends the CRC of `body`.
fn with_crc(mut body: Vec<u8>) -> Vec<u8> {
    let crc = crc32(&body);
    body.extend(crc.to_le_bytes());
    body
}

#[test]
fn test_trailing_and_malformed() {
    let good = small_i8_blob();
    let body = &good[..good.len() - 4];
    let mut extra = body.to_vec();
    extra.push(0);
    assert_eq!(Blob::parse(&with_crc(extra)), Err(BlobError::TrailingBytes));
    // Kind variant 7 does not exist.
    let mut bad = body.to_vec();
    bad[6 + 11] = 7;
    assert_eq!(Blob::parse(&with_crc(bad)), Err(BlobError::Malformed));
    // A payload cut short: the header's layer count promises more than is there.
    let short = body[..body.len() - 10].to_vec();
    assert_eq!(Blob::parse(&with_crc(short)), Err(BlobError::Truncated));
}

#[test]
fn test_shape_errors() {
    let n = i8_net();
    let recs = i8_records(&n);
    // Layers that do not chain.
    let mut bad = recs;
    bad[1].in_dim = 2;
    bad[1].weights = &n.w2[..4];
    assert_eq!(
        Blob::parse(&emit(&i8_repr(&bad))),
        Err(BlobError::ShapeMismatch)
    );
    // Weight bytes short of the dims.
    let mut bad = recs;
    bad[0].weights = &n.w1[..11];
    assert_eq!(
        Blob::parse(&emit(&i8_repr(&bad))),
        Err(BlobError::ShapeMismatch)
    );
    // An f32 layer with multipliers.
    let mut bad = recs;
    bad[0].weights = &[0u8; 48];
    bad[1].weights = &[0u8; 24];
    bad[1].multiplier = &n.m2;
    let repr = BlobRepr {
        kind: ModelKind::F32,
        ..i8_repr(&bad)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::ShapeMismatch));
    // No layers.
    assert_eq!(
        Blob::parse(&emit(&i8_repr(&[]))),
        Err(BlobError::ShapeMismatch)
    );
    // Fingerprint sizes differ from the network's.
    let repr = BlobRepr {
        fingerprint: Fingerprint { n_actions: 3, ..FP },
        ..i8_repr(&recs)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::ShapeMismatch));
    // Bad quantisation parameters.
    let neg = le_i32(&[1, -1, 1]);
    let mut bad = recs;
    bad[0].multiplier = &neg;
    assert_eq!(
        Blob::parse(&emit(&i8_repr(&bad))),
        Err(BlobError::BadQuantParam)
    );
    let repr = BlobRepr {
        input_steps: &[255, 0, 1, 1],
        ..i8_repr(&recs)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::BadQuantParam));
    // Input steps not one per feature; an f32 blob with input steps.
    let repr = BlobRepr {
        input_steps: &STEPS[..3],
        ..i8_repr(&recs)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::ShapeMismatch));
    let mut f32_recs = recs;
    f32_recs[0].weights = &[0u8; 48];
    f32_recs[0].bias = &[0u8; 12];
    f32_recs[0].multiplier = &[];
    f32_recs[0].shift = &[];
    f32_recs[1].weights = &[0u8; 24];
    f32_recs[1].bias = &[0u8; 8];
    f32_recs[1].multiplier = &[];
    f32_recs[1].shift = &[];
    let repr = BlobRepr {
        kind: ModelKind::F32,
        ..i8_repr(&f32_recs)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::ShapeMismatch));
    let repr = BlobRepr {
        kind: ModelKind::F32,
        input_steps: &[],
        ..i8_repr(&f32_recs)
    };
    assert!(Blob::parse(&emit(&repr)).is_ok());
}

#[test]
fn test_capacity_exceeded() {
    // Nine layers of 1 -> 1.
    let w = [1u8];
    let b = le_i32(&[0]);
    let m = le_i32(&[1 << 30]);
    let s = [0u8];
    let one = LayerRecord {
        in_dim: 1,
        out_dim: 1,
        weights: &w,
        bias: &b,
        multiplier: &m,
        shift: &s,
    };
    let fp = Fingerprint {
        obs_dim: 1,
        n_actions: 1,
        ..FP
    };
    let nine = [one; MAX_LAYERS + 1];
    let repr = BlobRepr {
        fingerprint: fp,
        input_steps: &[255],
        ..i8_repr(&nine)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::CapacityExceeded));
    let repr = BlobRepr {
        fingerprint: fp,
        input_steps: &[255],
        ..i8_repr(&nine[..MAX_LAYERS])
    };
    assert!(Blob::parse(&emit(&repr)).is_ok());
    // A layer wider than MAX_WIDTH.
    let wide = MAX_WIDTH + 1;
    let ww = vec![0u8; wide];
    let bw = vec![0u8; wide * 4];
    let sw = vec![0u8; wide];
    let layers = [LayerRecord {
        in_dim: 1,
        out_dim: wide as u16,
        weights: &ww,
        bias: &bw,
        multiplier: &bw,
        shift: &sw,
    }];
    let repr = BlobRepr {
        fingerprint: Fingerprint {
            obs_dim: 1,
            n_actions: wide as u16,
            ..FP
        },
        ..i8_repr(&layers)
    };
    assert_eq!(Blob::parse(&emit(&repr)), Err(BlobError::CapacityExceeded));
    // More than 255 layers cannot even be written.
    let many = vec![one; 256];
    assert_eq!(
        i8_repr(&many).buffer_len(),
        Err(BlobError::CapacityExceeded)
    );
}

#[test]
fn test_fingerprint() {
    let bytes = small_i8_blob();
    let blob = Blob::parse(&bytes).unwrap();
    assert_eq!(blob.check_fingerprint(&FP), Ok(()));
    let other = Fingerprint {
        preset_hash: 1,
        ..FP
    };
    assert_eq!(
        blob.check_fingerprint(&other),
        Err(BlobError::ScenarioMismatch)
    );
    let other = Fingerprint { uavs: 3, ..FP };
    assert_eq!(
        blob.check_fingerprint(&other),
        Err(BlobError::ScenarioMismatch)
    );
}

#[test]
fn test_emit_buffer_too_small() {
    let n = i8_net();
    let recs = i8_records(&n);
    let repr = i8_repr(&recs);
    let len = repr.buffer_len().unwrap();
    for short in [0, 3, 6, 20, len - 4, len - 1] {
        let mut buf = vec![0u8; short];
        assert_eq!(
            repr.emit(&mut buf),
            Err(BlobError::BufferTooSmall),
            "{short}"
        );
    }
    let mut buf = vec![0u8; len + 5];
    assert_eq!(repr.emit(&mut buf), Ok(len));
    assert!(Blob::parse(&buf[..len]).is_ok());
}

/// Parses `bytes`; on success runs one decision. Must never panic.
fn parse_and_run(bytes: &[u8]) -> Result<(), BlobError> {
    let blob = Blob::parse(bytes)?;
    let net = blob.network();
    let obs = [0.5f32; MAX_WIDTH];
    let mut q = [0.0f32; MAX_WIDTH];
    let obs = &obs[..net.input_dim()];
    net.q_values(obs, &mut q[..net.output_dim()]).unwrap();
    net.decide(obs, |a| a % 2 == 0).unwrap();
    Ok(())
}

/// Every single-byte mutation (all 255 other values at every offset) and every
/// truncation, each with the CRC as mutated and with the CRC fixed up, of both small
/// blobs: an error or a runnable network, never a panic.
#[test]
fn test_exhaustive_mutations_never_panic() {
    for good in [small_i8_blob(), small_f32_blob()] {
        let body_len = good.len() - 4;
        let mut ok_fixed = 0usize;
        let mut err_fixed = 0usize;
        for i in 0..good.len() {
            for delta in 1..=255u8 {
                let mut m = good.clone();
                m[i] = m[i].wrapping_add(delta);
                if i < body_len {
                    assert!(
                        parse_and_run(&m).is_err(),
                        "raw mutation at {i} passed the CRC"
                    );
                    match parse_and_run(&with_crc(m[..body_len].to_vec())) {
                        Ok(()) => ok_fixed += 1,
                        Err(_) => err_fixed += 1,
                    }
                } else {
                    assert_eq!(parse_and_run(&m), Err(BlobError::ChecksumMismatch));
                }
            }
        }
        for n in 0..good.len() {
            assert!(parse_and_run(&good[..n]).is_err());
            if n >= PREFIX_LEN {
                let r = parse_and_run(&with_crc(good[..n].to_vec()));
                // Cutting anything but the whole CRC breaks it; n == body_len rebuilds it.
                assert_eq!(r.is_ok(), n == body_len, "truncation {n}");
            }
        }
        // Mutated weights, biases and scales still parse: the CRC-fixed loop exercises
        // both the error paths and the forward pass.
        assert!(ok_fixed > 0 && err_fixed > 0, "{ok_fixed} {err_fixed}");
    }
}

#[test]
fn test_error_display() {
    use std::string::ToString;
    assert_eq!(
        BlobError::UnsupportedVersion(7).to_string(),
        "blob format version 7 is newer than this build's 3: update the software that reads it"
    );
    // An older blob is refused by name, with what to do.
    let old = BlobError::UnsupportedVersion(2).to_string();
    assert!(
        old.starts_with("blob format version 2 is older than this build's 3"),
        "{old}"
    );
    assert!(old.contains("re-export"), "{old}");
    let e: &dyn core::error::Error = &BlobError::ScenarioMismatch;
    assert!(e.to_string().contains("scenario"));
    assert_eq!(BlobError::from(NnError::NoLayers), BlobError::ShapeMismatch);
}
