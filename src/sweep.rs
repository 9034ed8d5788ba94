//! Resumable, shardable sweeps and Monte Carlo runs.
//!
//! A sweep is a list of independent jobs (one latency, one (μ, trial) pair, …) indexed
//! 0..N. Each job's result is written atomically to `DIR/runs/job-NNNNNN.json` as soon as it
//! completes, so an interrupted sweep resumes where it stopped when re-run with the same
//! `--out`, and a cluster can split the list with `--shard K/N` (job i belongs to shard
//! K when i mod N = K − 1). `dgnss merge` reads the run files of all shards and produces the
//! final tables and plots with the same code path a single run uses, so a merged sweep is
//! byte-identical to an unsharded one. A manifest (`DIR/manifest.json`) records what the sweep
//! is — command, scenario fingerprint, parameters, job count — so shards of different sweeps
//! are never mixed.
//!
//! Results are bit-identical for any thread count: jobs derive their seeds from the scenario
//! seed and their index, never from a shared generator, and outputs are ordered by index.

use crate::output::{ensure_dir, write_atomic, OutputError};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A slice of a sweep: the `index`-th (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number K.
    pub index: usize,
    /// Number of shards N.
    pub count: usize,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether job `job` belongs to this shard.
    pub fn owns(&self, job: usize) -> bool {
        job % self.count == self.index - 1
    }
}

