//! Configuration of the correction chain: base-station fit and publication, rover age limit.
//!
//! Deserialized (TOML/JSON) into [`RawCorrectionConfig`] with `deny_unknown_fields`, then
//! validated into [`CorrectionConfig`] by `TryFrom`, so an invalid value is an error naming
//! its field. Scenario files reuse these types under `[corrections]`.

use super::message::CorrectionKind;
use serde::{Deserialize, Serialize};

/// An invalid configuration value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("corrections.{field}: {reason} (got {value})")]
pub struct CorrectionConfigError {
    /// Field name.
    pub field: &'static str,
    /// Offending value.
    pub value: f64,
    /// Why it was rejected (with the limit, for a value above one).
    pub reason: String,
}

/// Correction-chain configuration as written in a file; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawCorrectionConfig {
    /// Line-fit window L, s (seed §IV-C; 500 s).
    pub window_s: f64,
    /// Interval between message publications, s.
    pub publish_interval_s: f64,
    /// Which correction the base broadcasts: "line-fit" or "rtcm".
    pub kind: CorrectionKind,
    /// The rover drops corrections older than this (t − t0), s.
    pub max_age_s: f64,
    /// The rover drops a line-fit correction whose age exceeds this multiple of the span the
    /// line was fit over (`window_s` of the message), so a line fit to the first tens of
    /// seconds of a rising satellite is not extrapolated for minutes; 0 (the default) = no
    /// such limit. Measured trade-off in [`super::rover`].
    pub max_extrapolation_ratio: f64,
    /// A satellite unobserved for longer than this restarts its fit, s.
    pub max_gap_s: f64,
    /// Minimum number of samples before a message is published.
    pub min_samples: usize,
    /// Span a new IODE's window must reach before the base switches its messages to it
    /// (the old IODE's window keeps being published meanwhile), s. Defaults to `window_s`.
    pub iode_switch_span_s: Option<f64>,
    /// RTCM-style baseline: window of the short line fit giving the range-rate correction, s.
    pub rtcm_rate_window_s: f64,
    /// Time constant of the Hatch filter smoothing the base pseudoranges with the carrier
    /// phase before the fit ([`super::smoothing`]), s; 0 = raw code (the seed's). Default 100 s
    /// (RTCA DO-229), ionosphere-aided: see [`super::smoothing`] for the measured trade-off.
    pub smoothing_tau_s: f64,
    /// Remove the Klobuchar Î from the code–carrier difference while smoothing (the
    /// single-frequency divergence-reduced filter, [`super::smoothing`]).
    pub smoothing_iono_aided: bool,
    /// Code–carrier innovation that restarts a satellite's smoothing filter (cycle slip or
    /// clock jump), m.
    pub smoothing_slip_threshold_m: f64,
    /// Line fit: also remove the standard troposphere T̂ (Saastamoinen + Niell,
    /// [`super::StandardTroposphere`]) from d̃, like Î, so the line carries only the residual
    /// T − T̂; the rover adds T̂ for its own position. Off: T stays in the line (seed eq. 6).
    /// On by default: the curvature of the slant delay of satellites rising or setting below
    /// ~25° is what a straight line extrapolates worst (tests/acceptance/corrections_world.rs).
    pub tropo_model: bool,
    /// The rover subtracts the rate of its Klobuchar model Î from its Doppler range rate (the
    /// carrier sees −dI/dt: [`super::rover`]); the troposphere's rate is modelled with
    /// `tropo_model`. Off only for a world without ionosphere (error-free scenarios).
    pub iono_rate_model: bool,
    /// The rover also corrects its Doppler range rate with the correction's rate (line-fit
    /// slope b, RTCM RRC) and adds the rate's variance to the Doppler's ([`super::rover`],
    /// "The correction's rate on the Doppler"). Off by default: it removes a bad orbit's
    /// metres per second from the Doppler, but on the default drive it costs the INS's
    /// ≥ 98 % claim (measured in docs/findings.md).
    pub doppler_rate_correction: bool,
}

impl Default for RawCorrectionConfig {
    fn default() -> Self {
        Self {
            window_s: 500.0,
            publish_interval_s: 1.0,
            kind: CorrectionKind::LineFit,
            max_age_s: 900.0,
            max_extrapolation_ratio: 0.0,
            max_gap_s: 10.0,
            min_samples: 10,
            iode_switch_span_s: None,
            rtcm_rate_window_s: 30.0,
            smoothing_tau_s: 100.0,
            smoothing_iono_aided: true,
            smoothing_slip_threshold_m: 10.0,
            tropo_model: true,
            iono_rate_model: true,
            doppler_rate_correction: false,
        }
    }
}

