//! The one way the host tools write a result file.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// Writes `bytes` to `path` so that no reader ever sees a partial file, and what `path` names
/// keeps its kind:
///
/// - a new path or a regular file: a hidden temporary file beside it (`.NAME.tmpPID`), written,
///   synced, then renamed over it; the temporary file is removed on any failure;
/// - a symbolic link: followed; the file it points to is written as above (the link stays);
/// - an existing file that is not a regular one (a device such as `/dev/null` or `/dev/full`,
///   a FIFO): written into directly, since a rename would replace the node;
/// - a directory: refused.
///
/// Missing parent folders are created. Every error names the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let target = resolve(path)?;
    match fs::metadata(&target) {
        Ok(m) if m.is_dir() => bail!("cannot write {}: it is a directory", path.display()),
        Ok(m) if !m.is_file() => {
            let mut f = OpenOptions::new()
                .write(true)
                .open(&target)
                .with_context(|| format!("cannot open {}", path.display()))?;
            return f
                .write_all(bytes)
                .and_then(|()| f.flush())
                .with_context(|| format!("cannot write {}", path.display()));
        }
        _ => {}
    }
    let name = target
        .file_name()
        .with_context(|| format!("cannot write {}: no file name", path.display()))?;
    let dir = target
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    if let Some(n) = name.to_str() {
        remove_stale_temporaries(dir, &format!(".{n}.tmp"));
    }
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = Temp(dir.join(tmp_name));
    let write = || -> std::io::Result<()> {
        let mut f = File::create(&tmp.0)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    write().with_context(|| format!("cannot write {}", path.display()))?;
    fs::rename(&tmp.0, &target).with_context(|| format!("cannot write {}", path.display()))?;
    std::mem::forget(tmp);
    Ok(())
}

/// Removes the files `PREFIXPID` in `dir` whose process `PID` no longer exists: temporaries
/// of a writer that was killed before it could rename or remove them (a `latest.ckpt` of
/// 50 MB, a frame file). Live writers' temporaries are left alone. Linux only (`/proc`);
/// elsewhere nothing is removed.
pub fn remove_stale_temporaries(dir: &Path, prefix: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(prefix)) else {
            continue;
        };
        let dead = pid.parse::<u32>().is_ok() && !Path::new("/proc").join(pid).exists();
        if dead && e.file_type().is_ok_and(|t| t.is_file()) {
            let _ = fs::remove_file(e.path());
        }
    }
}

/// Checks a command's output files before it does any work, so that a bad path never costs
/// a finished computation and an output never destroys data:
///
/// - no output may be one of the `inputs` (the same file, by any path: a `--json` naming the
///   scenario, an export over its own checkpoint);
/// - no two outputs may be the same file (one would silently replace the other);
/// - each output must be writable: not a directory, and a file can be created in its folder
///   (or in the nearest existing folder above it, which the write will create).
///
/// Each entry is `(flag, path)`, the flag naming it in the error; a `None` path (a flag not
/// given) is skipped. Outputs that exist and are not regular files (`/dev/null`, a FIFO) are
/// exempt from the first two rules.
pub fn check_outputs(
    inputs: &[(&str, Option<&Path>)],
    outputs: &[(&str, Option<&Path>)],
) -> Result<()> {
    let special = |p: &Path| fs::metadata(p).is_ok_and(|m| !m.is_file() && !m.is_dir());
    let inputs: Vec<(&str, PathBuf)> = inputs
        .iter()
        .filter_map(|&(f, p)| identity(p?).map(|id| (f, id)))
        .collect();
    let mut seen: Vec<(&str, PathBuf)> = Vec::new();
    for (flag, path) in outputs.iter().filter_map(|&(f, p)| Some((f, p?))) {
        if path.as_os_str().is_empty() {
            bail!("{flag}: the path is empty");
        }
        if fs::metadata(path).is_ok_and(|m| m.is_dir()) {
            bail!("{flag} {}: is a directory, not a file", path.display());
        }
        if special(path) {
            continue;
        }
        let Some(id) = identity(path) else {
            continue;
        };
        if let Some((what, _)) = inputs.iter().find(|(_, i)| *i == id) {
            bail!(
                "{flag} {} would overwrite the {what} input: name another file",
                path.display()
            );
        }
        if let Some((other, _)) = seen.iter().find(|(_, o)| *o == id) {
            bail!(
                "{flag} and {other} name the same file {}: name another one",
                path.display()
            );
        }
        probe_writable(flag, path, &id)?;
        seen.push((flag, id));
    }
    Ok(())
}

