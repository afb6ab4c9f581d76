//! A plain `f32` copy of the Q-network: forward pass, masked argmax, weight export.
//!
//! This is what acts (batch of one, no autodiff graph) and what the native learner trains. The
//! parameters live in one flat vector, layer after layer: `W_l` stored `[in][out]` (burn's
//! `Linear` layout, so a row of activations times `W` is a row-major product) followed by `b_l`.
//! The exchange format ([`PlainLayers`]) is PyTorch's: `W` row-major `[out][in]`.

use core::fmt;

use serde::{Deserialize, Serialize};

use super::linalg::matmul;
use super::rng::Rng;

/// Weights layer by layer as `(w, b)`: `w` row-major `[out][in]`, `b` of length `out`.
pub type PlainLayers = Vec<(Vec<f32>, Vec<f32>)>;

/// A set of weights that does not describe a chain of dense layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeError {
    /// No layers, or a zero width.
    Empty,
    /// Layer `usize`'s weight length is not a multiple of its bias length.
    BadWeight(usize),
    /// Layer `usize`'s input width differs from the previous layer's output width.
    Chain(usize),
    /// The flat parameter vector's length does not match the layer widths.
    ParamCount,
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => f.write_str("no layers or a zero-width layer"),
            Self::BadWeight(l) => write!(f, "layer {l}: weight length is not out * in"),
            Self::Chain(l) => write!(
                f,
                "layer {l}: input width differs from previous output width"
            ),
            Self::ParamCount => f.write_str("parameter count does not match the layer widths"),
        }
    }
}

impl std::error::Error for ShapeError {}

/// A dense ReLU network: `dims[0]` inputs, `dims.last()` linear outputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    dims: Vec<usize>,
    params: Vec<f32>,
}

/// Number of parameters of a network with layer widths `dims`.
pub fn param_count(dims: &[usize]) -> usize {
    dims.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

/// Reusable activation buffers for [`Mlp::forward`].
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    pub(crate) acts: Vec<Vec<f32>>,
}

impl Mlp {
    /// PyTorch `nn.Linear` initialisation: `W` and `b` uniform in `+-1/sqrt(in)`, drawn layer by
    /// layer in `[out][in]` order, then `b`.
    pub fn init(dims: &[usize], rng: &mut Rng) -> Result<Self, ShapeError> {
        if dims.len() < 2 || dims.contains(&0) {
            return Err(ShapeError::Empty);
        }
        let mut layers = PlainLayers::new();
        for w in dims.windows(2) {
            let (n_in, n_out) = (w[0], w[1]);
            let bound = 1.0 / (n_in as f32).sqrt();
            let wt = (0..n_in * n_out)
                .map(|_| rng.uniform(-bound, bound))
                .collect();
            let b = (0..n_out).map(|_| rng.uniform(-bound, bound)).collect();
            layers.push((wt, b));
        }
        Self::from_layers(&layers)
    }

