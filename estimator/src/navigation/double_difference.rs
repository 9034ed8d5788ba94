//! Rover measurements and double differences (seed §IV-D, eq. 10 and 12–19).
//!
//! **Input.** A rover filter consumes [`GnssEpoch`]s of [`CompensatedMeasurement`]s: the
//! DGNSS-compensated pseudorange Δρ = ρ − ĉ (eq. 10), the pseudorange rate from Doppler
//! (eq. 3 sign: positive receding, i.e. −λ·D with the RINEX Doppler D), and the satellite
//! position/velocity at transmission expressed in the ECEF frame of the reception instant.
//! How the corrections were made (latency-robust line fit, last value + rate, none) is not
//! this module's business, so the same filters run on simulated and real data.
//!
//! **Double differences.** The pivot s_p is the satellite of highest elevation (eq. 13):
//! - pseudorange DD ∇Δρ^s = Δρ^s − Δρ^{s_p} (eq. 13), model
//!   R(p, p̂^s) − R(p, p̂^{s_p}) + M^s − M^{s_p} + dη (eq. 14);
//! - single-differenced Doppler with the satellite motion removed,
//!   λΔD^s = ρ̇^s + κ^s 1^s·v̂^s (eq. 15, 1^s the unit vector from satellite to receiver), model
//!   κ^s 1^s·v + c·ḃ_r (eq. 16), then the DD λ∇ΔD^s = λΔD^s − λΔD^{s_p} (eq. 17), model
//!   (κ^s 1^s − κ^{s_p} 1^{s_p})·v + dε (eq. 18). The Doppler pivot is the highest-elevation
//!   satellite that has a Doppler; normally the same satellite.
//!
//! **The light-time factor κ^s** ([`range_rate_factor`]). The seed's eq. 15–16 treat the
//! range rate as 1^s·(v − v^s), the derivative of the range at a *fixed* flight time τ. But
//! τ = ρ/c shrinks as the range shrinks, so the transmission time moves with the reception
//! time: dt_tx/dt_rx = 1 − ρ̇/c. Differentiating ρ = |p_r(t) − p^s_I(t − τ)| in the inertial
//! frame aligned with ECEF at reception gives ρ̇ = 1^s·(v − v^s) / (1 − 1^s·w^s/c), with
//! w^s = v^s + ω_e × p^s the satellite's *inertial* velocity (the receiver's ω_e × p_r term
//! drops out of the numerator because 1^s·(ω_e × (p_r − p^s)) = 0). So κ^s = 1/(1 − 1^s·w^s/c)
//! ≈ 1 + 1^s·w^s/c. 1^s·w^s reaches ±2 km/s (the Earth-rotation part ω_e × p^s alone is
//! 1.9 km/s at GPS altitude), so κ − 1 ≈ 6·10⁻⁶, times a satellite's range rate of up to
//! 800 m/s: up to 5 mm/s per satellite, different for every satellite, so the double
//! difference does not cancel it. Left out, a Doppler weighted at σ ≈ cm/s turns it into a
//! velocity bias that the filter integrates into decimetres of position (Kaplan & Hegarty,
//! *Understanding GPS*, 2nd ed., §2.5.6 and §8.2: the pseudorange rate is the derivative of
//! the pseudorange with respect to *receive* time; Misra & Enge, *GPS*, 2nd ed., §6.2).
//!
//! **Covariance.** With independent undifferenced noise variances σ_s² the DD noise
//! covariance is D Σ Dᵀ: σ_s² + σ_p² on the diagonal and σ_p² between any two rows of the same
//! kind sharing the pivot (correlation ≈ 0.5 for equal variances). The seed keeps only the
//! diagonal (eq. 19, "the cross-satellite correlation ... has been ignored", §V-B); this
//! crate uses the full matrix by default ([`DdCovariance::Full`]) and keeps the seed's
//! version as [`DdCovariance::Diagonal`]. Pseudorange and Doppler noises are independent.
//!
//! **Elevation/C/N0 dependent variances** ([`NoiseModel`]): either
//! σ²(el) = σ0² (1 + a / sin² el) (the a² + b²/sin² el form of RTKLIB's `varerr`; with a = 1
//! the variance is 2σ0² at zenith, 5σ0² at 30° and grows as 1/sin² el toward the horizon), or
//! the DLL thermal-noise law σ² = σ0² · 10^{(C0 − C/N0)/10}, i.e. variance inversely
//! proportional to the linear carrier-to-noise density (Kaplan & Hegarty, *Understanding GPS*,
//! 2nd ed., §5.6.2, eq. 5.78 leading term).
//!
//! Frames/units: ECEF metres and m/s; variances in m² and m²/s².
//!
//! Limitations: single constellation/frequency (GPS L1); the satellite-velocity error term of
//! eq. 16 is neglected as in the seed; line-of-sight vectors are evaluated at the filter's
//! predicted position and the Doppler rows carry no position Jacobian (an error of 10 m in
//! that position changes 1^s·(v − v^s) by ~2 mm/s; after convergence the error is centimetres).

use crate::types::frames::{earth_rate_ecef_rad_s, Ecef, SPEED_OF_LIGHT_M_S};
use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use nalgebra::{DMatrix, Vector3};

/// One satellite's DGNSS-compensated rover measurements at one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompensatedMeasurement {
    /// Satellite.
    pub sat: SatId,
    /// DGNSS-compensated pseudorange Δρ = ρ − ĉ(t; t0) (eq. 10), m; satellite clock removed
    /// with the same ephemeris as the correction.
    pub pseudorange_m: f64,
    /// Pseudorange rate from Doppler, m/s, eq. 3 sign (positive when the range grows):
    /// −λ_L1 · D_RINEX. `None` if the receiver gave no Doppler.
    pub range_rate_m_s: Option<f64>,
    /// Satellite position at transmission, ECEF frame of the reception instant, m.
    pub sat_pos_m: Ecef,
    /// Satellite velocity at transmission, same frame, m/s.
    pub sat_vel_m_s: Ecef,
    /// Elevation seen from the rover, rad.
    pub el_rad: f64,
    /// Carrier-to-noise density, dB-Hz, if known.
    pub cn0_dbhz: Option<f64>,
    /// Standard deviation of the undifferenced pseudorange white noise, m.
    pub sigma_pr_m: f64,
    /// Standard deviation of the undifferenced range-rate white noise, m/s.
    pub sigma_rr_m_s: f64,
    /// Age t − t0 of the differential correction applied to the pseudorange, s (`None`:
    /// unknown or no correction). A receiver knows it from the message's time of
    /// applicability; [`CorrectionErrorModel`] turns it into a variance.
    pub correction_age_s: Option<f64>,
}

