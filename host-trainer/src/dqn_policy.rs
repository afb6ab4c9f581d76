//! Loading a trained DQN as a [`policy_core::policy::Policy`].

use std::path::Path;

use anyhow::{bail, Result};
use policy_core::policy::Policy;
use policy_core::Deployment;

/// Loads a DQN policy from a run folder or checkpoint.
pub fn load_policy(path: &Path, _dep: &Deployment) -> Result<Box<dyn Policy>> {
    bail!(
        "cannot load DQN policy from {}: this build has no DQN support yet",
        path.display()
    )
}
