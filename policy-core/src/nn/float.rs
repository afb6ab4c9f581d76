//! f32 reference inference over little-endian weight bytes.
//!
//! Bit-reproducible across targets: only IEEE-754 basic operations (multiply, add, compare),
//! never fused, in the fixed order that [`dot_f32`] documents.

use super::{
    check_chain, check_dims, check_len, masked_argmax_f32, rows, words, Activation, NnError,
    MAX_LAYERS, MAX_WIDTH,
};

/// Lanes of the fixed-order f32 dot product.
const LANES: usize = 8;

/// `sum_i w[i] * x[i]` over `min(w.len() / 4, x.len())` terms, `w` as little-endian f32
/// bytes.
///
/// Fixed order, identical on every target: term `i` is added to lane `i % 8` (each lane in
/// increasing `i`, starting from +0.0), then the lanes are combined as
/// `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))`. The eight lanes are independent, so
/// the compiler vectorises the loop without reassociating anything.
#[inline]
pub fn dot_f32(w: &[u8], x: &[f32]) -> f32 {
    let mut l = [0.0f32; LANES];
    // Constant chunk sizes: the chunk-size assertion and the length divisions fold away.
    let wc = w.chunks_exact(4 * LANES);
    let xc = x.chunks_exact(LANES);
    let (wt, xt) = (wc.remainder(), xc.remainder());
    for (wb, xb) in wc.zip(xc) {
        for ((a, wq), &xv) in l.iter_mut().zip(words(wb)).zip(xb) {
            *a += f32::from_le_bytes(wq) * xv;
        }
    }
    // The tail: at most 7 terms, into lanes 0.. in order. A tail of `x` with no weights
    // (only when the slices disagree) is ignored, as is the converse.
    for ((a, wq), &xv) in l.iter_mut().zip(words(wt)).zip(xt) {
        *a += f32::from_le_bytes(wq) * xv;
    }
    let [l0, l1, l2, l3, l4, l5, l6, l7] = l;
    ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))
}

/// ReLU with NaN mapped to 0 (a comparison, no float method).
#[inline(always)]
fn relu(v: f32) -> f32 {
    if v > 0.0 {
        v
    } else {
        0.0
    }
}

/// One fully connected f32 layer over borrowed bytes: `y = act(W x + b)`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerF32View<'a> {
    in_dim: usize,
    out_dim: usize,
    weights: &'a [u8],
    bias: &'a [u8],
}

impl<'a> LayerF32View<'a> {
    /// A zero-sized placeholder (fills unused slots of a network).
    pub const EMPTY: LayerF32View<'static> = LayerF32View {
        in_dim: 0,
        out_dim: 0,
        weights: &[],
        bias: &[],
    };

    /// Checks and wraps a layer: `weights` is `out_dim * in_dim` little-endian f32 values,
    /// row-major `[out][in]`; `bias` is `out_dim` little-endian f32 values.
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        weights: &'a [u8],
        bias: &'a [u8],
    ) -> Result<Self, NnError> {
        check_dims(in_dim, out_dim)?;
        check_len(weights, in_dim * out_dim, 4)?;
        check_len(bias, out_dim, 4)?;
        Ok(LayerF32View {
            in_dim,
            out_dim,
            weights,
            bias,
        })
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.in_dim
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.out_dim
    }

    /// The weight bytes, row-major `[out][in]`, little-endian f32.
    pub fn weights(&self) -> &'a [u8] {
        self.weights
    }

    /// The bias bytes, little-endian f32.
    pub fn bias(&self) -> &'a [u8] {
        self.bias
    }

    /// `y = act(W x + b)`; `x.len()` must be `in_dim` and `y.len()` must be `out_dim`.
    /// Each output is `dot_f32(row, x) + b`, then the activation.
    pub fn forward(&self, x: &[f32], y: &mut [f32], act: Activation) -> Result<(), NnError> {
        if x.len() != self.in_dim {
            return Err(NnError::InputLength);
        }
        if y.len() != self.out_dim {
            return Err(NnError::OutputLength);
        }
        self.run(x, y, act);
        Ok(())
    }

    /// The layer on checked slices; never panics (zips stop at the shortest).
    #[inline]
    fn run(&self, x: &[f32], y: &mut [f32], act: Activation) {
        let row_len = self.in_dim.saturating_mul(4);
        let channels = rows(self.weights, row_len).zip(words(self.bias));
        for (yo, (row, b)) in y.iter_mut().zip(channels) {
            let v = dot_f32(row, x) + f32::from_le_bytes(b);
            *yo = match act {
                Activation::Relu => relu(v),
                Activation::Linear => v,
            };
        }
    }
}

