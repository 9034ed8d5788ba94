//! Recorded data in: a base and a rover observation file, navigation files and optionally an
//! IMU log, run through the same chain as the simulator's world ([`crate::run::replay`]:
//! base station, channel, rover receiver, filters). Nothing here knows a truth; scoring
//! against one ([`crate::truth`]) happens after the run, at each solution's epoch.
//!
//! The base is processed over all its epochs (first, in [`Recorded::load`]; on a thread of
//! its own ahead of the rover, in [`Recorded::process`]), with every navigation record of the
//! files (a record's transmission time, when the file gives it, still keeps it from being
//! used before it was broadcast: [`estimator::models::ephemeris::EphemerisStore::select`]). Its
//! publications are stamped with their base epoch and replayed to the rover through a
//! channel of the run's latency, so base and rover may have different rates (a 30 s base
//! with a 1 s rover is what the seed's line fit is made for).
//!
//! IMU log (`--imu`), CSV with a header line, one row per sample, body axes
//! forward-right-down, interval-average specific force (m/s²) and angular rate w.r.t.
//! inertial space (rad/s) over the interval ending at the row's time:
//! - `gps_week,tow_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s` (GPS time), or
//! - `t_s,fx_m_s2,…` as `dgnss simulate` writes it (`sim::imu::IMU_CSV_HEADER`): `t_s` counts
//!   from the run's start, taken as the first rover epoch's time tag rounded to the whole
//!   second (the simulator starts its receivers on a whole second).
//!
//! The interval of a sample is the time since the previous one (the first takes the second's).

use crate::run::{
    replay, BasePublisher, Fix, ReplayOptions, ReplaySetup, Replayed, RoverBack, RoverFront, RoverInput,
    RunError, RunSpec,
};
use estimator::formats::rinex::nav::NavFile;
use estimator::formats::rinex::obs::ObsFile;
use estimator::models::atmosphere::KlobucharParams;
use estimator::models::ephemeris::BroadcastEphemeris;
use estimator::navigation::corrections::{CorrectionConfig, CorrectionKind, CorrectionMessage};
use estimator::navigation::filter::ins::mechanization::ImuSample;
use estimator::navigation::filter::replay::EpochWithFix;
use estimator::navigation::filter::RoverFilter;
use estimator::navigation::lsq::LsqOptions;
use estimator::types::frames::{Body, Ecef};
use estimator::types::observation::{ObservationEpoch, ReceiverRole};
use estimator::types::sat::SatId;
use estimator::types::time::GpsTime;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

/// Why recorded inputs could not be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordedError {
    /// An observation file that does not read.
    #[error("{path}: {message}")]
    Obs {
        /// File.
        path: PathBuf,
        /// The reader's message (with its line).
        message: String,
    },
    /// A navigation file that does not read.
    #[error("{path}: {message}")]
    Nav {
        /// File.
        path: PathBuf,
        /// The reader's message (with its line).
        message: String,
    },
    /// An observation file without data epochs.
    #[error("{path}: no observation epochs")]
    NoEpochs {
        /// File.
        path: PathBuf,
    },
    /// Base and rover do not overlap in time.
    #[error("{rover} ({rover_from} – {rover_to}) and base {base} ({base_from} – {base_to}) do not overlap in time")]
    NoOverlap {
        /// Rover file.
        rover: PathBuf,
        /// Rover first epoch.
        rover_from: GpsTime,
        /// Rover last epoch.
        rover_to: GpsTime,
        /// Base file.
        base: PathBuf,
        /// Base first epoch.
        base_from: GpsTime,
        /// Base last epoch.
        base_to: GpsTime,
    },
    /// The navigation files hold none of the satellites the rover observed.
    #[error(
        "{nav}: no ephemeris valid between {from} and {to} for any satellite the rover observed ({observed})"
    )]
    NoEphemerides {
        /// Navigation file(s).
        nav: String,
        /// Satellites observed.
        observed: String,
        /// Rover first epoch.
        from: GpsTime,
        /// Rover last epoch.
        to: GpsTime,
    },
    /// No base position given and none in the base header.
    #[error("{path}: no APPROX POSITION XYZ in the header; give --base-pos X,Y,Z")]
    NoBasePosition {
        /// Base file.
        path: PathBuf,
    },
    /// An IMU log that does not read.
    #[error("{path}: line {line}: {reason}")]
    Imu {
        /// File.
        path: PathBuf,
        /// 1-based line (0: the file as a whole).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The chain failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// Where the base position came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasePositionSource {
    /// Given by the user.
    Given,
    /// The base file's `APPROX POSITION XYZ`.
    Header,
}