/// The error of an aged differential correction, one first-order Gauss–Markov process per
/// satellite (an undifferenced pseudorange bias, like multipath): correlation time τ_c and
/// an age-dependent variance σ_c²(age) = σ₀² + q·age + (k·age)².
///
/// The variance law is the age-degradation model of SBAS and DGNSS error bounds (RTCA DO-229
/// §A.4.5: the fast/long-term correction degradation grows with the age of the message;
/// RTCM SC-104's UDRE plus the rate-of-change uncertainty times the age): σ₀ is the error of
/// a fresh correction, q·age the random-walk part (the truth wanders away from the fitted
/// line), (k·age)² the error of the fitted rate extrapolated over the age. The error is a
/// Markov process, not white noise, because consecutive messages come from line fits over
/// almost the same window (seed §VI-A: L = 500 s) extrapolated over the same age: it
/// changes over the time the window needs to renew, and a filter that treated it as white
/// would average it away (measured: white inflation of R left the NEES optimistic and made
/// the NIS conservative, `tests/properties/prop_consistency.rs` module docs).
///
/// Off by default ([`CorrectionErrorModel::none`], the seed's model): a per-satellite bias of
/// σ_c ≈ 1 m at large ℓ leaves the double differences less to say about position, so the
/// states trade accuracy for consistent covariances; how much is measured in
/// `docs/findings.md` (it changed with the filter fixes of issue 14). Enable it where honest
/// covariances matter (integrity, consistency tests): [`CorrectionErrorModel::base_monitor`],
/// `dgnss run --age-model`.
///
/// [`CorrectionErrorModel::base_monitor`] parameters, from what the base station itself can compute, acting as its own
/// integrity monitor (the reference-station practice of checking broadcast corrections
/// against later measurements): e_mon(k, ℓ) = d̃(k) − (a + b·ℓ) of the message published at
/// k − ℓ, d̃ the base's raw correction sample (eq. 7). Var e_mon(ℓ) minus the fit's residual
/// variance (the base's own multipath + noise, carried as `residual_rms_m` in every message)
/// is the aged-correction error variance. A double difference sees only its part that
/// differs between satellites (a part common to all satellites, such as the base clock's
/// extrapolation error, cancels), so the monitor statistic is taken about each epoch's
/// satellite mean, rescaled by n/(n − 1) for n satellites; the law σ₀² + q·ℓ + (k·ℓ)² is
/// fitted to it at ℓ = 0, 60, 120, 250, 500 s (three seeds of the default drive, line fit,
/// L = 500 s; `cargo run --release --example dd_error_budget monitor` prints both
/// statistics; the figures and the fit are in `docs/findings.md`). τ_c = L = 500 s, the time
/// over which the fit window is renewed. (The base's e_c of seed eq. 40, fresh minus aged fit,
/// overestimates the aged error: it contains the fresh fit's own error too.)
///
/// Limitations: the parameters belong to the base's receiver and antenna (a different base
/// needs its own monitor statistics) and to its 500 s fit window
/// ([`CorrectionErrorModel::base_monitor_for_window`] carries them to another window). The spatial decorrelation over the
/// baseline is not in the base's statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectionErrorModel {
    /// σ₀, the error of a fresh correction, m (at zenith for
    /// [`CorrectionElevationLaw::InverseSineSquared`]).
    pub sigma0_m: f64,
    /// Random-walk rate q of the error variance, m²/s.
    pub random_walk_m2_s: f64,
    /// Growth rate k of the rate-error part with the age, m/s.
    pub growth_m_s: f64,
    /// Correlation time τ_c, s.
    pub tau_s: f64,
    /// How the variance depends on the satellite's elevation.
    pub elevation_law: CorrectionElevationLaw,
    /// The fresh correction's error from the base's own multipath, σ_f(el) = f + h·e^{−el/e₀}
    /// ([`FreshCorrectionError`]), added to the age law's variance; `None`: no such term.
    pub fresh: Option<FreshCorrectionError>,
}

/// The error a fresh (ℓ = 0) line-fit correction carries from the base station's own code
/// multipath: the smoothed multipath the line keeps at its end (the line absorbs only its
/// linear part over the window), one value per satellite that changes as the window renews.
/// The σ a ground station publishes with its corrections for this is GBAS's σ_pr_gnd, sent
/// per satellite in the Type 1 message (RTCA DO-246), with an elevation curve of the same
/// exponential form as the multipath it comes from (RTCA DO-245A, the ground accuracy
/// designators: σ_pr_gnd(θ) = √((a₀ + a₁e^{−θ/θ₀})²/M + a₂²)); RTCM SSR's URA and SBAS's UDRE
/// are the same idea for other error sources. The law is σ_f(el) = f + h·e^{−el/e₀}: the base's multipath curve from
/// its own code-minus-carrier (Hofmann-Wellenhof et al., *GNSS*, §5.3.2), times the square
/// root of the line's end-value variance factor for that multipath after the base's Hatch
/// filter (`corrections::gm_smoothed_line_variance_factors`, exact for a Gauss–Markov
/// process); `cargo run --release --example dd_error_budget base-fresh` measures both
/// (`docs/findings.md`, session 18).
///
/// Why it matters: the base's own aged-correction monitor cannot see this part (its sample at
/// t0 carries the same multipath as the line's end), so without it a rover filter with an
/// honest multipath prior treats the low satellites' fresh corrections as exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreshCorrectionError {
    /// f, the floor (zenith-side) σ, m.
    pub floor_m: f64,
    /// h, the σ added toward the horizon, m.
    pub horizon_m: f64,
    /// e₀, the elevation scale, degrees.
    pub el_scale_deg: f64,
    /// τ_f, the time over which the error keeps its value while the window renews (the 1/e
    /// time of the end values' correlation, `corrections::gm_smoothed_line_end_correlation`), s.
    pub tau_s: f64,
}

impl FreshCorrectionError {
    /// σ_f(el)², m².
    pub fn variance_m2(&self, el_rad: f64) -> f64 {
        let s = self.floor_m + self.horizon_m * (-el_rad.max(0.0).to_degrees() / self.el_scale_deg).exp();
        s * s
    }

    /// Whether the law carries any error.
    pub fn is_active(&self) -> bool {
        self.floor_m > 0.0 || self.horizon_m > 0.0
    }
}

/// The elevation dependence of a [`CorrectionErrorModel`]'s variance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CorrectionElevationLaw {
    /// The same variance at every elevation ([`CorrectionErrorModel::base_monitor`]).
    #[default]
    Uniform,
    /// σ_c²(age, el) = σ_z²(age) / sin² el, the zenith law σ_z² mapped to the line of sight
    /// (elevation floored at 5°). Why: what an aged correction misses is mostly atmosphere
    /// (the residual ionosphere and troposphere drift since the fit), and slant delays grow
    /// with the mapping function ≈ 1/sin el (Saastamoinen 1972; the ionosphere's thin-shell
    /// obliquity factor, RTCA DO-229 §A.4.4.10.4) — the elevation weighting σ² = a² + b²/sin² el
    /// of GNSS code errors (Euler & Goad 1991, *Bull. Géod.* 65; RTKLIB's `errratio` model).
    /// Measured at the base: its monitor statistic times sin² el is about flat across elevation
    /// bins, and on seeds 1–3 the same (0.085–0.099 m² at ℓ = 500 s) where the uniform statistic
    /// is not (0.38–0.60 m²) (`docs/findings.md`, session 16).
    InverseSineSquared,
}