/// An f32 multilayer perceptron: ReLU on every layer but the last, linear output.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MlpF32View<'a> {
    layers: [LayerF32View<'a>; MAX_LAYERS],
    n_layers: usize,
}

impl<'a> MlpF32View<'a> {
    /// Checks the layer count (1..=[`MAX_LAYERS`]) and that the widths chain.
    pub fn new(layers: &[LayerF32View<'a>]) -> Result<Self, NnError> {
        check_chain(layers.len(), layers.iter().map(|l| (l.in_dim, l.out_dim)))?;
        let mut slots = [LayerF32View::EMPTY; MAX_LAYERS];
        for (s, l) in slots.iter_mut().zip(layers) {
            *s = *l;
        }
        Ok(MlpF32View {
            layers: slots,
            n_layers: layers.len(),
        })
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[LayerF32View<'a>] {
        self.layers.get(..self.n_layers).unwrap_or(&[])
    }

    /// Observation width.
    pub fn input_dim(&self) -> usize {
        self.layers().first().map_or(0, |l| l.in_dim)
    }

    /// Number of Q-values.
    pub fn output_dim(&self) -> usize {
        self.layers().last().map_or(0, |l| l.out_dim)
    }

    /// Q-values of `obs` into `q_out` (`input_dim` and `output_dim` long).
    pub fn forward(&self, obs: &[f32], q_out: &mut [f32]) -> Result<(), NnError> {
        if obs.len() != self.input_dim() {
            return Err(NnError::InputLength);
        }
        if q_out.len() != self.output_dim() {
            return Err(NnError::OutputLength);
        }
        let mut p = [0.0f32; MAX_WIDTH];
        let mut q = [0.0f32; MAX_WIDTH];
        let last = self.n_layers.saturating_sub(1);
        for (i, layer) in self.layers().iter().enumerate() {
            // Layer i reads p and writes q when i is odd, the converse when even; layer 0
            // reads the observation, the last layer writes q_out.
            let (src, dst) = if i % 2 == 0 {
                (&p, &mut q)
            } else {
                (&q, &mut p)
            };
            let x: &[f32] = if i == 0 {
                obs
            } else {
                src.get(..layer.in_dim).ok_or(NnError::ShapeMismatch)?
            };
            if i == last {
                layer.run(x, q_out, Activation::Linear);
            } else {
                let y = dst.get_mut(..layer.out_dim).ok_or(NnError::ShapeMismatch)?;
                layer.run(x, y, Activation::Relu);
            }
        }
        Ok(())
    }

    /// The highest-Q legal action (see [`masked_argmax_f32`]).
    // Not inlined: the f32 and int8 paths' buffers then never share one frame (the stack
    // high-water mark is the larger of the two, not their sum).
    #[inline(never)]
    pub fn decide(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        let mut q = [0.0f32; MAX_WIDTH];
        let q = q
            .get_mut(..self.output_dim())
            .ok_or(NnError::CapacityExceeded)?;
        self.forward(obs, q)?;
        Ok(masked_argmax_f32(q, legal))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    fn bytes(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn test_dot_f32_order() {
        // 11 terms: lanes 0..7 get terms 0..7, lanes 0..2 also get terms 8..10.
        let w: Vec<f32> = (1..=11).map(|i| i as f32).collect();
        let x = [1.0f32; 11];
        assert_eq!(dot_f32(&bytes(&w), &x), 66.0);
        // Order-sensitive case: terms 0 and 8 share lane 0, term 1 sits in lane 1.
        // Lane 0: 1e8 + 1 rounds to 1e8; lane 1: -1e8; total 0. Summed left to right the
        // result would be 1 (1e8 - 1e8 + ... + 1).
        let w = bytes(&[1e8, -1e8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(dot_f32(&w, &[1.0; 9]), 0.0);
        assert_eq!(dot_f32(&[], &[]), 0.0);
        // Mismatched lengths never panic.
        assert_eq!(dot_f32(&bytes(&[2.0, 3.0]), &[1.0]), 2.0);
    }

    #[test]
    fn test_layer_new_checks() {
        let w = bytes(&[0.0; 12]);
        let b = bytes(&[0.0; 3]);
        assert!(LayerF32View::new(4, 3, &w, &b).is_ok());
        assert_eq!(LayerF32View::new(3, 3, &w, &b), Err(NnError::ShapeMismatch));
        assert_eq!(
            LayerF32View::new(4, 3, &w[..47], &b),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            LayerF32View::new(4, 3, &w, &b[..8]),
            Err(NnError::ShapeMismatch)
        );
        assert_eq!(
            LayerF32View::new(MAX_WIDTH + 1, 3, &w, &b),
            Err(NnError::CapacityExceeded)
        );
        assert_eq!(
            LayerF32View::new(0, 0, &[], &[]),
            Err(NnError::ShapeMismatch)
        );
    }

    /// 2 -> 3 (ReLU) -> 2, computed by hand.
    #[test]
    fn test_tiny_forward() {
        // Hidden: W1 = [[1, 2], [-1, 0.5], [0, -3]], b1 = [0.5, 0, 1].
        let w1 = bytes(&[1.0, 2.0, -1.0, 0.5, 0.0, -3.0]);
        let b1 = bytes(&[0.5, 0.0, 1.0]);
        // Output: W2 = [[1, -1, 2], [0.25, 1, 0]], b2 = [0, -1].
        let w2 = bytes(&[1.0, -1.0, 2.0, 0.25, 1.0, 0.0]);
        let b2 = bytes(&[0.0, -1.0]);
        let l1 = LayerF32View::new(2, 3, &w1, &b1).unwrap();
        let l2 = LayerF32View::new(3, 2, &w2, &b2).unwrap();
        let net = MlpF32View::new(&[l1, l2]).unwrap();
        assert_eq!((net.input_dim(), net.output_dim()), (2, 2));
        // obs = [1, 0.5]: h = relu([1 + 1 + 0.5, -1 + 0.25, -1.5 + 1]) = [2.5, 0, 0]
        // q = [2.5, 0.625 - 1] = [2.5, -0.375]
        let mut q = [0.0; 2];
        net.forward(&[1.0, 0.5], &mut q).unwrap();
        assert_eq!(q, [2.5, -0.375]);
        assert_eq!(net.decide(&[1.0, 0.5], |_| true), Ok(Some(0)));
        assert_eq!(net.decide(&[1.0, 0.5], |a| a == 1), Ok(Some(1)));
        // obs = [0, 1]: h = relu([2.5, 0.5, -2]) = [2.5, 0.5, 0]; q = [2, 0.625 + 0.5 - 1]
        net.forward(&[0.0, 1.0], &mut q).unwrap();
        assert_eq!(q, [2.0, 0.125]);
        // Length errors.
        assert_eq!(net.forward(&[0.0], &mut q), Err(NnError::InputLength));
        assert_eq!(
            net.forward(&[0.0, 1.0], &mut [0.0; 3]),
            Err(NnError::OutputLength)
        );
        // Single layer forward with an activation.
        let mut h = [0.0; 3];
        l1.forward(&[1.0, 0.5], &mut h, Activation::Linear).unwrap();
        assert_eq!(h, [2.5, -0.75, -0.5]);
        assert_eq!(
            l1.forward(&[1.0], &mut h, Activation::Relu),
            Err(NnError::InputLength)
        );
    }

    #[test]
    fn test_mlp_new_checks() {
        let w = bytes(&[0.0; 12]);
        let b3 = bytes(&[0.0; 3]);
        let b4 = bytes(&[0.0; 4]);
        let a = LayerF32View::new(4, 3, &w, &b3).unwrap();
        let c = LayerF32View::new(3, 4, &w, &b4).unwrap();
        assert!(MlpF32View::new(&[a, c, a]).is_ok());
        assert_eq!(MlpF32View::new(&[a, a]), Err(NnError::ShapeMismatch));
        assert_eq!(MlpF32View::new(&[]), Err(NnError::NoLayers));
        let many = [a, c, a, c, a, c, a, c, a];
        assert_eq!(MlpF32View::new(&many), Err(NnError::CapacityExceeded));
        assert!(MlpF32View::new(&many[..8]).is_ok());
    }

    #[test]
    fn test_nan_input_relu() {
        let w = bytes(&[1.0]);
        let b = bytes(&[0.0]);
        let l = LayerF32View::new(1, 1, &w, &b).unwrap();
        let net = MlpF32View::new(&[l, l]).unwrap();
        let mut q = [1.0];
        // NaN through the hidden ReLU becomes 0.
        net.forward(&[f32::NAN], &mut q).unwrap();
        assert_eq!(q, [0.0]);
    }
}