/// The files of a recorded run.
#[derive(Debug, Clone)]
pub struct RecordedFiles {
    /// Rover observations.
    pub rover: PathBuf,
    /// Base observations.
    pub base: PathBuf,
    /// Navigation files (merged).
    pub nav: Vec<PathBuf>,
    /// Base position; default the base header's.
    pub base_pos: Option<Ecef>,
}

impl RecordedFiles {
    /// The RINEX 2 files [`crate::world_output::write_run`] (`dgnss simulate`) writes into
    /// `dir`, the base position from the base header.
    pub fn simulated_in(dir: &Path) -> Self {
        Self {
            rover: dir.join("rover.obs"),
            base: dir.join("base.obs"),
            nav: vec![dir.join("brdc.nav")],
            base_pos: None,
        }
    }
}

/// Recorded inputs read and checked, before the base station runs: everything of a run
/// but the base's publications.
#[derive(Debug, Clone)]
pub struct RecordedInputs {
    /// Rover epochs, time ordered.
    pub rover: Vec<ObservationEpoch>,
    /// Every navigation record of the files.
    pub nav: Vec<BroadcastEphemeris>,
    /// Broadcast ionosphere (the navigation header's; zero coefficients when absent).
    pub klobuchar: KlobucharParams,
    /// Whether the navigation files carried ionosphere coefficients.
    pub klobuchar_in_file: bool,
    /// Base position used.
    pub base_pos: Ecef,
    /// Where it came from.
    pub base_pos_source: BasePositionSource,
    /// Base epochs (all of them are processed).
    pub base_epochs: usize,
    /// The base's correction settings.
    pub corrections: CorrectionConfig,
    /// Rover satellites without an ephemeris valid in the rover's span (the rover drops them).
    pub unknown_satellites: Vec<SatId>,
    /// The base's sampling interval (median spacing of its epochs), s.
    pub base_interval_s: f64,
    /// The configured fit-gap limit when it was raised to follow a sparse base, s.
    pub fit_gap_raised_s: Option<f64>,
}

impl RecordedInputs {
    /// First rover epoch.
    pub fn start(&self) -> GpsTime {
        self.rover[0].t
    }

    fn setup(&self) -> ReplaySetup<'_> {
        ReplaySetup { start: self.start(), klobuchar: self.klobuchar, corrections: &self.corrections }
    }
}

/// Recorded inputs with the base already run: ready for [`Recorded::replay`].
#[derive(Debug, Clone)]
pub struct Recorded {
    /// The files' contents, checked.
    pub inputs: RecordedInputs,
    /// Publications per kind: (base epoch, messages), time ordered, non-empty.
    pub publications: HashMap<CorrectionKind, Vec<(GpsTime, Vec<CorrectionMessage>)>>,
}

