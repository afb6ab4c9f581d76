//! The model blob in flash: the bytes of a `host-trainer export` file (`build.rs` copies
//! the file named by `MCU_MODEL_BLOB`, default the committed int8 fixture), borrowed zero
//! copy by the network for the whole mission.
//!
//! [`load`] runs once at start and does what `QNetPolicy::from_blob` does, keeping the
//! parsed header for the report: `Blob::parse` (magic, version, CRC-32, layout, shapes,
//! quantisation parameters), `Blob::check_fingerprint` against the embedded deployment's
//! `Deployment::fingerprint()` (computed while the deployment is decoded, so the decoded
//! deployment need not be alive here), then `QNetPolicy::new` on the blob's network. A blob made for
//! another scenario, or a damaged one, is refused with the reason, and the image exits with
//! status 1.

use policy_core::blob::{Blob, BlobError, Fingerprint};
use policy_core::policy::QNetPolicy;

/// The model blob (`$OUT_DIR/model.bin`, written by `build.rs`).
static MODEL: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/model.bin"));

/// Size of the embedded blob in bytes.
pub const MODEL_LEN: usize = MODEL.len();

/// One-line reason for a refused blob (`BlobError`'s `Display`, without formatting).
pub const fn error_str(e: BlobError) -> &'static str {
    match e {
        BlobError::BadMagic => "bad magic (not a UAVQ model blob)",
        BlobError::UnsupportedVersion(_) => "unsupported blob format version",
        BlobError::Truncated => "blob truncated",
        BlobError::ChecksumMismatch => "blob CRC-32 mismatch",
        BlobError::Malformed => "blob payload malformed",
        BlobError::TrailingBytes => "trailing bytes after the last layer",
        BlobError::ShapeMismatch => "layer shapes do not match",
        BlobError::CapacityExceeded => "network exceeds MAX_LAYERS or MAX_WIDTH",
        BlobError::BadQuantParam => "quantisation parameter out of range",
        BlobError::ScenarioMismatch => {
            "blob was trained for another scenario (fingerprint differs from the deployment's)"
        }
        BlobError::BufferTooSmall => "output buffer too small for the blob",
    }
}

/// What the report says about the model.
#[derive(Clone, Copy, Debug)]
pub struct ModelInfo {
    /// `int8`, `16x8` or `f32`.
    pub kind: &'static str,
    /// Blob size in bytes, CRC included.
    pub bytes: usize,
    /// The stored CRC-32 (the last four bytes, little-endian), checked by `Blob::parse`.
    pub crc: u32,
    /// Number of layers.
    pub layers: usize,
    /// Multiply-accumulates per forward pass, `sum in * out`.
    pub macs: usize,
}

/// Parses the blob and checks it against the deployment's `fingerprint`: the policy and
/// what to report about it.
pub fn load(fingerprint: &Fingerprint) -> Result<(QNetPolicy<'static>, ModelInfo), BlobError> {
    let blob = Blob::parse(MODEL)?;
    blob.check_fingerprint(fingerprint)?;
    let policy = QNetPolicy::new(*blob.network());
    let (layers, macs) = (policy.network().n_layers(), policy.network().macs());
    let crc = match MODEL.last_chunk::<4>() {
        Some(c) => u32::from_le_bytes(*c),
        None => 0,
    };
    let info = ModelInfo {
        kind: blob.kind().name(),
        bytes: blob.byte_len(),
        crc,
        layers,
        macs,
    };
    Ok((policy, info))
}

/// The dims `(in, out)` of layer `i` of the loaded network, for the report.
pub fn layer_dims(policy: &QNetPolicy<'_>, i: usize) -> Option<(usize, usize)> {
    policy.network().layer_dims(i)
}
