//! Subcommands of the `dgnss` binary, one module each. To add a command: a module with an
//! `Args` struct (clap derive, doc comments become `--help`) and `pub fn run(args) ->
//! Result<(), CliError>`, plus one variant in [`Command`] and one arm in [`dispatch`].

pub mod check;
pub mod imu_from_motion;
pub mod merge;
pub mod outliers;
pub mod process;
pub mod run;
pub mod simulate;
pub mod sky;
pub mod sweep_latency;

use clap::{Parser, Subcommand};
use std::ffi::OsString;

/// dgnss — differential GNSS / GNSS-INS testbed on a simulated world with known truth.
#[derive(Debug, Parser)]
#[command(
    name = "dgnss",
    version,
    about,
    long_about = None,
    propagate_version = true,
    after_help = "Examples:\n  dgnss check scenarios/columbia-ave.toml\n  dgnss sky --site 33.97,-117.33,250 --at 2057:410400\n  dgnss sky --nav ../shared/data/rinex/brdc1820.10n --site 33.97,-117.33,250 --at 1590:388800 --csv\n\nErrors: one line on stderr, exit code 2."
)]
pub struct Cli {
    /// Command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate a scenario file and print a one-screen summary (time span, sites, satellites
    /// visible at the rover every 10 minutes, mean count).
    Check(check::Args),
    /// Run both filters (PVA, GNSS/INS) on a scenario (default: the built-in Columbia Ave
    /// drive) and print the seed's Table I with SAE J2945/1 and sub-metre verdicts; writes
    /// summary.json, epochs.csv and figures to --out (default out/<scenario>/).
    Run(run::Args),
    /// Satellite positions, velocities, clocks and atmosphere model values seen from a site at
    /// one GPS time (built-in constellation, or a RINEX navigation file with --nav).
    Sky(sky::Args),
    /// Simulate a scenario's GNSS world and write observations, truth ledger, rover truth,
    /// clocks and navigation data to --out DIR.
    Simulate(simulate::Args),
    /// Correction error e_c and horizontal error vs correction latency, line fit and
    /// RTCM-style (seed Fig. 2a/2b): latency.csv, correction_error.png, latency_horizontal.png.
    SweepLatency(sweep_latency::Args),
    /// Outlier Monte Carlo (seed §IX, Fig. 3): mean horizontal error and % measurements used
    /// vs outlier size μ per NP threshold γ: outliers.csv, outliers_error.png, outliers_used.png.
    Outliers(outliers::Args),
    /// Run the corrections and filters on recorded files (base and rover RINEX, navigation,
    /// optional IMU log): .pos, NMEA GGA and summary.json per run; with --truth also the
    /// statistics, epochs.csv and figures of `run`.
    Process(process::Args),
    /// Combine shard directories of one sweep into what a single run writes.
    Merge(merge::Args),
    /// Synthesise an error-free IMU record (the simulator's IMU model) from a recorded
    /// vehicle motion (Spirent SimGEN motion log), for `process --imu`.
    ImuFromMotion(imu_from_motion::Args),
}

/// A command failure, reported as one line.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CliError(pub String);

impl CliError {
    /// From anything displayable, flattened to one line.
    pub fn msg(e: impl std::fmt::Display) -> Self {
        Self(one_line(&e.to_string()))
    }
}

fn one_line(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ")
}

fn dispatch(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Check(a) => check::run(a),
        Command::Run(a) => run::run(a),
        Command::Sky(a) => sky::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::SweepLatency(a) => sweep_latency::run(a),
        Command::Outliers(a) => outliers::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Process(a) => process::run(a),
        Command::ImuFromMotion(a) => imu_from_motion::run(a),
    }
}

/// Options every sweep command shares: where results go, which shard, progress bar.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Output directory (default out/<scenario>/<latency|outliers>).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Run only the K-th of N slices of the jobs (merge the shard directories with `dgnss merge`).
    #[arg(long, default_value = "1/1")]
    pub shard: dgnss::sweep::Shard,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl SweepArgs {
    /// `--out`, or out/<scenario>/<sub>.
    fn out_dir(&self, scenario: &str, sub: &str) -> std::path::PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| sim::scenario::output_dir(std::path::Path::new("out"), scenario).join(sub))
    }

    fn options(&self) -> dgnss::sweep::RunOptions {
        dgnss::sweep::RunOptions { shard: self.shard, quiet: self.quiet }
    }
}

