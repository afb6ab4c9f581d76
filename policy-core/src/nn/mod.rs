//! Q-network inference: multilayer perceptrons over borrowed weight bytes.
//!
//! A network is a chain of fully connected layers, ReLU on every hidden layer and a linear
//! output layer whose outputs are the Q-values, one per action (docs/DESIGN.md §5). Two views run it:
//!
//! - [`MlpF32View`]: the f32 reference. Weights row-major `[out][in]` as little-endian f32
//!   bytes, biases little-endian f32. Only IEEE basic operations in a fixed order, so x86-64
//!   and a Cortex-M4F compute the same bits.
//! - [`MlpI8View`] and [`MlpI16x8View`]: integer-only inference. Per-output-channel
//!   symmetric int8 weights, i32 biases in accumulator scale, fixed-point requantisation
//!   between layers; int8 activations (zero point -128) or 16-bit ones (the 16x8 scheme,
//!   128 times finer); the only float operation is quantising the observation.
//!
//! Both views borrow their bytes (a model runs straight from flash), are validated once when
//! built, and keep their activations in two stack arrays of [`MAX_WIDTH`]. Nothing here
//! allocates or panics.

mod argmax;
mod float;
mod int8;

pub use argmax::{masked_argmax_f32, masked_argmax_i32};
pub use float::{dot_f32, LayerF32View, MlpF32View};
pub use int8::{
    dot_i16, dot_i8, quantize_input, quantize_input_code, quantize_input_i16, requantize,
    requantize_i32, requantize_relu, requantize_relu_i8, Code, Int8, LayerI16View, LayerI8View,
    LayerQView, MlpI16x8View, MlpI8View, MlpQView, ACT16_MAX, ACT_ZERO_POINT, MAX_IN_16X8,
    SHIFT_MAX, SHIFT_MIN,
};

use core::fmt;

/// Most layers a network may have (hidden layers plus the output layer).
pub const MAX_LAYERS: usize = 8;

/// Widest layer (input, hidden or output) a network may have: 512 unless the build sets
/// `POLICY_CORE_MAX_WIDTH` (see policy-core's `build.rs`).
pub const MAX_WIDTH: usize = crate::capacity::WIDTH;

/// What follows a layer's affine map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Activation {
    /// `max(0, x)`; every hidden layer.
    Relu,
    /// The identity; the output layer (Q-values).
    Linear,
}

/// Why a network could not be built or run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NnError {
    /// A layer's byte slices do not match its dims, a dim is zero, or layer `i`'s output
    /// width differs from layer `i + 1`'s input width.
    ShapeMismatch,
    /// More than [`MAX_LAYERS`] layers or a width above [`MAX_WIDTH`].
    CapacityExceeded,
    /// The network has no layers.
    NoLayers,
    /// A quantisation parameter is out of range: a scale that is not finite and positive,
    /// a negative multiplier, or a shift outside [`SHIFT_MIN`]..=[`SHIFT_MAX`].
    BadQuantParam,
    /// The observation's length differs from the network's input width.
    InputLength,
    /// The output buffer's length differs from the network's output width.
    OutputLength,
}

impl fmt::Display for NnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NnError::ShapeMismatch => "layer shapes do not match their data or do not chain",
            NnError::CapacityExceeded => "network exceeds MAX_LAYERS or MAX_WIDTH",
            NnError::NoLayers => "network has no layers",
            NnError::BadQuantParam => "quantisation parameter out of range",
            NnError::InputLength => "observation length differs from the input width",
            NnError::OutputLength => "output buffer length differs from the output width",
        })
    }
}

impl core::error::Error for NnError {}

