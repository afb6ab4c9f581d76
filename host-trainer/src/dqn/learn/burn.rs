//! The reference engine: the same learn step as the native one, in burn
//! (autodiff on the flex CPU backend, burn's Adam).
//!
//! burn's own gradient clipping (`GradientClippingConfig::Norm`) clips each parameter tensor on
//! its own; PyTorch's `clip_grad_norm_` (and the native learner) clip the global norm over all
//! parameters, so the clip is done here by hand between `backward` and the Adam step.

use burn::module::{Module, ParamId};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::store::ModuleRecord;
use burn::tensor::{Bool, Bytes, Device, Int, Tensor, TensorData};

use super::super::config::ComputeDevice;
use super::super::mlp::{bit, Mlp, PlainLayers, ShapeError};
use super::super::replay::Batch;
use super::qnet::QNet;
use super::{BurnLearnerState, StateError, StepParams};

/// Online network (autodiff), target network (plain device), burn Adam, and an `f32` mirror of
/// the online weights for acting.
pub struct BurnLearner {
    device: Device,
    online: QNet,
    target: QNet,
    optim: ModuleOptimizer,
    p: StepParams,
    mirror: Mlp,
}

fn adam(p: &StepParams) -> ModuleOptimizer {
    AdamConfig::new()
        .with_beta_1(p.beta1)
        .with_beta_2(p.beta2)
        .with_epsilon(p.eps)
        .init()
}

/// burn's device for `d`. A GPU device this build lacks the feature for cannot get here
/// ([`ComputeDevice::parse`] refuses it); should one arrive anyway, the CPU runs the step.
pub fn burn_device(d: ComputeDevice) -> Device {
    match d {
        #[cfg(feature = "cuda")]
        ComputeDevice::Cuda(i) => Device::cuda(i),
        #[cfg(feature = "wgpu")]
        ComputeDevice::Wgpu => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        _ => Device::flex(),
    }
}

impl BurnLearner {
    /// A learner starting from `online` (the target a copy), on `device`.
    pub fn new(online: &Mlp, p: StepParams, device: ComputeDevice) -> Self {
        let device = burn_device(device).autodiff();
        let layers = online.to_layers();
        let online_net = QNet::from_layers(&layers, &device).expect("valid network");
        let target = QNet::from_layers(&layers, &device.clone().inner()).expect("valid network");
        Self {
            device,
            online: online_net,
            target,
            optim: adam(&p),
            p,
            mirror: online.clone(),
        }
    }

    /// The `f32` copy of the online network (synchronised after every learn step).
    pub fn online(&self) -> &Mlp {
        &self.mirror
    }

    /// The online network as a burn module.
    pub fn online_module(&self) -> &QNet {
        &self.online
    }

    /// Target weights.
    pub fn target_layers(&self) -> PlainLayers {
        self.target.to_layers()
    }

    /// `target = tau * online + (1 - tau) * target`; `tau = 1` copies.
    pub fn update_target(&mut self, tau: f32) {
        let online = self.online.valid();
        self.target = if tau >= 1.0 {
            online
        } else {
            self.target.clone().blend_from(&online, tau)
        };
    }

    /// One learn step on `batch`; returns the mean Huber loss before the update.
    pub fn learn(&mut self, batch: &Batch) -> f32 {
        let (b, d) = (batch.size, batch.obs_dim);
        let plain = self.device.clone().inner();

        // TD target without a graph.
        let next = Tensor::<2>::from_data(
            TensorData::new(batch.states[b * d..2 * b * d].to_vec(), [b, d]),
            &plain,
        );
        let q_target_next = self.target.forward(next.clone());
        let q_select = if self.p.double_dqn {
            self.online.valid().forward(next)
        } else {
            q_target_next.clone()
        };
        let y = td_targets_tensor(q_select, q_target_next, batch);
        let y = Tensor::<1>::from_data(y.into_data(), &self.device);

        // Huber loss of Q(s, a) on the online net, with the graph.
        let states = Tensor::<2>::from_data(
            TensorData::new(batch.states[..b * d].to_vec(), [b, d]),
            &self.device,
        );
        let actions: Vec<i64> = batch.actions.iter().map(|&a| a as i64).collect();
        let actions = Tensor::<2, Int>::from_data(TensorData::new(actions, [b, 1]), &self.device);
        let q = self.online.forward(states).gather(1, actions).reshape([b]);
        let loss = huber_tensor(q - y, self.p.huber_delta).mean();
        let mut grads = GradientsParams::from_grads(loss.backward(), &self.online);
        if let Some(max_norm) = self.p.max_grad_norm {
            clip_global_norm(&self.online, &mut grads, max_norm);
        }
        let loss_value: f32 = loss.into_scalar();
        self.online = self
            .optim
            .step(self.p.lr as f64, self.online.clone(), grads);
        self.mirror = Mlp::from_layers(&self.online.to_layers()).expect("valid network");
        loss_value
    }

