//! The learner: one interface over two engines that do not import each other.
//!
//! - [`target`]: the TD target and the Huber loss both engines use;
//! - [`native`]: hand-written `f32` backprop and Adam on `gemm` (the fast default);
//! - [`burn`] (cargo feature `burn`): burn autodiff and burn's Adam, the reference the native
//!   engine is tested against, and the way to a GPU (`cuda` / `wgpu` features).
//!
//! [`Learner`] picks the engine of a [`DqnConfig`]; [`LearnerState`] is what a checkpoint
//! stores of either.

#[cfg(feature = "burn")]
pub mod burn;
pub mod native;
#[cfg(feature = "burn")]
pub mod qnet;
pub mod target;

use super::config::{DqnConfig, Engine, QHead, WeightInit};
use super::mlp::{Mlp, PlainLayers};
use super::replay::Batch;
use super::rng::{stream, Rng};
pub use native::{AdamState, HeadParams, NativeLearner, StepTimes};
pub use target::{huber, td_targets};

/// The optimiser and loss settings of a learn step (taken from [`DqnConfig`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepParams {
    /// Adam learning rate.
    pub lr: f32,
    /// Adam first-moment decay.
    pub beta1: f32,
    /// Adam second-moment decay.
    pub beta2: f32,
    /// Adam epsilon.
    pub eps: f32,
    /// Huber threshold.
    pub huber_delta: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: Option<f32>,
    /// Double DQN target.
    pub double_dqn: bool,
    /// Parameterisation of the output layer (native engine).
    pub head: QHead,
}

impl StepParams {
    /// The learn-step settings of a configuration.
    pub fn from_config(cfg: &DqnConfig) -> Self {
        Self {
            lr: cfg.learning_rate,
            beta1: cfg.adam_beta1,
            beta2: cfg.adam_beta2,
            eps: cfg.adam_eps,
            huber_delta: cfg.huber_delta,
            max_grad_norm: cfg.max_grad_norm,
            double_dqn: cfg.double_dqn,
            head: cfg.head,
        }
    }
}

/// A learner state that could not be written or read back.
#[derive(Debug)]
pub struct StateError(pub String);

impl core::fmt::Display for StateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "learner state: {}", self.0)
    }
}

impl std::error::Error for StateError {}

/// Serialised state of the burn engine: burnpack bytes of the online net (they keep the
/// parameter ids that key the optimizer state), of the Adam state, and the plain target weights.
/// Plain data, so that a build without the `burn` feature can name what it cannot load.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BurnLearnerState {
    /// `ModuleRecord` of the online network.
    pub online_burnpack: Vec<u8>,
    /// `OptimizerRecord` of Adam (moments and step count per parameter).
    pub optim_burnpack: Vec<u8>,
    /// Target weights.
    pub target: PlainLayers,
}

/// The message for a burn-engine request in a build without the `burn` feature.
pub const NO_BURN: &str =
    "this build has no burn engine: rebuild host-trainer with `--features burn`";

/// Serialisable state of either learner.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum LearnerState {
    /// Native: both networks and the Adam moments, flat.
    Native {
        /// Online network.
        online: Mlp,
        /// Target network.
        target: Mlp,
        /// Adam moments and step count.
        adam: AdamState,
    },
    /// burn: burnpack records.
    Burn(BurnLearnerState),
    /// Native with a dueling or factored head: as `Native`, and the head's own parameters
    /// and Adam moments (the online network holds their fold). Last, so that the variants
    /// before it keep their tags in checkpoints written before it existed.
    NativeHead {
        /// Online network (its output layer the head's fold).
        online: Mlp,
        /// Target network.
        target: Mlp,
        /// Adam moments and step count of the network (the output layer's unused).
        adam: AdamState,
        /// The head.
        head: HeadParams,
    },
}

/// The learner selected by [`DqnConfig::engine`].
#[allow(clippy::large_enum_variant)]
pub enum Learner {
    /// Hand-written `f32` kernels.
    Native(NativeLearner),
    /// burn autodiff.
    #[cfg(feature = "burn")]
    Burn(burn::BurnLearner),
}

