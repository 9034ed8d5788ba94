//! Scenario files: TOML → raw serde structs → validated [`Scenario`].
//!
//! Every section is deserialized with `#[serde(deny_unknown_fields)]` into a *raw* struct whose
//! keys are all optional except `seed`, then converted into its validated type with `TryFrom`
//! (STYLE.md): an invalid value (negative σ, τ ≤ 0, an elevation mask outside [0°, 90°), an end
//! before the start, a rate ≤ 0) is a [`ScenarioError`] naming the file, the field path (e.g.
//! `multipath.rover.tau_s`) and its line — never silently accepted.
//!
//! # Schema (all sections optional; defaults in brackets)
//! - `seed` (u64, required): master seed of every random stream ([`crate::rng::stream`]);
//!   `name` [file stem].
//! - `[time]`: `start` GPS time as `"YYYY-MM-DDThh:mm:ss"` (GPS time scale) or `"WEEK:TOW"`
//!   [[`DEFAULT_START`]]; `duration_s` [1800] or `end` (same formats, after `start`);
//!   `gnss_rate_hz` [1]; `imu_rate_hz` [200].
//! - `[base]`: `lat_deg`, `lon_deg`, `h_m` (WGS-84 ellipsoidal) [the Columbia Ave base].
//! - `[rover]`: parked position `lat_deg`, `lon_deg`, `h_m`, `heading_deg` [Columbia Ave at
//!   Iowa Ave]. The street route will extend this section.
//! - `[constellation]`: see [`crate::constellation::ConstellationSectionRaw`].
//! - `[ionosphere]`: `klobuchar_alpha`, `klobuchar_beta` (4 numbers each, RINEX ION ALPHA/BETA
//!   units) [RTKLIB's defaults, [`KlobucharParams::RTKLIB_DEFAULT`]].
//! - `[route]`: the street route the rover drives
//!   ([`crate::trajectory::street::RouteConfigRaw`], every key optional) [absent: the rover
//!   stays parked at `[rover]`; present, even empty: the Columbia Ave. route with those keys
//!   overridden]. Traffic draws from the stream `"route/traffic"`.
//! - `[imu]`: [`crate::imu::ImuConfigRaw`] (`grade`, `antenna_lever_arm_m`, optional turn-on
//!   bias / scale factor) [ADIS16360, antenna 0.4 m ahead and 1.1 m above the IMU]; errors
//!   draw from the stream `"imu/rover"`.
//! - `[multipath.base]`, `[multipath.rover]`: [`MultipathConfig`] (all keys) [its `base()` /
//!   `rover()`].
//! - `[filter]` and `[corrections]`: the estimator side of the same file (what the rover
//!   filters assume; the base station's correction chain), read and validated by the
//!   application (`dgnss::scenario::ScenarioFile`) into the estimator's own types. The world
//!   only lets these two sections through its unknown-key check: it never reads them.
//! - `[channel]`: [`crate::channel::RawChannelConfig`]: `[channel.latency]` `model` =
//!   "fixed" (`latency_s`) | "uniform" (`min_s`, `max_s`) | "exponential" (`min_s`,
//!   `mean_extra_s`) | "normal" (`mean_s`, `sigma_s`, `min_s`, `max_s`) [fixed 0 s];
//!   `[channel.loss]` `model` = "none" | "bernoulli" (`p`) | "gilbert-elliott"
//!   (`p_good_to_bad`, `p_bad_to_good`, `loss_good`, `loss_bad`) [none]; `outages` = list of
//!   `{ start_s, end_s }` from the scenario start [none].
//! - `[errors.orbit]`, `[errors.iono]`, `[errors.tropo]`: truth error models
//!   ([`crate::errors::orbit::OrbitErrorConfig`], [`crate::errors::iono::IonoTruthConfig`],
//!   [`crate::errors::tropo::TropoTruthConfig`]; every key optional) [their defaults];
//!   `[errors.enabled]`: `orbit`, `sat_clock`, `iono`, `tropo`, `multipath`, `noise` booleans
//!   [all true].
//! - `[noise.base]`, `[noise.rover]`: [`crate::errors::noise::TrackingConfig`] (C/N0 model,
//!   DLL/PLL/FLL) [survey / consumer]; `[clocks.base]`, `[clocks.rover]`:
//!   [`crate::errors::clock::ClockConfig`] (h₀, h₋₂, initial bias/drift) [OCXO / TCXO];
//!   `[obstruction]`: `canyon_elevation_deg` [0 = open sky].
//! - `[faults]`: [`crate::faults::FaultsRaw`] (`clock_jump`, `sky_blockage`, `imu_gap`, `bad_orbit`)
//!   [none]; `[errors.slips]`: [`crate::errors::slips::SlipConfig`] [third-order PLL].
//!
//! # Layout
//! The sections that belong to no model (`[time]`, `[base]`, `[rover]`, `[ionosphere]`,
//! `[multipath]`) are in `sections/`, the scenario name rules in `name.rs`, and the TOML line
//! locator that turns a field path into a line in `locate.rs`.
//!
//! # Adding a section
//! Put the raw struct (`Deserialize`, `deny_unknown_fields`, optional keys) and the validated
//! type with `TryFrom<Raw, Error = FieldError>` next to the model that uses it (or in
//! `sections/` if no model owns it); add one `Option<Raw>` field to [`ScenarioRaw`], one field
//! to [`Scenario`] and one `section(...)` line in [`Scenario::from_raw`]. The loader prefixes
//! the section name to the field and finds its line ([`key_line`]).