/// The file a write to `p` lands on, independent of how `p` is written: through symbolic
/// links (as [`write_atomic`] follows them), its canonical path; for a file that does not
/// exist yet, its nearest existing folder's canonical path and the rest of `p`, `..` taken
/// by text (parts that do not exist yet cannot be links).
fn identity(p: &Path) -> Option<PathBuf> {
    let p = resolve(p).ok()?;
    if let Ok(c) = fs::canonicalize(&p) {
        return Some(c);
    }
    let abs = std::path::absolute(&p).ok()?;
    let parts: Vec<std::path::Component> = abs.components().collect();
    let mut existing = PathBuf::new();
    let mut k = 0;
    for (i, c) in parts.iter().enumerate() {
        let next = existing.join(c);
        if !next.exists() {
            break;
        }
        existing = next;
        k = i + 1;
    }
    let mut out = fs::canonicalize(&existing).ok()?;
    for c in parts.get(k..).unwrap_or(&[]) {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    Some(out)
}

/// Creates and removes a hidden file in the folder the write to `path` lands in (its
/// [`identity`] `id`), or, where that does not exist yet, the nearest existing folder above.
fn probe_writable(flag: &str, path: &Path, id: &Path) -> Result<()> {
    let Some(dir) = id.ancestors().skip(1).find(|d| d.exists()) else {
        bail!("{flag} {}: no folder to write it in", path.display());
    };
    if !dir.is_dir() {
        bail!(
            "{flag} {}: {} is not a folder",
            path.display(),
            dir.display()
        );
    }
    let probe = Temp(dir.join(format!(".write-probe.tmp{}", std::process::id())));
    File::create(&probe.0)
        .with_context(|| format!("{flag} {}: cannot write there", path.display()))?;
    Ok(())
}

/// The largest model blob the host tools read: about twice the largest the format holds (8 f32
/// layers of 512 x 512).
pub const MAX_BLOB_BYTES: u64 = 16 << 20;

/// Reads at most `max` bytes of `path` (a scenario, a blob, a frame file): a larger input,
/// such as `/dev/zero`, is an error naming the file, not an unbounded allocation. `what` names
/// the expected kind of file in the message.
pub fn read_capped(path: &Path, max: u64, what: &str) -> Result<Vec<u8>> {
    use std::io::Read;
    let f = File::open(path).with_context(|| format!("cannot read {what} {}", path.display()))?;
    let mut bytes = Vec::new();
    f.take(max + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read {what} {}", path.display()))?;
    if bytes.len() as u64 > max {
        bail!(
            "{} is larger than {max} bytes: not a {what}",
            path.display()
        );
    }
    Ok(bytes)
}

/// The path a write to `path` lands on: `path`, or the file a symbolic link points to.
fn resolve(path: &Path) -> Result<PathBuf> {
    let mut p = path.to_path_buf();
    // A bounded walk: a link loop ends in an error, not a hang.
    for _ in 0..40 {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = fs::read_link(&p)
                    .with_context(|| format!("cannot read the link {}", p.display()))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            _ => return Ok(p),
        }
    }
    bail!(
        "cannot write {}: too many levels of symbolic links",
        path.display()
    )
}

/// A temporary file that is removed unless the write succeeded (then it was renamed away).
struct Temp(PathBuf);

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fsio-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    fn leftovers(d: &Path) -> Vec<String> {
        fs::read_dir(d)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp"))
            .collect()
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn reads_are_capped() {
        let err = format!(
            "{:#}",
            read_capped(Path::new("/dev/zero"), 1 << 20, "scenario file").unwrap_err()
        );
        assert!(
            err.contains("/dev/zero") && err.contains("not a scenario file"),
            "{err}"
        );
        let d = dir("cap");
        let p = d.join("small");
        fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_capped(&p, 10, "x").unwrap(), b"0123456789");
        assert!(read_capped(&p, 9, "x").is_err());
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn outputs_never_overwrite_inputs_or_each_other() {
        let d = dir("outputs");
        let input = d.join("scenario.json");
        fs::write(&input, b"{}").unwrap();
        let ins = [("--scenario", Some(input.as_path()))];
        // The same file by another path is still the input.
        let other_way = d.join("sub/../scenario.json");
        fs::create_dir_all(d.join("sub")).unwrap();
        for out in [input.clone(), other_way] {
            let err = format!(
                "{:#}",
                check_outputs(&ins, &[("--json", Some(out.as_path()))]).unwrap_err()
            );
            assert!(
                err.contains("--json") && err.contains("--scenario"),
                "{err}"
            );
        }
        assert_eq!(fs::read(&input).unwrap(), b"{}");
        // Through a folder that does not exist yet and back (`new/../scenario.json`), and
        // through a dangling link: still the input, or one output twice.
        let via_new = d.join("not-yet/../scenario.json");
        let err = format!(
            "{:#}",
            check_outputs(&ins, &[("--json", Some(via_new.as_path()))]).unwrap_err()
        );
        assert!(err.contains("--scenario"), "{err}");
        #[cfg(unix)]
        {
            let link = d.join("dangling.json");
            std::os::unix::fs::symlink("later/x.json", &link).unwrap();
            let target = d.join("later/x.json");
            let err = format!(
                "{:#}",
                check_outputs(
                    &ins,
                    &[
                        ("--json", Some(link.as_path())),
                        ("--episodes-csv", Some(target.as_path()))
                    ]
                )
                .unwrap_err()
            );
            assert!(err.contains("name the same file"), "{err}");
            fs::remove_file(&link).unwrap();
        }
        assert!(check_outputs(&ins, &[("--json", Some(Path::new("")))]).is_err());
        // Two outputs on one file, existing or not.
        let a = d.join("a.json");
        let err = format!(
            "{:#}",
            check_outputs(
                &ins,
                &[
                    ("--json", Some(a.as_path())),
                    ("--episodes-csv", Some(a.as_path()))
                ]
            )
            .unwrap_err()
        );
        assert!(err.contains("--episodes-csv and --json"), "{err}");
        // Distinct new files, also under a folder still to be created, are fine and leave
        // nothing behind.
        let deep = d.join("new/deeper/b.csv");
        check_outputs(
            &ins,
            &[
                ("--json", Some(a.as_path())),
                ("--episodes-csv", Some(deep.as_path())),
            ],
        )
        .unwrap();
        assert!(!d.join("new").exists());
        assert!(leftovers(&d).is_empty());
        // A folder is not a file.
        let err = format!(
            "{:#}",
            check_outputs(&ins, &[("--out", Some(d.as_path()))]).unwrap_err()
        );
        assert!(err.contains("directory"), "{err}");
        fs::remove_dir_all(&d).ok();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn unwritable_outputs_are_refused_and_devices_may_repeat() {
        let null = Path::new("/dev/null");
        check_outputs(
            &[("--in", Some(null))],
            &[("--json", Some(null)), ("--out", Some(null))],
        )
        .unwrap();
        let err = format!(
            "{:#}",
            check_outputs(&[], &[("--json", Some(Path::new("/proc/x")))]).unwrap_err()
        );
        assert!(err.contains("--json /proc/x"), "{err}");
    }

    #[test]
    fn writes_replace_regular_files_whole_and_create_folders() {
        let d = dir("regular");
        let p = d.join("sub/out.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"second");
        assert!(leftovers(&d.join("sub")).is_empty());
        fs::remove_dir_all(&d).ok();
    }

    #[cfg(unix)]
    #[test]
    fn links_are_followed_and_stay_links() {
        let d = dir("link");
        let target = d.join("target.json");
        fs::write(&target, b"old").unwrap();
        let link = d.join("link.json");
        std::os::unix::fs::symlink("target.json", &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(fs::read(&target).unwrap(), b"new");
        assert!(leftovers(&d).is_empty());
        fs::remove_dir_all(&d).ok();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn devices_are_written_into_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        write_atomic(Path::new("/dev/null"), b"x").unwrap();
        let err = format!(
            "{:#}",
            write_atomic(Path::new("/dev/full"), b"x").unwrap_err()
        );
        assert!(err.contains("/dev/full"), "{err}");
        for dev in ["/dev/null", "/dev/full"] {
            assert!(
                fs::metadata(dev).unwrap().file_type().is_char_device(),
                "{dev}"
            );
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_written_into() {
        use std::os::unix::fs::FileTypeExt;
        let d = dir("fifo");
        let fifo = d.join("pipe");
        let ok = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "mkfifo");
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || fs::read(&fifo).unwrap())
        };
        write_atomic(&fifo, b"through the pipe").unwrap();
        assert_eq!(reader.join().unwrap(), b"through the pipe");
        assert!(fs::metadata(&fifo).unwrap().file_type().is_fifo());
        assert!(leftovers(&d).is_empty());
        fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn temporaries_of_dead_writers_are_removed() {
        let d = std::env::temp_dir().join(format!("fsio-stale-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        // Above any pid_max: never a live process. PID 1 always is.
        let dead = d.join(".latest.ckpt.tmp4194305");
        let live = d.join(".latest.ckpt.tmp1");
        let other = d.join(".other.tmp4194305");
        for p in [&dead, &live, &other] {
            fs::write(p, b"x").unwrap();
        }
        write_atomic(&d.join("latest.ckpt"), b"new").unwrap();
        assert!(!dead.exists(), "a dead writer's temporary is removed");
        assert!(live.exists(), "a live writer's temporary is left alone");
        assert!(other.exists(), "another file's temporary is not touched");
        assert_eq!(fs::read(d.join("latest.ckpt")).unwrap(), b"new");
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn a_directory_is_refused_and_nothing_is_left_behind() {
        let d = dir("dir");
        let target = d.join("out");
        fs::create_dir_all(&target).unwrap();
        let err = format!("{:#}", write_atomic(&target, b"x").unwrap_err());
        assert!(err.contains("directory") && err.contains("out"), "{err}");
        assert!(leftovers(&d).is_empty());
        fs::remove_dir_all(&d).ok();
    }
}
