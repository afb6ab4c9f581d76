//! The run folder's CSV files as typed rows, written and read with the `csv` crate: one
//! [`MetricsRow`] per training episode in `metrics.csv`, one [`EvalRow`] per held-out greedy
//! evaluation in `eval.csv`. Every reader goes through these types; none picks columns by
//! index. Floats are written with a fixed number of decimals per column (the files' format
//! since their first version).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize, Serializer};

use crate::dqn::EpisodeMetrics;

fn fixed<S: Serializer>(s: S, v: f64, decimals: usize) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.decimals$}"))
}

fn d1<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fixed(s, *v, 1)
}

fn d2<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fixed(s, *v, 2)
}

fn d4<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fixed(s, *v, 4)
}

fn d6<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fixed(s, *v, 6)
}

fn opt_d6<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => fixed(s, *v, 6),
        None => s.serialize_none(),
    }
}

/// One training episode (`metrics.csv`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    /// Episode index (0-based).
    pub episode: u64,
    /// Slots played so far.
    pub global_slot: u64,
    /// Learn steps so far.
    pub learn_steps: u64,
    /// Sum of the episode's eq. (12) rewards (unscaled).
    #[serde(serialize_with = "d4")]
    pub reward: f64,
    /// Slots.
    pub length: u32,
    /// Ergodic age over the episode (slots).
    #[serde(serialize_with = "d4")]
    pub age: f64,
    /// Ergodic power over the episode (mW).
    #[serde(serialize_with = "d6")]
    pub power: f64,
    /// Exploration rate at the episode's last slot.
    #[serde(serialize_with = "d4")]
    pub epsilon: f64,
    /// Mean Huber loss of the episode's learn steps (empty before learning starts).
    #[serde(serialize_with = "opt_d6")]
    pub loss: Option<f64>,
    /// Slots per second over the episode.
    #[serde(serialize_with = "d1")]
    pub slots_per_s: f64,
    /// Training time of the run so far, all sessions (s).
    #[serde(serialize_with = "d1")]
    pub wall_s: f64,
}

impl MetricsRow {
    /// The row of an episode that ended `wall_s` seconds into the run.
    pub fn new(m: &EpisodeMetrics, wall_s: f64) -> Self {
        Self {
            episode: m.episode,
            global_slot: m.global_slot,
            learn_steps: m.learn_steps,
            reward: m.reward,
            length: m.length,
            age: m.age,
            power: m.power_mw,
            epsilon: f64::from(m.epsilon),
            loss: m.loss.map(f64::from),
            slots_per_s: m.slots_per_s,
            wall_s,
        }
    }
}

/// One held-out evaluation (`eval.csv`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// Slots played when it ran.
    pub global_slot: u64,
    /// Episodes finished when it ran.
    pub episode: u64,
    /// Training time so far (s).
    #[serde(serialize_with = "d1")]
    pub wall_s: f64,
    /// Ergodic age (slots), as in `host-trainer eval`.
    #[serde(serialize_with = "d4")]
    pub age: f64,
    /// Ergodic power (mW).
    #[serde(serialize_with = "d6")]
    pub power: f64,
    /// Reward per episode.
    #[serde(serialize_with = "d4")]
    pub reward: f64,
    /// Mean episode length (slots).
    #[serde(serialize_with = "d2")]
    pub length: f64,
    /// `age + lambda * power`.
    #[serde(serialize_with = "d4")]
    pub score: f64,
    /// 1 if this evaluation wrote `best.ckpt`.
    pub best: u8,
}

/// The header line of a row type's file (its field names, in order).
pub fn header<R: Serialize + Default>() -> String {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    // Serialising one row writes the header first; only the header is kept.
    let _ = w.serialize(R::default());
    let bytes = w.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    text.lines().next().unwrap_or_default().to_string()
}

/// An appending writer of rows without a header (the file has one already).
pub fn appender(file: File) -> csv::Writer<File> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(file)
}

/// Appends `row` and flushes it to the file.
pub fn append<R: Serialize>(w: &mut csv::Writer<File>, row: &R) -> Result<()> {
    w.serialize(row)?;
    w.flush()?;
    Ok(())
}

/// Every row of a CSV file with `header`; a damaged row is an error naming the file and line.
pub fn read_all<R: DeserializeOwned>(path: &Path, header: &str) -> Result<Vec<R>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse(&text, header).with_context(|| format!("{} is damaged", path.display()))
}

fn parse<R: DeserializeOwned>(text: &str, header: &str) -> Result<Vec<R>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h == header => {}
        Some(h) => bail!("its header is `{h}`, expected `{header}`"),
        None => bail!("it is empty (expected the header `{header}`)"),
    }
    lines
        .enumerate()
        .map(|(i, l)| parse_line(l).with_context(|| format!("line {}: `{l}`", i + 2)))
        .collect()
}

/// One row from one line without a header.
pub fn parse_line<R: DeserializeOwned>(line: &str) -> Result<R> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(line.as_bytes());
    match r.deserialize().next() {
        Some(row) => Ok(row?),
        None => bail!("no row"),
    }
}

