//! `policy-inspect` as a user runs it: a blob's report, a damaged blob named as damaged, and
//! usage errors as one line with status 1, like the other tools.

use std::path::Path;
use std::process::Command;

fn inspect(args: &[&str]) -> (Option<i32>, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_policy-inspect"))
        .args(args)
        .output()
        .expect("run policy-inspect");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn reports_blobs_and_refuses_bad_ones_and_bad_usage() {
    let good = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures/fixture-h32.bin");
    let (code, out, _) = inspect(&[good.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains("UAVQ version 3") && out.contains("scenario hash"),
        "{out}"
    );
    // One flipped byte in the version field: damaged, not "newer".
    let mut bytes = std::fs::read(&good).unwrap();
    bytes[5] ^= 0xFF;
    let bad = std::env::temp_dir().join(format!("inspect-{}.bin", std::process::id()));
    std::fs::write(&bad, &bytes).unwrap();
    let (code, _, err) = inspect(&[bad.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    assert!(
        err.starts_with("error: ") && err.contains("CRC-32 mismatch"),
        "{err}"
    );
    let _ = std::fs::remove_file(&bad);
    for args in [&[][..], &["a.bin", "b.bin"][..], &["--bogus"][..]] {
        let (code, _, err) = inspect(args);
        assert_eq!(code, Some(1), "{args:?}");
        assert!(
            err.starts_with("error: ") && err.lines().count() == 1,
            "{args:?}: {err}"
        );
    }
    let (code, out, _) = inspect(&["--version"]);
    assert_eq!(code, Some(0));
    assert!(out.starts_with("policy-inspect "), "{out}");
}