    /// Serialises the learner (burnpack records, see [`BurnLearnerState`]).
    pub fn state(&self) -> Result<BurnLearnerState, StateError> {
        let err = |e: burn::store::RecordError| StateError(e.to_string());
        Ok(BurnLearnerState {
            online_burnpack: self
                .online
                .clone()
                .into_record()
                .into_bytes()
                .map_err(err)?
                .to_vec(),
            optim_burnpack: self.optim.into_bytes().map_err(err)?.to_vec(),
            target: self.target.to_layers(),
        })
    }

    /// Rebuilds a learner from [`state`](Self::state); `dims` are the expected layer widths.
    pub fn from_state(
        state: &BurnLearnerState,
        dims: &[usize],
        p: StepParams,
        device: ComputeDevice,
    ) -> Result<Self, StateError> {
        let err = |e: burn::store::RecordError| StateError(e.to_string());
        let device = burn_device(device).autodiff();
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(state.online_burnpack.clone()))
            .map_err(err)?;
        let online = QNet::new(dims, &device)
            .try_load_record(record)
            .map_err(err)?;
        let optim = adam(&p)
            .from_bytes(Bytes::from_bytes_vec(state.optim_burnpack.clone()))
            .map_err(err)?;
        let shape = |e: ShapeError| StateError(e.to_string());
        let target = QNet::from_layers(&state.target, &device.clone().inner()).map_err(shape)?;
        if target.dims() != dims || online.dims() != dims {
            return Err(StateError(
                "layer widths differ from the configuration".into(),
            ));
        }
        let mirror = Mlp::from_layers(&online.to_layers()).map_err(shape)?;
        Ok(Self {
            device,
            online,
            target,
            optim,
            p,
            mirror,
        })
    }
}

/// [`super::target::td_targets`] on burn tensors: `a*` is the argmax of `q_select` with the
/// illegal actions filled with `-inf`, the value comes from `q_target`; `[size, n_actions]` in,
/// `[size]` out. Terminal rows (discount 0) take `r` alone.
pub fn td_targets_tensor(q_select: Tensor<2>, q_target: Tensor<2>, batch: &Batch) -> Tensor<1> {
    let (b, na) = (batch.size, batch.n_actions);
    let device = q_select.device();
    let illegal: Vec<bool> = (0..b * na)
        .map(|k| !bit(batch.legal(k / na), k % na))
        .collect();
    let illegal = Tensor::<2, Bool>::from_data(TensorData::new(illegal, [b, na]), &device);
    let best = q_select.mask_fill(illegal, f32::NEG_INFINITY).argmax(1);
    let q_next = q_target.gather(1, best).reshape([b]);
    let rewards = Tensor::<1>::from_data(TensorData::new(batch.rewards.clone(), [b]), &device);
    let discounts = Tensor::<1>::from_data(TensorData::new(batch.discounts.clone(), [b]), &device);
    rewards + discounts * q_next
}

/// Elementwise Huber loss of residuals ([`super::target::huber`] on burn tensors).
pub fn huber_tensor(r: Tensor<1>, delta: f32) -> Tensor<1> {
    burn::nn::loss::HuberLossConfig::new(delta)
        .init()
        .forward_residuals(r)
}

/// Scales all gradients by `min(1, max_norm / (||g||_2 + 1e-6))`, the norm taken over every
/// parameter together (PyTorch `clip_grad_norm_`).
fn clip_global_norm(net: &QNet, grads: &mut GradientsParams, max_norm: f32) {
    let mut ids2: Vec<ParamId> = Vec::new();
    let mut ids1: Vec<ParamId> = Vec::new();
    for layer in net.layers() {
        ids2.push(layer.weight.id);
        if let Some(b) = &layer.bias {
            ids1.push(b.id);
        }
    }
    let mut total: Option<Tensor<1>> = None;
    let mut add = |s: Tensor<1>| {
        total = Some(match total.take() {
            Some(t) => t + s,
            None => s,
        })
    };
    for &id in &ids2 {
        if let Some(g) = grads.get::<2>(id) {
            add(g.square().sum());
        }
    }
    for &id in &ids1 {
        if let Some(g) = grads.get::<1>(id) {
            add(g.square().sum());
        }
    }
    let Some(total) = total else { return };
    let norm = total.into_scalar::<f32>().sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef >= 1.0 {
        return;
    }
    for &id in &ids2 {
        if let Some(g) = grads.remove::<2>(id) {
            grads.register(id, g.mul_scalar(coef));
        }
    }
    for &id in &ids1 {
        if let Some(g) = grads.remove::<1>(id) {
            grads.register(id, g.mul_scalar(coef));
        }
    }
}