/// The lowest elevation the [`CorrectionElevationLaw::InverseSineSquared`] law maps to, rad
/// (5°, as the multipath law's floor: below it 1/sin² el would grow without bound).
const CORRECTION_MIN_EL_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The line-fit window of the base-monitor statistics behind
/// [`CorrectionErrorModel::base_monitor`], s (the default scenario's, seed §VI-A: L = 500 s).
pub const BASE_MONITOR_WINDOW_S: f64 = 500.0;

/// Variance floor of a correction-error state, m² (keeps the covariance positive definite
/// when the age is unknown; with the model off there are no such states).
pub const CORRECTION_ERROR_FLOOR_M2: f64 = 1e-6;

impl Default for CorrectionErrorModel {
    /// [`CorrectionErrorModel::none`] (see the type's docs for why).
    fn default() -> Self {
        Self::none()
    }
}

impl CorrectionErrorModel {
    /// The base station's own between-satellite monitor statistics of the default drive:
    /// σ₀ = 0.118 m, q = 5.49·10⁻⁴ m²/s, k = 9.47·10⁻⁴ m/s, τ_c = 500 s (see the type's docs).
    pub fn base_monitor() -> Self {
        Self {
            sigma0_m: 0.118,
            random_walk_m2_s: 5.49e-4,
            growth_m_s: 9.47e-4,
            tau_s: 500.0,
            elevation_law: CorrectionElevationLaw::Uniform,
            fresh: None,
        }
    }

    /// The base-monitor statistics at zenith, mapped by 1/sin² el
    /// ([`CorrectionElevationLaw::InverseSineSquared`]): the law fitted to the monitor
    /// statistic times sin² el (about each epoch's satellite mean, rescaled by n/(n − 1), as
    /// [`CorrectionErrorModel::base_monitor`]), at ℓ = 0, 60, 120, 250, 500 s, twelve seeds of
    /// the default drive (1–12, none a test seed; three seeds were too few: they scatter by
    /// 3× at 500 s), L = 500 s, least squares in the relative error (`MONITOR_SEEDS=12 cargo run
    /// --release --example dd_error_budget monitor`): σ₀ = 0.0429 m, q = 6.20·10⁻⁵ m²/s,
    /// k = 3.24·10⁻⁴ m/s, τ_c = 500 s; σ_z = 0.24 m at ℓ = 500 s (the uniform law's 0.72 m is
    /// the pooled mean of the low satellites' larger errors). Not the default: on the claims
    /// seeds it gains accuracy at ℓ = 500 s but leaves the PVA's NEES conservative there and
    /// costs accuracy on other worlds (`docs/findings.md`, session 16); a `[filter]` section
    /// selects it with the `correction_error_*` keys.
    pub fn base_monitor_zenith() -> Self {
        Self {
            sigma0_m: 0.0429,
            random_walk_m2_s: 6.20e-5,
            growth_m_s: 3.24e-4,
            tau_s: BASE_MONITOR_WINDOW_S,
            elevation_law: CorrectionElevationLaw::InverseSineSquared,
            fresh: None,
        }
    }

    /// [`CorrectionErrorModel::base_monitor`] for a line fit over `window_s` instead of the
    /// [`BASE_MONITOR_WINDOW_S`] its statistics were taken with. A least-squares line through
    /// N_eff independent residuals of variance σ² over a window L has its end value uncertain
    /// by 4σ²/N_eff and its slope by 12σ²/(N_eff L²) (Bevington & Robinson, *Data Reduction
    /// and Error Analysis for the Physical Sciences*, 3rd ed., ch. 6, the straight-line fit's
    /// coefficient variances, for N_eff ≫ 1); with N_eff ∝ L (the base's residuals decorrelate
    /// within a fixed time, much shorter than L), σ₀ scales as L^{−1/2} and the rate-error
    /// growth k as L^{−3/2}. The random walk q is the truth wandering away from any line, not
    /// a property of the fit, and stays. τ_c = L, the time the window takes to renew. A
    /// window that is not a positive finite number leaves the reference model.
    ///
    /// Why it matters: a short window extrapolated over an outage (a 120 s fit aged by 300 s:
    /// k·age = 2.4 m against 0.28 m with the 500 s law) carries metres of error that the
    /// 500 s law would let into the position (`docs/findings.md`, the 300 s correction outage).
    pub fn base_monitor_for_window(window_s: f64) -> Self {
        Self::base_monitor().scaled_to_window(window_s)
    }

    /// This model, whose terms were measured with a line-fit window τ_c (`tau_s`), carried to
    /// a fit over `window_s` by the scaling of [`CorrectionErrorModel::base_monitor_for_window`]
    /// (σ₀ ∝ L^{−1/2}, k ∝ L^{−3/2}, q unchanged, τ_c = L). A window that is not a positive
    /// finite number leaves the model as it is.
    pub fn scaled_to_window(&self, window_s: f64) -> Self {
        if !(window_s > 0.0 && window_s.is_finite()) {
            return *self;
        }
        let r = self.tau_s / window_s;
        Self {
            sigma0_m: self.sigma0_m * r.sqrt(),
            random_walk_m2_s: self.random_walk_m2_s,
            growth_m_s: self.growth_m_s * r.powf(1.5),
            tau_s: window_s,
            elevation_law: self.elevation_law,
            fresh: self.fresh,
        }
    }

    /// No correction error (the seed's model): the filters allocate no correction-error
    /// states ([`CorrectionErrorModel::is_active`] is false).
    pub fn none() -> Self {
        Self {
            sigma0_m: 0.0,
            random_walk_m2_s: 0.0,
            growth_m_s: 0.0,
            tau_s: 500.0,
            elevation_law: CorrectionElevationLaw::Uniform,
            fresh: None,
        }
    }

    /// Whether the model carries any error: false for [`CorrectionErrorModel::none`] (σ₀ = q =
    /// k = 0, every variance is the floor [`CORRECTION_ERROR_FLOOR_M2`]). The rover filters
    /// allocate a correction-error state per satellite only for an active model.
    pub fn is_active(&self) -> bool {
        self.sigma0_m > 0.0
            || self.random_walk_m2_s > 0.0
            || self.growth_m_s > 0.0
            || self.fresh.is_some_and(|f| f.is_active())
    }

    /// Bias states per tracked satellite in a rover filter with this model: the multipath
    /// state, followed by the correction-error state if the model [is
    /// active](CorrectionErrorModel::is_active).
    pub fn states_per_satellite(&self) -> usize {
        1 + usize::from(self.is_active())
    }

