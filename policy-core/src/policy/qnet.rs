//! A trained Q-network as a policy: observe, run the network (f32 or int8), masked argmax.
//! This is the decision path of the flight controller and of `host-trainer eval`.

use super::Policy;
use crate::blob::{Blob, BlobError};
use crate::deployment::Deployment;
use crate::nn::Network;
use crate::shield::{Action, ActionMask};
use crate::world::World;
use crate::MAX_OBS;

/// A Q-network policy over borrowed weights (zero copy from flash or a file buffer).
#[derive(Clone, Copy, Debug)]
pub struct QNetPolicy<'a> {
    net: Network<'a>,
    /// Decisions whose network evaluation failed (shape error) and fell back to the shield.
    pub failures: u32,
}

impl<'a> QNetPolicy<'a> {
    /// A policy for `net`, which must take `obs_dim` inputs and give `n_actions` outputs.
    pub fn new(net: Network<'a>) -> Self {
        Self { net, failures: 0 }
    }

    /// Parses a model blob and checks that it was made for `dep`.
    pub fn from_blob(bytes: &'a [u8], dep: &Deployment) -> Result<Self, BlobError> {
        let blob = Blob::parse(bytes)?;
        blob.check_fingerprint(&dep.fingerprint())?;
        Ok(Self::new(*blob.network()))
    }

    /// The network.
    pub fn network(&self) -> &Network<'a> {
        &self.net
    }
}

impl Policy for QNetPolicy<'_> {
    fn name(&self) -> &'static str {
        match self.net {
            Network::F32(_) => "dqn",
            Network::Int8(_) => "dqn-int8",
            Network::Int16x8(_) => "dqn-16x8",
        }
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let mut obs = [0.0f32; MAX_OBS];
        let n = world.observe(u, &mut obs);
        let l = world.n_clusters();
        let choice = obs
            .get(..n)
            .ok_or(crate::nn::NnError::InputLength)
            .and_then(|o| self.net.decide(o, |a| mask.is_legal_index(a)));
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
