//! The model blob: the flashable, versioned, zero-copy network artefact (DESIGN §6).
//!
//! # Layout (format version 2)
//!
//! ```text
//! offset  size  field
//! 0       4     magic b"UAVQ"
//! 4       2     format version, u16 little-endian (= 2)
//! 6       ..    postcard(Header)                     fingerprint, kind, layer count, scales
//! ..      ..    postcard(LayerRecord) x n_layers     dims, then four borrowed byte slices
//! len-4   4     CRC-32/IEEE of bytes [0, len-4), u32 little-endian
//! ```
//!
//! postcard writes integers wider than a byte as little-endian base-128 varints, f32 as 4
//! little-endian bytes, and each `&[u8]` as a varint length followed by the bytes, which
//! the parsed [`Blob`] borrows: the network runs straight from the input (flash,
//! `include_bytes!`). Per layer, the slices hold (all little-endian):
//!
//! | kind | `weights` | `bias` | `multiplier` | `shift` |
//! |---|---|---|---|---|
//! | F32 | `out*in` f32 `[out][in]` | `out` f32 | empty | empty |
//! | Int8 | `out*in` i8 `[out][in]` | `out` i32 (accumulator scale) | `out` i32 Q31 | `out` i8 |
//!
//! The header's `input_steps` (Int8: one byte per observation feature, the feature's codes
//! per unit; F32: empty) is borrowed the same way. Version 2 (this one) has int8
//! activations with zero point -128 and per-feature input steps; version 1 had zero-point-0
//! activations in [0, 127] and one input scale, and is refused as
//! [`BlobError::UnsupportedVersion`] (re-export the checkpoint).
//!
//! [`Blob::parse`] checks, in order: magic, version, length, CRC, postcard decoding, layer
//! count, trailing bytes, each layer's capacity, byte lengths and quantisation parameters,
//! that the layers chain, and that the fingerprint's observation and action sizes match the
//! network. After that no inference call can fail except on a caller's wrong lengths.

mod crc;

pub use crc::crc32;

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::deployment::Deployment;
use crate::nn::{LayerF32View, LayerI8View, MlpF32View, MlpI8View, Network, NnError, MAX_LAYERS};

/// The first four bytes of every blob.
pub const MAGIC: [u8; 4] = *b"UAVQ";

/// The format version this crate reads and writes.
pub const VERSION: u16 = 2;

/// Bytes before the postcard payload: magic and version.
const PREFIX_LEN: usize = 6;

/// Bytes of the trailing CRC.
const CRC_LEN: usize = 4;

/// The scenario a network was trained for; a blob only runs where it matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fingerprint {
    /// Grid side `N` (cells).
    pub grid_n: u8,
    /// Number of IoT devices `K`.
    pub devices: u16,
    /// Number of UAVs `U`.
    pub uavs: u8,
    /// Number of clusters `L`.
    pub clusters: u8,
    /// Observation width (the network's input).
    pub obs_dim: u16,
    /// Number of actions (the network's output), `5 (L + 1)`.
    pub n_actions: u16,
    /// Hash of the remaining scenario preset (physics constants, episode mode).
    pub preset_hash: u32,
}

impl Deployment {
    /// The fingerprint a model blob for this deployment carries.
    pub fn fingerprint(&self) -> Fingerprint {
        let c = &self.config;
        Fingerprint {
            grid_n: c.grid_n,
            devices: c.devices,
            uavs: c.uavs,
            clusters: c.clusters,
            obs_dim: c.obs_dim() as u16,
            n_actions: c.n_actions() as u16,
            preset_hash: self.scenario_hash(),
        }
    }
}

/// Which network the blob holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ModelKind {
    /// f32 weights and biases ([`MlpF32View`]).
    F32,
    /// int8 weights, i32 biases, fixed-point requantisation ([`MlpI8View`]).
    Int8,
}

/// The fixed part of the payload, right after magic and version.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Header<'a> {
    /// The scenario the network was trained for.
    pub fingerprint: Fingerprint,
    /// The network kind.
    pub kind: ModelKind,
    /// Number of [`LayerRecord`]s that follow (1..=[`MAX_LAYERS`]).
    pub n_layers: u8,
    /// Int8: real value of one step of the i32 Q-values. F32: unused (written as 1.0).
    pub output_scale: f32,
    /// Int8: codes per unit of each observation feature (1..=255, one byte per feature;
    /// see [`crate::nn::quantize_input`]). F32: empty.
    #[serde(borrow)]
    pub input_steps: &'a [u8],
}