    /// σ_c²(age, el) of a satellite at elevation `el_rad`, m², never below
    /// [`CORRECTION_ERROR_FLOOR_M2`]; the floor for an unknown age.
    pub fn variance_m2(&self, age_s: Option<f64>, el_rad: f64) -> f64 {
        let v = match age_s {
            Some(a) if a.is_finite() => {
                let a = a.max(0.0);
                let z = self.sigma0_m.powi(2) + self.random_walk_m2_s * a + (self.growth_m_s * a).powi(2);
                let aged = match self.elevation_law {
                    CorrectionElevationLaw::Uniform => z,
                    CorrectionElevationLaw::InverseSineSquared => {
                        z / el_rad.max(CORRECTION_MIN_EL_RAD).sin().powi(2)
                    }
                };
                aged + self.fresh.map_or(0.0, |f| f.variance_m2(el_rad))
            }
            _ => 0.0,
        };
        v.max(CORRECTION_ERROR_FLOOR_M2)
    }

    /// Transition and process noise (φ, q) of one state over `dt_s` whose variance target
    /// moves from `var_prev_m2` to `var_now_m2` (a satellite at `el_rad`): φ = e^{−T/τ},
    /// q = max(σ_now²(1 − φ²), σ_now² − φ² σ_prev²), so the state's variance follows a
    /// growing age (outage) at once and otherwise stays at its stationary value. τ is τ_c, or
    /// with a [`FreshCorrectionError`] the variance-weighted mean of τ_c and τ_f: one
    /// Gauss–Markov state standing for the sum of two keeps the sum's variance and its
    /// spectral density at zero frequency (2τσ², what a filter averaging over time sees).
    pub fn discretize(&self, dt_s: f64, var_prev_m2: f64, var_now_m2: f64, el_rad: f64) -> (f64, f64) {
        let tau = match self.fresh {
            Some(f) if var_now_m2 > 0.0 => {
                let vf = f.variance_m2(el_rad).min(var_now_m2);
                (vf * f.tau_s + (var_now_m2 - vf) * self.tau_s) / var_now_m2
            }
            _ => self.tau_s,
        };
        let phi = (-dt_s / tau).exp();
        let q = (var_now_m2 * (1.0 - phi * phi)).max(var_now_m2 - phi * phi * var_prev_m2);
        (phi, q.max(0.0))
    }

    /// Check the values; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, f64)> {
        if !(self.sigma0_m >= 0.0 && self.sigma0_m.is_finite()) {
            return Err(("correction_error.sigma0_m", self.sigma0_m));
        }
        if !(self.random_walk_m2_s >= 0.0 && self.random_walk_m2_s.is_finite()) {
            return Err(("correction_error.random_walk_m2_s", self.random_walk_m2_s));
        }
        if !(self.growth_m_s >= 0.0 && self.growth_m_s.is_finite()) {
            return Err(("correction_error.growth_m_s", self.growth_m_s));
        }
        if !(self.tau_s > 0.0 && self.tau_s.is_finite()) {
            return Err(("correction_error.tau_s", self.tau_s));
        }
        if let Some(f) = self.fresh {
            if !(f.floor_m >= 0.0 && f.floor_m.is_finite()) {
                return Err(("correction_error.fresh.floor_m", f.floor_m));
            }
            if !(f.horizon_m >= 0.0 && f.horizon_m.is_finite()) {
                return Err(("correction_error.fresh.horizon_m", f.horizon_m));
            }
            if !(f.el_scale_deg > 0.0 && f.el_scale_deg.is_finite()) {
                return Err(("correction_error.fresh.el_scale_deg", f.el_scale_deg));
            }
            if !(f.tau_s > 0.0 && f.tau_s.is_finite()) {
                return Err(("correction_error.fresh.tau_s", f.tau_s));
            }
        }
        Ok(())
    }
}

/// All compensated rover measurements at one receiver epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssEpoch {
    /// Measurement time (GPS time of reception).
    pub t: GpsTime,
    /// One entry per satellite (no duplicates).
    pub meas: Vec<CompensatedMeasurement>,
}

/// Elevation or C/N0 dependent white-noise model of undifferenced measurements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseModel {
    /// σ²(el) = σ0² (1 + a / sin² el), elevation clamped at `min_el_rad` to stay finite.
    Elevation {
        /// σ0 of the pseudorange, m.
        sigma0_pr_m: f64,
        /// σ0 of the range rate, m/s.
        sigma0_rr_m_s: f64,
        /// Elevation coefficient a (dimensionless, ≥ 0).
        a: f64,
        /// Elevation floor for the formula, rad.
        min_el_rad: f64,
    },
    /// σ² = σ0² · 10^{(C0 − C/N0)/10}; falls back to C0 when C/N0 is unknown.
    Cn0 {
        /// σ of the pseudorange at the reference C/N0, m.
        sigma0_pr_m: f64,
        /// σ of the range rate at the reference C/N0, m/s.
        sigma0_rr_m_s: f64,
        /// Reference C/N0 C0, dB-Hz.
        cn0_ref_dbhz: f64,
    },
}

impl Default for NoiseModel {
    /// Consumer receiver (u-blox M8 class) code and Doppler noise: 0.3 m and 0.03 m/s
    /// before the elevation factor, a = 1.
    fn default() -> Self {
        NoiseModel::Elevation { sigma0_pr_m: 0.3, sigma0_rr_m_s: 0.03, a: 1.0, min_el_rad: 5f64.to_radians() }
    }
}

impl NoiseModel {
    /// (σ_pseudorange m, σ_range-rate m/s) at elevation `el_rad` and optional C/N0.
    pub fn sigmas(&self, el_rad: f64, cn0_dbhz: Option<f64>) -> (f64, f64) {
        match *self {
            NoiseModel::Elevation { sigma0_pr_m, sigma0_rr_m_s, a, min_el_rad } => {
                let s = el_rad.max(min_el_rad).sin();
                let f = (1.0 + a / (s * s)).sqrt();
                (sigma0_pr_m * f, sigma0_rr_m_s * f)
            }
            NoiseModel::Cn0 { sigma0_pr_m, sigma0_rr_m_s, cn0_ref_dbhz } => {
                let c = cn0_dbhz.unwrap_or(cn0_ref_dbhz);
                let f = 10f64.powf((cn0_ref_dbhz - c) / 20.0);
                (sigma0_pr_m * f, sigma0_rr_m_s * f)
            }
        }
    }
}

/// How the double-difference noise covariance is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DdCovariance {
    /// Full D Σ Dᵀ, pivot variance on the off-diagonals (default).
    #[default]
    Full,
    /// The seed's diagonal approximation (eq. 19): cross-satellite correlation ignored.
    Diagonal,
}

