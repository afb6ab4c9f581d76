//! A trained Q-network as a policy: observe, run the network (f32, int8 or 16x8), masked
//! argmax. This is the decision path of the flight controller and of `host-trainer eval`.

use super::Policy;
use crate::blob::{Blob, BlobError};
use crate::deployment::Deployment;
use crate::nn::{Code, MlpF32View, MlpQView, Network, NnError};
use crate::shield::{Action, ActionMask};
use crate::world::World;
use crate::MAX_OBS;

/// A network a [`QNetPolicy`] can decide with: any [`Network`], or one concrete kind. A flight
/// image that knows its blob's kind holds the concrete view, so only that kind's kernels are
/// linked.
pub trait QNetwork: Copy {
    /// The policy's name: `dqn` (f32), `dqn-int8` or `dqn-16x8`.
    fn policy_name(&self) -> &'static str;
    /// The highest-Q legal action, `Ok(None)` when none is legal.
    fn decide_legal(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError>;

    /// [`QNetwork::decide_legal`] on UAV `u`'s observation of `world`. The f32 network reads
    /// [`World::observe`]; the integer networks read the same features as integer fractions
    /// ([`World::observe_fractions`]), the same action without float divisions.
    fn decide_world(
        &self,
        world: &World,
        u: usize,
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        decide_observed(self, world, u, legal)
    }
}

/// [`QNetwork::decide_legal`] on UAV `u`'s f32 observation ([`World::observe`]).
fn decide_observed<N: QNetwork>(
    net: &N,
    world: &World,
    u: usize,
    legal: impl Fn(usize) -> bool,
) -> Result<Option<usize>, NnError> {
    let mut obs = [0.0f32; MAX_OBS];
    let n = world.observe(u, &mut obs);
    let o = obs.get(..n).ok_or(NnError::InputLength)?;
    net.decide_legal(o, legal)
}

/// [`QNetwork::decide_world`] of an integer network: the observation as fractions. On a core
/// with an FPU (ARMv7E-M: the Cortex-M4F) the f32 features are cheaper and give the same
/// codes, so that build reads [`World::observe`].
fn decide_fractions<C: Code>(
    net: &MlpQView<'_, C>,
    world: &World,
    u: usize,
    legal: impl Fn(usize) -> bool,
) -> Result<Option<usize>, NnError> {
    #[cfg(policy_core_dsp)]
    {
        decide_observed(net, world, u, legal)
    }
    #[cfg(not(policy_core_dsp))]
    {
        let mut num = [0u16; MAX_OBS];
        let mut den = [0u16; MAX_OBS];
        let n = world.observe_fractions(u, &mut num);
        let m = world.observation_denominators(&mut den);
        match (num.get(..n), den.get(..m)) {
            (Some(num), Some(den)) if n == m => net.decide_fractions(num, den, legal),
            _ => Err(NnError::InputLength),
        }
    }
}

impl QNetwork for Network<'_> {
    fn policy_name(&self) -> &'static str {
        match self {
            Network::F32(n) => n.policy_name(),
            Network::Int8(n) => n.policy_name(),
            Network::Int16x8(n) => n.policy_name(),
        }
    }
    fn decide_legal(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        self.decide(obs, legal)
    }
    fn decide_world(
        &self,
        world: &World,
        u: usize,
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        match self {
            Network::F32(n) => n.decide_world(world, u, legal),
            Network::Int8(n) => decide_fractions(n, world, u, legal),
            Network::Int16x8(n) => decide_fractions(n, world, u, legal),
        }
    }
}

impl QNetwork for MlpF32View<'_> {
    fn policy_name(&self) -> &'static str {
        "dqn"
    }
    fn decide_legal(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        self.decide(obs, legal)
    }
}

impl<C: Code> QNetwork for MlpQView<'_, C> {
    fn policy_name(&self) -> &'static str {
        C::POLICY_NAME
    }
    fn decide_legal(
        &self,
        obs: &[f32],
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        self.decide(obs, legal)
    }
    fn decide_world(
        &self,
        world: &World,
        u: usize,
        legal: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, NnError> {
        decide_fractions(self, world, u, legal)
    }
}

/// A Q-network policy over borrowed weights (zero copy from flash or a file buffer); `N` is
/// [`Network`] (any kind) unless the caller fixes the kind.
#[derive(Clone, Copy, Debug)]
pub struct QNetPolicy<'a, N: QNetwork = Network<'a>> {
    net: N,
    /// Decisions whose network evaluation failed (shape error) and fell back to the shield.
    pub failures: u32,
    _borrow: core::marker::PhantomData<&'a ()>,
}

impl<'a, N: QNetwork> QNetPolicy<'a, N> {
    /// A policy for `net`, which must take `obs_dim` inputs and give `n_actions` outputs.
    pub fn new(net: N) -> Self {
        Self {
            net,
            failures: 0,
            _borrow: core::marker::PhantomData,
        }
    }

    /// The network.
    pub fn network(&self) -> &N {
        &self.net
    }
}

impl<'a> QNetPolicy<'a> {
    /// Parses a model blob and checks that it was made for `dep`.
    pub fn from_blob(bytes: &'a [u8], dep: &Deployment) -> Result<Self, BlobError> {
        let blob = Blob::parse(bytes)?;
        blob.check_fingerprint(&dep.fingerprint())?;
        Ok(Self::new(*blob.network()))
    }
}

impl<N: QNetwork> Policy for QNetPolicy<'_, N> {
    fn name(&self) -> &'static str {
        self.net.policy_name()
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let l = world.n_clusters();
        let legal = mask.legal_set();
        let choice = self.net.decide_world(world, u, |a| legal.contains(a));
        match choice {
            Ok(Some(a)) => Action::from_index(a, l).unwrap_or_else(|| mask.fallback()),
            Ok(None) => mask.fallback(),
            Err(_) => {
                self.failures = self.failures.saturating_add(1);
                mask.fallback()
            }
        }
    }
}