/// One layer as stored: dims and borrowed bytes (see the module table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerRecord<'a> {
    /// Input width.
    pub in_dim: u16,
    /// Output width.
    pub out_dim: u16,
    /// Weights, row-major `[out][in]`.
    #[serde(borrow)]
    pub weights: &'a [u8],
    /// Biases.
    #[serde(borrow)]
    pub bias: &'a [u8],
    /// Int8: per-channel Q31 multipliers. F32: empty.
    #[serde(borrow)]
    pub multiplier: &'a [u8],
    /// Int8: per-channel shifts. F32: empty.
    #[serde(borrow)]
    pub shift: &'a [u8],
}

impl LayerRecord<'_> {
    /// An empty record (fills unused slots).
    pub const EMPTY: LayerRecord<'static> = LayerRecord {
        in_dim: 0,
        out_dim: 0,
        weights: &[],
        bias: &[],
        multiplier: &[],
        shift: &[],
    };
}

/// Why a blob was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BlobError {
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// The format version is not [`VERSION`].
    UnsupportedVersion(u16),
    /// The input ends before the blob does.
    Truncated,
    /// The trailing CRC-32 does not match the bytes before it.
    ChecksumMismatch,
    /// The payload is not a valid postcard encoding of the header and layers.
    Malformed,
    /// Bytes are left between the last layer and the CRC.
    TrailingBytes,
    /// A layer's bytes do not match its dims, a dim is zero, the layers do not chain, there
    /// are no layers, or the fingerprint's sizes differ from the network's.
    ShapeMismatch,
    /// More than [`MAX_LAYERS`] layers or a width above [`crate::nn::MAX_WIDTH`].
    CapacityExceeded,
    /// A scale, multiplier or shift is out of range.
    BadQuantParam,
    /// The blob was trained for another scenario ([`Blob::check_fingerprint`]).
    ScenarioMismatch,
    /// The output buffer is too small ([`BlobRepr::emit`]).
    BufferTooSmall,
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BlobError::BadMagic => f.write_str("bad magic (not a UAVQ model blob)"),
            BlobError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "unsupported blob format version {v} (expected {VERSION})"
                )
            }
            BlobError::Truncated => f.write_str("blob truncated"),
            BlobError::ChecksumMismatch => f.write_str("blob CRC-32 mismatch"),
            BlobError::Malformed => f.write_str("blob payload malformed"),
            BlobError::TrailingBytes => f.write_str("trailing bytes after the last layer"),
            BlobError::ShapeMismatch => f.write_str("layer shapes do not match"),
            BlobError::CapacityExceeded => f.write_str("network exceeds MAX_LAYERS or MAX_WIDTH"),
            BlobError::BadQuantParam => f.write_str("quantisation parameter out of range"),
            BlobError::ScenarioMismatch => f.write_str("blob was trained for another scenario"),
            BlobError::BufferTooSmall => f.write_str("output buffer too small for the blob"),
        }
    }
}

impl core::error::Error for BlobError {}

impl From<NnError> for BlobError {
    fn from(e: NnError) -> Self {
        match e {
            NnError::CapacityExceeded => BlobError::CapacityExceeded,
            NnError::BadQuantParam => BlobError::BadQuantParam,
            NnError::ShapeMismatch
            | NnError::NoLayers
            | NnError::InputLength
            | NnError::OutputLength => BlobError::ShapeMismatch,
        }
    }
}

fn from_postcard(e: postcard::Error) -> BlobError {
    match e {
        postcard::Error::DeserializeUnexpectedEnd => BlobError::Truncated,
        postcard::Error::SerializeBufferFull => BlobError::BufferTooSmall,
        _ => BlobError::Malformed,
    }
}

/// A parsed, validated blob: header plus a ready network borrowing the input bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Blob<'a> {
    header: Header<'a>,
    network: Network<'a>,
    byte_len: usize,
}