/// Measurement kind of a double-difference row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DdKind {
    /// Pseudorange DD ∇Δρ, m.
    Pseudorange,
    /// Doppler DD λ∇ΔD (range-rate units), m/s.
    RangeRate,
}

/// Options of double-difference formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdOptions {
    /// Satellites below this elevation are not used, rad.
    pub elevation_mask_rad: f64,
    /// Form Doppler double differences.
    pub use_doppler: bool,
}

impl Default for DdOptions {
    fn default() -> Self {
        Self { elevation_mask_rad: 10f64.to_radians(), use_doppler: true }
    }
}

/// One double-difference measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdRow {
    /// Kind.
    pub kind: DdKind,
    /// The non-pivot satellite.
    pub sat: SatId,
    /// The pivot satellite of this row.
    pub pivot: SatId,
    /// Measured double difference (m or m/s).
    pub z: f64,
    /// Unit vector from the satellite to the receiver at the linearization point, 1^s.
    pub los_sat: Vector3<f64>,
    /// Unit vector from the pivot to the receiver, 1^{s_p}.
    pub los_pivot: Vector3<f64>,
    /// Light-time factors (κ^s, κ^{s_p}) of the range-rate model ([`range_rate_factor`]);
    /// (1, 1) for pseudorange rows.
    pub rate_factor: (f64, f64),
    /// Satellite position (for the nonlinear pseudorange model), m.
    pub sat_pos_m: Ecef,
    /// Pivot position, m.
    pub pivot_pos_m: Ecef,
    /// Undifferenced noise variance of the satellite's measurement (m² or m²/s²).
    pub var_sat: f64,
    /// Undifferenced noise variance of the pivot's measurement.
    pub var_pivot: f64,
}

impl DdRow {
    /// Geometry row: the derivative of the model w.r.t. position, 1^s − 1^{s_p} (pseudorange,
    /// eq. 36), or w.r.t. velocity, κ^s 1^s − κ^{s_p} 1^{s_p} (range rate, eq. 18 with the
    /// light-time factors of the module docs).
    pub fn geometry(&self) -> Vector3<f64> {
        self.los_sat * self.rate_factor.0 - self.los_pivot * self.rate_factor.1
    }

    /// Model value without multipath: R(p, p̂^s) − R(p, p̂^{s_p}) (eq. 14) or
    /// (κ^s 1^s − κ^{s_p} 1^{s_p})·v (eq. 18).
    pub fn predicted(&self, pos_m: &Ecef, vel_m_s: &Ecef) -> f64 {
        match self.kind {
            DdKind::Pseudorange => {
                (pos_m.0 - self.sat_pos_m.0).norm() - (pos_m.0 - self.pivot_pos_m.0).norm()
            }
            DdKind::RangeRate => self.geometry().dot(&vel_m_s.0),
        }
    }
}

/// The double differences of one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct DdSet {
    /// Epoch.
    pub t: GpsTime,
    /// Pseudorange pivot (highest elevation).
    pub pivot: SatId,
    /// Doppler pivot (highest elevation with a Doppler), if any Doppler rows exist.
    pub doppler_pivot: Option<SatId>,
    /// Rows: all pseudorange rows first (satellites in input order), then range-rate rows.
    pub rows: Vec<DdRow>,
    /// Satellites that passed the mask and validity checks (pivot included).
    pub sats_used: Vec<SatId>,
}

/// Why double differences could not be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DdError {
    /// Fewer than two usable satellites.
    #[error("{available} usable satellite(s) at {t}: double differences need two")]
    TooFewSatellites {
        /// Epoch.
        t: GpsTime,
        /// Usable satellites.
        available: usize,
    },
    /// A satellite appears twice in one epoch.
    #[error("{sat} appears twice at {t}")]
    DuplicateSatellite {
        /// Satellite.
        sat: SatId,
        /// Epoch.
        t: GpsTime,
    },
}

/// Whether a measurement's mandatory fields are usable.
fn valid(m: &CompensatedMeasurement) -> bool {
    m.pseudorange_m.is_finite()
        && m.sat_pos_m.iter().all(|v| v.is_finite())
        && m.sat_vel_m_s.iter().all(|v| v.is_finite())
        && m.el_rad.is_finite()
        && m.sigma_pr_m.is_finite()
        && m.sigma_pr_m > 0.0
}

fn valid_doppler(m: &CompensatedMeasurement) -> bool {
    m.range_rate_m_s.is_some_and(f64::is_finite) && m.sigma_rr_m_s.is_finite() && m.sigma_rr_m_s > 0.0
}

/// Light-time factor κ = 1 / (1 − 1ˢ·wˢ/c) of the range rate ρ̇ = κ 1ˢ·(v − vˢ) (module docs),
/// with 1ˢ the unit vector from the satellite to the receiver and wˢ = vˢ + ω_e × pˢ the
/// satellite's inertial velocity; `sat_pos_m` and `sat_vel_m_s` are the satellite's state at
/// transmission in the ECEF frame of the reception instant (as [`CompensatedMeasurement`]).
pub fn range_rate_factor(los_sat_to_rx: &Vector3<f64>, sat_pos_m: &Ecef, sat_vel_m_s: &Ecef) -> f64 {
    let w = sat_vel_m_s.0 + earth_rate_ecef_rad_s().0.cross(&sat_pos_m.0);
    1.0 / (1.0 - los_sat_to_rx.dot(&w) / SPEED_OF_LIGHT_M_S)
}

/// Unit vector from `sat_pos` to `rx_pos`.
fn los(rx_pos_m: &Ecef, sat_pos_m: &Ecef) -> Vector3<f64> {
    (rx_pos_m.0 - sat_pos_m.0).normalize()
}