    /// He (Kaiming) uniform initialisation for ReLU layers: hidden `W` uniform in
    /// `+-sqrt(6 / in)` (variance `2 / in`, which keeps the activation scale through ReLU
    /// layers), the output layer's `W` in `+-1/sqrt(in)`, every bias 0; drawn in the same order as
    /// [`Mlp::init`].
    ///
    /// PyTorch's `nn.Linear` default ([`Mlp::init`]) has variance `1 / (3 in)`: each ReLU layer
    /// shrinks the input-dependent part of the activations by about 2.4 while the biases stay, so
    /// with the paper's five hidden layers the initial Q-values hardly depend on the observation
    /// and learning which cluster is old stalls (measured on the paper preset: after 20 000 learn
    /// steps of a pure regression on replayed transitions the Q-values still ignored the cluster
    /// ages with the default, and had learned a third of the dependence with this one).
    pub fn init_he(dims: &[usize], rng: &mut Rng) -> Result<Self, ShapeError> {
        if dims.len() < 2 || dims.contains(&0) {
            return Err(ShapeError::Empty);
        }
        let mut layers = PlainLayers::new();
        let last = dims.len() - 2;
        for (l, w) in dims.windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            let bound = if l == last {
                1.0 / (n_in as f32).sqrt()
            } else {
                (6.0 / n_in as f32).sqrt()
            };
            let wt = (0..n_in * n_out)
                .map(|_| rng.uniform(-bound, bound))
                .collect();
            layers.push((wt, vec![0.0; n_out]));
        }
        Self::from_layers(&layers)
    }

    /// Builds the network from exported weights (`w` row-major `[out][in]`).
    pub fn from_layers(layers: &[(Vec<f32>, Vec<f32>)]) -> Result<Self, ShapeError> {
        if layers.is_empty() {
            return Err(ShapeError::Empty);
        }
        let mut dims = Vec::with_capacity(layers.len() + 1);
        for (l, (w, b)) in layers.iter().enumerate() {
            let n_out = b.len();
            if n_out == 0 || w.is_empty() || w.len() % n_out != 0 {
                return Err(ShapeError::BadWeight(l));
            }
            let n_in = w.len() / n_out;
            if l == 0 {
                dims.push(n_in);
            } else if dims[l] != n_in {
                return Err(ShapeError::Chain(l));
            }
            dims.push(n_out);
        }
        let mut params = Vec::with_capacity(param_count(&dims));
        for (l, (w, b)) in layers.iter().enumerate() {
            let (n_in, n_out) = (dims[l], dims[l + 1]);
            for i in 0..n_in {
                params.extend((0..n_out).map(|o| w[o * n_in + i]));
            }
            params.extend_from_slice(b);
        }
        Ok(Self { dims, params })
    }

    /// Builds the network from widths and a flat parameter vector in this type's layout.
    pub fn from_flat(dims: Vec<usize>, params: Vec<f32>) -> Result<Self, ShapeError> {
        if dims.len() < 2 || dims.contains(&0) {
            return Err(ShapeError::Empty);
        }
        if params.len() != param_count(&dims) {
            return Err(ShapeError::ParamCount);
        }
        Ok(Self { dims, params })
    }

    /// Exports the weights (`w` row-major `[out][in]`, i.e. transposed from the storage).
    pub fn to_layers(&self) -> PlainLayers {
        (0..self.n_layers())
            .map(|l| {
                let (n_in, n_out) = (self.dims[l], self.dims[l + 1]);
                let (w, b) = self.layer(l);
                let mut wt = vec![0.0; n_in * n_out];
                for i in 0..n_in {
                    for o in 0..n_out {
                        wt[o * n_in + i] = w[i * n_out + o];
                    }
                }
                (wt, b.to_vec())
            })
            .collect()
    }

    /// Layer widths from input to output.
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    /// Number of dense layers.
    pub fn n_layers(&self) -> usize {
        self.dims.len() - 1
    }

    /// Input width.
    pub fn n_inputs(&self) -> usize {
        self.dims[0]
    }

    /// Output width (number of actions).
    pub fn n_outputs(&self) -> usize {
        self.dims[self.dims.len() - 1]
    }

    /// All parameters, flat.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, flat, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Offset of layer `l`'s weight in the flat vector (its bias follows at `+ in * out`).
    pub(crate) fn offset(&self, l: usize) -> usize {
        param_count(&self.dims[..=l])
    }

    /// Layer `l`'s `(W [in][out], b [out])`.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (n_in, n_out) = (self.dims[l], self.dims[l + 1]);
        let off = self.offset(l);
        self.params[off..off + n_in * n_out + n_out].split_at(n_in * n_out)
    }

    /// Forward pass of `rows` inputs (`x` row-major `[rows][n_inputs]`); returns the outputs
    /// `[rows][n_outputs]`, which stay in `ws`. Every layer's activations stay in `ws` too.
    pub fn forward<'w>(&self, x: &[f32], rows: usize, ws: &'w mut Workspace) -> &'w [f32] {
        // Compiled for the best instruction set available (see `native::NativeLearner::learn`).
        struct Forward<'a> {
            net: &'a Mlp,
            x: &'a [f32],
            rows: usize,
            ws: &'a mut Workspace,
        }
        impl pulp::WithSimd for Forward<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _simd: S) {
                self.net.forward_impl(self.x, self.rows, self.ws)
            }
        }
        pulp::Arch::new().dispatch(Forward {
            net: self,
            x,
            rows,
            ws: &mut *ws,
        });
        &ws.acts[self.n_layers() - 1][..rows * self.n_outputs()]
    }

    #[inline(always)]
    fn forward_impl(&self, x: &[f32], rows: usize, ws: &mut Workspace) {
        let n_layers = self.n_layers();
        ws.acts.resize_with(n_layers, Vec::new);
        for l in 0..n_layers {
            let (n_in, n_out) = (self.dims[l], self.dims[l + 1]);
            let (done, rest) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 {
                &x[..rows * n_in]
            } else {
                &done[l - 1][..rows * n_in]
            };
            let out = &mut rest[0];
            if out.len() < rows * n_out {
                out.resize(rows * n_out, 0.0);
            }
            let out = &mut out[..rows * n_out];
            let (w, b) = self.layer(l);
            for row in out.chunks_exact_mut(n_out) {
                row.copy_from_slice(b);
            }
            matmul(rows, n_out, n_in, out, true, input, false, w, false);
            if l + 1 < n_layers {
                out.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
    }
}

/// Is bit `a` set in a packed legal mask?
#[inline]
pub fn bit(mask: &[u64], a: usize) -> bool {
    mask[a / 64] >> (a % 64) & 1 == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn export_import_round_trip_and_layout() {
        let mut rng = Rng::new(3, 0);
        let net = Mlp::init(&[3, 4, 2], &mut rng).unwrap();
        let layers = net.to_layers();
        assert_eq!(layers[0].0.len(), 12);
        assert_eq!(layers[1].1.len(), 2);
        let back = Mlp::from_layers(&layers).unwrap();
        assert_eq!(back, net);
        // w[o][i] of the export is W[i][o] of the storage.
        let (w, _) = net.layer(0);
        assert_eq!(layers[0].0[2 * 3 + 1], w[4 + 2]);
    }

    #[test]
    fn he_init_keeps_the_activation_scale_through_deep_relu_layers() {
        let dims = [57, 64, 128, 256, 128, 128, 130];
        let mut rng = Rng::new(4, 1);
        let x: Vec<f32> = (0..57 * 64).map(|_| rng.unit_f32()).collect();
        // Spread of the outputs across inputs (how much Q depends on the observation).
        let spread = |net: &Mlp| {
            let mut ws = Workspace::default();
            let y = net.forward(&x, 64, &mut ws).to_vec();
            let mean: Vec<f32> = (0..130)
                .map(|a| (0..64).map(|r| y[r * 130 + a]).sum::<f32>() / 64.0)
                .collect();
            let var: f32 = (0..64 * 130)
                .map(|k| (y[k] - mean[k % 130]).powi(2))
                .sum::<f32>()
                / (64.0 * 130.0);
            var.sqrt()
        };
        let he = Mlp::init_he(&dims, &mut Rng::new(1, 1)).unwrap();
        let torch = Mlp::init(&dims, &mut Rng::new(1, 1)).unwrap();
        assert!(he.layer(0).1.iter().all(|&b| b == 0.0));
        assert!(
            spread(&he) > 10.0 * spread(&torch),
            "{} vs {}",
            spread(&he),
            spread(&torch)
        );
    }

    #[test]
    fn forward_matches_a_hand_computation() {
        // 2 -> 2 (ReLU) -> 1.
        let layers = vec![
            (vec![1.0, -1.0, 0.5, 2.0], vec![0.0, -1.0]), // h0 = x0 - x1, h1 = 0.5 x0 + 2 x1 - 1
            (vec![3.0, 1.0], vec![0.25]),
        ];
        let net = Mlp::from_layers(&layers).unwrap();
        let mut ws = Workspace::default();
        let x = [1.0, 2.0, 2.0, 0.0];
        let y = net.forward(&x, 2, &mut ws).to_vec();
        // Row 0: h = (relu(-1), relu(3.5)) = (0, 3.5); y = 3.5 + 0.25.
        // Row 1: h = (2, 0); y = 6 + 0.25.
        assert_eq!(y, vec![3.75, 6.25]);
    }

    #[test]
    fn shape_errors_are_named() {
        assert_eq!(Mlp::from_layers(&[]), Err(ShapeError::Empty));
        assert_eq!(
            Mlp::from_layers(&[(vec![1.0; 5], vec![0.0; 2])]),
            Err(ShapeError::BadWeight(0))
        );
        let chain = [(vec![1.0; 6], vec![0.0; 2]), (vec![1.0; 3], vec![0.0; 1])];
        assert_eq!(Mlp::from_layers(&chain), Err(ShapeError::Chain(1)));
        assert_eq!(
            Mlp::from_flat(vec![2, 1], vec![0.0; 2]),
            Err(ShapeError::ParamCount)
        );
    }
}