/// Median spacing of `epochs`' time tags, s (1 s for a single epoch).
pub fn median_interval_s(epochs: &[ObservationEpoch]) -> f64 {
    let mut d: Vec<f64> = epochs.windows(2).map(|w| w[1].t.seconds_since(w[0].t)).collect();
    if d.is_empty() {
        return 1.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn read_obs(path: &Path, role: ReceiverRole) -> Result<ObsFile, RecordedError> {
    let f = ObsFile::read(path, role)
        .map_err(|e| RecordedError::Obs { path: path.to_path_buf(), message: e.to_string() })?;
    // Out-of-order epochs are the reader's error (`ObsError::EpochOutOfOrder`, with the line).
    if f.epochs.is_empty() {
        return Err(RecordedError::NoEpochs { path: path.to_path_buf() });
    }
    Ok(f)
}

/// What the base file alone decides: its span, and its position and correction settings.
struct BaseHead {
    from: GpsTime,
    to: GpsTime,
    epochs: usize,
    /// Checked after the overlap, the navigation files and their satellites.
    settings: Result<BaseSettings, RecordedError>,
}

struct BaseSettings {
    base_pos: Ecef,
    base_pos_source: BasePositionSource,
    corrections: CorrectionConfig,
    base_interval_s: f64,
    fit_gap_raised_s: Option<f64>,
}

fn base_head(files: &RecordedFiles, base: &ObsFile, corrections: CorrectionConfig) -> BaseHead {
    BaseHead {
        from: base.epochs[0].t,
        to: base.epochs[base.epochs.len() - 1].t,
        epochs: base.epochs.len(),
        settings: base_settings(files, base, corrections),
    }
}

fn base_settings(
    files: &RecordedFiles,
    base: &ObsFile,
    corrections: CorrectionConfig,
) -> Result<BaseSettings, RecordedError> {
    let (base_pos, base_pos_source) = match (files.base_pos, base.approx_position_m) {
        (Some(p), _) => (p, BasePositionSource::Given),
        (None, Some(p)) => (p, BasePositionSource::Header),
        (None, None) => return Err(RecordedError::NoBasePosition { path: files.base.clone() }),
    };
    // A fit restarts after a gap of max_gap_s; a base that samples more sparsely than that
    // (GEONET: 30 s) would restart at every sample. The limit follows the base's own
    // interval: 2.5 samples, i.e. one missed sample is bridged, as 10 s bridges nine at 1 Hz.
    let mut corrections = corrections;
    let base_interval_s = median_interval_s(&base.epochs);
    let fit_gap_raised_s = if corrections.max_gap_s() < 2.5 * base_interval_s {
        let from = corrections.max_gap_s();
        corrections =
            corrections.edited(|r| r.max_gap_s = 2.5 * base_interval_s).map_err(|e| RecordedError::Obs {
                path: files.base.clone(),
                message: format!("sampled every {base_interval_s} s, too sparse for a fit: {e}"),
            })?;
        Some(from)
    } else {
        None
    };
    // The window must hold min_samples at the base's own rate, else nothing is published.
    let capacity = estimator::navigation::corrections::config::limits::window_capacity(
        corrections.window_s(),
        1.0 / base_interval_s,
    );
    if corrections.min_samples() > capacity {
        return Err(RecordedError::Obs {
            path: files.base.clone(),
            message: format!(
                "sampled every {base_interval_s} s, a {} s window (corrections.window_s) holds at most {capacity} samples: corrections.min_samples = {} must be <= {capacity}, or no correction is ever published",
                corrections.window_s(),
                corrections.min_samples()
            ),
        });
    }
    Ok(BaseSettings { base_pos, base_pos_source, corrections, base_interval_s, fit_gap_raised_s })
}

/// The navigation files' records, merged, and the first ionosphere coefficients found.
type NavRecords = Result<(Vec<BroadcastEphemeris>, Option<KlobucharParams>), RecordedError>;

fn read_nav(files: &RecordedFiles) -> NavRecords {
    let mut nav = Vec::new();
    let mut klobuchar = None;
    for p in &files.nav {
        let f =
            NavFile::read(p).map_err(|e| RecordedError::Nav { path: p.clone(), message: e.to_string() })?;
        klobuchar = klobuchar.or(f.iono);
        nav.extend(f.ephemerides);
    }
    Ok((nav, klobuchar))
}

/// The checks between the two files and the navigation files, in the order of their
/// errors: the overlap, the navigation files, their satellites, then the base's settings.
/// Returns the inputs and the base station to run over the base's epochs.
fn join_inputs(
    files: &RecordedFiles,
    rover: ObsFile,
    base: BaseHead,
    nav: NavRecords,
    kind: Option<CorrectionKind>,
) -> Result<(RecordedInputs, BasePublisher), RecordedError> {
    let (r0, r1) = (rover.epochs[0].t, rover.epochs[rover.epochs.len() - 1].t);
    let (b0, b1) = (base.from, base.to);
    if b0 > r1 || r0 > b1 {
        return Err(RecordedError::NoOverlap {
            rover: files.rover.clone(),
            rover_from: r0,
            rover_to: r1,
            base: files.base.clone(),
            base_from: b0,
            base_to: b1,
        });
    }
    let (nav, klobuchar) = nav?;
    // A satellite counts as known when one of its sets is valid (fit interval) at the
    // rover's first, middle or last epoch: a navigation file of another day names the
    // same PRNs but helps nothing.
    let probes = [r0, rover.epochs[rover.epochs.len() / 2].t, r1];
    let with_eph: BTreeSet<SatId> =
        nav.iter().filter(|e| probes.iter().any(|&t| e.is_within_fit(t))).map(|e| e.sat).collect();
    let observed: BTreeSet<SatId> = rover.epochs.iter().flat_map(|e| e.obs.iter().map(|o| o.sat)).collect();
    let unknown: Vec<SatId> = observed.difference(&with_eph).copied().collect();
    if unknown.len() == observed.len() {
        return Err(RecordedError::NoEphemerides {
            nav: files.nav.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
            observed: observed.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(" "),
            from: r0,
            to: r1,
        });
    }
    let s = base.settings?;
    let klobuchar_in_file = klobuchar.is_some();
    let klobuchar = klobuchar.unwrap_or(KlobucharParams { alpha: [0.0; 4], beta: [0.0; 4] });
    let mut publisher = BasePublisher::new(s.base_pos, s.corrections.clone(), klobuchar, b0)?;
    if let Some(k) = kind {
        publisher = publisher.only(k);
    }
    let inputs = RecordedInputs {
        rover: rover.epochs,
        nav,
        klobuchar,
        klobuchar_in_file,
        base_pos: s.base_pos,
        base_pos_source: s.base_pos_source,
        base_epochs: base.epochs,
        corrections: s.corrections,
        unknown_satellites: unknown,
        base_interval_s: s.base_interval_s,
        fit_gap_raised_s: s.fit_gap_raised_s,
    };
    Ok((inputs, publisher))
}

/// Why [`Recorded::process`] failed: in reading and checking the files or running the
/// base (before its `prepare` was called), or after.
#[derive(Debug)]
pub enum ProcessError<E> {
    /// The files or the base station; `prepare` was not called.
    Load(RecordedError),
    /// `prepare`'s error.
    Prepare(E),
    /// The rover chain's error (a filter's), after `prepare`.
    Run(RunError),
}

/// What [`Recorded::process`] gives back: the inputs and the rover chain's output.
#[derive(Debug)]
pub struct Processed {
    /// The files' contents, checked.
    pub inputs: RecordedInputs,
    /// Solutions and records per filter.
    pub replayed: Replayed,
    /// The spec `prepare` gave.
    pub spec: RunSpec,
}

/// What [`Recorded::process`]'s `prepare` gives: the run's spec and filters.
pub struct RoverChain {
    /// Kind, channel, noise, maximum age.
    pub spec: RunSpec,
    /// The filters.
    pub filters: Vec<Box<dyn RoverFilter + Send>>,
    /// The options with which the filters' lock monitors ask for each epoch's single-epoch
    /// fix ([`estimator::navigation::filter::replay::shared_position_fix`]): the receiver's
    /// thread computes it ahead of them. Other options than theirs only cost that thread
    /// the work (the filters compute their own); `None`: not computed ahead.
    pub lock_fix: Option<LsqOptions>,
}

impl std::fmt::Debug for RoverChain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.filters.iter().map(|x| x.name()).collect();
        f.debug_struct("RoverChain")
            .field("spec", &self.spec)
            .field("filters", &names)
            .field("lock_fix", &self.lock_fix)
            .finish()
    }
}