/// A ready network of either kind, as handed out by [`crate::blob::Blob::network`].
// Both variants are a few hundred bytes of slice headers; without alloc there is no Box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Network<'a> {
    /// The f32 reference network.
    F32(MlpF32View<'a>),
    /// The integer-only int8 network.
    Int8(MlpI8View<'a>),
    /// The integer-only 16x8 network (int8 weights, 16-bit activations).
    Int16x8(MlpI16x8View<'a>),
}

impl<'a> Network<'a> {
    /// Observation width.
    pub fn input_dim(&self) -> usize {
        match self {
            Network::F32(n) => n.input_dim(),
            Network::Int8(n) => n.input_dim(),
            Network::Int16x8(n) => n.input_dim(),
        }
    }

    /// Number of actions (Q-values).
    pub fn output_dim(&self) -> usize {
        match self {
            Network::F32(n) => n.output_dim(),
            Network::Int8(n) => n.output_dim(),
            Network::Int16x8(n) => n.output_dim(),
        }
    }

    /// Q-values as f32: exact for the f32 network, dequantised (diagnostics) for int8.
    pub fn q_values(&self, obs: &[f32], q_out: &mut [f32]) -> Result<(), NnError> {
        match self {
            Network::F32(n) => n.forward(obs, q_out),
            Network::Int8(n) => n.q_values_f32(obs, q_out),
            Network::Int16x8(n) => n.q_values_f32(obs, q_out),
        }
    }

    /// The action with the highest Q-value among those `legal` accepts (ties to the lowest
    /// index), or `Ok(None)` when no action is legal. The int8 network decides on its
    /// integer Q-values (so does the 16x8 one).
    pub fn decide(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        match self {
            Network::F32(n) => n.decide(obs, legal),
            Network::Int8(n) => n.decide(obs, legal),
            Network::Int16x8(n) => n.decide(obs, legal),
        }
    }
}

impl<'a> From<MlpF32View<'a>> for Network<'a> {
    fn from(n: MlpF32View<'a>) -> Self {
        Network::F32(n)
    }
}

impl<'a> From<MlpI8View<'a>> for Network<'a> {
    fn from(n: MlpI8View<'a>) -> Self {
        Network::Int8(n)
    }
}

impl<'a> From<MlpI16x8View<'a>> for Network<'a> {
    fn from(n: MlpI16x8View<'a>) -> Self {
        Network::Int16x8(n)
    }
}

impl Network<'_> {
    /// Number of layers (hidden plus output).
    pub fn n_layers(&self) -> usize {
        match self {
            Network::F32(n) => n.layers().len(),
            Network::Int8(n) => n.layers().len(),
            Network::Int16x8(n) => n.layers().len(),
        }
    }

    /// `(in, out)` of layer `i`, input first; `None` past the last.
    pub fn layer_dims(&self, i: usize) -> Option<(usize, usize)> {
        match self {
            Network::F32(n) => n.layers().get(i).map(|l| (l.in_dim(), l.out_dim())),
            Network::Int8(n) => n.layers().get(i).map(|l| (l.in_dim(), l.out_dim())),
            Network::Int16x8(n) => n.layers().get(i).map(|l| (l.in_dim(), l.out_dim())),
        }
    }

    /// Multiply-accumulates per forward pass, `sum in * out`.
    pub fn macs(&self) -> usize {
        (0..self.n_layers())
            .filter_map(|i| self.layer_dims(i))
            .map(|(i, o)| i * o)
            .sum()
    }

    /// Weights plus biases.
    pub fn params(&self) -> usize {
        (0..self.n_layers())
            .filter_map(|i| self.layer_dims(i))
            .map(|(i, o)| i * o + o)
            .sum()
    }

    /// The scheme's name: `f32`, `int8` or `16x8`.
    pub fn scheme(&self) -> &'static str {
        match self {
            Network::F32(_) => "f32",
            Network::Int8(_) => <i8 as Code>::SCHEME,
            Network::Int16x8(_) => <i16 as Code>::SCHEME,
        }
    }
}

/// The 4-byte words of `b`, in order (a trailing partial word is ignored).
///
/// Built on `split_first_chunk`, like [`rows`]: no division and no chunk-size assertion,
/// so no panic path survives even when the optimiser cannot see the sizes (`opt-level =
/// "s"` on the MCU).
#[inline(always)]
fn words(b: &[u8]) -> impl Iterator<Item = [u8; 4]> + '_ {
    let mut rest = b;
    core::iter::from_fn(move || {
        let (w, tail) = rest.split_first_chunk::<4>()?;
        rest = tail;
        Some(*w)
    })
}

