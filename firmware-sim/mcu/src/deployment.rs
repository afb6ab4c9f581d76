//! The deployment in flash: postcard bytes written by `build.rs` from a
//! `host-trainer scenario` JSON, decoded with `postcard::from_bytes`.

use policy_core::Deployment;

include!(concat!(env!("OUT_DIR"), "/scenario.rs"));

/// The postcard-encoded `policy_core::Deployment`.
static DEPLOYMENT: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/deployment.postcard"));

/// Decodes the embedded deployment; check it with [`check`].
///
/// Its own frame, returning postcard's result as it is (no conversion, so no further copy
/// of the 2.6 KiB value): postcard's working copies are dead once it returns.
#[inline(never)]
pub fn decode() -> Result<Deployment, postcard::Error> {
    postcard::from_bytes(DEPLOYMENT)
}

/// The decoded deployment, checked against the scenario hash `build.rs` computed.
pub fn check(decoded: &Result<Deployment, postcard::Error>) -> Result<&Deployment, &'static str> {
    match decoded {
        Ok(dep) if dep.scenario_hash() == SCENARIO_HASH => Ok(dep),
        Ok(_) => Err("scenario hash differs from the host's"),
        Err(_) => Err("postcard decode failed"),
    }
}
