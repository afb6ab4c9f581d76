//! cargo-fuzz target: `Blob::parse` on arbitrary bytes must return, never panic; on `Ok`, one
//! Q-value pass and one decision must run. Goes to `fuzz/fuzz_targets/fuzz_blob.rs` with
//! `policy-core` as the fuzz crate's dependency; seed the corpus with exported blobs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use policy_core::blob::Blob;
use policy_core::nn::MAX_WIDTH;

fuzz_target!(|data: &[u8]| {
    let Ok(blob) = Blob::parse(data) else {
        return;
    };
    let net = blob.network();
    let (n_in, n_out) = (net.input_dim(), net.output_dim());
    assert!(n_in <= MAX_WIDTH && n_out <= MAX_WIDTH);
    // Observation from the input's own bytes, features in [0, 1].
    let mut obs = [0.0f32; MAX_WIDTH];
    for (o, &b) in obs.iter_mut().zip(data.iter().rev()) {
        *o = f32::from(b) / 255.0;
    }
    let obs = &obs[..n_in];
    let mut q = [0.0f32; MAX_WIDTH];
    net.q_values(obs, &mut q[..n_out])
        .expect("a parsed network runs on correctly sized buffers");
    let a = net
        .decide(obs, |i| i % 3 != 0)
        .expect("a parsed network decides");
    if let Some(a) = a {
        assert!(a < n_out && a % 3 != 0);
    }
});