mod locate;
mod name;
mod sections;

pub use locate::key_line;
pub use locate::parse_error;
pub use name::output_dir;
use name::{check_name, safe_name};
pub use sections::ionosphere::{IonosphereRaw, IonosphereSection};
pub use sections::multipath::{MultipathRaw, MultipathSection};
pub use sections::sites::{
    BaseSection, RoverRaw, RoverSection, SiteRaw, DEFAULT_BASE_LLH, DEFAULT_ROVER_LLH,
};
pub use sections::time::{
    parse_gps_time, TimeRaw, TimeSpan, WorkEstimate, DEFAULT_DURATION_S, DEFAULT_GNSS_RATE_HZ,
    DEFAULT_IMU_RATE_HZ, DEFAULT_START, GNSS_EPOCH_BYTES, GNSS_RATE_RANGE_HZ, IMU_RATE_RANGE_HZ,
    IMU_SAMPLE_BYTES, MAX_DURATION_S, MAX_GNSS_EPOCHS, MAX_IMU_SAMPLES,
};

use crate::channel::{ChannelConfig, RawChannelConfig};
use crate::constellation::{ConstellationSection, ConstellationSectionRaw, ConstellationSource};
use crate::imu::{ImuConfig, ImuConfigRaw, ImuError};
use crate::trajectory::street::{RouteConfig, RouteConfigRaw, RouteError, StreetTrajectory};
use crate::trajectory::Trajectory;
use estimator::types::frames::Geodetic;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::validation::short;
pub use crate::validation::FieldError;

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read scenario: {source}", file.display())]
    Read {
        /// The scenario file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown field, a wrong type or a missing required field.
    #[error("{}: {field}: {message}", Location(file, *line))]
    Parse {
        /// The scenario file.
        file: PathBuf,
        /// 1-based line, if known.
        line: Option<usize>,
        /// Field path, e.g. `time.duration_s` (empty for document-level syntax errors).
        field: String,
        /// The parser's message.
        message: String,
    },
    /// A value that parses but is not allowed.
    #[error("{}: {field}: {message}", Location(file, *line))]
    Invalid {
        /// The scenario file.
        file: PathBuf,
        /// 1-based line of the field's key, if the field is written in the file.
        line: Option<usize>,
        /// Field path, e.g. `multipath.rover.tau_s`.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl ScenarioError {
    /// A value of `text` (the file `file`) that parses but is not allowed, with the line
    /// where its field is written.
    pub fn invalid(text: &str, file: &Path, e: FieldError) -> Self {
        Self::Invalid {
            file: file.to_path_buf(),
            line: key_line(text, &e.field),
            field: e.field,
            message: e.message,
        }
    }

    /// Field path the error refers to (empty for read errors).
    pub fn field(&self) -> &str {
        match self {
            Self::Read { .. } => "",
            Self::Parse { field, .. } | Self::Invalid { field, .. } => field,
        }
    }

    /// 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::Read { .. } => None,
            Self::Parse { line, .. } | Self::Invalid { line, .. } => *line,
        }
    }
}

