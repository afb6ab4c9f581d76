//! The Q-network as a burn [`Module`], with import/export in the plain [`PlainLayers`] form.
//!
//! burn's `Linear` stores its weight `[in, out]` (`y = x W + b`); the plain form is PyTorch's
//! `[out][in]`, so both directions transpose.

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};

use super::super::mlp::{PlainLayers, ShapeError};

/// Dense ReLU network `dims[0] -> hidden.. -> dims.last()` (linear output layer).
#[derive(Module, Debug)]
pub struct QNet {
    layers: Vec<Linear>,
}

impl QNet {
    /// A network with burn's default initialisation on `device`.
    pub fn new(dims: &[usize], device: &Device) -> Self {
        Self {
            layers: dims
                .windows(2)
                .map(|w| LinearConfig::new(w[0], w[1]).init(device))
                .collect(),
        }
    }

    /// A network holding `layers` (`w` row-major `[out][in]`) on `device`. On an autodiff
    /// device the parameters require gradients.
    pub fn from_layers(
        layers: &[(Vec<f32>, Vec<f32>)],
        device: &Device,
    ) -> Result<Self, ShapeError> {
        // Shape checks are shared with the plain network.
        let plain = super::super::mlp::Mlp::from_layers(layers)?;
        let dims = plain.dims();
        let layers = (0..plain.n_layers())
            .map(|l| {
                let (w, b) = plain.layer(l); // already [in][out]
                Linear {
                    weight: Param::from_data(
                        TensorData::new(w.to_vec(), [dims[l], dims[l + 1]]),
                        device,
                    ),
                    bias: Some(Param::from_data(
                        TensorData::new(b.to_vec(), [dims[l + 1]]),
                        device,
                    )),
                }
            })
            .collect();
        Ok(Self { layers })
    }

    /// The weights in plain form (`w` row-major `[out][in]`, transposed from burn's `[in, out]`).
    pub fn to_layers(&self) -> PlainLayers {
        self.layers
            .iter()
            .map(|layer| {
                let w = layer.weight.val();
                let [n_in, n_out] = w.dims();
                let w: Vec<f32> = w.into_data().try_into_vec().expect("f32 weights");
                let mut wt = vec![0.0; n_in * n_out];
                for i in 0..n_in {
                    for o in 0..n_out {
                        wt[o * n_in + i] = w[i * n_out + o];
                    }
                }
                let b = match &layer.bias {
                    Some(b) => b.val().into_data().try_into_vec().expect("f32 bias"),
                    None => vec![0.0; n_out],
                };
                (wt, b)
            })
            .collect()
    }

    /// Layer widths from input to output.
    pub fn dims(&self) -> Vec<usize> {
        let mut dims: Vec<usize> = self.layers.iter().map(|l| l.weight.dims()[0]).collect();
        dims.extend(self.layers.last().map(|l| l.weight.dims()[1]));
        dims
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// Q-values `[batch, n_actions]` of observations `[batch, obs_dim]`.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i + 1 < n {
                x = relu(x);
            }
        }
        x
    }

    /// `self = tau * online + (1 - tau) * self`, parameter by parameter (`online` on the same
    /// plain device as `self`).
    pub fn blend_from(self, online: &QNet, tau: f32) -> Self {
        let mix = |t: Tensor<2>, o: Tensor<2>| o.mul_scalar(tau).add(t.mul_scalar(1.0 - tau));
        let mix1 = |t: Tensor<1>, o: Tensor<1>| o.mul_scalar(tau).add(t.mul_scalar(1.0 - tau));
        let layers = self
            .layers
            .into_iter()
            .zip(&online.layers)
            .map(|(t, o)| Linear {
                weight: Param::from_tensor(mix(t.weight.val(), o.weight.val())),
                bias: match (&t.bias, &o.bias) {
                    (Some(tb), Some(ob)) => Some(Param::from_tensor(mix1(tb.val(), ob.val()))),
                    _ => t.bias.clone(),
                },
            })
            .collect();
        Self { layers }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dqn::mlp::{Mlp, Workspace};
    use crate::dqn::rng::Rng;

    #[test]
    fn plain_round_trip_and_same_forward_as_mlp() {
        let device = Device::flex();
        let mlp = Mlp::init(&[5, 8, 3], &mut Rng::new(1, 1)).unwrap();
        let layers = mlp.to_layers();
        let net = QNet::from_layers(&layers, &device).unwrap();
        assert_eq!(net.dims(), vec![5, 8, 3]);
        assert_eq!(net.to_layers(), layers);
        let x: Vec<f32> = (0..10).map(|i| i as f32 / 10.0).collect();
        let q: Vec<f32> = net
            .forward(Tensor::from_data(
                TensorData::new(x.clone(), [2, 5]),
                &device,
            ))
            .into_data()
            .try_into_vec()
            .unwrap();
        let want = mlp.forward(&x, 2, &mut Workspace::default()).to_vec();
        for (a, b) in q.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn export_transposes_burns_in_out_layout() {
        let device = Device::flex();
        let net = QNet::new(&[3, 2], &device);
        let w: Vec<f32> = net.layers()[0]
            .weight
            .val()
            .into_data()
            .try_into_vec()
            .unwrap(); // [in=3][out=2]
        let (wt, b) = &net.to_layers()[0];
        assert_eq!(b.len(), 2);
        for i in 0..3 {
            for o in 0..2 {
                assert_eq!(wt[o * 3 + i], w[i * 2 + o]);
            }
        }
    }
}
