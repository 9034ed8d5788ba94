//! A scenario file as the application reads it: the world it simulates ([`sim::Scenario`])
//! and what the estimator side assumes — the base station's correction chain
//! (`[corrections]`, [`CorrectionConfig`]) and the rover filters (`[filter]`,
//! [`FilterSettings`]). The world never reads the estimator's sections, and the estimator's
//! never read the world's truth.
//!
//! One code path for every command, test and bench: scenario file → [`ScenarioFile`] (every
//! section validated once, here, with the file, line and field of a bad value) → a command's
//! override (`--latency`, `--gamma`), applied through the same validating constructors
//! ([`ScenarioFile::with_fixed_latency`], [`ScenarioFile::with_gamma`]).

use estimator::models::ephemeris::EphemerisStore;
use estimator::navigation::corrections::{CorrectionConfig, RawCorrectionConfig};
use estimator::navigation::filter::settings::{FilterSettings, RawFilterSettings};
use serde::Deserialize;
use sim::channel::LatencyModel;
use sim::scenario::{FieldError, Scenario, ScenarioError};
use std::path::Path;

/// The estimator's sections of a scenario file. Top-level keys other than these are the
/// world's, checked (unknown keys refused) by [`Scenario::from_toml_str`].
#[derive(Debug, Default, Deserialize)]
struct EstimatorSectionsRaw {
    corrections: Option<RawCorrectionConfig>,
    filter: Option<RawFilterSettings>,
}

/// A validated scenario file: its world and the estimator side's configuration.
///
/// The fields are private so that every combination is checked across sections
/// ([`ScenarioFile::cross_check`]); the world's sections read through (`Deref`), and are
/// changed with [`ScenarioFile::edit_world`], which checks again.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioFile {
    world: Scenario,
    corrections: CorrectionConfig,
    filter: FilterSettings,
}

impl std::ops::Deref for ScenarioFile {
    type Target = Scenario;
    fn deref(&self) -> &Scenario {
        &self.world
    }
}

/// `corrections.<field>` / `filter.<field>` from an estimator configuration error.
fn section_error(section: &str, field: &str, value: f64, reason: &str) -> FieldError {
    FieldError::new(field, format!("{value} {reason}")).prefixed(section)
}