/// Epochs passed from one stage to the next at a time: a hand-over that finds the other
/// thread asleep costs a wake-up (futex, context switch: several µs in this KVM guest), so
/// the stages trade batches, not single epochs.
const BATCH: usize = 32;
/// Batches in flight between two stages (a bounded queue: a base far ahead of the rover
/// would only hold memory).
const BATCHES_IN_FLIGHT: usize = 4;

impl Recorded {
    /// Read the files, check that they fit together, run the base station over its epochs.
    /// Only `kind` is published, or both kinds when `None`.
    pub fn load(
        files: &RecordedFiles,
        corrections: CorrectionConfig,
        kind: Option<CorrectionKind>,
    ) -> Result<Recorded, RecordedError> {
        let rover = read_obs(&files.rover, ReceiverRole::Rover)?;
        let base = read_obs(&files.base, ReceiverRole::Base)?;
        let head = base_head(files, &base, corrections);
        let (inputs, mut publisher) = join_inputs(files, rover, head, read_nav(files), kind)?;
        let mut publications: HashMap<CorrectionKind, Vec<(GpsTime, Vec<CorrectionMessage>)>> =
            HashMap::new();
        // The base's epochs are consumed as they are processed: each one's memory is free
        // for the publications that follow (similar sizes), so the base's 1 MB of
        // observations and its 1 MB of publications share their pages instead of faulting in
        // twice (a fresh page costs ~3 µs here: BENCHMARKS.md, session 15).
        for (k, ep) in base.epochs.into_iter().enumerate() {
            let first = if k == 0 { inputs.nav.as_slice() } else { &[] };
            for (kind, msgs) in publisher.epoch(&ep, first)? {
                let list = publications.entry(kind).or_default();
                if !msgs.is_empty() {
                    list.push((ep.t, msgs));
                }
            }
        }
        Ok(Recorded { inputs, publications })
    }