/// The last complete row of a file that may be growing (the tail's last line that parses).
pub fn last_row<R: DeserializeOwned>(path: &Path) -> Option<R> {
    let mut f = File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(1024))).ok()?;
    let mut text = String::new();
    f.read_to_string(&mut text).ok()?;
    // Only lines that end in a newline are complete.
    let complete = &text[..text.rfind('\n')?];
    complete.lines().rev().find_map(|l| parse_line(l).ok())
}

/// Rewrites `path` as `header` plus the rows of its old contents that `keep` accepts (a fresh
/// file when there is none). A damaged header or row is an error: a resumed run never
/// silently drops episodes.
pub fn keep_rows<R: DeserializeOwned>(
    path: &Path,
    header: &str,
    keep: impl Fn(&R) -> bool,
) -> Result<()> {
    let mut text = format!("{header}\n");
    if let Ok(old) = std::fs::read_to_string(path) {
        let mut lines = old.lines();
        let first = lines.next();
        if first.is_some_and(|h| h != header) {
            bail!(
                "{} does not start with its header (`{header}`): the file is damaged or of another version; repair it or delete the run to start again",
                path.display()
            );
        }
        {
            for (i, l) in lines.enumerate() {
                let row: R = parse_line(l).with_context(|| {
                    format!(
                        "{} line {} is damaged (`{l}`); repair or delete the line to resume",
                        path.display(),
                        i + 2
                    )
                })?;
                if keep(&row) {
                    text.push_str(l);
                    text.push('\n');
                }
            }
        }
    }
    host_common::fsio::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode() -> EpisodeMetrics {
        EpisodeMetrics {
            episode: 3,
            global_slot: 400,
            learn_steps: 350,
            reward: -123.5,
            length: 100,
            age: 7.25,
            power_mw: 0.0123,
            epsilon: 0.5,
            loss: None,
            slots_per_s: 1000.0,
        }
    }

    fn written<R: Serialize>(row: &R) -> String {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(row).unwrap();
        String::from_utf8(w.into_inner().unwrap()).unwrap()
    }

    #[test]
    fn rows_are_written_with_fixed_decimals_and_read_back() {
        let row = MetricsRow::new(&episode(), 12.34);
        let line = written(&row);
        assert_eq!(
            line,
            "3,400,350,-123.5000,100,7.2500,0.012300,0.5000,,1000.0,12.3\n"
        );
        let back: MetricsRow = parse_line(line.trim_end()).unwrap();
        assert_eq!(back.loss, None);
        assert_eq!((back.episode, back.length, back.wall_s), (3, 100, 12.3));
        let e = EvalRow {
            global_slot: 20_000,
            episode: 370,
            wall_s: 61.25,
            age: 6.5,
            power: 0.02,
            reward: -350.0,
            length: 54.0,
            score: 7.0,
            best: 1,
        };
        assert_eq!(
            written(&e),
            "20000,370,61.2,6.5000,0.020000,-350.0000,54.00,7.0000,1\n"
        );
    }

    #[test]
    fn headers_are_the_field_names() {
        // The documented headers of the run folder are the row types' fields, in order.
        assert_eq!(header::<MetricsRow>(), crate::training::METRICS_HEADER);
        assert_eq!(header::<EvalRow>(), crate::training::EVAL_HEADER);
    }

    #[test]
    fn damaged_rows_are_named_and_never_dropped() {
        let dir = std::env::temp_dir().join(format!("rows-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("metrics.csv");
        let h = header::<MetricsRow>();
        let good = written(&MetricsRow::new(&episode(), 1.0));
        std::fs::write(&p, format!("{h}\n{good}3,x,1\n")).unwrap();
        let err = format!("{:#}", read_all::<MetricsRow>(&p, &h).unwrap_err());
        assert!(err.contains("line 3"), "{err}");
        let err = format!(
            "{:#}",
            keep_rows::<MetricsRow>(&p, &h, |_| true).unwrap_err()
        );
        assert!(err.contains("line 3") && err.contains("damaged"), "{err}");
        // A clean file keeps exactly the accepted rows, byte for byte.
        std::fs::write(&p, format!("{h}\n{good}{good}")).unwrap();
        keep_rows::<MetricsRow>(&p, &h, |r| r.episode == 3).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            format!("{h}\n{good}{good}")
        );
        keep_rows::<MetricsRow>(&p, &h, |_| false).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), format!("{h}\n"));
        // A damaged header is an error too, and the rows stay where they are.
        let damaged = format!("{}\n{good}", h.replace("episode", "episdoe"));
        std::fs::write(&p, &damaged).unwrap();
        let err = format!(
            "{:#}",
            keep_rows::<MetricsRow>(&p, &h, |_| true).unwrap_err()
        );
        assert!(err.contains("header"), "{err}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), damaged);
        // A growing file: the half-written last line is not a row.
        std::fs::write(&p, format!("{h}\n{good}4,500,3")).unwrap();
        let last: MetricsRow = last_row(&p).unwrap();
        assert_eq!(last.episode, 3);
        std::fs::remove_dir_all(&dir).ok();
    }
}