impl ScenarioFile {
    /// Load and validate a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Read { file: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate scenario text; `file` names it in errors and anchors the world's
    /// relative paths. The world's sections first, then `[corrections]`, `[filter]` and the
    /// checks across both sides.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, ScenarioError> {
        let world = Scenario::from_toml_str(text, file)?;
        let (corrections, filter) = estimator_sections(text, file)?;
        let sc = Self { world, corrections, filter };
        sc.cross_check().map_err(|e| ScenarioError::invalid(text, file, e))?;
        Ok(sc)
    }

    /// A scenario from already validated parts (checked across them).
    pub fn new(
        world: Scenario,
        corrections: CorrectionConfig,
        filter: FilterSettings,
    ) -> Result<Self, FieldError> {
        let sc = Self { world, corrections, filter };
        sc.cross_check()?;
        Ok(sc)
    }

    /// The world: time, sites, constellation, truth errors, trajectory, IMU, channel, faults.
    pub fn world(&self) -> &Scenario {
        &self.world
    }

    /// The base station's correction chain and the rover's age limit (`[corrections]`).
    pub fn corrections(&self) -> &CorrectionConfig {
        &self.corrections
    }

    /// What the rover filters assume (`[filter]`).
    pub fn filter(&self) -> &FilterSettings {
        &self.filter
    }

    /// The world alone.
    pub fn into_world(self) -> Scenario {
        self.world
    }

    /// The same file with its world changed by `edit`, checked again across sections.
    pub fn edit_world(mut self, edit: impl FnOnce(&mut Scenario)) -> Result<Self, FieldError> {
        edit(&mut self.world);
        self.world.cross_check()?;
        self.cross_check()?;
        Ok(self)
    }

    /// The same file with another correction configuration.
    pub fn with_corrections(self, corrections: CorrectionConfig) -> Result<Self, FieldError> {
        Self::new(self.world, corrections, self.filter)
    }

    /// The same file with other filter assumptions.
    pub fn with_filter(self, filter: FilterSettings) -> Result<Self, FieldError> {
        Self::new(self.world, self.corrections, filter)
    }

    /// The command line's `--gamma`: the filters' NP threshold γ replaced, validated by
    /// [`FilterSettings::with_gamma`] (an error names `--gamma` and says why; the caller
    /// adds the value).
    pub fn with_gamma(self, gamma: f64) -> Result<Self, FieldError> {
        let filter =
            self.filter.with_gamma(gamma).map_err(|e| FieldError::new("--gamma", e.reason.to_string()))?;
        self.with_filter(filter)
    }

    /// The command line's `--latency`: the channel's latency replaced by a fixed ℓ (loss
    /// and outages kept), validated by the channel (an error names `--latency`) and checked
    /// to leave an analysed span (an error names `channel.latency.latency_s`).
    pub fn with_fixed_latency(self, latency_s: f64) -> Result<Self, FieldError> {
        let channel = self
            .world
            .channel
            .clone()
            .with_latency(LatencyModel::Fixed { latency_s })
            .map_err(|e| FieldError::new("--latency", e.reason.to_string()))?;
        self.edit_world(|w| w.channel = channel)
    }

    /// The base warm-up excluded from statistics: the line-fit window L (seed §VI-A), at
    /// most half the run.
    pub fn warmup_s(&self) -> f64 {
        warmup_for_s(&self.corrections, self.world.time.duration_s)
    }

    /// Whether a fixed correction latency ℓ leaves epochs to analyse: the statistics start
    /// at the warm-up plus ℓ (a correction issued at t₀ ≥ L reaches the rover at t₀ + ℓ) and
    /// must start before the last epoch. The message names the span.
    pub fn check_analysis_span(&self, latency_s: f64) -> Result<(), String> {
        let t = &self.world.time;
        let warmup_s = self.warmup_s();
        let last_epoch_s = ((t.duration_s * t.gnss_rate_hz).floor()) / t.gnss_rate_hz;
        if warmup_s + latency_s >= last_epoch_s {
            return Err(format!(
                "latency {latency_s} s after the {warmup_s} s warm-up leaves no epoch to analyse: the analysed span starts at {} s and the last epoch is at {last_epoch_s} s (time.duration_s = {})",
                warmup_s + latency_s,
                t.duration_s
            ));
        }
        Ok(())
    }

    /// The elevation mask in force (the higher of the world's and the filters') and the
    /// field that sets it.
    pub fn effective_mask(&self) -> (f64, &'static str) {
        let world = self.world.constellation.elevation_mask_rad;
        let filter = self.filter.raw().elevation_mask_deg.to_radians();
        if filter > world {
            (filter, "filter.elevation_mask_deg")
        } else {
            (world, "constellation.elevation_mask_deg")
        }
    }

    /// Refuse a sky with no position fix anywhere in the run under the mask in force
    /// ([`Self::effective_mask`], [`Scenario::check_visibility`]). Returns the count of
    /// the first epoch with 4 or more satellites.
    pub fn check_visibility(&self, store: &EphemerisStore) -> Result<usize, FieldError> {
        let (mask_rad, field) = self.effective_mask();
        self.world.check_visibility(store, mask_rad, field)
    }

    /// Why the INS cannot give a solution in this scenario, if it cannot: it takes its
    /// initial heading from the GNSS velocity once the car moves (a consumer gyro cannot
    /// gyrocompass; `estimator::navigation::filter::ins::align`), so with the rover parked
    /// (no `[route]`) it never aligns. `run` reports that as "no solution"; the sweeps, which
    /// score the INS, refuse such a scenario up front with this reason.
    pub fn ins_cannot_align(&self) -> Option<String> {
        self.world.route.is_none().then(|| {
            format!(
                "scenario {:?} parks the rover (no [route]): the INS takes its heading from the GNSS velocity once the car moves, so it never aligns",
                self.world.name
            )
        })
    }

    /// What only both sides together can check, so that `check` refuses what `run` would
    /// fail on later: a fixed channel latency must leave epochs to analyse after the warm-up,
    /// and the base's window must be able to hold `min_samples` at the world's GNSS rate
    /// (else no correction is ever published).
    fn cross_check(&self) -> Result<(), FieldError> {
        let (c, rate_hz) = (&self.corrections, self.world.time.gnss_rate_hz);
        let capacity =
            estimator::navigation::corrections::config::limits::window_capacity(c.window_s(), rate_hz);
        if c.min_samples() > capacity {
            return Err(FieldError::new(
                "corrections.min_samples",
                format!(
                    "{} must be <= {capacity}: a {} s window (corrections.window_s) holds at most {capacity} samples at {rate_hz} Hz (time.gnss_rate_hz), so no correction would ever be published",
                    c.min_samples(),
                    c.window_s()
                ),
            ));
        }
        if let Some(latency_s) = self.world.channel.fixed_latency_s() {
            self.check_analysis_span(latency_s)
                .map_err(|m| FieldError::new("channel.latency.latency_s", m))?;
        }
        Ok(())
    }
}