/// Upper bounds of the `[corrections]` values, each with the reason it is the limit: a value
/// past one is a typo (seconds for milliseconds, a digit too many), refused with its field
/// rather than run for hours or silently never publishing.
pub mod limits {
    /// Longest line-fit window, s: no satellite stays above the horizon longer than about
    /// 6 h from one site (GPS period 11 h 58 min), so a longer window is never filled. The
    /// seed's L is 500 s.
    pub const MAX_WINDOW_S: f64 = 6.0 * 3600.0;
    /// Longest publication interval, s: RTCM SC-104 links publish every 1–30 s; a 10 min
    /// interval leaves the rover without a fresh correction for longer than the seed's
    /// robustness result (ℓ > 500 s) covers.
    pub const MAX_PUBLISH_INTERVAL_S: f64 = 600.0;
    /// Largest rover age limit, s: GPS uploads a new ephemeris (IODE) every 2 h and a
    /// correction is tied to its IODE, so a correction is never older than one IODE's
    /// lifetime plus the longest window.
    pub const MAX_AGE_S: f64 = 2.0 * 3600.0 + MAX_WINDOW_S;
    /// Largest age/fit-span ratio of a line-fit correction (0 = none): a line extrapolated
    /// 100× beyond the span it was fit over carries no information from the fit.
    pub const MAX_EXTRAPOLATION_RATIO: f64 = 100.0;
    /// Longest data gap a fit may bridge, s: a GPS satellite (period 11 h 58 min) moves
    /// about 30° across the sky in an hour, so the lines on the two sides of a longer gap
    /// are different lines.
    pub const MAX_GAP_S: f64 = 3600.0;
    /// Highest observation rate the project accepts, Hz: the top of a scenario's
    /// `gnss_rate_hz` range (`sim::scenario::GNSS_RATE_RANGE_HZ`; the estimator does not
    /// depend on the simulator, so a test in the application checks the two agree). Bounds
    /// what a window can hold ([`max_min_samples`]).
    pub const MAX_SAMPLE_RATE_HZ: f64 = 20.0;

    /// Samples a window of `window_s` holds at `rate_hz`: a window keeps the samples of
    /// [t₀ − L, t₀], both ends included, so ⌊L·f⌋ + 1.
    pub fn window_capacity(window_s: f64, rate_hz: f64) -> usize {
        (window_s * rate_hz + 1e-9).floor() as usize + 1
    }

    /// Most samples a fit of a `window_s` window may wait for: what the window holds at
    /// [`MAX_SAMPLE_RATE_HZ`]. More would never be reached, and no correction published.
    pub fn max_min_samples(window_s: f64) -> usize {
        window_capacity(window_s, MAX_SAMPLE_RATE_HZ)
    }
    /// Longest RTCM-style rate window, s: the longest window.
    pub const MAX_RTCM_RATE_WINDOW_S: f64 = MAX_WINDOW_S;
    /// Longest Hatch time constant, s: with single-frequency code the code–carrier
    /// ionospheric divergence (2 dI/dt) grows the smoothing bias with τ; DO-229 uses 100 s
    /// and no published single-frequency filter goes past an hour.
    pub const MAX_SMOOTHING_TAU_S: f64 = 3600.0;
    /// Largest slip threshold of the smoothing filter, m: a 1 ms receiver clock jump is
    /// ≈ 300 km of code–carrier step; a threshold of 1 km still catches it and anything
    /// larger catches no slip at all.
    pub const MAX_SMOOTHING_SLIP_THRESHOLD_M: f64 = 1000.0;
}

/// Validated correction-chain configuration (see [`RawCorrectionConfig`] for the fields).
///
/// The fields are private: a value is built only by [`CorrectionConfig::try_from`] (the
/// file's path, every value checked once against its range and [`limits`]) or by the
/// `with_*` methods and [`CorrectionConfig::edited`], which go through the same check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CorrectionConfig {
    window_s: f64,
    publish_interval_s: f64,
    kind: CorrectionKind,
    max_age_s: f64,
    max_extrapolation_ratio: f64,
    max_gap_s: f64,
    min_samples: usize,
    /// Resolved (the file may leave it to default to `window_s`).
    iode_switch_span_s: f64,
    /// Whether the file set `iode_switch_span_s`, so that [`CorrectionConfig::to_raw`] gives
    /// back what was written and an edited `window_s` still carries the default along.
    #[serde(skip)]
    iode_switch_span_set: bool,
    rtcm_rate_window_s: f64,
    smoothing_tau_s: f64,
    smoothing_iono_aided: bool,
    smoothing_slip_threshold_m: f64,
    tropo_model: bool,
    iono_rate_model: bool,
    doppler_rate_correction: bool,
}

