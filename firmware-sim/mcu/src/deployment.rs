//! The deployment in flash: postcard bytes written by `build.rs` from a
//! `host-trainer scenario` JSON, decoded with `postcard::from_bytes`.

use policy_core::Deployment;

include!(concat!(env!("OUT_DIR"), "/scenario.rs"));

/// The postcard-encoded `policy_core::Deployment`.
static DEPLOYMENT: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/deployment.postcard"));

/// Decodes and checks the embedded deployment.
pub fn decode() -> Result<Deployment, &'static str> {
    let dep: Deployment = postcard::from_bytes(DEPLOYMENT).map_err(|_| "postcard decode failed")?;
    if dep.scenario_hash() != SCENARIO_HASH {
        return Err("scenario hash differs from the host's");
    }
    Ok(dep)
}
