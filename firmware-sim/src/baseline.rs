//! The baseline policies of `policy-core` behind one enum, so a firmware image can pick one
//! at run time without a heap (`Box<dyn Policy>`). `no_std`.
#![deny(clippy::std_instead_of_core, clippy::alloc_instead_of_core)]

use core::fmt;

use policy_core::policy::{Greedy, NearestNeighbour, Policy, QNetPolicy, RandomWalk, Tour};
use policy_core::shield::{Action, ActionMask};
use policy_core::world::World;

/// Which baseline (`--policy ga|nn|rw|tour`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BaselineKind {
    /// RW: a uniformly random legal action.
    Rw,
    /// GA: the oldest legal cluster, flying towards it.
    Ga,
    /// NN: the nearest legal cluster, random legal move.
    Nn,
    /// Tour: the hand-designed tour over the centroids.
    Tour,
}

impl BaselineKind {
    /// All kinds.
    pub const ALL: [BaselineKind; 4] = [
        BaselineKind::Rw,
        BaselineKind::Ga,
        BaselineKind::Nn,
        BaselineKind::Tour,
    ];

    /// The kind named `name` (`rw`, `ga`, `nn`, `tour`).
    pub fn from_name(name: &str) -> Option<BaselineKind> {
        BaselineKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Short name, as `host-trainer eval --policy` spells it.
    pub const fn name(self) -> &'static str {
        match self {
            BaselineKind::Rw => "rw",
            BaselineKind::Ga => "ga",
            BaselineKind::Nn => "nn",
            BaselineKind::Tour => "tour",
        }
    }
}

impl fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One of the baselines, built exactly as `host_trainer::eval::make_policy` builds it (so a
/// mission here equals `host-trainer eval` on the same seed).
///
/// Sized by its largest variant (Tour's fixed tour tables); no `Box`, since a firmware image
/// keeps it in a `static` without a heap.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Baseline {
    /// RW.
    Rw(RandomWalk),
    /// GA.
    Ga(Greedy),
    /// NN.
    Nn(NearestNeighbour),
    /// Tour.
    Tour(Tour),
    /// A trained Q-network from a model blob (int8 or f32), borrowed from flash or a buffer
    /// that lives for the whole mission.
    Qnet(QNetPolicy<'static>),
}

impl Baseline {
    /// The baseline `kind`; `lambda` parametrises Tour, `seed` the random ones (each
    /// re-derives its stream from the episode seed at [`Policy::reset`]).
    pub fn new(kind: BaselineKind, lambda: f32, seed: u64) -> Baseline {
        match kind {
            BaselineKind::Rw => Baseline::Rw(RandomWalk::new(seed)),
            BaselineKind::Ga => Baseline::Ga(Greedy),
            BaselineKind::Nn => Baseline::Nn(NearestNeighbour::new(seed)),
            BaselineKind::Tour => Baseline::Tour(Tour::new(lambda)),
        }
    }

    fn inner(&mut self) -> &mut dyn Policy {
        match self {
            Baseline::Rw(p) => p,
            Baseline::Ga(p) => p,
            Baseline::Nn(p) => p,
            Baseline::Tour(p) => p,
            Baseline::Qnet(p) => p,
        }
    }
}

impl Policy for Baseline {
    fn name(&self) -> &'static str {
        match self {
            Baseline::Rw(p) => p.name(),
            Baseline::Ga(p) => p.name(),
            Baseline::Nn(p) => p.name(),
            Baseline::Tour(p) => p.name(),
            Baseline::Qnet(p) => p.name(),
        }
    }

    fn reset(&mut self, world: &World, seed: u64) {
        self.inner().reset(world, seed)
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        self.inner().decide(world, u, mask)
    }
}