    /// First rover epoch.
    pub fn start(&self) -> GpsTime {
        self.inputs.start()
    }

    /// Run the rover chain with `spec` (kind, channel latency, noise, maximum age) into
    /// `filters`, keeping every solution.
    pub fn replay(
        &self,
        spec: &RunSpec,
        filters: &mut [Box<dyn RoverFilter + Send>],
    ) -> Result<Replayed, RecordedError> {
        Ok(self.chain(spec, filters)?)
    }

    fn chain(
        &self,
        spec: &RunSpec,
        filters: &mut [Box<dyn RoverFilter + Send>],
    ) -> Result<Replayed, RunError> {
        let empty = Vec::new();
        let pubs = self.publications.get(&spec.kind).unwrap_or(&empty);
        let inputs = self.inputs.rover.iter().enumerate().map(|(k, obs)| RoverInput {
            obs,
            nav: if k == 0 { self.inputs.nav.as_slice() } else { &[] },
            truth: None,
        });
        let publications = pubs.iter().map(|(t, m)| (*t, m.as_slice()));
        let options = ReplayOptions { keep_fixes: true };
        replay(&self.inputs.setup(), inputs, publications, spec, filters, options)
    }

    /// [`Recorded::process`] on the caller's thread alone: [`Recorded::load`], `prepare`,
    /// [`Recorded::replay`], one after the other. The same output bit for bit and the same
    /// errors; less CPU time (no hand-overs), more wall time when a second core is free.
    pub fn process_in_order<E>(
        files: &RecordedFiles,
        corrections: CorrectionConfig,
        kind: CorrectionKind,
        prepare: impl FnOnce(&RecordedInputs) -> Result<RoverChain, E>,
    ) -> Result<Processed, ProcessError<E>> {
        let rec = Recorded::load(files, corrections, Some(kind)).map_err(ProcessError::Load)?;
        // `lock_fix` only says what to compute ahead; here the filters compute it themselves.
        let RoverChain { spec, mut filters, lock_fix: _ } =
            prepare(&rec.inputs).map_err(ProcessError::Prepare)?;
        let replayed = rec.chain(&spec, &mut filters).map_err(ProcessError::Run)?;
        Ok(Processed { inputs: rec.inputs, replayed, spec })
    }