struct Location<'a>(&'a Path, Option<usize>);

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.1 {
            Some(l) => write!(f, "{}:{l}", self.0.display()),
            None => write!(f, "{}", self.0.display()),
        }
    }
}

/// The whole file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioRaw {
    /// Master seed.
    pub seed: u64,
    /// Scenario name.
    pub name: Option<String>,
    /// `[time]`.
    pub time: Option<TimeRaw>,
    /// `[base]`.
    pub base: Option<SiteRaw>,
    /// `[rover]`.
    pub rover: Option<RoverRaw>,
    /// `[constellation]`.
    pub constellation: Option<ConstellationSectionRaw>,
    /// `[ionosphere]`.
    pub ionosphere: Option<IonosphereRaw>,
    /// `[multipath]`.
    pub multipath: Option<MultipathRaw>,
    /// `[corrections]`: the estimator's section, read by the application, skipped here.
    pub corrections: Option<serde::de::IgnoredAny>,
    /// `[filter]`: the estimator's section, read by the application, skipped here.
    pub filter: Option<serde::de::IgnoredAny>,
    /// `[channel]`.
    pub channel: Option<RawChannelConfig>,
    /// `[errors]` (`[errors.orbit]`, `[errors.iono]`, `[errors.tropo]`, `[errors.enabled]`).
    pub errors: Option<crate::errors::ErrorsRaw>,
    /// `[noise]` (`[noise.base]`, `[noise.rover]`).
    pub noise: Option<crate::receiver::NoiseRaw>,
    /// `[clocks]` (`[clocks.base]`, `[clocks.rover]`).
    pub clocks: Option<crate::receiver::ClocksRaw>,
    /// `[obstruction]`.
    pub obstruction: Option<crate::receiver::ObstructionRaw>,
    /// `[route]`.
    pub route: Option<RouteConfigRaw>,
    /// `[imu]`.
    pub imu: Option<ImuConfigRaw>,
    /// `[faults]`.
    pub faults: Option<crate::faults::FaultsRaw>,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (from the file or its stem).
    pub name: String,
    /// Master seed of every random stream.
    pub seed: u64,
    /// Time span and rates.
    pub time: TimeSpan,
    /// Base station.
    pub base: BaseSection,
    /// Rover.
    pub rover: RoverSection,
    /// Satellites and mask. A RINEX path is resolved relative to the scenario file.
    pub constellation: ConstellationSection,
    /// Broadcast ionosphere coefficients.
    pub ionosphere: IonosphereSection,
    /// Multipath of both receivers.
    pub multipath: MultipathSection,
    /// Correction link: latency, loss, outages.
    pub channel: ChannelConfig,
    /// Truth error models (orbit/clock, ionosphere, troposphere) and their switches.
    pub errors: crate::errors::ErrorsSection,
    /// Signal levels and tracking-loop noise of both receivers.
    pub noise: crate::receiver::NoiseSection,
    /// Receiver oscillators.
    pub clocks: crate::receiver::ClocksSection,
    /// Rover sky obstruction (street canyon).
    pub obstruction: crate::receiver::ObstructionConfig,
    /// The street route, if the rover drives one (`[route]` present).
    pub route: Option<RouteConfig>,
    /// The rover's IMU.
    pub imu: ImuConfig,
    /// Injected faults (none by default).
    pub faults: crate::faults::Faults,
}

/// Validate one optional section: defaults when absent, field path prefixed on error.
fn section<R, T>(raw: Option<R>, name: &str) -> Result<T, FieldError>
where
    T: TryFrom<R, Error = FieldError> + Default,
{
    match raw {
        None => Ok(T::default()),
        Some(r) => T::try_from(r).map_err(|e| e.prefixed(name)),
    }
}