/// The estimator's sections of `text` (a scenario, or a settings file for recorded data
/// that has only these), validated: `[corrections]` and `[filter]`, each defaulted when
/// absent; every other top-level key is left to the world. Errors name `file`, the line and
/// the field.
pub fn estimator_sections(
    text: &str,
    file: &Path,
) -> Result<(CorrectionConfig, FilterSettings), ScenarioError> {
    let raw: EstimatorSectionsRaw =
        toml::from_str(text).map_err(|e| sim::scenario::parse_error(&e, text, file))?;
    let invalid = |e: FieldError| ScenarioError::invalid(text, file, e);
    let corrections = CorrectionConfig::try_from(raw.corrections.unwrap_or_default())
        .map_err(|e| invalid(section_error("corrections", e.field, e.value, &e.reason)))?;
    let filter = FilterSettings::try_from(raw.filter.unwrap_or_default())
        .map_err(|e| invalid(section_error("filter", e.field, e.value, e.reason)))?;
    Ok((corrections, filter))
}

/// [`ScenarioFile::warmup_s`] from the correction settings and the run's length (before a
/// scenario exists, e.g. for recorded data).
pub fn warmup_for_s(corrections: &CorrectionConfig, duration_s: f64) -> f64 {
    corrections.window_s().min(0.5 * duration_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimator::navigation::corrections::CorrectionKind;

    fn load(text: &str) -> Result<ScenarioFile, ScenarioError> {
        ScenarioFile::from_toml_str(text, Path::new("x.toml"))
    }

    /// `(field, line)` of a text that must be refused for a bad value.
    fn invalid(text: &str) -> (String, Option<usize>) {
        match load(text) {
            Err(ScenarioError::Invalid { field, line, .. }) => (field, line),
            other => panic!("{text:?}: expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn corrections_section_is_read_and_validated_here() {
        let sc = load("seed = 1\n[corrections]\nwindow_s = 300.0\nkind = \"rtcm\"\n").unwrap();
        assert_eq!(sc.corrections().window_s(), 300.0);
        assert_eq!(sc.corrections().kind(), CorrectionKind::Rtcm);
        assert_eq!(sc.corrections().smoothing_tau_s(), 100.0, "carrier-smoothed base code by default");
        let defaults = load("seed = 1\n").unwrap();
        assert_eq!(defaults.corrections(), &CorrectionConfig::default());
        assert_eq!(defaults.filter(), &FilterSettings::default());
        let bad = "seed = 1\n[corrections]\npublish_interval_s = 0.0\n";
        assert_eq!(invalid(bad), ("corrections.publish_interval_s".into(), Some(3)));
        let bad = "seed = 1\n[corrections]\nsmoothing_tau_s = -100.0\n";
        assert_eq!(invalid(bad), ("corrections.smoothing_tau_s".into(), Some(3)));
        let raw = load("seed = 1\n[corrections]\nsmoothing_tau_s = 0.0\n");
        assert_eq!(raw.expect("raw code is valid").corrections().smoothing_tau_s(), 0.0);
        match load("seed = 1\n[time]\nduration_s = 600.0\n[corrections]\nwindow = 3.0\n") {
            Err(ScenarioError::Parse { field, line, message, .. }) => {
                assert_eq!((field.as_str(), line), ("corrections.window", Some(5)));
                assert!(message.contains("unknown field `window`"), "{message}");
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn filter_section_is_read_and_validated_here() {
        let sc = load("seed = 1\n[filter]\ngamma = 2.5\n").unwrap();
        assert_eq!(sc.filter().raw().gamma, 2.5);
        let (field, line) = invalid("seed = 1\n\n[filter]\ngamma = -1.0\n");
        assert_eq!((field.as_str(), line), ("filter.gamma", Some(4)));
        match load("seed = 1\n[filter]\ngama = 2.0\n") {
            Err(ScenarioError::Parse { field, line, .. }) => {
                assert_eq!((field.as_str(), line), ("filter.gama", Some(3)))
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    /// Issue 17: a `[filter]` number typed 1000× too large is refused with its field and line,
    /// like a value below its lower bound; the defaults and the values the shipped scenarios
    /// use stay accepted.
    #[test]
    fn filter_values_a_thousand_times_too_large_are_refused() {
        let d = estimator::navigation::filter::settings::RawFilterSettings::default();
        let fields = [
            ("gamma", d.gamma),
            ("code_sigma_m", d.code_sigma_m),
            ("doppler_sigma_m_s", d.doppler_sigma_m_s),
            ("noise_cn0_ref_dbhz", d.noise_cn0_ref_dbhz),
            ("multipath_tau_s", d.multipath_tau_s),
            ("multipath_sigma_m", d.multipath_sigma_m),
            ("multipath_elevation_a", d.multipath_elevation_a),
            ("acc_tau_s", d.acc_tau_s),
            ("acc_sigma_horizontal_m_s2", d.acc_sigma_horizontal_m_s2),
            ("acc_sigma_vertical_m_s2", d.acc_sigma_vertical_m_s2),
            ("manoeuvre_acc_sigma_m_s2", d.manoeuvre_acc_sigma_m_s2),
            ("manoeuvre_bias_consider_mu", d.manoeuvre_bias_consider_mu),
            ("standstill_alpha", d.standstill_alpha),
            ("standstill_vel_sigma_m_s", d.standstill_vel_sigma_m_s),
            ("standstill_acc_sigma_m_s2", d.standstill_acc_sigma_m_s2),
            ("elevation_mask_deg", d.elevation_mask_deg),
        ];
        for (key, default) in fields {
            assert!(load(&format!("seed = 1\n[filter]\n{key} = {default:?}\n")).is_ok(), "{key} default");
            let (field, line) = invalid(&format!("seed = 1\n\n[filter]\n{key} = {:?}\n", default * 1000.0));
            assert_eq!((field.as_str(), line), (format!("filter.{key}").as_str(), Some(4)), "{key}");
        }
        assert!(load("seed = 1\n[filter]\nelevation_mask_deg = 89.0\ngamma = 100.0\n").is_ok());
        assert_eq!(invalid("seed = 1\n[filter]\nelevation_mask_deg = 90.0\n").0, "filter.elevation_mask_deg");
    }

    /// Issue 18 item 9: a fixed latency must leave an analysed span after the warm-up, the
    /// same rule for the file's channel and for `--latency`.
    #[test]
    fn a_fixed_latency_must_leave_an_analysed_span() {
        let text =
            "seed = 1\n[time]\nduration_s = 60.0\n[channel.latency]\nmodel = \"fixed\"\nlatency_s = 30.0\n";
        let (field, line) = invalid(text);
        assert_eq!((field.as_str(), line), ("channel.latency.latency_s", Some(6)));
        let sc = load("seed = 1\n[time]\nduration_s = 60.0\n").unwrap();
        assert!(sc.check_analysis_span(29.0).is_ok());
        assert!(sc.check_analysis_span(30.0).is_err(), "warm-up 30 s + 30 s reaches the last epoch");
        let e = sc.clone().with_fixed_latency(30.0).unwrap_err();
        assert_eq!(e.field, "channel.latency.latency_s");
        let e = sc.clone().with_fixed_latency(-1.0).unwrap_err();
        assert_eq!(e.field, "--latency");
        let l = sc.with_fixed_latency(29.0).unwrap();
        assert_eq!(l.channel.fixed_latency_s(), Some(29.0));
    }

    #[test]
    fn overrides_are_validated_like_the_file() {
        let sc = load("seed = 1\n").unwrap();
        assert_eq!(sc.clone().with_gamma(1.0).unwrap().filter().raw().gamma, 1.0);
        assert_eq!(sc.clone().with_gamma(0.0).unwrap_err().field, "--gamma");
        let e = sc.edit_world(|w| w.time.duration_s = 100.0).unwrap();
        assert_eq!(e.warmup_s(), 50.0, "the warm-up is at most half the run");
    }

    /// The mask in force is the higher of the world's and the filters'.
    #[test]
    fn a_sky_without_a_fix_is_refused_with_the_mask_in_force() {
        let sc = load("seed = 1\n[time]\nduration_s = 600.0\n[filter]\nelevation_mask_deg = 89.9\n").unwrap();
        let store = sim::constellation::nominal_ephemerides(sc.time.start, sc.time.duration_s).unwrap();
        assert_eq!(sc.check_visibility(&store).unwrap_err().field, "filter.elevation_mask_deg");
        let ok = load("seed = 1\n[time]\nduration_s = 600.0\n").unwrap();
        assert!(ok.check_visibility(&store).unwrap() >= 4);
    }
}