impl CorrectionConfig {
    /// Line-fit window L, s (> 0).
    pub fn window_s(&self) -> f64 {
        self.window_s
    }
    /// Publication interval, s (> 0).
    pub fn publish_interval_s(&self) -> f64 {
        self.publish_interval_s
    }
    /// Broadcast kind.
    pub fn kind(&self) -> CorrectionKind {
        self.kind
    }
    /// Rover maximum correction age, s (≥ 0).
    pub fn max_age_s(&self) -> f64 {
        self.max_age_s
    }
    /// Rover maximum ratio of a line-fit correction's age to its fit span (≥ 0; 0 = none).
    pub fn max_extrapolation_ratio(&self) -> f64 {
        self.max_extrapolation_ratio
    }
    /// Data gap that restarts a fit, s (> 0).
    pub fn max_gap_s(&self) -> f64 {
        self.max_gap_s
    }
    /// Minimum samples per published fit (≥ 2).
    pub fn min_samples(&self) -> usize {
        self.min_samples
    }
    /// Span at which the base switches to a new IODE's window, s (0 < span ≤ window_s).
    pub fn iode_switch_span_s(&self) -> f64 {
        self.iode_switch_span_s
    }
    /// RTCM-style rate window, s (> 0).
    pub fn rtcm_rate_window_s(&self) -> f64 {
        self.rtcm_rate_window_s
    }
    /// Hatch filter time constant, s (≥ 0; 0 = raw code).
    pub fn smoothing_tau_s(&self) -> f64 {
        self.smoothing_tau_s
    }
    /// Ionosphere-aided smoothing.
    pub fn smoothing_iono_aided(&self) -> bool {
        self.smoothing_iono_aided
    }
    /// Slip threshold of the smoothing filter, m (> 0).
    pub fn smoothing_slip_threshold_m(&self) -> f64 {
        self.smoothing_slip_threshold_m
    }
    /// Remove the standard troposphere from the line-fit d̃ (the rover adds it back), and
    /// model its rate in the rover's Doppler.
    pub fn tropo_model(&self) -> bool {
        self.tropo_model
    }
    /// Model the Klobuchar rate in the rover's Doppler.
    pub fn iono_rate_model(&self) -> bool {
        self.iono_rate_model
    }
    /// Correct the rover's Doppler with the correction's rate.
    pub fn doppler_rate_correction(&self) -> bool {
        self.doppler_rate_correction
    }

    /// The configuration as a file would write it (`try_from(c.to_raw()) == c`).
    pub fn to_raw(&self) -> RawCorrectionConfig {
        RawCorrectionConfig {
            window_s: self.window_s,
            publish_interval_s: self.publish_interval_s,
            kind: self.kind,
            max_age_s: self.max_age_s,
            max_extrapolation_ratio: self.max_extrapolation_ratio,
            max_gap_s: self.max_gap_s,
            min_samples: self.min_samples,
            iode_switch_span_s: self.iode_switch_span_set.then_some(self.iode_switch_span_s),
            rtcm_rate_window_s: self.rtcm_rate_window_s,
            smoothing_tau_s: self.smoothing_tau_s,
            smoothing_iono_aided: self.smoothing_iono_aided,
            smoothing_slip_threshold_m: self.smoothing_slip_threshold_m,
            tropo_model: self.tropo_model,
            iono_rate_model: self.iono_rate_model,
            doppler_rate_correction: self.doppler_rate_correction,
        }
    }

    /// The same configuration with the file form changed by `edit`, checked again like a
    /// file (the general builder behind the `with_*` methods).
    pub fn edited(&self, edit: impl FnOnce(&mut RawCorrectionConfig)) -> Result<Self, CorrectionConfigError> {
        let mut raw = self.to_raw();
        edit(&mut raw);
        Self::try_from(raw)
    }

    /// The same configuration with the switches, which cannot be out of range, replaced.
    fn switched(&self, set: impl FnOnce(&mut Self)) -> Self {
        let mut c = self.clone();
        set(&mut c);
        c
    }