    /// [`Recorded::load`] then [`Recorded::replay`] of `kind` alone, on three threads that
    /// overlap: the base file read and the base station run (one thread), the rover file
    /// read and its receiver ([`RoverFront`], another), the filters ([`RoverBack`], the
    /// caller's). The stages pass the same values in the same order as the sequential
    /// chain, so the output is the same bit for bit. `prepare` gets the inputs once they
    /// are read and checked, while the base runs, and returns the run's spec and filters.
    ///
    /// Errors are those of `load` then `replay`, with the same precedence: a reading or
    /// checking error before any base error, a base error before `prepare`'s or a filter's.
    pub fn process<E>(
        files: &RecordedFiles,
        corrections: CorrectionConfig,
        kind: CorrectionKind,
        prepare: impl FnOnce(&RecordedInputs) -> Result<RoverChain, E>,
    ) -> Result<Processed, ProcessError<E>> {
        let base_failed = AtomicBool::new(false);
        std::thread::scope(|scope| {
            let (head_tx, head_rx) = mpsc::channel::<Result<BaseHead, RecordedError>>();
            let (go_tx, go_rx) = mpsc::channel::<(BasePublisher, Vec<BroadcastEphemeris>)>();
            let (pub_tx, pub_rx) =
                mpsc::sync_channel::<Vec<(GpsTime, Vec<CorrectionMessage>)>>(BATCHES_IN_FLIGHT);
            let base_failed = &base_failed;
            let base_thread = scope.spawn(move || -> Result<(), RecordedError> {
                let base = match read_obs(&files.base, ReceiverRole::Base) {
                    Ok(b) => b,
                    Err(e) => {
                        let _ = head_tx.send(Err(e));
                        return Ok(());
                    }
                };
                if head_tx.send(Ok(base_head(files, &base, corrections))).is_err() {
                    return Ok(());
                }
                // No go: the caller found an error first and reports it.
                let Ok((mut publisher, nav)) = go_rx.recv() else { return Ok(()) };
                // Every base epoch is processed even when the rover has stopped listening
                // (its file ended, or a filter failed): a base error takes precedence, as
                // in `load`, where the base runs to its end first.
                let mut listening = true;
                let mut batch = Vec::with_capacity(BATCH);
                for (k, ep) in base.epochs.into_iter().enumerate() {
                    let first = if k == 0 { nav.as_slice() } else { &[] };
                    let published = match publisher.epoch(&ep, first) {
                        Ok(p) => p,
                        Err(e) => {
                            base_failed.store(true, Ordering::Release);
                            return Err(e.into());
                        }
                    };
                    for (k, msgs) in published {
                        if k == kind && !msgs.is_empty() && listening {
                            batch.push((ep.t, msgs));
                        }
                    }
                    if batch.len() == BATCH {
                        listening =
                            pub_tx.send(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))).is_ok();
                    }
                }
                if !batch.is_empty() && listening {
                    let _ = pub_tx.send(batch);
                }
                Ok(())
            });
            // The rover file is read while the base's and the navigation files are.
            let nav_thread = scope.spawn(|| read_nav(files));
            let loaded = match read_obs(&files.rover, ReceiverRole::Rover) {
                Err(e) => Err(e),
                Ok(rover) => match head_rx.recv() {
                    Ok(head) => {
                        head.and_then(|head| join_inputs(files, rover, head, join(nav_thread), Some(kind)))
                    }
                    // The base's thread ends without its head only by a panic, which `join`
                    // carries on here.
                    Err(_) => {
                        let base = join(base_thread).err();
                        return Err(ProcessError::Load(
                            base.unwrap_or(RecordedError::NoEpochs { path: files.base.clone() }),
                        ));
                    }
                },
            };
            let (inputs, publisher) = match loaded {
                Ok(x) => x,
                Err(e) => return Err(ProcessError::Load(e)),
            };
            // Checked: the base runs while the caller prepares its filters.
            let _ = go_tx.send((publisher, inputs.nav.clone()));
            let RoverChain { spec, mut filters, lock_fix } = match prepare(&inputs) {
                Ok(x) => x,
                Err(e) => {
                    drop(pub_rx);
                    return Err(match join(base_thread) {
                        Err(b) => ProcessError::Load(b),
                        Ok(()) => ProcessError::Prepare(e),
                    });
                }
            };
            // The rover's thread borrows the inputs, made in this scope: a scope of its own.
            let (back, counts, failed) = std::thread::scope(|inner| {
                let (gnss_tx, gnss_rx) =
                    mpsc::sync_channel::<Vec<(GpsTime, EpochWithFix)>>(BATCHES_IN_FLIGHT);
                let (inputs, spec) = (&inputs, &spec);
                let front_thread = inner.spawn(move || {
                    let setup = inputs.setup();
                    let mut front = RoverFront::new(&setup, spec);
                    let mut pubs = pub_rx.into_iter().flatten().peekable();
                    let mut batch = Vec::with_capacity(BATCH);
                    for (k, obs) in inputs.rover.iter().enumerate() {
                        if base_failed.load(Ordering::Acquire) {
                            break;
                        }
                        let nav = if k == 0 { inputs.nav.as_slice() } else { &[] };
                        if let Some(gnss) = front.epoch(obs, nav, &mut pubs) {
                            batch.push((obs.t, EpochWithFix::new(gnss, lock_fix)));
                        }
                        if batch.len() == BATCH
                            && gnss_tx.send(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))).is_err()
                        {
                            break;
                        }
                    }
                    if !batch.is_empty() {
                        let _ = gnss_tx.send(batch);
                    }
                    front.counts()
                });
                let mut back =
                    RoverBack::new(inputs.start(), filters.len(), ReplayOptions { keep_fixes: true });
                let mut failed = None;
                'run: for batch in gnss_rx {
                    for (t, ahead) in batch {
                        let gnss = ahead.into_remembered();
                        if let Err(e) = back.epoch(&mut filters, t, None, &gnss) {
                            failed = Some(e);
                            break 'run;
                        }
                    }
                }
                // `gnss_rx` is gone: the rover's thread stops at its next epoch.
                (back, join(front_thread), failed)
            });
            if let Err(b) = join(base_thread) {
                return Err(ProcessError::Load(b));
            }
            if let Some(e) = failed {
                return Err(ProcessError::Run(e));
            }
            let replayed = back.finish(&filters, counts);
            Ok(Processed { inputs, replayed, spec })
        })
    }
}

