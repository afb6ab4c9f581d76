//! Target detection that `cfg(target_feature)` cannot do on stable Rust: ARM's `dsp`
//! feature is unstable, so `cfg!(target_feature = "dsp")` is false even on thumbv7em.
//! ARMv7E-M (`thumbv7em-*`: Cortex-M4/M7) always has the DSP extension (SMLAD, SXTB16);
//! `policy_core_dsp` selects the int8 kernel that uses it.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(policy_core_dsp)");
    println!("cargo::rerun-if-changed=build.rs");
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumbv7em-") {
        println!("cargo::rustc-cfg=policy_core_dsp");
    }
}
