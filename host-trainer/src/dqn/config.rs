//! Hyperparameters of the DQN trainer (one doc line per field, CleanRL style).

use core::fmt;

use serde::{Deserialize, Serialize};

/// Which implementation runs the learn step.
///
/// Both compute the same update (tested against each other); they differ in speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Engine {
    /// Hand-written f32 forward/backward/Adam on `gemm` kernels, single thread (the fast path).
    Native,
    /// burn autodiff on the flex CPU backend with burn's Adam (the reference path; cargo
    /// feature `burn`).
    Burn,
}

impl Engine {
    /// The engines this build can run.
    #[cfg(feature = "burn")]
    pub const BUILT: &'static [Engine] = &[Engine::Native, Engine::Burn];
    /// The engines this build can run.
    #[cfg(not(feature = "burn"))]
    pub const BUILT: &'static [Engine] = &[Engine::Native];
}

/// Where burn's learn step runs (`--engine burn`; the native engine always runs on the CPU).
///
/// GPU backends are cargo features of host-trainer, off by default (each pulls in a large
/// build): `cuda` (burn's CubeCL CUDA backend; needs the NVIDIA driver and CUDA runtime at run
/// time) and `wgpu` (Vulkan / Metal / DX12 through wgpu). Acting, replay and evaluation stay on
/// the CPU in every case; only the batch's forward, backward and Adam step move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", content = "index")]
pub enum ComputeDevice {
    /// burn's pure-Rust flex CPU backend.
    #[default]
    Cpu,
    /// CUDA device `index` (feature `cuda`).
    Cuda(usize),
    /// The default wgpu adapter (feature `wgpu`).
    Wgpu,
}

impl ComputeDevice {
    /// Parses `cpu`, `cuda`, `cuda:N` or `wgpu`; says which feature a GPU device needs when this
    /// build lacks it.
    pub fn parse(s: &str) -> Result<Self, String> {
        let d = match s {
            "cpu" => Self::Cpu,
            "cuda" => Self::Cuda(0),
            "wgpu" => Self::Wgpu,
            other => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
                Some(Ok(i)) => Self::Cuda(i),
                _ => {
                    return Err(format!(
                        "unknown device `{other}` (expected cpu, cuda, cuda:N or wgpu)"
                    ))
                }
            },
        };
        let missing = match d {
            Self::Cpu => None,
            Self::Cuda(_) if !cfg!(feature = "cuda") => Some("cuda"),
            Self::Wgpu if !cfg!(feature = "wgpu") => Some("wgpu"),
            _ => None,
        };
        match missing {
            Some(f) => Err(format!(
                "device `{s}` needs burn's {f} backend, which this build does not include: rebuild \
                 with `cargo build --release -p host-trainer --features {f}`"
            )),
            None => Ok(d),
        }
    }
}

/// Initial weights of the Q-network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightInit {
    /// He (Kaiming) uniform for the ReLU layers, zero biases ([`super::Mlp::init_he`]).
    He,
    /// PyTorch's `nn.Linear` default, as the authors' code has it ([`super::Mlp::init`]).
    Torch,
}

/// How the output layer is parameterised while it learns. Every head computes the Q-values
/// linearly from the last hidden layer, so a learnt network folds into the plain layer the
/// model blob holds ([`crate::dqn::learn::native::HeadParams::fold`]); they differ in how one
/// transition's gradient spreads over the actions (native engine only).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QHead {
    /// One weight row per action.
    #[default]
    Plain,
    /// Dueling (Wang et al., 2016) on the last hidden layer: `Q(a) = V + A(a)`, so every
    /// transition also moves the state's value for all actions.
    Dueling,
    /// `Q(m, s) = V + M(m) + S(s) + A(m, s)` over the move `m` and the scheduled cluster `s`
    /// (action index `m (L + 1) + s`): a transition also moves every action with the same move
    /// and every action with the same schedule.
    Factored,
}

