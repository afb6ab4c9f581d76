//! The model blob: the flashable, versioned, zero-copy network artefact (docs/DESIGN.md §6).
//!
//! # Layout (format version 3)
//!
//! ```text
//! offset  size  field
//! 0       4     magic b"UAVQ"
//! 4       2     format version, u16 little-endian (= 3)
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
//! | Int8, Int16x8 | `out*in` i8 `[out][in]` | `out` i32 (accumulator scale) | `out` i32 Q31 | `out` i8 |
//!
//! The header's `input_steps` (Int8 and Int16x8: one byte per observation feature, the
//! feature's codes per unit, times 128 for 16x8; F32: empty) is borrowed the same way.
//!
//! Versions: 3 (this one) added the 16x8 kind ([`ModelKind::Int16x8`]: int8 weights, 16-bit
//! activations with zero point 0). Version 2 had int8 activations with zero point -128 and
//! per-feature input steps (as the Int8 kind still does); version 1 zero-point-0
//! activations in [0, 127] and one input scale. Older and newer blobs are refused as
//! [`BlobError::UnsupportedVersion`], whose message says which (re-export the checkpoint
//! with this build's `host-trainer export`).
//!
//! Every later version keeps the trailing CRC-32 of the bytes before it, so that a reader can
//! tell a newer blob from a damaged one: a blob of a newer version whose CRC does not verify
//! is refused as [`BlobError::ChecksumMismatch`].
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
use crate::nn::{
    Code, LayerF32View, LayerQView, MlpF32View, MlpQView, Network, NnError, MAX_LAYERS,
};

/// The first four bytes of every blob.
pub const MAGIC: [u8; 4] = *b"UAVQ";

/// The format version this crate reads and writes.
pub const VERSION: u16 = 3;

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
    /// int8 weights, i32 biases, fixed-point requantisation, int8 activations
    /// ([`crate::nn::MlpI8View`]).
    Int8,
    /// The same with 16-bit activations, zero point 0 ([`crate::nn::MlpI16x8View`]).
    Int16x8,
}

impl ModelKind {
    /// The name the tools print and `--scheme` takes: `f32`, `int8`, `16x8`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::F32 => "f32",
            ModelKind::Int8 => "int8",
            ModelKind::Int16x8 => "16x8",
        }
    }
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
            BlobError::UnsupportedVersion(v) if *v < VERSION => write!(
                f,
                "blob format version {v} is older than this build's {VERSION}: re-export the checkpoint with this build's `host-trainer export`"
            ),
            BlobError::UnsupportedVersion(v) => write!(
                f,
                "blob format version {v} is newer than this build's {VERSION}: update the software that reads it"
            ),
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

/// The bytes before the trailing CRC-32, once it verifies.
fn split_checked(bytes: &[u8]) -> Result<&[u8], BlobError> {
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
    Ok(body)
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
        let checked = split_checked(bytes);
        if version != VERSION {
            // Every later version keeps the trailing CRC-32 (a rule of the format): a "newer"
            // blob that does not verify is a damaged one (a flipped version byte), not news.
            if version > VERSION && matches!(checked, Err(BlobError::ChecksumMismatch)) {
                return Err(BlobError::ChecksumMismatch);
            }
            return Err(BlobError::UnsupportedVersion(version));
        }
        let body = checked?;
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
        ModelKind::Int8 => Ok(Network::Int8(integer_network::<i8>(header, records)?)),
        ModelKind::Int16x8 => Ok(Network::Int16x8(integer_network::<i16>(header, records)?)),
    }
}

/// The integer network of scheme `C` from decoded records.
fn integer_network<'a, C: Code>(
    header: &Header<'a>,
    records: &[LayerRecord<'a>],
) -> Result<MlpQView<'a, C>, BlobError> {
    let mut layers = [LayerQView::<C>::EMPTY; MAX_LAYERS];
    for (slot, r) in layers.iter_mut().zip(records) {
        *slot = LayerQView::new(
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
    Ok(MlpQView::new(
        layers,
        header.input_steps,
        header.output_scale,
    )?)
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
mod tests;