impl Scenario {
    /// Load and validate a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Read { file: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate scenario text; `file` names it in errors and anchors relative paths.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, ScenarioError> {
        let raw: ScenarioRaw = toml::from_str(text).map_err(|e| parse_error(&e, text, file))?;
        let mut sc = Self::from_raw(raw, file).map_err(|e| ScenarioError::invalid(text, file, e))?;
        if let ConstellationSource::Rinex(p) = &mut sc.constellation.source {
            if p.is_relative() {
                if let Some(dir) = file.parent() {
                    *p = dir.join(&*p);
                }
            }
        }
        Ok(sc)
    }

    /// Validate the raw sections, then what only the whole scenario can check
    /// ([`Scenario::cross_check`]).
    pub fn from_raw(raw: ScenarioRaw, file: &Path) -> Result<Self, FieldError> {
        let name = match &raw.name {
            Some(n) => check_name(n)?,
            // A file stem is not checked by the user: keep its safe characters only.
            None => file.file_stem().map(|s| safe_name(&s.to_string_lossy())).unwrap_or_default(),
        };
        let name = if name.is_empty() { "scenario".to_string() } else { name };
        let sc = Self::sections(raw, name)?;
        sc.cross_check()?;
        Ok(sc)
    }

    /// The sections validated one by one.
    fn sections(raw: ScenarioRaw, name: String) -> Result<Self, FieldError> {
        Ok(Self {
            name,
            seed: raw.seed,
            time: section(raw.time, "time")?,
            base: section(raw.base, "base")?,
            rover: section(raw.rover, "rover")?,
            constellation: section(raw.constellation, "constellation")?,
            ionosphere: section(raw.ionosphere, "ionosphere")?,
            multipath: section(raw.multipath, "multipath")?,
            channel: ChannelConfig::try_from(raw.channel.unwrap_or_default()).map_err(|e| {
                FieldError::new(e.field, format!("{} {}", e.value, e.reason)).prefixed("channel")
            })?,
            errors: section(raw.errors, "errors")?,
            noise: section(raw.noise, "noise")?,
            clocks: section(raw.clocks, "clocks")?,
            obstruction: section(raw.obstruction, "obstruction")?,
            route: match raw.route {
                None => None,
                Some(r) => {
                    Some(RouteConfig::try_from(r).map_err(|e| route_field_error(e).prefixed("route"))?)
                }
            },
            imu: match raw.imu {
                None => ImuConfig::default(),
                Some(r) => ImuConfig::try_from(r).map_err(|e| imu_field_error(e).prefixed("imu"))?,
            },
            faults: section(raw.faults, "faults")?,
        })
    }

    /// Checks across the world's sections, so that `check` refuses what `run` would fail on
    /// later: the route must last the scenario. (What needs the estimator's sections too,
    /// such as the analysed span after a fixed latency, is checked by the application.)
    pub fn cross_check(&self) -> Result<(), FieldError> {
        if let Some(cfg) = &self.route {
            // The route's length depends on the traffic draws, so the actual plan decides:
            // the route `rover_trajectory` builds, from the same stream, without the parts
            // that do not change its length.
            let covered_s =
                StreetTrajectory::planned_duration_s(self.time.start, cfg, &mut self.traffic_stream())
                    .map_err(|e| route_field_error(e).prefixed("route"))?;
            if self.time.duration_s > covered_s + 1e-9 {
                let min_s = self.route.as_ref().map_or(0.0, |r| r.values().min_duration_s);
                return Err(FieldError::new(
                    "time.duration_s",
                    format!(
                        "{} s is longer than the route's drive ({covered_s:.3} s with route.min_duration_s = {min_s}): raise route.min_duration_s or shorten the run",
                        self.time.duration_s
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Where the rover starts: the route's start, or the parked position.
    pub fn rover_start(&self) -> Geodetic {
        match &self.route {
            Some(r) => r.start(),
            None => self.rover.start_position(),
        }
    }

    /// Refuse a sky with no position fix anywhere in the run: fewer than 4 satellites of
    /// `store` above `mask_rad` (the mask in force, set by `field`) at every one of up to
    /// 600 evenly spaced epochs, seen from the rover's start (the filters would then solve
    /// nothing and `run` end in "no epochs"). Returns the count of the first epoch with 4 or
    /// more: the scan stops there, since one such epoch settles it (the 600 epochs of the
    /// whole scan were 1 % of `run`'s instructions); a refused sky was scanned whole, and its
    /// message names the largest count.
    pub fn check_visibility(
        &self,
        store: &estimator::models::ephemeris::EphemerisStore,
        mask_rad: f64,
        field: &str,
    ) -> Result<usize, FieldError> {
        let site = self.rover_start();
        let step_s = (1.0 / self.time.gnss_rate_hz).max(self.time.duration_s / 600.0);
        let n = (self.time.duration_s / step_s).floor() as usize + 1;
        let mut max = 0;
        for k in 0..n {
            let t = self.time.start.add_seconds(k as f64 * step_s);
            max = max.max(crate::constellation::visible_satellites(store, &site, t, mask_rad).len());
            if max >= 4 {
                return Ok(max);
            }
        }
        Err(FieldError::new(
            field,
            format!(
                "{:.1} deg: at most {max} satellites are above it during the run (a position needs 4)",
                mask_rad.to_degrees()
            ),
        ))
    }

    /// The rover's truth trajectory (IMU reference point): the street route if `[route]` is
    /// present (traffic from the stream `"route/traffic"` of the scenario seed), else parked
    /// at `[rover]`. The antenna is at `imu.antenna_lever_arm_b_m` from it
    /// ([`crate::trajectory::TruthState::at_lever_arm`]).
    pub fn rover_trajectory(&self) -> Result<Box<dyn Trajectory>, RouteError> {
        match &self.route {
            Some(cfg) => {
                Ok(Box::new(StreetTrajectory::new(self.time.start, cfg, &mut self.traffic_stream())?))
            }
            None => Ok(Box::new(self.rover.trajectory(&self.time))),
        }
    }

    /// The route's traffic stream (the route is a pure function of its config and this).
    fn traffic_stream(&self) -> rand_chacha::ChaCha8Rng {
        crate::rng::stream(self.seed, "route/traffic")
    }
}

fn route_field_error(e: RouteError) -> FieldError {
    match e {
        RouteError::BadField { field, value, why } => {
            FieldError::new(field, format!("{}: {why}", short(value)))
        }
        other => FieldError::new("", other.to_string()),
    }
}

fn imu_field_error(e: ImuError) -> FieldError {
    match e {
        ImuError::BadParameter { field, value, why } => {
            FieldError::new(field, format!("{}: {why}", short(value)))
        }
        ImuError::UnknownGrade(_) => FieldError::new("grade", e.to_string()),
        other => FieldError::new("", other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        let t = TimeSpan::default();
        assert_eq!(t.duration_s, 1800.0);
        let sc = Scenario::from_toml_str("seed = 7\n", Path::new("x.toml")).unwrap();
        assert_eq!(sc.seed, 7);
        assert_eq!(sc.name, "x");
        assert_eq!(sc.constellation.source, ConstellationSource::Nominal);
    }

    #[test]
    fn channel_section() {
        let text = "seed = 1\n[channel]\noutages = [{ start_s = 10.0, end_s = 310.0 }]\n[channel.latency]\nmodel = \"uniform\"\nmin_s = 0.0\nmax_s = 20.0\n[channel.loss]\nmodel = \"bernoulli\"\np = 0.1\n";
        let sc = Scenario::from_toml_str(text, Path::new("x.toml")).unwrap();
        assert_eq!(sc.channel.outages().len(), 1);
        assert_eq!(sc.channel.loss(), crate::channel::LossModel::Bernoulli { p: 0.1 });
        let defaults = Scenario::from_toml_str("seed = 1\n", Path::new("x.toml")).unwrap();
        assert_eq!(defaults.channel, ChannelConfig::default());
        let bad = "seed = 1\n[channel.latency]\nmodel = \"fixed\"\nlatency_s = -5.0\n";
        match Scenario::from_toml_str(bad, Path::new("x.toml")) {
            Err(ScenarioError::Invalid { field, line, .. }) => {
                assert_eq!(field, "channel.latency.latency_s");
                assert_eq!(line, Some(4));
            }
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    /// The estimator's sections pass the world's unknown-key check unread (the application
    /// validates them); any other unknown top-level key is still refused with its line.
    #[test]
    fn estimator_sections_are_let_through_unread() {
        let text = "seed = 1\n[corrections]\nwindow_s = -3.0\nnot_a_key = 1\n[filter]\ngamma = \"x\"\n";
        assert!(Scenario::from_toml_str(text, Path::new("x.toml")).is_ok());
        match Scenario::from_toml_str("seed = 1\n\n[correction]\nwindow_s = 3.0\n", Path::new("x.toml")) {
            Err(ScenarioError::Parse { line, message, .. }) => {
                assert_eq!(line, Some(3));
                assert!(message.contains("unknown field `correction`"), "{message}");
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    /// `(field, message)` of a scenario text that must be refused.
    fn refused(text: &str) -> (String, String) {
        match Scenario::from_toml_str(text, Path::new("x.toml")) {
            Err(ScenarioError::Invalid { field, message, .. })
            | Err(ScenarioError::Parse { field, message, .. }) => (field, message),
            other => panic!("{text:?} must be refused, got {other:?}"),
        }
    }

    /// Issue 18 items 1–2: every input that sizes work is bounded, refused at load in well
    /// under a second with the field, the limit and (for counts) the estimate.
    #[test]
    fn work_sizing_inputs_are_bounded() {
        let cases: [(&str, &str, &str); 9] = [
            ("[errors.orbit]\ngrid_step_s = 1e-300\n", "errors.orbit.grid_step_s", "[1, 600]"),
            ("[errors.orbit]\ngrid_step_s = 1e-6\n", "errors.orbit.grid_step_s", "[1, 600]"),
            ("[errors.orbit]\ngrid_step_s = 1e-3\n", "errors.orbit.grid_step_s", "[1, 600]"),
            ("[time]\nimu_rate_hz = 1e7\n", "time.imu_rate_hz", "[50, 2000]"),
            ("[time]\nimu_rate_hz = 1e9\n", "time.imu_rate_hz", "[50, 2000]"),
            ("[time]\nduration_s = 1e9\n", "time.duration_s", "86400"),
            ("[time]\nduration_s = 1e300\n", "time.duration_s", "86400"),
            ("[time]\ngnss_rate_hz = 1e5\n", "time.gnss_rate_hz", "[0.1, 20]"),
            ("[time]\nduration_s = 86400.0\nimu_rate_hz = 1000.0\n", "time.duration_s", "IMU samples"),
        ];
        for (body, field, needle) in cases {
            let t0 = std::time::Instant::now();
            let (f, m) = refused(&format!("seed = 1\n{body}"));
            assert!(t0.elapsed().as_secs_f64() < 0.5, "{body}: {:?}", t0.elapsed());
            assert_eq!(f, field, "{body}");
            assert!(m.contains(needle), "{body}: {m}");
        }
        let (_, m) = refused("seed = 1\n[time]\nduration_s = 86400.0\nimu_rate_hz = 1000.0\n");
        assert!(m.contains("86400001 IMU samples") && m.contains("MiB") && m.contains("8000000"), "{m}");
        // A day at 1 Hz and 50 Hz is within every limit.
        let ok = Scenario::from_toml_str(
            "seed = 1\n[time]\nduration_s = 86400.0\nimu_rate_hz = 50.0\n",
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(ok.time.work_estimate().gnss_epochs, 86_401);
    }

    /// Issue 18 items 8–9: values that parse but make no physical sense, or that `run`
    /// would refuse only after simulating.
    #[test]
    fn nonsense_values_are_refused_with_their_field() {
        let cases: [(&str, &str); 16] = [
            ("[rover]\nheading_deg = 1e300\n", "rover.heading_deg"),
            ("[route]\nheading_deg = 1e300\n", "route.heading_deg"),
            ("[time]\nimu_rate_hz = 0.001\n", "time.imu_rate_hz"),
            ("[time]\nimu_rate_hz = 100.5\n", "time.imu_rate_hz"),
            (
                "[multipath.rover]\ncode_sigma0_m = 1e300\ncode_floor_m = 0.3\ncarrier_sigma0_m = 0.02\ncarrier_floor_m = 0.002\nel_scale_deg = 15.0\ntau_s = 30.0\n",
                "multipath.rover.code_sigma0_m",
            ),
            (
                "[multipath.base]\ncode_sigma0_m = 0.8\ncode_floor_m = 0.1\ncarrier_sigma0_m = 0.01\ncarrier_floor_m = 0.001\nel_scale_deg = 15.0\ntau_s = 1e300\n",
                "multipath.base.tau_s",
            ),
            ("[errors.orbit]\nradial_sigma_m = 1e300\n", "errors.orbit.radial_sigma_m"),
            ("[errors.iono]\nresidual_tau_s = 1e300\n", "errors.iono.residual_tau_s"),
            ("[errors.tropo]\nzwd_residual_sigma_m = 1e300\n", "errors.tropo.zwd_residual_sigma_m"),
            ("[noise.rover]\ncn0_zenith_dbhz = 1e300\n", "noise.rover.cn0_zenith_dbhz"),
            (
                "[noise.rover]\ncn0_horizon_dbhz = 50.0\ncn0_zenith_dbhz = 45.0\n",
                "noise.rover.cn0_horizon_dbhz",
            ),
            ("[ionosphere]\nklobuchar_alpha = [1e-8, 0.0, 0.0, 0.0, 0.0]\n", "ionosphere.klobuchar_alpha"),
            ("[ionosphere]\nklobuchar_beta = \"1e5\"\n", "ionosphere.klobuchar_beta"),
            ("[imu]\nantenna_lever_arm_m = [0.4, 0.0, -1.1, 2.0]\n", "imu.antenna_lever_arm_m"),
            ("[channel.loss]\nmodel = \"none\"\np = 0.5\n", "channel.loss"),
            ("[clocks.rover]\ninitial_bias_s = 1e300\n", "clocks.rover.initial_bias_s"),
        ];
        for (body, field) in cases {
            let (f, m) = refused(&format!("seed = 1\n{body}"));
            assert!(f.starts_with(field), "{body}: field {f:?} ({m})");
        }
        let (_, m) = refused("seed = 1\n[ionosphere]\nklobuchar_alpha = [1e-8, 0.0, 0.0, 0.0, 0.0]\n");
        assert!(m.contains("exactly 4"), "{m}");
    }

    /// Issue 18 item 9: the route must last the run (the world refused 1801 s only after
    /// `check` said valid). The analysed span after a fixed latency needs the corrections'
    /// window: `dgnss::scenario` tests it.
    #[test]
    fn cross_section_limits() {
        let (f, m) = refused("seed = 1\n[time]\nduration_s = 1801.0\n[route]\n");
        assert_eq!(f, "time.duration_s");
        assert!(m.contains("route.min_duration_s"), "{m}");
        assert!(Scenario::from_toml_str(
            "seed = 1\n[time]\nduration_s = 1801.0\n[route]\nmin_duration_s = 1801.0\n",
            Path::new("x.toml")
        )
        .is_ok());
    }

    /// Issue 18 item 7: the name becomes a directory; only one safe component passes.
    #[test]
    fn names_are_single_safe_components() {
        for bad in ["../../escape", "/etc/x", "a/b", "a\nb", ".", "..", "", "naïve", "a b"] {
            let (f, _) = refused(&format!("seed = 1\nname = {bad:?}\n"));
            assert_eq!(f, "name", "{bad:?}");
        }
        for good in ["columbia-ave", "run_2.v1", "...x", "A9"] {
            let sc = Scenario::from_toml_str(&format!("seed = 1\nname = {good:?}\n"), Path::new("x.toml"));
            assert_eq!(sc.expect(good).name, good);
        }
        let sc = Scenario::from_toml_str("seed = 1\n", Path::new("/tmp/my scenario.toml")).unwrap();
        assert_eq!(sc.name, "my_scenario");
        assert_eq!(output_dir(Path::new("out"), "columbia-ave"), Path::new("out/columbia-ave"));
        assert_eq!(output_dir(Path::new("out"), "../../escape"), Path::new("out/scenario"));
        assert_eq!(output_dir(Path::new("out"), "/abs"), Path::new("out/scenario"));
        assert_eq!(output_dir(Path::new("out"), ".."), Path::new("out/scenario"));
    }

    /// Issue 18 item 9: a mask no satellite ever clears is refused naming the field.
    #[test]
    fn a_sky_without_a_fix_is_refused() {
        let sc = Scenario::from_toml_str(
            "seed = 1\n[time]\nduration_s = 600.0\n[constellation]\nelevation_mask_deg = 89.9\n",
            Path::new("x.toml"),
        )
        .unwrap();
        let store = crate::constellation::nominal_ephemerides(sc.time.start, sc.time.duration_s).unwrap();
        let (mask, field) = (sc.constellation.elevation_mask_rad, "constellation.elevation_mask_deg");
        let e = sc.check_visibility(&store, mask, field).unwrap_err();
        assert_eq!(e.field, "constellation.elevation_mask_deg");
        let ok =
            Scenario::from_toml_str("seed = 1\n[time]\nduration_s = 600.0\n", Path::new("x.toml")).unwrap();
        assert!(ok.check_visibility(&store, ok.constellation.elevation_mask_rad, field).unwrap() >= 4);
    }
}