impl<'a> Blob<'a> {
    /// Parses and validates `bytes` (see the module docs for the checks). Never panics.
    pub fn parse(bytes: &'a [u8]) -> Result<Blob<'a>, BlobError> {
        match bytes.get(..MAGIC.len()) {
            None => return Err(BlobError::Truncated),
            Some(m) if m != MAGIC => return Err(BlobError::BadMagic),
            Some(_) => {}
        }
        let version = match bytes.get(MAGIC.len()..PREFIX_LEN) {
            Some([a, b]) => u16::from_le_bytes([*a, *b]),
            _ => return Err(BlobError::Truncated),
        };
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion(version));
        }
        let body_len = bytes
            .len()
            .checked_sub(CRC_LEN)
            .filter(|&n| n >= PREFIX_LEN)
            .ok_or(BlobError::Truncated)?;
        let (body, crc) = bytes
            .split_at_checked(body_len)
            .ok_or(BlobError::Truncated)?;
        let stored = match crc {
            [a, b, c, d] => u32::from_le_bytes([*a, *b, *c, *d]),
            _ => return Err(BlobError::Truncated),
        };
        if crc32(body) != stored {
            return Err(BlobError::ChecksumMismatch);
        }
        let payload = body.get(PREFIX_LEN..).ok_or(BlobError::Truncated)?;
        let (header, mut rest): (Header<'a>, &'a [u8]) =
            postcard::take_from_bytes(payload).map_err(from_postcard)?;
        let n = usize::from(header.n_layers);
        if n == 0 {
            return Err(BlobError::ShapeMismatch);
        }
        if n > MAX_LAYERS {
            return Err(BlobError::CapacityExceeded);
        }
        let mut records = [LayerRecord::EMPTY; MAX_LAYERS];
        for slot in records.iter_mut().take(n) {
            let (rec, tail): (LayerRecord<'a>, &'a [u8]) =
                postcard::take_from_bytes(rest).map_err(from_postcard)?;
            *slot = rec;
            rest = tail;
        }
        if !rest.is_empty() {
            return Err(BlobError::TrailingBytes);
        }
        let records = records.get(..n).ok_or(BlobError::CapacityExceeded)?;
        let network = build_network(&header, records)?;
        let fp = &header.fingerprint;
        if usize::from(fp.obs_dim) != network.input_dim()
            || usize::from(fp.n_actions) != network.output_dim()
        {
            return Err(BlobError::ShapeMismatch);
        }
        Ok(Blob {
            header,
            network,
            byte_len: bytes.len(),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header<'a> {
        &self.header
    }

    /// The scenario fingerprint.
    pub fn fingerprint(&self) -> &Fingerprint {
        &self.header.fingerprint
    }

    /// The network kind.
    pub fn kind(&self) -> ModelKind {
        self.header.kind
    }

    /// The ready network (borrowing the blob's bytes).
    pub fn network(&self) -> &Network<'a> {
        &self.network
    }

    /// Total size of the blob in bytes, CRC included.
    pub fn byte_len(&self) -> usize {
        self.byte_len
    }

    /// `Ok` if the blob was trained for `expected`, else [`BlobError::ScenarioMismatch`].
    pub fn check_fingerprint(&self, expected: &Fingerprint) -> Result<(), BlobError> {
        if self.header.fingerprint == *expected {
            Ok(())
        } else {
            Err(BlobError::ScenarioMismatch)
        }
    }
}

/// Builds the network views from decoded records; every check lives in the view builders.
fn build_network<'a>(
    header: &Header<'a>,
    records: &[LayerRecord<'a>],
) -> Result<Network<'a>, BlobError> {
    match header.kind {
        ModelKind::F32 => {
            if !header.input_steps.is_empty() {
                return Err(BlobError::ShapeMismatch);
            }
            let mut layers = [LayerF32View::EMPTY; MAX_LAYERS];
            for (slot, r) in layers.iter_mut().zip(records) {
                if !r.multiplier.is_empty() || !r.shift.is_empty() {
                    return Err(BlobError::ShapeMismatch);
                }
                *slot = LayerF32View::new(r.in_dim.into(), r.out_dim.into(), r.weights, r.bias)?;
            }
            let layers = layers
                .get(..records.len())
                .ok_or(BlobError::CapacityExceeded)?;
            Ok(Network::F32(MlpF32View::new(layers)?))
        }
        ModelKind::Int8 => {
            let mut layers = [LayerI8View::EMPTY; MAX_LAYERS];
            for (slot, r) in layers.iter_mut().zip(records) {
                *slot = LayerI8View::new(
                    r.in_dim.into(),
                    r.out_dim.into(),
                    r.weights,
                    r.bias,
                    r.multiplier,
                    r.shift,
                )?;
            }
            let layers = layers
                .get(..records.len())
                .ok_or(BlobError::CapacityExceeded)?;
            Ok(Network::Int8(MlpI8View::new(
                layers,
                header.input_steps,
                header.output_scale,
            )?))
        }
    }
}

