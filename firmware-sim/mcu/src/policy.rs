//! The policy the image flies, behind [`Policy`], with the decision markers around each
//! decision.
//!
//! - the baselines of `firmware_sim::baseline` (feature `baselines`, on by default): the
//!   same enum the host simulator uses, built the same way;
//! - the learned policy: `policy_core::policy::QNetPolicy` over the embedded model blob
//!   (int8 or f32, [`crate::model`]), chosen by `policy=dqn`. Each decision is
//!   `World::observe` → network → masked argmax over the shield's legal actions.

#[cfg(feature = "baselines")]
use firmware_sim::baseline::{Baseline, BaselineKind};
use policy_core::policy::Policy;
use policy_core::shield::{Action, ActionMask};
use policy_core::world::World;
use policy_core::MAX_CLUSTERS;

use crate::markers;

/// What the image can fly. Sized by its largest variant (Tour's tables); no `Box` without
/// a heap.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum FleetPolicy {
    /// A baseline (RW, GA, NN, Tour).
    #[cfg(feature = "baselines")]
    Baseline(Baseline),
    /// The Q-network of the model blob in flash.
    QNet(crate::model::ModelPolicy),
}

impl FleetPolicy {
    /// The baseline `kind`, as `firmware_sim::mission::simulate` builds it.
    #[cfg(feature = "baselines")]
    pub fn baseline(kind: BaselineKind, lambda: f32, seed: u64) -> Self {
        FleetPolicy::Baseline(Baseline::new(kind, lambda, seed))
    }

    /// Decisions of the Q-network whose evaluation failed and fell back to the shield (0
    /// for a baseline; the image reports an error if it is not 0).
    pub fn failures(&self) -> u32 {
        match self {
            #[cfg(feature = "baselines")]
            FleetPolicy::Baseline(_) => 0,
            FleetPolicy::QNet(p) => p.failures,
        }
    }
}

impl Policy for FleetPolicy {
    fn name(&self) -> &'static str {
        match self {
            #[cfg(feature = "baselines")]
            FleetPolicy::Baseline(p) => p.name(),
            FleetPolicy::QNet(p) => p.name(),
        }
    }

    fn reset(&mut self, world: &World, seed: u64) {
        match self {
            #[cfg(feature = "baselines")]
            FleetPolicy::Baseline(p) => p.reset(world, seed),
            FleetPolicy::QNet(p) => p.reset(world, seed),
        }
    }

    // Not inlined into the mission loop: the decision's buffers (observation, the network's
    // activations) then occupy the stack only during a decision, not during `setup`.
    #[inline(never)]
    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        markers::decision_begin();
        let a = match self {
            #[cfg(feature = "baselines")]
            FleetPolicy::Baseline(p) => p.decide(world, u, mask),
            // `World::new` never builds more than MAX_CLUSTERS clusters; saying so here lets
            // the optimiser see that `Action::from_index(a, n_clusters)` (inside
            // `QNetPolicy::decide`) cannot divide by zero, so that panic is not linked.
            FleetPolicy::QNet(_) if world.n_clusters() > MAX_CLUSTERS => mask.fallback(),
            FleetPolicy::QNet(p) => p.decide(world, u, mask),
        };
        markers::decision_end();
        a
    }
}