impl FromStr for Shard {
    type Err = SweepError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || SweepError::BadShard(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// What a sweep is; shards and resumed runs must agree on it exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Command that produced it (`sweep-latency`, `outliers`).
    pub command: String,
    /// Scenario name.
    pub scenario: String,
    /// Fingerprint of the scenario text and seed.
    pub scenario_fingerprint: String,
    /// Command parameters (grids, trials, durations).
    pub params: serde_json::Value,
    /// Number of jobs in the whole sweep.
    pub total_jobs: usize,
}

/// Sweep failures.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// `--shard` not of the form K/N with 1 ≤ K ≤ N.
    #[error("--shard {0:?}: expected K/N with 1 <= K <= N")]
    BadShard(String),
    /// An output directory holds a different sweep.
    #[error("{dir}: holds a different sweep ({what}); use another --out or remove it")]
    ManifestMismatch {
        /// Directory.
        dir: PathBuf,
        /// Which field differs.
        what: String,
    },
    /// A run file could not be parsed.
    #[error("{path}: unreadable run file: {message}")]
    BadRunFile {
        /// File.
        path: PathBuf,
        /// Parser message.
        message: String,
    },
    /// Merge found jobs missing.
    #[error("merge: {missing} of {total} jobs missing (first missing job {first}); run the remaining shards first")]
    Incomplete {
        /// How many are missing.
        missing: usize,
        /// Total jobs.
        total: usize,
        /// First missing index.
        first: usize,
    },
    /// A job failed.
    #[error("job {job}: {message}")]
    Job {
        /// Job index.
        job: usize,
        /// What went wrong.
        message: String,
    },
    /// A flag asks for more work or memory than a sweep may take ([`MAX_GRID_POINTS`],
    /// [`MAX_JOBS`], [`MAX_FILTER_EPOCHS`]).
    #[error("{what}: {estimate}, over the limit of {limit}")]
    TooLarge {
        /// The flags and values that size the work.
        what: String,
        /// The up-front estimate.
        estimate: String,
        /// The bound it exceeds.
        limit: String,
    },
    /// A grid or list flag that is not a usable set of values.
    #[error("{what}: {why}")]
    BadValues {
        /// The flag and its value.
        what: String,
        /// What is wrong.
        why: String,
    },
    /// I/O.
    #[error(transparent)]
    Output(#[from] OutputError),
}

// ---------------------------------------------------------------------------------------
// Size limits, checked before anything is allocated or simulated.

/// Most values one grid or list flag (`--from/--to/--step`, `--mu`, `--gamma`) may expand to:
/// far beyond any figure's resolution (the seed's Fig. 2 has 17 latencies, Fig. 3 14 μ
/// values), small enough that building the grid and its job list is instant.
pub const MAX_GRID_POINTS: usize = 10_000;

/// Most jobs one sweep may hold. A 10 000-trial Fig. 3 (14 μ values: 140 000 jobs, the
/// cluster example of the README) fits; every job is one run file in `runs/`, and `merge`
/// holds every result in memory at once.
pub const MAX_JOBS: usize = 200_000;

/// Most filter-epochs one sweep may replay (jobs × filter runs per job × epochs per run).
/// The 10 000-trial Fig. 3 replays about 9·10⁸ (4 γ × 2 runs × 800 epochs per job); ten
/// times that is a cluster's week, beyond which a typo (`--trials 1000000000`) is likelier
/// than intent.
pub const MAX_FILTER_EPOCHS: f64 = 1e10;

/// Most epochs one run of a sweep may simulate: a day at 10 Hz. Every job replays the whole
/// simulated data set, which one process holds in memory.
pub const MAX_EPOCHS_PER_RUN: f64 = 864_000.0;

/// `x < limit`, false for NaN.
fn below(x: f64, limit: f64) -> bool {
    x.is_finite() && x < limit
}

/// `x <= limit`, false for NaN.
fn at_most(x: f64, limit: f64) -> bool {
    x.is_finite() && x <= limit
}

/// A flag's number as the user would write it: plain when moderate, in exponent notation when
/// huge or tiny (`1e300`, not 301 digits).
pub fn flag_value(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The inclusive grid `from, from + step, …, ≤ to` (integer steps, no accumulated rounding),
/// with its size checked against [`MAX_GRID_POINTS`] before it is built. `flag` names the
/// flags in errors (`--from 0 --to 800 --step 50`, `--mu 0:1:0.1`).
pub fn grid(flag: &str, from: f64, to: f64, step: f64) -> Result<Vec<f64>, SweepError> {
    let bad = |why: &str| SweepError::BadValues { what: flag.into(), why: why.into() };
    if !(from.is_finite() && to.is_finite() && step.is_finite()) {
        return Err(bad("every bound and the step must be finite numbers"));
    }
    if from < 0.0 || to < from || step <= 0.0 {
        return Err(bad("need 0 <= FROM <= TO and STEP > 0"));
    }
    // The 1e-9 keeps TO itself when (TO − FROM)/STEP is an integer up to rounding.
    let steps = ((to - from) / step + 1e-9).floor();
    if !below(steps, MAX_GRID_POINTS as f64) {
        return Err(SweepError::TooLarge {
            what: flag.into(),
            estimate: format!("{:.3e} grid points", steps + 1.0),
            limit: format!("{MAX_GRID_POINTS} points (sweep::MAX_GRID_POINTS)"),
        });
    }
    let values: Vec<f64> = (0..=steps as usize).map(|i| from + i as f64 * step).collect();
    if values.windows(2).any(|w| w[0] == w[1]) {
        return Err(bad("STEP is below the resolution of the values (repeated grid points)"));
    }
    Ok(values)
}

/// Check a parsed list flag: at most [`MAX_GRID_POINTS`] values, none repeated (a repeated
/// value would run the same jobs twice and draw one curve twice).
pub fn check_list(flag: &str, text: &str, values: &[f64]) -> Result<(), SweepError> {
    if values.len() > MAX_GRID_POINTS {
        return Err(SweepError::TooLarge {
            what: format!("{flag} ({} values)", values.len()),
            estimate: format!("{} values", values.len()),
            limit: format!("{MAX_GRID_POINTS} values (sweep::MAX_GRID_POINTS)"),
        });
    }
    for (i, a) in values.iter().enumerate() {
        if values[..i].contains(a) {
            return Err(SweepError::BadValues {
                what: format!("{flag} {text:?}"),
                why: format!("{a} is given twice"),
            });
        }
    }
    Ok(())
}

/// Check the up-front estimate of a sweep against [`MAX_JOBS`] and [`MAX_FILTER_EPOCHS`]
/// before its job list is built: `jobs` jobs (as a float, so that absurd products do not
/// overflow), each replaying `runs_per_job` filter runs of `epochs_per_run` epochs. `what`
/// names the flags that size it.
pub fn check_size(what: &str, jobs: f64, runs_per_job: f64, epochs_per_run: f64) -> Result<(), SweepError> {
    let work = jobs * runs_per_job * epochs_per_run;
    let estimate = format!(
        "{jobs:.3e} jobs × {runs_per_job} filter runs × {epochs_per_run:.0} epochs = {work:.3e} filter-epochs"
    );
    if !at_most(epochs_per_run, MAX_EPOCHS_PER_RUN) {
        return Err(SweepError::TooLarge {
            what: what.into(),
            estimate: format!("{epochs_per_run:.3e} epochs per run"),
            limit: format!("{MAX_EPOCHS_PER_RUN:.0} epochs per run (sweep::MAX_EPOCHS_PER_RUN)"),
        });
    }
    if !at_most(jobs, MAX_JOBS as f64) {
        return Err(SweepError::TooLarge {
            what: what.into(),
            estimate,
            limit: format!("{MAX_JOBS} jobs per sweep (sweep::MAX_JOBS)"),
        });
    }
    if !at_most(work, MAX_FILTER_EPOCHS) {
        return Err(SweepError::TooLarge {
            what: what.into(),
            estimate,
            limit: format!("{MAX_FILTER_EPOCHS:.0e} filter-epochs per sweep (sweep::MAX_FILTER_EPOCHS)"),
        });
    }
    Ok(())
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Output(OutputError { path: path.to_path_buf(), source })
}

fn run_file(dir: &Path, job: usize) -> PathBuf {
    dir.join("runs").join(format!("job-{job:06}.json"))
}

/// Fingerprint of a scenario text + seed (FNV-1a 64, hex), to tell sweeps apart.
pub fn fingerprint(text: &str, seed: u64) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.as_bytes().iter().chain(seed.to_le_bytes().iter()) {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn check_or_write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), SweepError> {
    let path = dir.join("manifest.json");
    if path.exists() {
        let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
        let existing: Manifest = serde_json::from_str(&text)
            .map_err(|e| SweepError::BadRunFile { path: path.clone(), message: e.to_string() })?;
        let what = if existing.command != manifest.command {
            Some("command")
        } else if existing.scenario_fingerprint != manifest.scenario_fingerprint {
            Some("scenario or seed")
        } else if existing.params != manifest.params {
            Some("parameters")
        } else if existing.total_jobs != manifest.total_jobs {
            Some("job count")
        } else {
            None
        };
        if let Some(w) = what {
            return Err(SweepError::ManifestMismatch { dir: dir.to_path_buf(), what: w.to_string() });
        }
        return Ok(());
    }
    let bytes = serde_json::to_vec_pretty(manifest).unwrap_or_default();
    write_atomic(&path, &bytes)?;
    Ok(())
}

/// Options shared by every sweep command.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Which slice to run.
    pub shard: Shard,
    /// Suppress the progress bar.
    pub quiet: bool,
}

/// Run the jobs of `shard` that have no result yet, in parallel, writing each result as it
/// completes. Returns how many jobs were run now (the rest were already done or belong to
/// other shards).
///
/// The run files are written (each atomically, with its fsync) by a thread of their own as
/// the jobs hand them over: an fsync waits 1–15 ms for the disk, and a job thread that waited
/// for its own left a core idle meanwhile (1602 fsyncs in `sweep-latency --step 1`, ≈ 3 s of
/// its 2-core wall time). The files and their bytes are those of a job-by-job write; a write
/// error stops the sweep (the jobs still running finish, and their results are not written),
/// and takes precedence over a job's error, as when it ended the sweep at once.
pub fn run_jobs<J, R, F>(
    dir: &Path,
    manifest: &Manifest,
    jobs: &[J],
    opts: RunOptions,
    job_fn: F,
) -> Result<usize, SweepError>
where
    J: Sync,
    R: Serialize + DeserializeOwned,
    F: Fn(usize, &J) -> Result<R, String> + Sync,
{
    ensure_dir(&dir.join("runs"))?;
    check_or_write_manifest(dir, manifest)?;
    let todo: Vec<usize> = (0..jobs.len())
        .filter(|&i| opts.shard.owns(i))
        .filter(|&i| read_run::<R>(&run_file(dir, i)).is_err())
        .collect();
    let bar = progress_bar(todo.len() as u64, opts.quiet, &manifest.command);
    let (to_writer, written) = std::sync::mpsc::channel::<(usize, Vec<u8>)>();
    let (computed, wrote) = std::thread::scope(|scope| {
        let bar = &bar;
        let writer = scope.spawn(move || -> Result<(), SweepError> {
            for (i, bytes) in written {
                write_atomic(&run_file(dir, i), &bytes)?;
                bar.inc(1);
            }
            Ok(())
        });
        let computed =
            todo.par_iter().try_for_each_with(to_writer, |to_writer, &i| -> Result<(), SweepError> {
                let r = job_fn(i, &jobs[i]).map_err(|message| SweepError::Job { job: i, message })?;
                let v = serde_json::to_value(&r)
                    .map_err(|e| SweepError::Job { job: i, message: e.to_string() })?;
                check_figures(&v).map_err(|e| SweepError::Job { job: i, message: format!("result: {e}") })?;
                let bytes =
                    serde_json::to_vec(&r).map_err(|e| SweepError::Job { job: i, message: e.to_string() })?;
                // The writer hangs up only after a write error, which it returns below.
                to_writer
                    .send((i, bytes))
                    .map_err(|_| SweepError::Job { job: i, message: "run file not written".into() })
            });
        // Every sender is dropped with the parallel loop: the writer drains what it was given.
        (computed, writer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
    });
    wrote?;
    computed?;
    bar.finish_and_clear();
    Ok(todo.len())
}

/// Largest magnitude a figure of a run file may have. Every figure is metres, seconds, a
/// percentage or a count, and 1e9 is beyond all of them (a pseudorange is 2·10⁷ m, a sweep run
/// at most [`MAX_EPOCHS_PER_RUN`] epochs): a larger value is a corrupt or hand-edited file,
/// and would overflow the pooled statistics (`std_m = 1e308` squared is infinite).
pub const MAX_FIGURE: f64 = 1e9;

/// The first figure of `v` that is not a finite number of magnitude ≤ [`MAX_FIGURE`], as
/// "field PATH = VALUE: why". JSON has no NaN or infinity; serde writes them as `null`.
pub fn check_figures(v: &serde_json::Value) -> Result<(), String> {
    fn walk(v: &serde_json::Value, at: &mut String) -> Result<(), String> {
        use serde_json::Value;
        match v {
            Value::Null => Err(format!("field {at} is null (a non-finite figure)")),
            Value::Number(n) => match n.as_f64() {
                Some(x) if x.is_finite() && x.abs() <= MAX_FIGURE => Ok(()),
                Some(x) => {
                    Err(format!("field {at} = {}: not a finite figure within ±{MAX_FIGURE:e}", flag_value(x)))
                }
                None => Err(format!("field {at} = {n}: not a finite figure within ±{MAX_FIGURE:e}")),
            },
            Value::Array(a) => a.iter().enumerate().try_for_each(|(i, x)| {
                let len = at.len();
                at.push_str(&format!("[{i}]"));
                walk(x, at)?;
                at.truncate(len);
                Ok(())
            }),
            Value::Object(o) => o.iter().try_for_each(|(k, x)| {
                let len = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                walk(x, at)?;
                at.truncate(len);
                Ok(())
            }),
            Value::Bool(_) | Value::String(_) => Ok(()),
        }
    }
    walk(v, &mut String::new())
}

fn read_value(path: &Path) -> Result<serde_json::Value, SweepError> {
    let bad = |message: String| SweepError::BadRunFile { path: path.to_path_buf(), message };
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let v: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
    check_figures(&v).map_err(bad)?;
    Ok(v)
}

fn read_run<R: DeserializeOwned>(path: &Path) -> Result<R, SweepError> {
    typed(path, read_value(path)?)
}

/// `v`, read from `path`, as a job result of type `R` (errors name the file).
pub fn typed<R: DeserializeOwned>(path: &Path, v: serde_json::Value) -> Result<R, SweepError> {
    serde_json::from_value(v)
        .map_err(|e| SweepError::BadRunFile { path: path.to_path_buf(), message: e.to_string() })
}

/// Read the manifest and every job result from one or more directories (shards of one
/// sweep), in job order. Fails if the manifests differ or a job is missing.
pub fn collect<R: DeserializeOwned>(dirs: &[PathBuf]) -> Result<(Manifest, Vec<R>), SweepError> {
    let (manifest, files) = collect_files(dirs)?;
    let results = files.into_iter().map(|(p, v)| typed(&p, v)).collect::<Result<_, _>>()?;
    Ok((manifest, results))
}

/// As [`collect`], each result still as JSON with the file it came from (so that the caller
/// picks the type from the manifest and its errors name the file). Every figure is checked
/// ([`check_figures`]); a job present in two directories with different contents, or a run
/// file that is no job of this sweep (`job-999999.json` of a 34-job sweep, a stray file),
/// is an error: it means directories of different runs were mixed, and merging would hide it.
pub fn collect_files(dirs: &[PathBuf]) -> Result<(Manifest, Vec<(PathBuf, serde_json::Value)>), SweepError> {
    let mut manifest: Option<Manifest> = None;
    for d in dirs {
        let p = d.join("manifest.json");
        let text = std::fs::read_to_string(&p).map_err(io_err(&p))?;
        let m: Manifest = serde_json::from_str(&text)
            .map_err(|e| SweepError::BadRunFile { path: p.clone(), message: e.to_string() })?;
        match &manifest {
            None => manifest = Some(m),
            Some(first) if *first != m => {
                return Err(SweepError::ManifestMismatch { dir: d.clone(), what: "manifest".into() })
            }
            Some(_) => {}
        }
    }
    let manifest = manifest.ok_or(SweepError::Incomplete { missing: 0, total: 0, first: 0 })?;
    for d in dirs {
        let runs = d.join("runs");
        let Ok(entries) = std::fs::read_dir(&runs) else { continue };
        for e in entries {
            let e = e.map_err(io_err(&runs))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue; // a `.partial.*` file of an interrupted write
            }
            let index = name.strip_prefix("job-").and_then(|n| n.strip_suffix(".json"));
            let why = match index.map(|n| (n.len() == 6, n.parse::<usize>())) {
                Some((true, Ok(i))) if i < manifest.total_jobs => continue,
                Some((true, Ok(i))) => format!(
                    "job {i} is outside this sweep's {} jobs (manifest.json); it belongs to another sweep",
                    manifest.total_jobs
                ),
                _ => "not a run file (runs/ holds job-NNNNNN.json only)".to_string(),
            };
            return Err(SweepError::BadRunFile { path: e.path(), message: why });
        }
    }
    let mut results = Vec::with_capacity(manifest.total_jobs);
    let mut missing = Vec::new();
    for i in 0..manifest.total_jobs {
        let mut found = dirs.iter().map(|d| run_file(d, i)).filter(|p| p.exists());
        match found.next() {
            Some(p) => {
                for other in found {
                    let same = std::fs::read(&p).map_err(io_err(&p))?
                        == std::fs::read(&other).map_err(io_err(&other))?;
                    if !same && p.canonicalize().ok() != other.canonicalize().ok() {
                        return Err(SweepError::BadRunFile {
                            path: other.clone(),
                            message: format!("job {i} differs from {}; shards must not overlap", p.display()),
                        });
                    }
                }
                let v = read_value(&p)?;
                results.push((p, v));
            }
            None => missing.push(i),
        }
    }
    if let Some(&first) = missing.first() {
        return Err(SweepError::Incomplete { missing: missing.len(), total: manifest.total_jobs, first });
    }
    Ok((manifest, results))
}

/// A progress bar with ETA on stderr, hidden when `quiet` or stderr is not a terminal.
pub fn progress_bar(len: u64, quiet: bool, label: &str) -> ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(len);
    if let Ok(style) =
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs, {elapsed} elapsed, ETA {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(label.to_string());
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dgnss-sweep-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn manifest(n: usize) -> Manifest {
        Manifest {
            command: "test".into(),
            scenario: "s".into(),
            scenario_fingerprint: fingerprint("x", 1),
            params: serde_json::json!({"n": n}),
            total_jobs: n,
        }
    }

    #[test]
    fn shard_parsing_and_ownership() {
        let s: Shard = "2/4".parse().unwrap();
        assert!(s.owns(1) && s.owns(5) && !s.owns(0));
        assert!("0/4".parse::<Shard>().is_err());
        assert!("5/4".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
        // Every job belongs to exactly one shard.
        for j in 0..50 {
            assert_eq!((1..=4).filter(|k| Shard { index: *k, count: 4 }.owns(j)).count(), 1);
        }
    }

    #[test]
    fn sharded_then_merged_equals_single_run_and_resumes() {
        let jobs: Vec<u64> = (0..10).collect();
        let f = |_i: usize, j: &u64| -> Result<u64, String> { Ok(j * j) };
        let single = tmp("single");
        let opts = RunOptions { shard: Shard::ALL, quiet: true };
        assert_eq!(run_jobs(&single, &manifest(10), &jobs, opts, f).unwrap(), 10);
        // Resume: nothing left to do.
        assert_eq!(run_jobs(&single, &manifest(10), &jobs, opts, f).unwrap(), 0);
        let (_, all): (_, Vec<u64>) = collect(std::slice::from_ref(&single)).unwrap();
        let shards: Vec<PathBuf> = (1..=3).map(|k| tmp(&format!("shard{k}"))).collect();
        for (k, d) in shards.iter().enumerate() {
            let o = RunOptions { shard: Shard { index: k + 1, count: 3 }, quiet: true };
            run_jobs(d, &manifest(10), &jobs, o, f).unwrap();
        }
        let (_, merged): (_, Vec<u64>) = collect(&shards).unwrap();
        assert_eq!(merged, all);
        // A missing shard is reported, not silently merged.
        assert!(matches!(collect::<u64>(&shards[..2]), Err(SweepError::Incomplete { .. })));
        // A different sweep in the same directory is refused.
        assert!(matches!(
            run_jobs(&single, &manifest(11), &jobs, opts, f),
            Err(SweepError::ManifestMismatch { .. })
        ));
        for d in shards.iter().chain([&single]) {
            std::fs::remove_dir_all(d).unwrap();
        }
    }
}