/// What to write into a blob: the emitting side (smoltcp's `Repr`). [`BlobRepr::emit`]
/// formats without checking the contents, so tests can build invalid blobs with a valid
/// CRC; writers that want a guarantee parse the result back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlobRepr<'r, 'a> {
    /// The scenario the network was trained for.
    pub fingerprint: Fingerprint,
    /// The network kind.
    pub kind: ModelKind,
    /// See [`Header::output_scale`].
    pub output_scale: f32,
    /// See [`Header::input_steps`].
    pub input_steps: &'a [u8],
    /// The layers, input first.
    pub layers: &'r [LayerRecord<'a>],
}

impl<'a> BlobRepr<'_, 'a> {
    fn header(&self) -> Result<Header<'a>, BlobError> {
        Ok(Header {
            fingerprint: self.fingerprint,
            kind: self.kind,
            n_layers: u8::try_from(self.layers.len()).map_err(|_| BlobError::CapacityExceeded)?,
            output_scale: self.output_scale,
            input_steps: self.input_steps,
        })
    }

    /// Exact size of the emitted blob in bytes.
    pub fn buffer_len(&self) -> Result<usize, BlobError> {
        let size = |r: Result<usize, postcard::Error>| r.map_err(from_postcard);
        let mut n = PREFIX_LEN + CRC_LEN;
        n += size(postcard::serialize_with_flavor(
            &self.header()?,
            postcard::ser_flavors::Size::default(),
        ))?;
        for l in self.layers {
            n += size(postcard::serialize_with_flavor(
                l,
                postcard::ser_flavors::Size::default(),
            ))?;
        }
        Ok(n)
    }

    /// Writes the blob to the front of `buf`; returns its length.
    pub fn emit(&self, buf: &mut [u8]) -> Result<usize, BlobError> {
        let header = self.header()?;
        let mut pos = 0;
        for (d, s) in buf
            .iter_mut()
            .zip(MAGIC.iter().chain(&VERSION.to_le_bytes()))
        {
            *d = *s;
            pos += 1;
        }
        if pos != PREFIX_LEN {
            return Err(BlobError::BufferTooSmall);
        }
        let put = |pos: &mut usize, r: Result<&mut [u8], postcard::Error>| {
            *pos += r.map_err(from_postcard)?.len();
            Ok::<(), BlobError>(())
        };
        let tail = buf.get_mut(pos..).ok_or(BlobError::BufferTooSmall)?;
        put(&mut pos, postcard::to_slice(&header, tail))?;
        for l in self.layers {
            let tail = buf.get_mut(pos..).ok_or(BlobError::BufferTooSmall)?;
            put(&mut pos, postcard::to_slice(l, tail))?;
        }
        let crc = crc32(buf.get(..pos).ok_or(BlobError::BufferTooSmall)?).to_le_bytes();
        let dst = buf
            .get_mut(pos..pos + CRC_LEN)
            .ok_or(BlobError::BufferTooSmall)?;
        for (d, s) in dst.iter_mut().zip(crc) {
            *d = s;
        }
        Ok(pos + CRC_LEN)
    }
}

#[cfg(test)]
mod tests {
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
        assert_eq!(&b[4..6], &[2, 0]);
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
        assert_eq!(Blob::parse(b"UAVX\x02\x00"), Err(BlobError::BadMagic));
        assert_eq!(Blob::parse(b"UAVQ\x02"), Err(BlobError::Truncated));
        assert_eq!(
            Blob::parse(b"UAVQ\x03\x00rest"),
            Err(BlobError::UnsupportedVersion(3))
        );
        // Version 1 (zero-point-0 activations) is refused, not misread.
        let mut v1 = good.clone();
        v1[4] = 1;
        assert_eq!(Blob::parse(&v1), Err(BlobError::UnsupportedVersion(1)));
        assert_eq!(Blob::parse(b"UAVQ\x02\x00abc"), Err(BlobError::Truncated));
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
        let mut empty = b"UAVQ\x02\x00".to_vec();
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
            "unsupported blob format version 7 (expected 2)"
        );
        let e: &dyn core::error::Error = &BlobError::ScenarioMismatch;
        assert!(e.to_string().contains("scenario"));
        assert_eq!(BlobError::from(NnError::NoLayers), BlobError::ShapeMismatch);
    }
}