    /// The same configuration broadcasting `kind`.
    pub fn with_kind(&self, kind: CorrectionKind) -> Self {
        self.switched(|c| c.kind = kind)
    }

    /// The same configuration with the standard troposphere removed from the line or not.
    pub fn with_tropo_model(&self, on: bool) -> Self {
        self.switched(|c| c.tropo_model = on)
    }

    /// The same configuration with ionosphere-aided smoothing or not.
    pub fn with_smoothing_iono_aided(&self, on: bool) -> Self {
        self.switched(|c| c.smoothing_iono_aided = on)
    }

    /// The same configuration with the rover's Klobuchar-rate model on or off.
    pub fn with_iono_rate_model(&self, on: bool) -> Self {
        self.switched(|c| c.iono_rate_model = on)
    }

    /// The same configuration with the rover's Doppler corrected by the correction's rate
    /// or not.
    pub fn with_doppler_rate_correction(&self, on: bool) -> Self {
        self.switched(|c| c.doppler_rate_correction = on)
    }

    /// The same configuration publishing every `interval_s` (checked).
    pub fn with_publish_interval_s(&self, interval_s: f64) -> Result<Self, CorrectionConfigError> {
        self.edited(|r| r.publish_interval_s = interval_s)
    }

    /// The same configuration with the rover's age limit `max_age_s` (checked).
    pub fn with_max_age_s(&self, max_age_s: f64) -> Result<Self, CorrectionConfigError> {
        self.edited(|r| r.max_age_s = max_age_s)
    }

    /// The same configuration with raw-code corrections (no carrier smoothing).
    pub fn raw_code(&self) -> Self {
        self.switched(|c| c.smoothing_tau_s = 0.0)
    }

    /// The same configuration with the base code carrier-smoothed with time constant `tau_s`
    /// (RTCA DO-229 / DO-245A use 100 s); a non-positive or non-finite `tau_s` means raw code.
    pub fn smoothed(&self, tau_s: f64) -> Result<Self, CorrectionConfigError> {
        let tau = if tau_s.is_finite() && tau_s > 0.0 { tau_s } else { 0.0 };
        self.edited(|r| r.smoothing_tau_s = tau)
    }
}

impl Default for CorrectionConfig {
    fn default() -> Self {
        // The raw defaults are valid by construction (checked in a test).
        Self::try_from(RawCorrectionConfig::default()).unwrap_or_else(|_| unreachable!())
    }
}

fn refused(field: &'static str, value: f64, reason: impl Into<String>) -> CorrectionConfigError {
    CorrectionConfigError { field, value, reason: reason.into() }
}

/// `v` in (0, max].
fn positive(field: &'static str, v: f64, max: f64) -> Result<f64, CorrectionConfigError> {
    if !(v.is_finite() && v > 0.0) {
        return Err(refused(field, v, "must be a finite number > 0"));
    }
    at_most(field, v, max)
}

/// `v` in [0, max]; `reason` says what 0 means.
fn non_negative(field: &'static str, v: f64, max: f64, reason: &str) -> Result<f64, CorrectionConfigError> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(refused(field, v, reason));
    }
    at_most(field, v, max)
}

/// `v` ≤ `max`, its [`limits`] entry.
fn at_most(field: &'static str, v: f64, max: f64) -> Result<f64, CorrectionConfigError> {
    if v > max {
        return Err(refused(field, v, format!("must be <= {max} (corrections::config::limits)")));
    }
    Ok(v)
}