impl Learner {
    /// A fresh learner: networks initialised from the config seed (stream [`stream::INIT`]), the
    /// same initial weights for both engines.
    pub fn new(cfg: &DqnConfig, obs_dim: usize, n_actions: usize) -> Result<Self, StateError> {
        let dims = cfg.layer_dims(obs_dim, n_actions);
        let mut rng = Rng::new(cfg.seed, stream::INIT);
        let online = match cfg.init {
            WeightInit::He => Mlp::init_he(&dims, &mut rng),
            WeightInit::Torch => Mlp::init(&dims, &mut rng),
        }
        .map_err(|e| StateError(e.to_string()))?;
        Self::from_online(cfg, online)
    }

    /// A fresh learner starting from given online weights; fails only for the burn engine in a
    /// build without it.
    pub fn from_online(cfg: &DqnConfig, online: Mlp) -> Result<Self, StateError> {
        let p = StepParams::from_config(cfg);
        match cfg.engine {
            Engine::Native => Ok(Self::Native(
                NativeLearner::with_head(online, p).map_err(StateError)?,
            )),
            #[cfg(feature = "burn")]
            Engine::Burn => Ok(Self::Burn(burn::BurnLearner::new(&online, p, cfg.device))),
            #[cfg(not(feature = "burn"))]
            Engine::Burn => Err(StateError(NO_BURN.into())),
        }
    }

    /// The `f32` online network that acts.
    pub fn online(&self) -> &Mlp {
        match self {
            Self::Native(l) => l.online(),
            #[cfg(feature = "burn")]
            Self::Burn(l) => l.online(),
        }
    }

    /// Target network weights (plain form).
    pub fn target_layers(&self) -> PlainLayers {
        match self {
            Self::Native(l) => l.target().to_layers(),
            #[cfg(feature = "burn")]
            Self::Burn(l) => l.target_layers(),
        }
    }

    /// One learn step; returns the loss.
    pub fn learn(&mut self, batch: &Batch, times: Option<&mut StepTimes>) -> f32 {
        match self {
            Self::Native(l) => l.learn_timed(batch, times),
            #[cfg(feature = "burn")]
            Self::Burn(l) => l.learn(batch),
        }
    }

    /// Moves the target towards the online network (`tau = 1`: copy).
    pub fn update_target(&mut self, tau: f32) {
        match self {
            Self::Native(l) => l.update_target(tau),
            #[cfg(feature = "burn")]
            Self::Burn(l) => l.update_target(tau),
        }
    }

    /// Serialisable state.
    pub fn state(&self) -> Result<LearnerState, StateError> {
        Ok(match self {
            Self::Native(l) => match l.head() {
                None => LearnerState::Native {
                    online: l.online().clone(),
                    target: l.target().clone(),
                    adam: l.adam().clone(),
                },
                Some(h) => LearnerState::NativeHead {
                    online: l.online().clone(),
                    target: l.target().clone(),
                    adam: l.adam().clone(),
                    head: h.clone(),
                },
            },
            #[cfg(feature = "burn")]
            Self::Burn(l) => LearnerState::Burn(l.state()?),
        })
    }

    /// Rebuilds a learner; `dims` are the widths the configuration expects.
    pub fn from_state(
        state: LearnerState,
        cfg: &DqnConfig,
        dims: &[usize],
    ) -> Result<Self, StateError> {
        let p = StepParams::from_config(cfg);
        let check = |online: &Mlp, target: &Mlp, adam: &AdamState| {
            let n = online.params().len();
            if online.dims() != dims
                || target.dims() != dims
                || adam.m.len() != n
                || adam.v.len() != n
            {
                return Err(StateError(
                    "native state does not match the layer widths".into(),
                ));
            }
            Ok(())
        };
        let head_differs = |saved: QHead| {
            StateError(format!(
                "the checkpoint was trained with head {saved:?} and the configuration asks for \
                 {:?}: the head cannot change within a run",
                cfg.head
            ))
        };
        match state {
            LearnerState::Native {
                online,
                target,
                adam,
            } => {
                check(&online, &target, &adam)?;
                if cfg.head != QHead::Plain {
                    return Err(head_differs(QHead::Plain));
                }
                Ok(Self::Native(NativeLearner::from_parts(
                    online, target, adam, p,
                )))
            }
            LearnerState::NativeHead {
                online,
                target,
                adam,
                head,
            } => {
                check(&online, &target, &adam)?;
                if cfg.head != head.kind() {
                    return Err(head_differs(head.kind()));
                }
                let mut l = NativeLearner::from_parts(online, target, adam, p);
                l.set_head(head).map_err(StateError)?;
                Ok(Self::Native(l))
            }
            #[cfg(feature = "burn")]
            LearnerState::Burn(s) => Ok(Self::Burn(burn::BurnLearner::from_state(
                &s, dims, p, cfg.device,
            )?)),
            #[cfg(not(feature = "burn"))]
            LearnerState::Burn(_) => Err(StateError(NO_BURN.into())),
        }
    }
}