/// The rows and satellites of [`DdSet::form`] into cleared buffers; returns the pseudorange
/// and Doppler pivots. The usable measurements are filtered afresh wherever they are read
/// (the test is a few comparisons) instead of collected, so nothing is allocated once the
/// buffers have grown.
fn form_rows(
    epoch: &GnssEpoch,
    rover_pos_m: &Ecef,
    opts: &DdOptions,
    rows: &mut Vec<DdRow>,
    sats_used: &mut Vec<SatId>,
) -> Result<(SatId, Option<SatId>), DdError> {
    rows.clear();
    sats_used.clear();
    for (i, m) in epoch.meas.iter().enumerate() {
        if epoch.meas[..i].iter().any(|o| o.sat == m.sat) {
            return Err(DdError::DuplicateSatellite { sat: m.sat, t: epoch.t });
        }
    }
    let usable = || epoch.meas.iter().filter(|m| valid(m) && m.el_rad >= opts.elevation_mask_rad);
    let available = usable().count();
    if available < 2 {
        return Err(DdError::TooFewSatellites { t: epoch.t, available });
    }
    // Highest elevation; ties broken by satellite id so the choice is deterministic.
    let by_el = |a: &&CompensatedMeasurement, b: &&CompensatedMeasurement| {
        a.el_rad.total_cmp(&b.el_rad).then(b.sat.cmp(&a.sat))
    };
    let pivot = usable().max_by(by_el).ok_or(DdError::TooFewSatellites { t: epoch.t, available: 0 })?;
    let los_p = los(rover_pos_m, &pivot.sat_pos_m);
    rows.reserve(2 * available);
    for m in usable().filter(|m| m.sat != pivot.sat) {
        rows.push(DdRow {
            kind: DdKind::Pseudorange,
            sat: m.sat,
            pivot: pivot.sat,
            z: m.pseudorange_m - pivot.pseudorange_m,
            los_sat: los(rover_pos_m, &m.sat_pos_m),
            los_pivot: los_p,
            rate_factor: (1.0, 1.0),
            sat_pos_m: m.sat_pos_m,
            pivot_pos_m: pivot.sat_pos_m,
            var_sat: m.sigma_pr_m * m.sigma_pr_m,
            var_pivot: pivot.sigma_pr_m * pivot.sigma_pr_m,
        });
    }
    let mut doppler_pivot = None;
    if opts.use_doppler {
        let with_d = || usable().filter(|m| valid_doppler(m));
        if with_d().count() >= 2 {
            let dp = with_d().max_by(by_el).ok_or(DdError::TooFewSatellites { t: epoch.t, available: 0 })?;
            let los_dp = los(rover_pos_m, &dp.sat_pos_m);
            let k_dp = range_rate_factor(&los_dp, &dp.sat_pos_m, &dp.sat_vel_m_s);
            // Eq. 15: λΔD = ρ̇ + κ 1^s·v̂^s (satellite motion removed).
            let sd = |m: &CompensatedMeasurement, l: &Vector3<f64>, k: f64| {
                m.range_rate_m_s.unwrap_or(f64::NAN) + k * l.dot(&m.sat_vel_m_s.0)
            };
            let sd_p = sd(dp, &los_dp, k_dp);
            for m in with_d().filter(|m| m.sat != dp.sat) {
                let l = los(rover_pos_m, &m.sat_pos_m);
                let k = range_rate_factor(&l, &m.sat_pos_m, &m.sat_vel_m_s);
                rows.push(DdRow {
                    kind: DdKind::RangeRate,
                    sat: m.sat,
                    pivot: dp.sat,
                    z: sd(m, &l, k) - sd_p,
                    los_sat: l,
                    los_pivot: los_dp,
                    rate_factor: (k, k_dp),
                    sat_pos_m: m.sat_pos_m,
                    pivot_pos_m: dp.sat_pos_m,
                    var_sat: m.sigma_rr_m_s * m.sigma_rr_m_s,
                    var_pivot: dp.sigma_rr_m_s * dp.sigma_rr_m_s,
                });
            }
            doppler_pivot = Some(dp.sat);
        }
    }
    sats_used.extend(usable().map(|m| m.sat));
    Ok((pivot.sat, doppler_pivot))
}

impl DdSet {
    /// Form the double differences of `epoch`, linearized at the rover position
    /// `rover_pos_m` (the filter's prior). Invalid measurements (non-finite values, σ ≤ 0)
    /// and satellites under the mask are skipped; a measurement without a usable Doppler
    /// still contributes its pseudorange.
    pub fn form(epoch: &GnssEpoch, rover_pos_m: &Ecef, opts: &DdOptions) -> Result<Self, DdError> {
        let (mut rows, mut sats_used) = (Vec::new(), Vec::new());
        let (pivot, doppler_pivot) = form_rows(epoch, rover_pos_m, opts, &mut rows, &mut sats_used)?;
        Ok(Self { t: epoch.t, pivot, doppler_pivot, rows, sats_used })
    }

    /// [`DdSet::form`] into this set's own row and satellite buffers (no allocation once they
    /// have grown to the epoch's size): the same rows, bit for bit. On an error the set's
    /// rows are unspecified.
    pub fn form_into(
        &mut self,
        epoch: &GnssEpoch,
        rover_pos_m: &Ecef,
        opts: &DdOptions,
    ) -> Result<(), DdError> {
        let (pivot, doppler_pivot) =
            form_rows(epoch, rover_pos_m, opts, &mut self.rows, &mut self.sats_used)?;
        self.t = epoch.t;
        self.pivot = pivot;
        self.doppler_pivot = doppler_pivot;
        Ok(())
    }

    /// Number of rows of a kind.
    pub fn count(&self, kind: DdKind) -> usize {
        self.rows.iter().filter(|r| r.kind == kind).count()
    }

    /// Noise covariance of the rows. `Full`: R_ii = σ_s² + σ_p², R_ij = σ_p² when rows i, j
    /// have the same kind and pivot (D Σ Dᵀ); `Diagonal`: the off-diagonal terms dropped.
    pub fn covariance(&self, mode: DdCovariance) -> DMatrix<f64> {
        let mut r = DMatrix::zeros(0, 0);
        self.covariance_into(mode, &mut r);
        r
    }