/// How the target network follows the online network.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum TargetUpdate {
    /// Copy the online weights every `period` learn steps (paper Alg. 1, "every O instants").
    Hard {
        /// Learn steps between copies.
        period: u64,
    },
    /// Polyak averaging after every learn step: `target = tau * online + (1 - tau) * target`.
    Soft {
        /// Interpolation factor in (0, 1].
        tau: f32,
    },
}

/// DQN hyperparameters. `Default` gives the paper's network and optimiser settings.
///
/// Exploration is linear in the global slot count (CleanRL's `linear_schedule`), but over an
/// absolute number of slots rather than a fraction of the run, so that it does not depend on how
/// the run is budgeted (episodes or wall-clock time).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Master seed; network init, exploration, replay sampling and episode seeds derive from it.
    pub seed: u64,
    /// Implementation of the learn step.
    pub engine: Engine,
    /// Where the burn engine's learn step runs (the native engine needs [`ComputeDevice::Cpu`]).
    pub device: ComputeDevice,
    /// Hidden layer widths of the Q-network, ReLU after each (paper: 64, 128, 256, 128, 128).
    pub hidden: Vec<usize>,
    /// Initial weights.
    pub init: WeightInit,
    /// Replay buffer capacity in transitions (one transition per agent decision).
    pub buffer_size: usize,
    /// Transitions sampled (uniformly, with replacement) per learn step.
    pub batch_size: usize,
    /// Discount factor per slot.
    pub gamma: f32,
    /// Steps of the return before bootstrapping (1 = one-step Q-learning; n counts the agent's
    /// own decisions, the discount is `gamma` per slot).
    pub n_step: u32,
    /// Adam learning rate.
    pub learning_rate: f32,
    /// Adam first-moment decay.
    pub adam_beta1: f32,
    /// Adam second-moment decay.
    pub adam_beta2: f32,
    /// Adam denominator epsilon (PyTorch default 1e-8; burn's own default is 1e-5).
    pub adam_eps: f32,
    /// Huber loss threshold on the TD error (1 = smooth L1, as in PyTorch).
    pub huber_delta: f32,
    /// Clip the global L2 norm of the gradient (PyTorch `clip_grad_norm_`); `None` disables.
    pub max_grad_norm: Option<f32>,
    /// Double DQN target (argmax from the online net, value from the target net); false = max of target.
    pub double_dqn: bool,
    /// Target network update rule.
    pub target_update: TargetUpdate,
    /// Exploration rate at slot 0.
    pub start_e: f32,
    /// Exploration rate after `exploration_slots` slots.
    pub end_e: f32,
    /// Slots over which epsilon falls linearly from `start_e` to `end_e`.
    pub exploration_slots: u64,
    /// Slots played before the first learn step.
    pub learning_starts: u64,
    /// Learn every `train_frequency` slots.
    pub train_frequency: u64,
    /// Learn steps each time learning is due.
    pub gradient_steps: u32,
    /// Rewards are multiplied by this before they enter the replay buffer (metrics stay unscaled).
    pub reward_scale: f32,
    /// Coefficient `c` of the potential-based age shaping `Phi(s) = -c sum delta_k A_k` that
    /// [`super::WorldEnv`] applies to the learner's reward (0 = none; the optimal policy does not
    /// depend on it, see [`super::world_env`]).
    pub age_potential: f32,
    /// Added to every slot's reward before [`Self::reward_scale`] (0 = none). With terminal
    /// episode ends (`bootstrap_at_end` false) an offset `rho` turns the episode average the
    /// paper scores into a sum the learner can maximise (Dinkelbach's transform of a ratio): a
    /// slot cheaper than `rho` pays, so ending an episode early no longer does. With
    /// time-limit ends a constant offset only shifts the Q-values.
    pub reward_offset: f32,
    /// Treat the end of an episode as a time limit and bootstrap from the state it ends in
    /// ([`super::WorldEnv::with_truncation`]); false makes it terminal (no bootstrap).
    pub bootstrap_at_end: bool,
    /// Of the exploratory decisions (probability epsilon), the fraction that take the
    /// environment's guide action ([`super::MultiAgentEnv::guide_action`]; for
    /// [`super::WorldEnv`] the Tour baseline) instead of a uniformly random legal one. 0 = plain
    /// epsilon-greedy. Q-learning is off-policy: the guide only changes which transitions the
    /// buffer holds, not what the network learns to estimate.
    pub guide_fraction: f32,
    /// Parameterisation of the output layer while learning (the exported network is plain).
    pub head: QHead,
}

