//! The model blob in flash: the bytes of a `host-trainer export` file (`build.rs` copies
//! the file named by `MCU_MODEL_BLOB`, default the committed int8 fixture), borrowed zero
//! copy by the network for the whole mission.
//!
//! [`load`] runs once at start and does what `QNetPolicy::from_blob` does, keeping the
//! parsed header for the report: `Blob::parse` (magic, version, CRC-32, layout, shapes,
//! quantisation parameters), `Blob::check_fingerprint` against the embedded deployment's
//! `Deployment::fingerprint()` (computed while the deployment is decoded, so the decoded
//! deployment need not be alive here), then `QNetPolicy::new` on the blob's network as the
//! concrete type of its kind ([`Net`], chosen by `build.rs` from the same bytes, so a 16x8
//! image links no int8 kernel and the converse). A blob made for
//! another scenario, or a damaged one, is refused with the reason, and the image exits with
//! status 1.

use policy_core::blob::{Blob, BlobError, Fingerprint};
use policy_core::nn::{Network, MAX_LAYERS};
use policy_core::policy::QNetPolicy;

/// The network type the image decides with: the embedded blob's kind (`build.rs` sets
/// `mcu_model` from it), so only that kind's kernels are linked; `Network` (every kind) when
/// the blob does not parse.
#[cfg(mcu_model = "int8")]
pub type Net = policy_core::nn::MlpI8View<'static>;
/// See the `int8` [`Net`].
#[cfg(mcu_model = "16x8")]
pub type Net = policy_core::nn::MlpI16x8View<'static>;
/// See the `int8` [`Net`].
#[cfg(mcu_model = "f32")]
pub type Net = policy_core::nn::MlpF32View<'static>;
/// See the `int8` [`Net`].
#[cfg(not(any(mcu_model = "int8", mcu_model = "16x8", mcu_model = "f32")))]
pub type Net = Network<'static>;

/// The policy over the embedded network.
pub type ModelPolicy = QNetPolicy<'static, Net>;

/// The embedded network as [`Net`]; a blob of another kind than the build saw (impossible:
/// both come from the same bytes) is refused as malformed.
fn concrete(n: Network<'static>) -> Result<Net, BlobError> {
    #[cfg(mcu_model = "int8")]
    let net = match n {
        Network::Int8(v) => Some(v),
        _ => None,
    };
    #[cfg(mcu_model = "16x8")]
    let net = match n {
        Network::Int16x8(v) => Some(v),
        _ => None,
    };
    #[cfg(mcu_model = "f32")]
    let net = match n {
        Network::F32(v) => Some(v),
        _ => None,
    };
    #[cfg(not(any(mcu_model = "int8", mcu_model = "16x8", mcu_model = "f32")))]
    let net = Some(n);
    net.ok_or(BlobError::Malformed)
}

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
    /// `(in, out)` of each layer (the first `layers`).
    pub dims: [(usize, usize); MAX_LAYERS],
}

/// Parses the blob and checks it against the deployment's `fingerprint`: the policy and
/// what to report about it.
pub fn load(fingerprint: &Fingerprint) -> Result<(ModelPolicy, ModelInfo), BlobError> {
    let blob = Blob::parse(MODEL)?;
    blob.check_fingerprint(fingerprint)?;
    let network = *blob.network();
    let policy = QNetPolicy::new(concrete(network)?);
    let (layers, macs) = (network.n_layers(), network.macs());
    let mut dims = [(0, 0); MAX_LAYERS];
    for (i, d) in dims.iter_mut().enumerate() {
        *d = network.layer_dims(i).unwrap_or((0, 0));
    }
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
        dims,
    };
    Ok((policy, info))
}

/// The dims `(in, out)` of layer `i` of the loaded network, for the report.
pub fn layer_dims(info: &ModelInfo, i: usize) -> Option<(usize, usize)> {
    info.dims.get(..info.layers)?.get(i).copied()
}