/// The engines against each other: the burn TD target applies the same mask, and the native
/// learn step (backward pass, clipping, Adam) computes what burn's autodiff and Adam compute.
#[cfg(all(test, feature = "burn"))]
mod cross_engine {
    use super::burn::{td_targets_tensor, BurnLearner};
    use super::native::tests::{params, random_batch};
    use super::target::tests::hand_batch;
    use super::*;
    use crate::dqn::config::ComputeDevice;
    use crate::dqn::rng::Rng;
    use ::burn::tensor::{Device, Tensor, TensorData};

    #[test]
    fn burn_target_applies_the_same_mask() {
        let (batch, q_online, q_target) = hand_batch();
        let device = Device::flex();
        let t = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [3, 3]), &device);
        let y: Vec<f32> = td_targets_tensor(t(q_online), t(q_target), &batch)
            .into_data()
            .try_into_vec()
            .unwrap();
        assert_eq!(y, vec![-1.0 + 0.9 * 20.0, -2.0, 0.0]);
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    /// The hand-written backward pass, clipping and Adam against burn's autodiff and Adam.
    fn compare_with_burn(p: StepParams, dims: &[usize], steps: usize) {
        let mut rng = Rng::new(5, 0);
        let init = Mlp::init(dims, &mut rng).unwrap();
        let mut native = NativeLearner::new(init.clone(), p);
        let mut reference = BurnLearner::new(&init, p, ComputeDevice::Cpu);
        for step in 0..steps {
            let batch = random_batch(&mut rng, 32, dims[0], *dims.last().unwrap());
            let l_native = native.learn(&batch);
            let l_burn = reference.learn(&batch);
            assert!(
                (l_native - l_burn).abs() <= 1e-4 * l_burn.abs().max(1.0),
                "step {step}: loss {l_native} vs {l_burn}"
            );
            let diff = max_diff(native.online().params(), reference.online().params());
            assert!(diff < 2e-5, "step {step}: weights differ by {diff}");
            if step == 1 {
                native.update_target(1.0);
                reference.update_target(1.0);
            }
            if step == 2 {
                native.update_target(0.3);
                reference.update_target(0.3);
            }
        }
        let target_native = native
            .target()
            .to_layers()
            .into_iter()
            .flat_map(|(w, b)| w.into_iter().chain(b))
            .collect::<Vec<_>>();
        let target_burn = reference
            .target_layers()
            .into_iter()
            .flat_map(|(w, b)| w.into_iter().chain(b))
            .collect::<Vec<_>>();
        assert!(max_diff(&target_native, &target_burn) < 2e-5);
        assert_ne!(native.online().params(), init.params(), "the weights moved");
    }

    #[test]
    fn native_step_matches_burn_autodiff_and_adam() {
        compare_with_burn(params(None, true), &[7, 16, 12, 5], 5);
    }

    #[test]
    fn native_global_norm_clipping_matches_burn() {
        // A small max norm so that clipping is active on every step.
        compare_with_burn(params(Some(0.05), true), &[7, 16, 12, 5], 5);
    }

    #[test]
    fn native_vanilla_target_matches_burn() {
        compare_with_burn(params(Some(10.0), false), &[6, 20, 70], 4);
    }
}