    /// [`DdSet::covariance`] written into `r` (reshaped if its size differs).
    pub fn covariance_into(&self, mode: DdCovariance, r: &mut DMatrix<f64>) {
        let n = self.rows.len();
        if r.shape() == (n, n) {
            r.as_mut_slice().fill(0.0);
        } else {
            *r = DMatrix::zeros(n, n);
        }
        for (i, a) in self.rows.iter().enumerate() {
            r[(i, i)] = a.var_sat + a.var_pivot;
            if mode == DdCovariance::Full {
                for (j, b) in self.rows.iter().enumerate().skip(i + 1) {
                    if a.kind == b.kind && a.pivot == b.pivot {
                        r[(i, j)] = a.var_pivot;
                        r[(j, i)] = a.var_pivot;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::frames::Geodetic;

    fn sat(prn: u8, rx: &Ecef, az_deg: f64, el_deg: f64) -> CompensatedMeasurement {
        let g = rx.to_geodetic();
        let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
        let ned = crate::types::frames::Ned::new(az.cos() * el.cos(), az.sin() * el.cos(), -el.sin());
        let u = g.ecef_from_ned_vector(&ned);
        let pos = Ecef(rx.0 + u.0 * 21_000e3);
        let vel = Ecef::new(1000.0 * prn as f64, -2000.0, 500.0);
        let range = (rx.0 - pos.0).norm();
        let u = (rx.0 - pos.0).normalize();
        CompensatedMeasurement {
            sat: SatId::gps(prn).unwrap(),
            pseudorange_m: range + 1234.5,
            // Static receiver: ρ̇ = κ 1^s·(0 − v^s) + drift.
            range_rate_m_s: Some(-range_rate_factor(&u, &pos, &vel) * u.dot(&vel.0) + 7.0),
            sat_pos_m: pos,
            sat_vel_m_s: vel,
            el_rad: el,
            cn0_dbhz: None,
            sigma_pr_m: 0.5 + prn as f64 * 0.1,
            sigma_rr_m_s: 0.05,
            correction_age_s: None,
        }
    }

    fn epoch(rx: &Ecef) -> GnssEpoch {
        GnssEpoch {
            t: GpsTime::from_week_tow(2000, 100.0),
            meas: vec![
                sat(3, rx, 10.0, 40.0),
                sat(5, rx, 120.0, 75.0),
                sat(9, rx, 250.0, 20.0),
                sat(12, rx, 300.0, 5.0),
            ],
        }
    }

    /// A set refilled by [`DdSet::form_into`] from epochs of other sizes (more satellites, a
    /// new pivot, a satellite without its Doppler) equals a fresh [`DdSet::form`], and
    /// [`DdSet::covariance_into`] a used matrix of the same or another size the fresh matrix.
    #[test]
    fn form_into_a_used_set_equals_a_fresh_form() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let opts = DdOptions::default();
        let small = epoch(&rx);
        let mut large = epoch(&rx);
        large.meas.push(sat(17, &rx, 60.0, 80.0));
        large.meas.push(sat(22, &rx, 200.0, 35.0));
        large.meas[0].range_rate_m_s = None;
        let mut set = DdSet::form(&large, &rx, &opts).unwrap();
        for e in [&small, &large, &small] {
            set.form_into(e, &rx, &opts).unwrap();
            let fresh = DdSet::form(e, &rx, &opts).unwrap();
            assert_eq!(set, fresh);
            let mut r = DMatrix::from_element(2, 2, 7.0);
            for mode in [DdCovariance::Full, DdCovariance::Diagonal, DdCovariance::Full] {
                set.covariance_into(mode, &mut r);
                assert_eq!(r, fresh.covariance(mode), "{mode:?}");
            }
        }
        assert_eq!(
            set.form_into(&GnssEpoch { t: small.t, meas: vec![small.meas[0]] }, &rx, &opts),
            Err(DdError::TooFewSatellites { t: small.t, available: 1 })
        );
    }

    #[test]
    fn pivot_is_highest_and_clock_cancels() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let dd = DdSet::form(&epoch(&rx), &rx, &DdOptions::default()).unwrap();
        assert_eq!(dd.pivot, SatId::gps(5).unwrap());
        // G12 is under the 10° mask.
        assert_eq!(dd.sats_used.len(), 3);
        assert_eq!(dd.count(DdKind::Pseudorange), 2);
        assert_eq!(dd.count(DdKind::RangeRate), 2);
        // Clock bias (1234.5 m) and drift (7 m/s) cancel: the residual at the truth is zero.
        for r in &dd.rows {
            let res = r.z - r.predicted(&rx, &Ecef::zeros());
            assert!(res.abs() < 1e-6, "{r:?}: {res}");
        }
    }

    /// The range-rate model against a central difference of the light-time solved range of
    /// [`crate::models::ephemeris::transmit_state`] for a receiver driving at 20 m/s: the analytic
    /// κ 1ˢ·(v − vˢ) must match to 0.1 mm/s (the difference's own truncation error over
    /// ±0.5 s is ~1e-6 m/s), and the seed's factor-free 1ˢ·(v − vˢ) must not (it is millimetres
    /// per second off for a setting or rising satellite).
    #[test]
    fn range_rate_model_is_the_derivative_of_the_light_time_range() {
        use crate::models::ephemeris::{tests::sample, transmit_state};
        let eph = sample();
        // A site 25° south of the satellite's ground point at toe: it rises, culminates and
        // sets during the ±3.5 h scanned.
        let sub = eph.state_at(eph.toe).pos_m.to_geodetic();
        let site = Geodetic::from_deg(sub.lat_rad.to_degrees() - 25.0, sub.lon_rad.to_degrees(), 250.0);
        let p0 = site.to_ecef();
        let v_rx = site.ecef_from_ned_vector(&crate::types::frames::Ned::new(12.0, -16.0, 0.3));
        let mut worst_seed_model = 0.0f64;
        let mut visible = 0;
        for k in 0..48 {
            let t = eph.toe.add_seconds(-7000.0 + 300.0 * k as f64);
            let ts = transmit_state(&eph, t, &p0);
            let (_, el) = crate::types::frames::azimuth_elevation(&site, &p0, &ts.sat.pos_m);
            if el < 0.0 {
                continue;
            }
            let h = 0.5;
            let range_at = |dt: f64| {
                let p = Ecef(p0.0 + v_rx.0 * dt);
                transmit_state(&eph, t.add_seconds(dt), &p).range_m
            };
            let numeric = (range_at(h) - range_at(-h)) / (2.0 * h);
            let u = ts.los_sat_to_rx.0;
            let plain = u.dot(&(v_rx.0 - ts.sat.vel_m_s.0));
            let model = range_rate_factor(&u, &ts.sat.pos_m, &ts.sat.vel_m_s) * plain;
            assert!((model - numeric).abs() < 1e-4, "t {t}: model {model} numeric {numeric}");
            worst_seed_model = worst_seed_model.max((plain - numeric).abs());
            visible += 1;
        }
        assert!(visible > 10, "{visible} visible epochs");
        assert!(worst_seed_model > 1e-3, "the factor should matter: {worst_seed_model}");
    }

    #[test]
    fn full_covariance_is_d_sigma_dt() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let e = epoch(&rx);
        let dd = DdSet::form(&e, &rx, &DdOptions { elevation_mask_rad: 0.0, use_doppler: false }).unwrap();
        // Explicit differencing operator on the undifferenced variances.
        let used: Vec<&CompensatedMeasurement> = e.meas.iter().collect();
        let n = used.len();
        let sigma = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            n,
            used.iter().map(|m| m.sigma_pr_m.powi(2)),
        ));
        let pi = used.iter().position(|m| m.sat == dd.pivot).unwrap();
        let mut d = DMatrix::zeros(n - 1, n);
        for (row, (k, _)) in used.iter().enumerate().filter(|(k, _)| *k != pi).enumerate() {
            d[(row, k)] = 1.0;
            d[(row, pi)] = -1.0;
        }
        let want = &d * sigma * d.transpose();
        assert!((dd.covariance(DdCovariance::Full) - &want).abs().max() < 1e-12);
        let diag = dd.covariance(DdCovariance::Diagonal);
        assert!((diag.diagonal() - want.diagonal()).abs().max() < 1e-12);
        assert_eq!(diag[(0, 1)], 0.0);
    }

