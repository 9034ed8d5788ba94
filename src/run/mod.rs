//! The run layer: from a scenario to the compared filters' results, the shared set-up of
//! every command (`run`, `process`, the sweeps, the tests and the benches).
//!
//! The end-to-end chain (the project design's "Data flow"):
//!
//! ```text
//! sim::World ─► base ObservationEpoch ─► estimator BaseStation ─► CorrectionMessage (both kinds)
//!           │                                     └─► sim CorrectionChannel (latency, loss, outages)
//!           └─► rover ObservationEpoch (+ §IX-A outliers) ─► RoverCorrector (eq. 9–10)
//!                 ─► GnssEpoch (compensated Δρ, Doppler range rate) ─► RoverFilter(s) ─► Solution
//! solutions + truth ─► EpochRecord (NED error, covariance, counts, NEES) ─► metrics
//! ```
//!
//! - [`prepare`] simulates a scenario once: its world ([`sim::world::World::from_scenario`]),
//!   the base station's messages of both kinds ([`Dataset`]) and the rover's IMU record, all
//!   from the one rover trajectory the world drives.
//! - [`filters`] builds the PVA filter and the GNSS/INS EKF with the scenario's installation
//!   (lever arm, IMU rate) and the assumptions of its `[filter]` section, never the world's
//!   truth settings.
//! - [`RunSpec`] holds one rover run's settings; [`RunSpec::for_scenario`] is the one way to
//!   build them from a scenario.
//! - [`run_rover`] replays a [`Dataset`] through the channel of a [`RunSpec`] into the
//!   filters ([`replay`], the same chain recorded data goes through), so every filter,
//!   latency and correction kind sees identical measurements. Outliers are drawn from the
//!   run's own stream before any filter sees the data (seed §IX-A: the same corrupted data
//!   for every algorithm).
//! - [`score`] compares each solution with the truth ([`EpochRecord`]).
//! - Statistics use the analysed span only: the epochs after the base warm-up plus a fixed
//!   latency ([`warmup_s`], [`analysis_start_s`]).
//!
//! The rover never sees truth: its receiver-side processing — approximate position and clock
//! from its own fixes, reception time, satellite clock and drift, noise σ — is
//! [`estimator::navigation::corrections::RoverReceiver`], the same code that runs on recorded data.

mod dataset;
mod filters;
mod records;
mod replay;
mod spec;

pub use dataset::{prepare, prepare_in, prepare_publishing, BasePublisher, Dataset, Prepared, Published};
pub use filters::{filters, run_filters, run_filters_with_fixes, FilterOptions};
pub use records::{score, AntennaTruth, EpochRecord, Fix, RunRecords, ScoredTruth, Scorer};
pub use replay::{
    replay, run_rover, run_rover_with, ReplayOptions, ReplaySetup, Replayed, RoverBack, RoverFront,
    RoverInput,
};
pub use spec::{analysis_start_s, max_age_for_latency_s, warmup_for_s, warmup_s, RunSpec};

use crate::scenario::ScenarioFile;
use estimator::navigation::corrections::{CorrectionKind, DgnssError};
use estimator::navigation::filter::settings::FilterSettingsError;
use estimator::navigation::filter::FilterError;
use estimator::types::time::GpsTime;
use sim::imu::ImuError;
use sim::scenario::ScenarioError;
use sim::validation::FieldError;
use sim::world::WorldError;
use std::path::Path;

/// The built-in default scenario (the seed's Columbia Ave experiment), embedded so that
/// `dgnss run` works from any directory.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../scenarios/columbia-ave.toml");
/// How the built-in scenario is named in messages.
pub const DEFAULT_SCENARIO_LABEL: &str = "scenarios/columbia-ave.toml (built-in)";