/// Slots of the default training budget (about 10 minutes on one core of the 2-core
/// development machine with the paper preset and network; docs/RESULTS.md has measured times).
pub const DEFAULT_SLOTS: u64 = 600_000;

/// The trainer's one set of defaults, tuned on the paper preset for [`DEFAULT_SLOTS`] slots.
/// What chose each value that is not the paper's or CleanRL's is in docs/TRAINING.md
/// ("Defaults"); in short (one training run per setting, held-out best score
/// `age + lambda power`):
///
/// - the paper's network (64, 128, 256, 128, 128), He-initialised ([`super::Mlp::init_he`]:
///   with PyTorch's default init and five hidden layers the initial Q-values hardly depend on
///   the observation); Adam with the paper's lr 1e-4; Double DQN; Huber loss; clipping at
///   norm 10; batch 64; one learn step per slot;
/// - `bootstrap_at_end`: episode ends are time limits (as terminal states, with every reward
///   negative, they paid the policy for ending paper episodes early: it hovered and ended them
///   after 37–39 slots instead of GA's 55);
/// - `gamma` 0.8: at lambda = 25, gamma 0.99 / 0.95 / 0.9 / 0.8 / 0.7 reached 8.82 / 7.56 /
///   7.26 / 7.12 / 7.12 (with time-limit ends and 0.99 the Q-values are 20 times larger);
/// - `guide_fraction` 0.8: at lambda = 25, 0.5 took the score from 7.12 to 6.99; at
///   lambda = 3, 0.8 instead of 0.5 took the best held-out age from 6.481 to 6.381;
/// - `n_step` 3; `exploration_slots` half of [`DEFAULT_SLOTS`] (with a short schedule the
///   greedy policy locks onto a few clusters before the network knows which are old);
///   `learning_starts` 5 000; hard target copies every 1 000 learn steps; `reward_scale` 0.2
///   (per-slot rewards of about -1 put TD errors in Huber's quadratic range); no shaping;
/// - `head` plain: in paper mode (λ = 10) the dueling and factored heads traded age for power
///   against it; on missions the factored head dominates it, so the reproduction's flight runs
///   use that one (docs/TRAINING.md, "Output heads").
impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            engine: Engine::Native,
            device: ComputeDevice::Cpu,
            hidden: vec![64, 128, 256, 128, 128],
            init: WeightInit::He,
            buffer_size: 100_000,
            batch_size: 64,
            gamma: 0.8,
            n_step: 3,
            learning_rate: 1e-4,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            huber_delta: 1.0,
            max_grad_norm: Some(10.0),
            double_dqn: true,
            target_update: TargetUpdate::Hard { period: 1_000 },
            start_e: 1.0,
            end_e: 0.05,
            exploration_slots: DEFAULT_SLOTS / 2,
            learning_starts: 5_000,
            train_frequency: 1,
            gradient_steps: 1,
            reward_scale: 0.2,
            age_potential: 0.0,
            reward_offset: 0.0,
            bootstrap_at_end: true,
            guide_fraction: 0.8,
            head: QHead::Plain,
        }
    }
}

