//! The checked-in MAVLink codecs (`policy-core/src/wire/generated.rs`) are exactly what
//! `mavgen` generates from the vendored XML definitions: a hand edit or a generator change
//! without regenerating fails here.

use std::path::Path;
use std::process::Command;

#[test]
fn generated_codecs_are_up_to_date() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../policy-core/src/wire/generated.rs");
    let out = Command::new(env!("CARGO_BIN_EXE_mavgen"))
        .arg("--check")
        .arg(&file)
        .output()
        .expect("run mavgen");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_bad_definitions_folder_is_an_error_not_a_panic() {
    let out = Command::new(env!("CARGO_BIN_EXE_mavgen"))
        .args(["--definitions", "/nonexistent-folder"])
        .output()
        .expect("run mavgen");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: "));
}
