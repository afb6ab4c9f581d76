//! `policy-inspect policy.bin`: header, layer dims, scenario fingerprint, CRC status and size
//! of a model blob; for a bad file, what exactly is wrong with it.

use std::process::ExitCode;

use policy_core::blob::{crc32, Blob, BlobError, ModelKind, MAGIC, VERSION};

const USAGE: &str = "usage: policy-inspect POLICY.bin\n\nPrints the header, layer dimensions, scenario fingerprint, CRC status and size of a\nmodel blob written by `host-trainer export`, or explains what is wrong with the file.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // Usage errors end as every other error of the project's tools: one line, status 1.
    let path = match args.as_slice() {
        [h] if h == "-h" || h == "--help" => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        [v] if v == "-V" || v == "--version" => {
            println!("policy-inspect {}", env!("CARGO_PKG_VERSION"));
            return ExitCode::SUCCESS;
        }
        [p] if !p.starts_with('-') => p.clone(),
        [flag] => {
            eprintln!(
                "error: unknown option `{flag}` (usage: policy-inspect POLICY.bin; see --help)"
            );
            return ExitCode::from(1);
        }
        _ => {
            eprintln!(
                "error: expected one model blob (usage: policy-inspect POLICY.bin; see --help)"
            );
            return ExitCode::from(1);
        }
    };
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: cannot read {path}: {e}");
            return ExitCode::from(1);
        }
    };
    println!("file         {path} ({} bytes)", bytes.len());
    match Blob::parse(&bytes) {
        Ok(blob) => {
            print_blob(&blob, &bytes);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {path} is not a valid model blob: {e}");
            eprintln!("       {}", explain(e, &bytes));
            ExitCode::from(1)
        }
    }
}

fn crc_status(bytes: &[u8]) -> String {
    if bytes.len() < 4 {
        return "no CRC (file shorter than 4 bytes)".into();
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = crc32(body);
    if stored == computed {
        format!("ok (0x{stored:08x})")
    } else {
        format!("MISMATCH: stored 0x{stored:08x}, computed 0x{computed:08x}")
    }
}

fn explain(e: BlobError, bytes: &[u8]) -> String {
    match e {
        BlobError::BadMagic => {
            let head: Vec<String> = bytes.iter().take(4).map(|b| format!("{b:02x}")).collect();
            let want: Vec<String> = MAGIC.iter().map(|b| format!("{b:02x}")).collect();
            format!(
                "the file starts with [{}], a model blob starts with [{}] (\"UAVQ\"); is this the right file?",
                head.join(" "),
                want.join(" ")
            )
        }
        BlobError::UnsupportedVersion(v) => format!(
            "format version {v}; this build reads version {VERSION}: re-export with a matching host-trainer"
        ),
        BlobError::Truncated => format!("the file ends early ({} bytes); it was cut short in a copy or download", bytes.len()),
        BlobError::ChecksumMismatch => format!("CRC-32 {}: the file was damaged, cut short or edited after export", crc_status(bytes)),
        BlobError::ScenarioMismatch => "the blob was exported for another scenario".into(),
        other => format!("{other} (CRC {})", crc_status(bytes)),
    }
}

/// `steps` as `value xcount` groups in order of first appearance.
fn steps_summary(steps: &[u8]) -> String {
    let mut groups: Vec<(u8, usize)> = Vec::new();
    for &k in steps {
        match groups.iter_mut().find(|(v, _)| *v == k) {
            Some((_, n)) => *n += 1,
            None => groups.push((k, 1)),
        }
    }
    let parts: Vec<String> = groups.iter().map(|(v, n)| format!("{v} x{n}")).collect();
    parts.join(", ")
}

fn print_blob(blob: &Blob<'_>, bytes: &[u8]) {
    let h = blob.header();
    let fp = blob.fingerprint();
    let kind = match blob.kind() {
        ModelKind::F32 => "f32 (reference)",
        ModelKind::Int8 => "int8 (integer-only hidden layers, int8 activations)",
        ModelKind::Int16x8 => "16x8 (integer-only hidden layers, int8 weights, 16-bit activations)",
    };
    println!("format       UAVQ version {VERSION}");
    println!("kind         {kind}");
    println!("crc-32       {}", crc_status(bytes));
    println!(
        "fingerprint  grid {}x{}, K = {} devices, U = {} UAVs, L = {} clusters, obs {} -> actions {}, scenario hash {:08x}",
        fp.grid_n, fp.grid_n, fp.devices, fp.uavs, fp.clusters, fp.obs_dim, fp.n_actions, fp.preset_hash
    );
    if blob.kind() != ModelKind::F32 {
        let (times, zero) = match blob.kind() {
            ModelKind::Int16x8 => (" x 128", "0"),
            _ => ("", "-128"),
        };
        println!(
            "input        {}{times} codes per unit of each feature (zero point {zero})",
            steps_summary(h.input_steps)
        );
        println!(
            "output scale {:.6e} per step of the i32 Q-values",
            h.output_scale
        );
    }
    let net = blob.network();
    let params = net.params();
    let dims: Vec<(usize, usize)> = (0..net.n_layers())
        .filter_map(|i| net.layer_dims(i))
        .collect();
    println!("layers       {}", dims.len());
    for (i, (a, b)) in dims.iter().enumerate() {
        let act = if i + 1 == dims.len() {
            "linear (Q-values)"
        } else {
            "ReLU"
        };
        println!("  {i:>2}  {a:>4} -> {b:<4} {act}");
    }
    println!(
        "size         {} bytes for {} parameters ({:.3} bytes/parameter)",
        blob.byte_len(),
        params,
        blob.byte_len() as f64 / params.max(1) as f64
    );
}
