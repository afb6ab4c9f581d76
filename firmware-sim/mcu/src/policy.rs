//! The policy the image flies, behind [`Policy`], with the decision markers around each
//! decision.
//!
//! Today: the baselines of `firmware_sim::baseline` (the same enum the host simulator uses,
//! built the same way). The learned policy plugs in here: a `FleetPolicy::QNet` variant
//! holding a model blob decoded from flash (`include_bytes!`, zero copy) and its int8
//! network, chosen by `policy=dqn`, once `policy-core` has its `blob` and `nn` layers.

use firmware_sim::baseline::{Baseline, BaselineKind};
use policy_core::policy::Policy;
use policy_core::shield::{Action, ActionMask};
use policy_core::world::World;

use crate::markers;

/// What the image can fly.
#[derive(Clone, Debug)]
pub enum FleetPolicy {
    /// A baseline (RW, GA, NN, Tour).
    Baseline(Baseline),
}

impl FleetPolicy {
    /// The baseline `kind`, as `firmware_sim::mission::simulate` builds it.
    pub fn baseline(kind: BaselineKind, lambda: f32, seed: u64) -> Self {
        FleetPolicy::Baseline(Baseline::new(kind, lambda, seed))
    }
}

impl Policy for FleetPolicy {
    fn name(&self) -> &'static str {
        match self {
            FleetPolicy::Baseline(p) => p.name(),
        }
    }

    fn reset(&mut self, world: &World, seed: u64) {
        match self {
            FleetPolicy::Baseline(p) => p.reset(world, seed),
        }
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        markers::decision_begin();
        let a = match self {
            FleetPolicy::Baseline(p) => p.decide(world, u, mask),
        };
        markers::decision_end();
        a
    }
}