/// Why a run could not be set up or did not finish.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scenario file is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scenario's world could not be built.
    #[error(transparent)]
    World(#[from] WorldError),
    /// No epoch of the run sees 4 satellites above the mask in force (the field names it).
    #[error("{}: {}", .0.field, .0.message)]
    Visibility(FieldError),
    /// The rover's IMU record could not be simulated.
    #[error(transparent)]
    Imu(#[from] ImuError),
    /// The run's channel with its override (a fixed latency ℓ) is invalid.
    #[error(transparent)]
    Channel(#[from] sim::channel::ChannelConfigError),
    /// The filter settings with a run's override (γ) are invalid.
    #[error(transparent)]
    FilterSettings(#[from] FilterSettingsError),
    /// A filter refused its configuration.
    #[error(transparent)]
    FilterConfig(#[from] FilterError),
    /// The base station rejected its input.
    #[error("base station at {t}: {source}")]
    Base {
        /// Epoch.
        t: GpsTime,
        /// What went wrong.
        source: DgnssError,
    },
    /// A filter failed in a way it could not recover from.
    #[error("{filter} at {t}: {source}")]
    Filter {
        /// Filter name.
        filter: &'static str,
        /// Epoch.
        t: GpsTime,
        /// What went wrong.
        source: FilterError,
    },
    /// The run asks for a correction kind the data set does not hold.
    #[error("no {0:?} corrections simulated")]
    MissingCorrections(CorrectionKind),
}

/// A validated scenario with the text it came from (the sweeps' fingerprint covers its
/// values, so shards of one sweep cannot be merged with another's).
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// Validated scenario: the world and the estimator's sections.
    pub scenario: ScenarioFile,
    /// Its TOML text.
    pub text: String,
}

impl LoadedScenario {
    /// Fingerprint of the scenario's values + seed. It is taken over the TOML document as
    /// re-serialized with sorted keys, so that editing a comment, the layout or the order of
    /// keys does not orphan a half-finished sweep, while every change of a value does.
    pub fn fingerprint(&self) -> String {
        let canonical = self.text.parse::<toml::Table>().map(|t| t.to_string());
        // The text was validated, so it parses; the raw text is a safe fallback all the same.
        crate::sweep::fingerprint(canonical.as_deref().unwrap_or(&self.text), self.scenario.seed)
    }
}

/// Load `path`, or the built-in default scenario when `None`.
pub fn load_scenario(path: Option<&Path>) -> Result<LoadedScenario, ScenarioError> {
    let (text, label) = match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|source| ScenarioError::Read { file: p.to_path_buf(), source })?,
            p,
        ),
        None => (DEFAULT_SCENARIO_TOML.to_string(), Path::new(DEFAULT_SCENARIO_LABEL)),
    };
    let scenario = ScenarioFile::from_toml_str(&text, label)?;
    Ok(LoadedScenario { scenario, text })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded(text: &str) -> LoadedScenario {
        LoadedScenario {
            scenario: ScenarioFile::from_toml_str(text, Path::new("t.toml")).unwrap(),
            text: text.into(),
        }
    }

    #[test]
    fn the_fingerprint_follows_values_not_comments_or_layout() {
        let base = loaded(DEFAULT_SCENARIO_TOML);
        let commented = DEFAULT_SCENARIO_TOML.replace("# length of the run", "#   length of this run");
        let spaced = DEFAULT_SCENARIO_TOML.replace("gnss_rate_hz = 1.0", "gnss_rate_hz   =   1.0");
        assert_ne!(commented, DEFAULT_SCENARIO_TOML);
        assert_ne!(spaced, DEFAULT_SCENARIO_TOML);
        assert_eq!(loaded(&commented).fingerprint(), base.fingerprint());
        assert_eq!(loaded(&spaced).fingerprint(), base.fingerprint());
        let value = DEFAULT_SCENARIO_TOML.replace("gnss_rate_hz = 1.0", "gnss_rate_hz = 2.0");
        let seed = DEFAULT_SCENARIO_TOML.replace("seed = 20190613", "seed = 20190614");
        assert_ne!(loaded(&value).fingerprint(), base.fingerprint());
        assert_ne!(loaded(&seed).fingerprint(), base.fingerprint());
    }
}