/// A configuration value that cannot be trained with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// `hidden` is empty or has a zero width.
    BadHidden,
    /// `batch_size` is zero or larger than `buffer_size`.
    BadBatch,
    /// `gamma` is outside [0, 1].
    BadGamma,
    /// A learning-rate, Adam, Huber or clipping parameter is not positive and finite.
    BadOptimizer,
    /// Epsilon or the guide fraction outside [0, 1].
    BadEpsilon,
    /// Hard period zero or soft tau outside (0, 1].
    BadTargetUpdate,
    /// `train_frequency` or `n_step` is zero.
    BadFrequency,
    /// A GPU device with the native engine (it runs on the CPU only).
    DeviceNeedsBurn,
    /// The burn engine in a build without the `burn` feature.
    BurnNotBuilt,
    /// More layers or wider layers than the model blob holds.
    NotExportable,
    /// `reward_scale` not in `(0, 1e6]`.
    BadRewardScale,
    /// `reward_offset` not finite or of magnitude above 1e6.
    BadRewardOffset,
    /// A dueling or factored head with the burn engine (the native engine has them).
    HeadNeedsNative,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BadHidden => "hidden layers must be non-empty with non-zero widths",
            Self::BadBatch => "batch_size must be in 1..=buffer_size",
            Self::BadGamma => "gamma must be in [0, 1]",
            Self::BadOptimizer => {
                "learning rate, Adam, Huber and clipping parameters must be positive"
            }
            Self::BadEpsilon => "start_e, end_e and guide_fraction must be in [0, 1]",
            Self::BadTargetUpdate => "target update needs period >= 1 or tau in (0, 1]",
            Self::BadFrequency => "train_frequency, gradient_steps and n_step must be >= 1",
            Self::NotExportable => {
                "the network must have at most 7 hidden layers of at most policy-core's MAX_WIDTH (512) units, the most a model blob holds"
            }
            Self::BadRewardScale => "reward_scale must be a positive number of at most 1e6",
            Self::BadRewardOffset => "reward_offset must be a number within [-1e6, 1e6]",
            Self::HeadNeedsNative => {
                "a dueling or factored head needs the native engine (head \"plain\" with burn)"
            }
            Self::DeviceNeedsBurn => {
                "the native engine runs on the CPU only: use --engine burn for a GPU device"
            }
            Self::BurnNotBuilt => {
                "the burn engine is not in this build: rebuild host-trainer with `--features burn`"
            }
        })
    }
}

impl std::error::Error for ConfigError {}

impl DqnConfig {
    /// The network and batch of the authors' public code (`reference-code` preset): two hidden
    /// layers of 256; one batch of 64 per slot stands for their 2 agents x batch 32.
    pub fn reference_code() -> Self {
        Self {
            hidden: vec![256, 256],
            ..Self::default()
        }
    }

    /// Epsilon at global slot `slot`: linear from `start_e` to `end_e` over `exploration_slots`,
    /// constant afterwards.
    pub fn epsilon(&self, slot: u64) -> f32 {
        if self.exploration_slots == 0 || slot >= self.exploration_slots {
            return self.end_e;
        }
        let frac = slot as f64 / self.exploration_slots as f64;
        (self.start_e as f64 + (self.end_e as f64 - self.start_e as f64) * frac) as f32
    }

    /// Layer widths from input to output: `[obs_dim, hidden.., n_actions]`.
    pub fn layer_dims(&self, obs_dim: usize, n_actions: usize) -> Vec<usize> {
        let mut dims = Vec::with_capacity(self.hidden.len() + 2);
        dims.push(obs_dim);
        dims.extend_from_slice(&self.hidden);
        dims.push(n_actions);
        dims
    }