/// The files a sweep owns in its output directory ([`dgnss::output::OutputSet`]); its
/// finished jobs (`manifest.json`, `runs/`) seed a new run, so a sweep resumes.
pub const SWEEP_FAMILY: dgnss::output::Family =
    &["manifest.json", "runs", "latency.csv", "outliers.csv", "*.png"];

/// What a sweep resumes from.
const SWEEP_SEED: &[&str] = &["manifest.json", "runs"];

/// Run `sweep` into the staging directory of `out` and publish it; on failure the finished
/// jobs are kept for a resume (and the error says so), or the staging directory is removed
/// when it holds nothing to resume.
fn staged_sweep(
    out: &std::path::Path,
    sweep: impl FnOnce(&std::path::Path) -> Result<usize, dgnss::experiments::ExperimentError>,
) -> Result<usize, CliError> {
    use dgnss::experiments::ExperimentError;
    use dgnss::sweep::SweepError;
    let set = dgnss::output::OutputSet::resume(out, SWEEP_FAMILY, SWEEP_SEED).map_err(CliError::msg)?;
    match sweep(set.dir()) {
        Ok(n) => {
            set.commit().map_err(CliError::msg)?;
            Ok(n)
        }
        Err(e) => {
            let staging = set.dir().to_path_buf();
            let mut msg = one_line(&e.to_string());
            let done = std::fs::read_dir(staging.join("runs")).map_or(0, |d| d.count());
            if let ExperimentError::Sweep(SweepError::ManifestMismatch { .. }) = e {
                // Another sweep is in --out (seeded from it): name --out, not the staging copy.
                msg = msg.replace(&staging.display().to_string(), &out.display().to_string());
                if set.fresh() {
                    let _ = set.discard();
                }
            } else if done == 0 {
                let _ = set.discard();
            } else {
                msg = format!(
                    "{msg}; the {done} finished jobs are kept in {}: run the same command again to resume",
                    staging.display()
                );
            }
            Err(CliError(msg))
        }
    }
}

/// Tell the user what a sweep did (stderr, so stdout stays clean for piping).
fn report_sweep(
    command: &str,
    ran: usize,
    out: &std::path::Path,
    shard: dgnss::sweep::Shard,
    files: &[&str],
) {
    eprintln!(
        "{command}: {ran} jobs run now (shard {}/{}), results in {}",
        shard.index,
        shard.count,
        out.display()
    );
    if files.iter().all(|f| out.join(f).exists()) {
        println!(
            "{}",
            files.iter().map(|f| out.join(f).display().to_string()).collect::<Vec<_>>().join("\n")
        );
    } else {
        eprintln!("{command}: sweep incomplete; run the other shards, then `dgnss merge`");
    }
}

/// Parse `args`, run the command, print any error as one line; returns the exit code
/// (0 success, 2 error).
pub fn main_with_args(args: impl IntoIterator<Item = OsString>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                // Help and version go to stdout, exit 0.
                let _ = e.print();
                return 0;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                let _ = e.print();
                return 2;
            }
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            eprintln!("error: {} (see dgnss --help)", first.trim());
            return 2;
        }
    };
    // A panic is a bug; still report it as one line and exit 2, without a backtrace. The
    // exception is stdout closed by the reader (`dgnss sky | head`): std's print macros
    // panic on EPIPE, and a Unix tool then stops quietly.
    static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            STDOUT_CLOSED.store(true, std::sync::atomic::Ordering::SeqCst);
            return;
        }
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("error: internal error{at}: {}", one_line(&msg));
    }));
    match std::panic::catch_unwind(|| dispatch(cli)) {
        Ok(Ok(())) => 0,
        Ok(Err(e)) => {
            eprintln!("error: {}", one_line(&e.0));
            2
        }
        Err(_) if STDOUT_CLOSED.load(std::sync::atomic::Ordering::SeqCst) => 0,
        Err(_) => 2,
    }
}