impl TryFrom<RawCorrectionConfig> for CorrectionConfig {
    type Error = CorrectionConfigError;
    fn try_from(r: RawCorrectionConfig) -> Result<Self, Self::Error> {
        use limits::*;
        let window_s = positive("window_s", r.window_s, MAX_WINDOW_S)?;
        let switch = positive("iode_switch_span_s", r.iode_switch_span_s.unwrap_or(window_s), f64::INFINITY)?;
        if switch > window_s {
            return Err(refused(
                "iode_switch_span_s",
                switch,
                "must not exceed window_s (a window never spans more than L)",
            ));
        }
        if r.min_samples < 2 {
            return Err(refused("min_samples", r.min_samples as f64, "a line needs at least 2 samples"));
        }
        let max_samples = max_min_samples(window_s);
        if r.min_samples > max_samples {
            return Err(refused(
                "min_samples",
                r.min_samples as f64,
                format!(
                    "must be <= {max_samples}: a {window_s} s window (window_s) holds at most {max_samples} samples at {MAX_SAMPLE_RATE_HZ} Hz, the highest rate accepted (corrections::config::limits), so no correction would ever be published"
                ),
            ));
        }
        Ok(Self {
            window_s,
            publish_interval_s: positive("publish_interval_s", r.publish_interval_s, MAX_PUBLISH_INTERVAL_S)?,
            kind: r.kind,
            max_age_s: non_negative("max_age_s", r.max_age_s, MAX_AGE_S, "must be a finite number >= 0")?,
            max_extrapolation_ratio: non_negative(
                "max_extrapolation_ratio",
                r.max_extrapolation_ratio,
                MAX_EXTRAPOLATION_RATIO,
                "must be a finite number >= 0 (0 = no limit)",
            )?,
            max_gap_s: positive("max_gap_s", r.max_gap_s, MAX_GAP_S)?,
            min_samples: r.min_samples,
            iode_switch_span_s: switch,
            iode_switch_span_set: r.iode_switch_span_s.is_some(),
            rtcm_rate_window_s: positive("rtcm_rate_window_s", r.rtcm_rate_window_s, MAX_RTCM_RATE_WINDOW_S)?,
            smoothing_tau_s: non_negative(
                "smoothing_tau_s",
                r.smoothing_tau_s,
                MAX_SMOOTHING_TAU_S,
                "must be a finite number >= 0 (0 = no smoothing)",
            )?,
            smoothing_iono_aided: r.smoothing_iono_aided,
            smoothing_slip_threshold_m: positive(
                "smoothing_slip_threshold_m",
                r.smoothing_slip_threshold_m,
                MAX_SMOOTHING_SLIP_THRESHOLD_M,
            )?,
            tropo_model: r.tropo_model,
            iono_rate_model: r.iono_rate_model,
            doppler_rate_correction: r.doppler_rate_correction,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_seed() {
        let c = CorrectionConfig::default();
        assert_eq!(c.window_s(), 500.0);
        assert_eq!(c.iode_switch_span_s(), 500.0);
        assert_eq!(c.kind(), CorrectionKind::LineFit);
        assert_eq!(c.smoothing_tau_s(), 100.0, "carrier-smoothed code by default (DO-229)");
        assert!(c.smoothing_iono_aided());
        assert!(c.tropo_model(), "standard troposphere removed from the line by default");
        assert_eq!(c.raw_code().smoothing_tau_s(), 0.0);
        assert_eq!(c.raw_code().smoothed(100.0), Ok(c.clone()));
        assert_eq!(CorrectionConfig::try_from(c.to_raw()), Ok(c));
    }

    #[test]
    fn invalid_values_name_their_field() {
        let e = CorrectionConfig::try_from(RawCorrectionConfig { window_s: -1.0, ..Default::default() })
            .unwrap_err();
        assert_eq!(e.field, "window_s");
        let e = CorrectionConfig::try_from(RawCorrectionConfig { min_samples: 1, ..Default::default() })
            .unwrap_err();
        assert_eq!(e.field, "min_samples");
        let e = CorrectionConfig::try_from(RawCorrectionConfig {
            iode_switch_span_s: Some(600.0),
            ..Default::default()
        })
        .unwrap_err();
        assert_eq!(e.field, "iode_switch_span_s");
        assert!(e.to_string().starts_with("corrections.iode_switch_span_s"));
        for tau in [-1.0, f64::NAN] {
            let e = CorrectionConfig::try_from(RawCorrectionConfig {
                smoothing_tau_s: tau,
                ..Default::default()
            })
            .unwrap_err();
            assert_eq!(e.field, "smoothing_tau_s");
        }
        let e = CorrectionConfig::try_from(RawCorrectionConfig {
            smoothing_slip_threshold_m: 0.0,
            ..Default::default()
        })
        .unwrap_err();
        assert_eq!(e.field, "smoothing_slip_threshold_m");
        assert!(CorrectionConfig::try_from(RawCorrectionConfig {
            smoothing_tau_s: 0.0,
            ..Default::default()
        })
        .is_ok());
    }

    /// Issue 18: a value mistyped by 1000× (or more) is refused with its field and limit,
    /// the largest value allowed still passes.
    #[test]
    fn values_past_their_limit_are_refused() {
        let d = RawCorrectionConfig::default();
        type Set = fn(&mut RawCorrectionConfig, f64);
        let cases: [(&str, f64, f64, Set); 8] = [
            ("window_s", d.window_s, limits::MAX_WINDOW_S, |r, v| {
                r.window_s = v;
                r.iode_switch_span_s = Some(1.0);
            }),
            ("publish_interval_s", d.publish_interval_s, limits::MAX_PUBLISH_INTERVAL_S, |r, v| {
                r.publish_interval_s = v
            }),
            ("max_age_s", d.max_age_s, limits::MAX_AGE_S, |r, v| r.max_age_s = v),
            ("max_extrapolation_ratio", 1.0, limits::MAX_EXTRAPOLATION_RATIO, |r, v| {
                r.max_extrapolation_ratio = v
            }),
            ("max_gap_s", d.max_gap_s, limits::MAX_GAP_S, |r, v| r.max_gap_s = v),
            ("rtcm_rate_window_s", d.rtcm_rate_window_s, limits::MAX_RTCM_RATE_WINDOW_S, |r, v| {
                r.rtcm_rate_window_s = v
            }),
            ("smoothing_tau_s", d.smoothing_tau_s, limits::MAX_SMOOTHING_TAU_S, |r, v| r.smoothing_tau_s = v),
            (
                "smoothing_slip_threshold_m",
                d.smoothing_slip_threshold_m,
                limits::MAX_SMOOTHING_SLIP_THRESHOLD_M,
                |r, v| r.smoothing_slip_threshold_m = v,
            ),
        ];
        for (field, typical, max, set) in cases {
            let with = |v: f64| {
                let mut r = RawCorrectionConfig::default();
                set(&mut r, v);
                CorrectionConfig::try_from(r)
            };
            assert!(with(max).is_ok(), "{field} = {max} (the limit) is allowed");
            let e = with(1000.0 * typical).unwrap_err();
            assert_eq!(e.field, field);
            assert!(e.to_string().contains(&format!("must be <= {max}")), "{e}");
            assert!(e.to_string().contains(&format!("got {}", 1000.0 * typical)), "{e}");
        }
        let e = CorrectionConfig::try_from(RawCorrectionConfig {
            min_samples: 1000 * d.min_samples * 10,
            ..Default::default()
        })
        .unwrap_err();
        assert_eq!(e.field, "min_samples");
        // The limit follows the window: 500 s at 20 Hz hold 10 001 samples, 30 s hold 601.
        let with = |window_s: f64, min_samples: usize| {
            CorrectionConfig::try_from(RawCorrectionConfig {
                window_s,
                iode_switch_span_s: Some(window_s),
                min_samples,
                ..Default::default()
            })
        };
        assert!(with(500.0, 10_001).is_ok());
        let e = with(500.0, 10_002).unwrap_err();
        assert_eq!(e.field, "min_samples");
        assert!(e.to_string().contains("must be <= 10001") && e.to_string().contains("20 Hz"), "{e}");
        assert!(with(30.0, 601).is_ok());
        assert_eq!(with(30.0, 602).unwrap_err().field, "min_samples");
        assert_eq!(limits::window_capacity(0.5, 1.0), 1);
        assert_eq!(limits::window_capacity(120.0, 0.1), 13);
    }

    /// The builders go through the file's check and keep every other value.
    #[test]
    fn builders_are_checked_like_the_file() {
        let d = CorrectionConfig::default();
        let c = d.with_publish_interval_s(5.0).unwrap();
        assert_eq!(c.publish_interval_s(), 5.0);
        assert_eq!(c.with_publish_interval_s(1.0), Ok(d.clone()));
        assert_eq!(d.with_publish_interval_s(0.0).unwrap_err().field, "publish_interval_s");
        assert_eq!(d.with_max_age_s(1e9).unwrap_err().field, "max_age_s");
        assert!(!d.with_tropo_model(false).tropo_model());
        assert_eq!(d.with_tropo_model(false).with_tropo_model(true), d);
        assert_eq!(d.with_kind(CorrectionKind::Rtcm).kind(), CorrectionKind::Rtcm);
        // An IODE switch span left to default follows an edited window; a set one does not.
        let short = d.edited(|r| r.window_s = 300.0).unwrap();
        assert_eq!(short.iode_switch_span_s(), 300.0);
        let set = d.edited(|r| r.iode_switch_span_s = Some(400.0)).unwrap();
        assert_eq!(set.edited(|r| r.window_s = 300.0).unwrap_err().field, "iode_switch_span_s");
    }
}