    /// Checks every field; a valid config cannot make the trainer panic.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |x: f32| x.is_finite() && x > 0.0;
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(ConfigError::BadHidden);
        }
        // What the model blob (and the flight controller) can hold: refused before training,
        // not after it (and before a width allocates gigabytes).
        if self.hidden.len() + 1 > policy_core::nn::MAX_LAYERS
            || self.hidden.iter().any(|&w| w > policy_core::nn::MAX_WIDTH)
        {
            return Err(ConfigError::NotExportable);
        }
        if self.batch_size == 0 || self.batch_size > self.buffer_size {
            return Err(ConfigError::BadBatch);
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(ConfigError::BadGamma);
        }
        let betas_ok =
            (0.0..1.0).contains(&self.adam_beta1) && (0.0..1.0).contains(&self.adam_beta2);
        if !pos(self.learning_rate)
            || !pos(self.adam_eps)
            || !betas_ok
            || !pos(self.huber_delta)
            || self.max_grad_norm.is_some_and(|m| !pos(m))
            || !self.age_potential.is_finite()
        {
            return Err(ConfigError::BadOptimizer);
        }
        if !(self.reward_offset.is_finite() && self.reward_offset.abs() <= 1e6) {
            return Err(ConfigError::BadRewardOffset);
        }
        if !pos(self.reward_scale) || self.reward_scale > 1e6 {
            return Err(ConfigError::BadRewardScale);
        }
        if self.gradient_steps == 0 {
            return Err(ConfigError::BadFrequency);
        }
        if !(0.0..=1.0).contains(&self.start_e)
            || !(0.0..=1.0).contains(&self.end_e)
            || !(0.0..=1.0).contains(&self.guide_fraction)
        {
            return Err(ConfigError::BadEpsilon);
        }
        match self.target_update {
            TargetUpdate::Hard { period: 0 } => return Err(ConfigError::BadTargetUpdate),
            TargetUpdate::Soft { tau } if !(tau > 0.0 && tau <= 1.0) => {
                return Err(ConfigError::BadTargetUpdate)
            }
            _ => {}
        }
        if self.train_frequency == 0 || self.n_step == 0 {
            return Err(ConfigError::BadFrequency);
        }
        if self.engine == Engine::Native && self.device != ComputeDevice::Cpu {
            return Err(ConfigError::DeviceNeedsBurn);
        }
        if self.engine == Engine::Burn && !cfg!(feature = "burn") {
            return Err(ConfigError::BurnNotBuilt);
        }
        if self.engine == Engine::Burn && self.head != QHead::Plain {
            return Err(ConfigError::HeadNeedsNative);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_parse_and_name_the_missing_feature() {
        assert_eq!(ComputeDevice::parse("cpu"), Ok(ComputeDevice::Cpu));
        assert!(ComputeDevice::parse("tpu")
            .unwrap_err()
            .contains("unknown device"));
        assert!(ComputeDevice::parse("cuda:x").is_err());
        for (s, want, feature) in [
            ("cuda", ComputeDevice::Cuda(0), "cuda"),
            ("cuda:3", ComputeDevice::Cuda(3), "cuda"),
            ("wgpu", ComputeDevice::Wgpu, "wgpu"),
        ] {
            match ComputeDevice::parse(s) {
                Ok(d) => assert_eq!(d, want),
                Err(e) => assert!(e.contains(&format!("--features {feature}")), "{e}"),
            }
        }
        // A config written before the field existed reads as the CPU.
        let c: DqnConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c.device, ComputeDevice::Cpu);
        let j = serde_json::to_string(&ComputeDevice::Cuda(1)).unwrap();
        assert_eq!(
            serde_json::from_str::<ComputeDevice>(&j).unwrap(),
            ComputeDevice::Cuda(1)
        );
    }

    #[test]
    fn epsilon_schedule_values() {
        let cfg = DqnConfig {
            start_e: 1.0,
            end_e: 0.1,
            exploration_slots: 1000,
            ..DqnConfig::default()
        };
        assert_eq!(cfg.epsilon(0), 1.0);
        assert!((cfg.epsilon(500) - 0.55).abs() < 1e-6);
        assert!((cfg.epsilon(250) - 0.775).abs() < 1e-6);
        assert!((cfg.epsilon(999) - 0.1009).abs() < 1e-6);
        assert_eq!(cfg.epsilon(1000), 0.1);
        assert_eq!(cfg.epsilon(10_000_000), 0.1);
        let flat = DqnConfig {
            exploration_slots: 0,
            ..cfg
        };
        assert_eq!(flat.epsilon(0), 0.1);
    }

    #[test]
    fn default_is_valid_and_round_trips_through_json() {
        let cfg = DqnConfig::default();
        assert_eq!(cfg.validate(), Ok(()));
        let text = serde_json::to_string(&cfg).unwrap();
        let back: DqnConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, cfg);
        let partial: DqnConfig =
            serde_json::from_str(r#"{"seed": 7, "target_update": {"kind": "soft", "tau": 0.005}}"#)
                .unwrap();
        assert_eq!(partial.seed, 7);
        assert_eq!(partial.target_update, TargetUpdate::Soft { tau: 0.005 });
        assert_eq!(partial.hidden, cfg.hidden);
    }

    #[test]
    fn validate_names_the_bad_field() {
        let bad = |f: fn(&mut DqnConfig)| {
            let mut c = DqnConfig::default();
            f(&mut c);
            c.validate().unwrap_err()
        };
        assert_eq!(bad(|c| c.hidden.clear()), ConfigError::BadHidden);
        assert_eq!(bad(|c| c.batch_size = 0), ConfigError::BadBatch);
        assert_eq!(bad(|c| c.gamma = 1.5), ConfigError::BadGamma);
        assert_eq!(bad(|c| c.learning_rate = 0.0), ConfigError::BadOptimizer);
        assert_eq!(bad(|c| c.end_e = -0.1), ConfigError::BadEpsilon);
        assert_eq!(
            bad(|c| c.target_update = TargetUpdate::Soft { tau: 0.0 }),
            ConfigError::BadTargetUpdate
        );
        assert_eq!(bad(|c| c.train_frequency = 0), ConfigError::BadFrequency);
        assert_eq!(bad(|c| c.gradient_steps = 0), ConfigError::BadFrequency);
        assert_eq!(bad(|c| c.reward_scale = -0.2), ConfigError::BadRewardScale);
        assert_eq!(bad(|c| c.reward_scale = 1e30), ConfigError::BadRewardScale);
        assert_eq!(
            bad(|c| c.reward_offset = f32::NAN),
            ConfigError::BadRewardOffset
        );
        assert_eq!(
            bad(|c| c.reward_offset = -2e6),
            ConfigError::BadRewardOffset
        );
        assert_eq!(
            bad(|c| c.hidden = vec![100_000, 100_000]),
            ConfigError::NotExportable
        );
        assert_eq!(bad(|c| c.hidden = vec![8; 8]), ConfigError::NotExportable);
        let mut seven = DqnConfig {
            hidden: vec![8; 7],
            ..DqnConfig::default()
        };
        seven.hidden[0] = policy_core::nn::MAX_WIDTH;
        assert_eq!(
            seven.validate(),
            Ok(()),
            "the largest exportable network trains"
        );
        assert_eq!(
            bad(|c| c.device = ComputeDevice::Cuda(0)),
            ConfigError::DeviceNeedsBurn
        );
        if cfg!(feature = "burn") {
            assert_eq!(
                bad(|c| {
                    c.engine = Engine::Burn;
                    c.head = QHead::Dueling
                }),
                ConfigError::HeadNeedsNative
            );
        }
    }

    #[test]
    fn heads_read_by_name_and_default_to_plain() {
        let c: DqnConfig = serde_json::from_str(r#"{"head": "factored"}"#).unwrap();
        assert_eq!(c.head, QHead::Factored);
        let c: DqnConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c.head, QHead::Plain);
        let e = serde_json::from_str::<DqnConfig>(r#"{"head": "branching"}"#).unwrap_err();
        assert!(e.to_string().contains("unknown variant"), "{e}");
    }
}