/// A stage's result; its panic goes on in the caller's thread.
fn join<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))
}

/// Score `fixes` against `truth` at each fix's epoch: the records `run` writes, `t_s` from
/// `start`, east/north from the first truth point used. Fixes the truth does not cover are
/// left out.
pub fn score_fixes(
    fixes: &[Fix],
    truth: &crate::truth::Truth,
    start: GpsTime,
) -> Vec<crate::run::EpochRecord> {
    let mut scorer = None;
    fixes
        .iter()
        .filter_map(|f| {
            let tr = truth.at(f.t)?;
            let scorer = scorer.get_or_insert_with(|| crate::run::Scorer::new(&tr.pos_m.to_geodetic()));
            Some(scorer.at(&tr).score(f, f.t.seconds_since(start)))
        })
        .collect()
}

/// Read an IMU log (format in the module documentation); `start` is the run's first rover
/// epoch (the origin of a `t_s` column).
pub fn read_imu_csv(path: &Path, start: GpsTime) -> Result<Vec<ImuSample>, RecordedError> {
    let err = |line: usize, reason: String| RecordedError::Imu { path: path.to_path_buf(), line, reason };
    let bytes = estimator::formats::rinex::read_maybe_gzip(path).map_err(|e| err(0, e.to_string()))?;
    let text = String::from_utf8(bytes).map_err(|_| err(0, "not UTF-8 text".into()))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else { return Err(err(1, "empty file".into())) };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let tail = ["fx_m_s2", "fy_m_s2", "fz_m_s2", "wx_rad_s", "wy_rad_s", "wz_rad_s"];
    let (time_cols, origin) = if cols.len() == 8 && cols[..2] == ["gps_week", "tow_s"] && cols[2..] == tail {
        (2, None)
    } else if cols.len() == 7 && cols[0] == "t_s" && cols[1..] == tail {
        let whole = GpsTime::from_nanos((start.nanos() as f64 / 1e9).round() as i64 * 1_000_000_000);
        (1, Some(whole))
    } else {
        return Err(err(
            1,
            format!("header {header:?} is neither gps_week,tow_s,{t} nor t_s,{t}", t = tail.join(",")),
        ));
    };
    let mut rows: Vec<(GpsTime, [f64; 6])> = Vec::new();
    for (i, l) in lines {
        let line = i + 1;
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != cols.len() {
            return Err(err(line, format!("{} fields, header has {}", f.len(), cols.len())));
        }
        let mut v = [0.0; 8];
        for (k, s) in f.iter().enumerate() {
            v[k] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(line, format!("{} is not a number: {s:?}", cols[k])))?;
        }
        let t = match origin {
            Some(o) => o.add_seconds(v[0]),
            None => GpsTime::from_week_tow(v[0] as i64, v[1]),
        };
        if let Some((prev, _)) = rows.last() {
            if t <= *prev {
                return Err(err(line, format!("time {t} is not after the previous sample")));
            }
        }
        let mut m = [0.0; 6];
        m.copy_from_slice(&v[time_cols..time_cols + 6]);
        rows.push((t, m));
    }
    if rows.len() < 2 {
        return Err(err(0, "fewer than two samples".into()));
    }
    Ok(rows
        .iter()
        .enumerate()
        .map(|(k, (t, m))| {
            let dt_s = if k == 0 { rows[1].0.seconds_since(*t) } else { t.seconds_since(rows[k - 1].0) };
            ImuSample::from_rates(*t, dt_s, Body::new(m[3], m[4], m[5]), Body::new(m[0], m[1], m[2]))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The three threads of `process` hand over the same values in the same order as the
    /// sequential chain, with and without the lock monitor's fix computed ahead: the same
    /// solutions, records and counts, bit for bit.
    #[test]
    fn threads_give_the_sequential_chains_output_bit_for_bit() {
        use estimator::navigation::filter::pva::PvaFilter;
        let sc = crate::run::load_scenario(None).unwrap().scenario;
        let sc = sc.edit_world(|w| w.time.duration_s = 240.0).unwrap();
        let dir = std::env::temp_dir().join(format!("dgnss-process-threads-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        crate::world_output::write_run(sim::world::World::from_scenario(&sc).unwrap(), &dir).unwrap();
        let files = RecordedFiles::simulated_in(&dir);
        let kind = CorrectionKind::LineFit;
        let pva = sc.filter().pva();
        let ahead = LsqOptions { require_consistent: false, initial_pos_m: None, ..pva.lsq };
        for lock_fix in [Some(ahead), None] {
            let prepare = |_: &RecordedInputs| -> Result<RoverChain, RecordedError> {
                let spec = RunSpec {
                    kind,
                    channel: sim::channel::ChannelConfig::default()
                        .with_latency(sim::channel::LatencyModel::Fixed { latency_s: 2.0 })
                        .unwrap(),
                    seed: 0,
                    outliers: None,
                    noise: sc.filter().noise(),
                    max_age_s: crate::run::max_age_for_latency_s(sc.corrections().max_age_s(), 2.0),
                };
                let filter = PvaFilter::new(pva)
                    .map_err(|e| RecordedError::Obs { path: PathBuf::new(), message: e.to_string() })?;
                Ok(RoverChain { spec, filters: vec![Box::new(filter)], lock_fix })
            };
            let threads = Recorded::process(&files, sc.corrections().clone(), kind, prepare).unwrap();
            let in_order =
                Recorded::process_in_order(&files, sc.corrections().clone(), kind, prepare).unwrap();
            let (a, b) = (&threads.replayed, &in_order.replayed);
            assert!(a.fixes[0].len() > 200, "{} fixes", a.fixes[0].len());
            assert!(a.records.corrections_used > 0);
            assert_eq!(a.fixes[0].len(), b.fixes[0].len(), "fixes (lock fix ahead: {})", lock_fix.is_some());
            // Compared whole (`PartialEq` down to every bit of every float) without printing it.
            assert!(a == b, "threads and sequential differ (lock fix ahead: {})", lock_fix.is_some());
            assert!(threads.inputs.rover == in_order.inputs.rover);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn imu_csv_both_forms() {
        let dir = std::env::temp_dir().join(format!("dgnss-imu-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("imu.csv");
        let start = GpsTime::from_week_tow(2244, 36000.0000001);
        std::fs::write(
            &p,
            format!(
                "{}\n0.005,0.1,0.2,-9.8,0.001,0.002,0.003\n0.010,0.1,0.2,-9.8,0.001,0.002,0.003\n",
                sim::imu::IMU_CSV_HEADER
            ),
        )
        .unwrap();
        let s = read_imu_csv(&p, start).unwrap();
        assert_eq!(s[0].t, GpsTime::from_week_tow(2244, 36000.005));
        assert!((s[0].dt_s - 0.005).abs() < 1e-12 && (s[1].dt_s - 0.005).abs() < 1e-12);
        assert!((s[1].f_ib_b_m_s2().z + 9.8).abs() < 1e-12);
        assert!((s[1].omega_ib_b_rad_s().y - 0.002).abs() < 1e-12);
        std::fs::write(&p, "gps_week,tow_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s\n2244,1.0,0,0,0,0,0,0\n2244,1.01,0,0,0,0,0,0\n").unwrap();
        let s = read_imu_csv(&p, start).unwrap();
        assert_eq!(s[1].t, GpsTime::from_week_tow(2244, 1.01));
        std::fs::write(&p, "gps_week,tow_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s\n2244,1.0,0,0,0,0,0,0\n2244,0.5,0,0,0,0,0,0\n").unwrap();
        let e = read_imu_csv(&p, start).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("not after"), "{e}");
        std::fs::write(&p, "time,ax\n").unwrap();
        assert!(matches!(read_imu_csv(&p, start), Err(RecordedError::Imu { line: 1, .. })));
        std::fs::remove_dir_all(&dir).ok();
    }
}