/// The consecutive `len`-element rows of `b` (none if `len` is 0; a partial row is ignored).
#[inline(always)]
fn rows<T>(b: &[T], len: usize) -> impl Iterator<Item = &[T]> {
    let mut rest = b;
    core::iter::from_fn(move || {
        if len == 0 {
            return None;
        }
        let (row, tail) = rest.split_at_checked(len)?;
        rest = tail;
        Some(row)
    })
}

/// Checks the layer count and that consecutive widths chain; `dims` yields `(in, out)`.
fn check_chain(n_layers: usize, dims: impl Iterator<Item = (usize, usize)>) -> Result<(), NnError> {
    if n_layers == 0 {
        return Err(NnError::NoLayers);
    }
    if n_layers > MAX_LAYERS {
        return Err(NnError::CapacityExceeded);
    }
    let mut prev_out: Option<usize> = None;
    for (i, o) in dims {
        if prev_out.is_some_and(|p| p != i) {
            return Err(NnError::ShapeMismatch);
        }
        prev_out = Some(o);
    }
    Ok(())
}

/// Checks one layer's dims against the capacities and that none is zero.
fn check_dims(in_dim: usize, out_dim: usize) -> Result<(), NnError> {
    if in_dim > MAX_WIDTH || out_dim > MAX_WIDTH {
        return Err(NnError::CapacityExceeded);
    }
    if in_dim == 0 || out_dim == 0 {
        return Err(NnError::ShapeMismatch);
    }
    Ok(())
}

/// `count * elem` bytes, or `ShapeMismatch` if `bytes` has another length.
fn check_len(bytes: &[u8], count: usize, elem: usize) -> Result<(), NnError> {
    match count.checked_mul(elem) {
        Some(n) if n == bytes.len() => Ok(()),
        _ => Err(NnError::ShapeMismatch),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_words_and_rows() {
        let b = [0x78, 0x56, 0x34, 0x12, 0xff, 0xff, 0xff, 0xff, 1, 2, 3];
        let w: std::vec::Vec<i32> = words(&b).map(i32::from_le_bytes).collect();
        assert_eq!(w, [0x1234_5678, -1]);
        assert_eq!(words(&[]).count(), 0);
        let r: std::vec::Vec<&[u8]> = rows(&b, 4).collect();
        assert_eq!(r, [&b[0..4], &b[4..8]]);
        assert_eq!(rows(&b, 0).count(), 0);
        assert_eq!(rows(&b, 11).count(), 1);
        assert_eq!(rows(&b, 12).count(), 0);
    }

    #[test]
    fn test_check_chain() {
        assert_eq!(check_chain(0, [].into_iter()), Err(NnError::NoLayers));
        assert_eq!(
            check_chain(MAX_LAYERS + 1, [].into_iter()),
            Err(NnError::CapacityExceeded)
        );
        assert_eq!(check_chain(2, [(3, 4), (4, 2)].into_iter()), Ok(()));
        assert_eq!(
            check_chain(2, [(3, 4), (5, 2)].into_iter()),
            Err(NnError::ShapeMismatch)
        );
    }

    #[test]
    fn test_check_dims() {
        assert_eq!(check_dims(MAX_WIDTH, 1), Ok(()));
        assert_eq!(check_dims(MAX_WIDTH + 1, 1), Err(NnError::CapacityExceeded));
        assert_eq!(check_dims(1, MAX_WIDTH + 1), Err(NnError::CapacityExceeded));
        assert_eq!(check_dims(0, 1), Err(NnError::ShapeMismatch));
    }

    #[test]
    fn test_error_display() {
        use std::string::ToString;
        assert!(NnError::CapacityExceeded.to_string().contains("MAX_WIDTH"));
        let e: &dyn core::error::Error = &NnError::NoLayers;
        assert_eq!(e.to_string(), "network has no layers");
    }
}