    /// The window scaling: the reference window gives the reference model exactly; a window
    /// four times shorter doubles σ₀, multiplies k by 8, keeps q, and renews in its own time.
    #[test]
    fn base_monitor_scales_with_the_line_fit_window() {
        let reference = CorrectionErrorModel::base_monitor();
        assert_eq!(CorrectionErrorModel::base_monitor_for_window(BASE_MONITOR_WINDOW_S), reference);
        let short = CorrectionErrorModel::base_monitor_for_window(BASE_MONITOR_WINDOW_S / 4.0);
        assert!((short.sigma0_m - 2.0 * reference.sigma0_m).abs() < 1e-12);
        assert!((short.growth_m_s - 8.0 * reference.growth_m_s).abs() < 1e-12);
        assert_eq!(short.random_walk_m2_s, reference.random_walk_m2_s);
        assert_eq!(short.tau_s, BASE_MONITOR_WINDOW_S / 4.0);
        // An aged short fit is far worse than an aged long one.
        assert!(short.variance_m2(Some(300.0), 1.0) > 4.0 * reference.variance_m2(Some(300.0), 1.0));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(CorrectionErrorModel::base_monitor_for_window(bad), reference);
        }
        assert!(short.validate().is_ok());
    }

    /// The fresh-correction term: σ_f(el) = f + h·e^{−el/e₀} added to the age law's variance at
    /// every age (an unknown age keeps the floor), alone enough to make the model active; the
    /// state's correlation time is the variance-weighted mean of τ_f and τ_c; bad values are
    /// refused by name.
    #[test]
    fn fresh_correction_error_adds_its_elevation_law_and_its_time() {
        let fresh = FreshCorrectionError { floor_m: 0.1, horizon_m: 1.3, el_scale_deg: 10.0, tau_s: 240.0 };
        let only = CorrectionErrorModel { fresh: Some(fresh), ..CorrectionErrorModel::none() };
        assert!(only.is_active() && only.states_per_satellite() == 2);
        let el = 20f64.to_radians();
        let want = (0.1 + 1.3 * (-2.0f64).exp()).powi(2);
        assert!((only.variance_m2(Some(0.0), el) - want).abs() < 1e-12);
        assert!((only.variance_m2(Some(500.0), el) - want).abs() < 1e-12, "no age law: constant in age");
        assert_eq!(only.variance_m2(None, el), CORRECTION_ERROR_FLOOR_M2);
        assert!(only.variance_m2(Some(0.0), 10f64.to_radians()) > 4.0 * only.variance_m2(Some(0.0), 1.2));
        let both = CorrectionErrorModel { fresh: Some(fresh), ..CorrectionErrorModel::base_monitor_zenith() };
        let aged = CorrectionErrorModel::base_monitor_zenith().variance_m2(Some(300.0), el);
        assert!((both.variance_m2(Some(300.0), el) - aged - want).abs() < 1e-12);
        // Time: fresh alone renews in τ_f; with the age law the mean of the two, by variance.
        let (phi, _) = only.discretize(1.0, want, want, el);
        assert!((phi - (-1.0f64 / 240.0).exp()).abs() < 1e-12);
        let v = both.variance_m2(Some(300.0), el);
        let tau = (want * 240.0 + aged * both.tau_s) / v;
        let (phi, q) = both.discretize(1.0, v, v, el);
        assert!((phi - (-1.0 / tau).exp()).abs() < 1e-12 && (q - v * (1.0 - phi * phi)).abs() < 1e-15);
        assert_eq!(both.scaled_to_window(120.0).fresh, Some(fresh), "the law is the base's, as published");
        for (bad, field) in [
            (FreshCorrectionError { floor_m: -0.1, ..fresh }, "correction_error.fresh.floor_m"),
            (FreshCorrectionError { horizon_m: f64::NAN, ..fresh }, "correction_error.fresh.horizon_m"),
            (FreshCorrectionError { el_scale_deg: 0.0, ..fresh }, "correction_error.fresh.el_scale_deg"),
            (FreshCorrectionError { tau_s: 0.0, ..fresh }, "correction_error.fresh.tau_s"),
        ] {
            let m = CorrectionErrorModel { fresh: Some(bad), ..CorrectionErrorModel::none() };
            assert_eq!(m.validate().unwrap_err().0, field);
        }
    }

    /// The zenith law maps by 1/sin² el (floored at 5°), the uniform law does not, and both
    /// keep the floor for an unknown age; the window scaling keeps the law.
    #[test]
    fn zenith_law_maps_the_variance_by_the_elevation() {
        let z = CorrectionErrorModel::base_monitor_zenith();
        let at = |el_deg: f64| z.variance_m2(Some(500.0), f64::to_radians(el_deg));
        let zenith = 0.0429f64.powi(2) + 6.20e-5 * 500.0 + (3.24e-4 * 500.0f64).powi(2);
        assert!((at(90.0) - zenith).abs() < 1e-12);
        assert!((at(30.0) - 4.0 * zenith).abs() < 1e-9);
        assert_eq!(at(1.0), at(5.0));
        assert!(at(5.0).is_finite() && at(5.0) > at(10.0));
        assert_eq!(z.variance_m2(None, 0.3), CORRECTION_ERROR_FLOOR_M2);
        // An unknown (NaN) elevation maps as the floor's.
        assert_eq!(z.variance_m2(Some(100.0), f64::NAN), z.variance_m2(Some(100.0), 0.0));
        let u = CorrectionErrorModel::base_monitor();
        assert_eq!(u.variance_m2(Some(500.0), 0.2), u.variance_m2(Some(500.0), 1.5));
        let short = z.scaled_to_window(125.0);
        assert_eq!(short.elevation_law, CorrectionElevationLaw::InverseSineSquared);
        assert!((short.growth_m_s - 8.0 * z.growth_m_s).abs() < 1e-12);
        assert!(z.validate().is_ok() && z.is_active());
    }

    #[test]
    fn noise_models() {
        let m = NoiseModel::Elevation { sigma0_pr_m: 1.0, sigma0_rr_m_s: 0.1, a: 1.0, min_el_rad: 0.1 };
        let (z, _) = m.sigmas(std::f64::consts::FRAC_PI_2, None);
        assert!((z - 2f64.sqrt()).abs() < 1e-12);
        let (l, _) = m.sigmas(30f64.to_radians(), None);
        assert!((l - 5f64.sqrt()).abs() < 1e-12);
        let c = NoiseModel::Cn0 { sigma0_pr_m: 1.0, sigma0_rr_m_s: 0.1, cn0_ref_dbhz: 45.0 };
        // 10 dB weaker: variance ×10.
        assert!((c.sigmas(0.5, Some(35.0)).0.powi(2) - 10.0).abs() < 1e-9);
    }

    #[test]
    fn duplicates_and_too_few_are_errors() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let mut e = epoch(&rx);
        e.meas.push(e.meas[0]);
        assert!(matches!(
            DdSet::form(&e, &rx, &DdOptions::default()),
            Err(DdError::DuplicateSatellite { .. })
        ));
        let e1 = GnssEpoch { t: e.t, meas: vec![e.meas[0]] };
        assert!(matches!(
            DdSet::form(&e1, &rx, &DdOptions::default()),
            Err(DdError::TooFewSatellites { .. })
        ));
    }
}
