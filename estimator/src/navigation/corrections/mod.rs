//! Latency-robust differential GNSS corrections (seed §IV-B/C, eq. 5–11) and the standard
//! RTCM-style baseline they must beat.
//!
//! # Data flow
//!
//! ```text
//! base ObservationEpoch + EphemerisStore ──► BaseStation::process_epoch
//!     ρ̄_bˢ = Hatch(ρ_bˢ, Φ_bˢ, Îˢ)   (carrier smoothing, τ = 100 s; off: ρ̄ = ρ)
//!     c̃ˢ(t) = ρ_bˢ − R(p_b, p̂ˢ) − c·t̂_b + c·t̂ˢ            (eq. 5)
//!     d̃ˢ(t) = c̃ˢ(t) − Îˢ(t)                                 (eq. 7)
//!     least-squares line a + b(t − t0) over [t0 − L, t0]      (§IV-C)
//!  ──► CorrectionMessage [sat, IODE, t0, a, b, …]  (every publish interval)
//!  ──► (channel: latency, loss, outages — in the simulator)
//!  ──► RoverCorrector: ĉ(t; t0) = a + b(t − t0) + Îˢ(t)      (eq. 9, ephemeris of that IODE)
//!                      Δρ = ρ − ĉ(t; t0)                      (eq. 10)
//! ```
//!
//! * [`base`]: the base station (geometry with light time, Sagnac, satellite clock with the
//!   relativistic term and T_GD; base clock estimate; per-satellite, per-IODE fit windows).
//! * [`fit`]: the centred least-squares line with standard errors.
//! * [`message`]: the correction message and its two kinds (line fit, RTCM-style PRC/RRC).
//! * [`rover`]: the rover's correction store, reconstruction and age/IODE checks.
//! * [`latency`]: the correction error e_c(k, ℓ) of eq. 40 and its statistics.
//! * [`smoothing`]: the Hatch filter (carrier-smoothed base code) and its divergence.
//! * [`config`]: the configuration (serde, validated).
//!
//! # Conventions
//!
//! Units: metres, seconds, m/s; times are [`GpsTime`](crate::types::time::GpsTime). Pseudoranges are
//! GPS L1 C/A. The correction is *added to the model* (subtracted from the measurement):
//! Δρ = ρ − ĉ, so ĉ has the sign of the delays (ionosphere and troposphere are positive).
//!
//! # Limitations
//!
//! * Single base station, single frequency. The base code can be carrier-smoothed
//!   (`smoothing_tau_s` > 0: [`smoothing`], Hatch filter, ionosphere-aided with Klobuchar);
//!   the default is raw code (the seed's). The rover uses raw code, so the residual
//!   code–carrier divergence of the base filter (≈ −2τ·d(I − Î)/dt) is a correction error:
//!   on the default world it outweighs the multipath the filter removes, and smoothing both
//!   kinds removes the line fit's advantage over the RTCM-style baseline (see [`smoothing`]).
//! * The troposphere is kept inside the correction (unless `tropo_model`, which removes the
//!   standard model T̂ at the base and adds it back at the rover), as in the seed's eq. 6: the fitted line
//!   carries T (a slowly varying, highly predictable term), and no tropospheric model has to
//!   agree between base and rover. A tropospheric model is used only to reduce the spread of
//!   the base clock estimate (see [`base`]).
//! * The base receiver clock estimate c·t̂_b is a per-epoch weighted robust mean. Its error
//!   c·δt_b is common to every satellite at an epoch and is absorbed by the rover's clock
//!   (seed eq. 11, ct_rb) or cancelled in double differences.

pub mod base;
pub mod config;
pub mod fit;
pub mod latency;
pub mod message;
pub mod receiver;
pub mod rover;
pub mod smoothing;
#[cfg(test)]
mod tests;

pub use base::{BaseCounters, BaseEpochReport, BaseSample, BaseStation};
pub use config::{CorrectionConfig, CorrectionConfigError, RawCorrectionConfig};
pub use fit::{
    fit_line, gm_line_variance_factors, gm_smoothed_line_end_correlation, gm_smoothed_line_variance_factors,
    LineFit,
};
pub use latency::{
    correction_error, correction_error_from, summarize, CorrectionErrorStats, CorrectionHistory,
};
pub use message::{CorrectionKind, CorrectionMessage};
pub use receiver::RoverReceiver;
pub use rover::{
    reconstruct_m, AtmosphereRates, CompensatedEpoch, CompensatedPseudorange, CorrectionRate,
    CorrectionStore, DropCounts, DropReason, RoverCorrector,
};
pub use smoothing::{HatchBank, HatchConfig, RestartReason, Smoothed, SmoothingCounters};

use crate::types::frames::{Ecef, Geodetic};
use crate::types::sat::SatId;
use crate::types::time::GpsTime;

/// Errors of the DGNSS correction chain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DgnssError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] CorrectionConfigError),
    /// An epoch arrived out of time order.
    #[error("base epoch {t} is not after the previous epoch {previous}")]
    EpochOutOfOrder {
        /// This epoch.
        t: GpsTime,
        /// The last processed epoch.
        previous: GpsTime,
    },
    /// A pseudorange is not finite.
    #[error("pseudorange of {sat} at {t} is not finite")]
    NonFinitePseudorange {
        /// Satellite.
        sat: SatId,
        /// Epoch.
        t: GpsTime,
    },
    /// The base position is not a plausible terrestrial position.
    #[error("base position {0:?} m is not near the Earth's surface")]
    ImplausibleBasePosition([f64; 3]),
}

/// A predictor of the L1 ionospheric group delay Î (seed eq. 7, 9): in practice the broadcast
/// Klobuchar model (IS-GPS-200 §20.3.3.5.2.5). The base station and the rover must use the
/// same model and coefficients, or the difference enters the correction.
///
/// Any `Fn(GpsTime, &Geodetic, az_rad, el_rad) -> f64` implements it, so a Klobuchar function
/// with its coefficients captured in a closure plugs in directly.
pub trait IonoModel {
    /// L1 group delay in metres (positive) for a receiver at `rx` seeing a satellite at
    /// azimuth `az_rad`, elevation `el_rad`, at GPS time `t`.
    fn l1_delay_m(&self, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> f64;

    /// d Î/dt, m/s, for a satellite whose azimuth and elevation change at `az_rate_rad_s`,
    /// `el_rate_rad_s`, the receiver fixed and the time advancing (the Doppler's atmosphere
    /// rate: [`AtmosphereRates`]). By default a central difference of [`Self::l1_delay_m`]
    /// over ±[`rover::RATE_STEP_S`] along that linear track; a model with an analytic
    /// derivative (Klobuchar) overrides it.
    #[allow(clippy::too_many_arguments)]
    fn l1_delay_rate_m_s(
        &self,
        t: GpsTime,
        rx: &Geodetic,
        az_rad: f64,
        el_rad: f64,
        az_rate_rad_s: f64,
        el_rate_rad_s: f64,
    ) -> f64 {
        let h = rover::RATE_STEP_S;
        let at = |d: f64| {
            self.l1_delay_m(t.add_seconds(d), rx, az_rad + az_rate_rad_s * d, el_rad + el_rate_rad_s * d)
        };
        (at(h) - at(-h)) / (2.0 * h)
    }

    /// [`Self::l1_delay_m`] and [`Self::l1_delay_rate_m_s`] together (a model that shares
    /// their work overrides it), m and m/s.
    #[allow(clippy::too_many_arguments)]
    fn l1_delay_and_rate_m(
        &self,
        t: GpsTime,
        rx: &Geodetic,
        az_rad: f64,
        el_rad: f64,
        az_rate_rad_s: f64,
        el_rate_rad_s: f64,
    ) -> (f64, f64) {
        (
            self.l1_delay_m(t, rx, az_rad, el_rad),
            self.l1_delay_rate_m_s(t, rx, az_rad, el_rad, az_rate_rad_s, el_rate_rad_s),
        )
    }
}

impl<F> IonoModel for F
where
    F: Fn(GpsTime, &Geodetic, f64, f64) -> f64,
{
    fn l1_delay_m(&self, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> f64 {
        self(t, rx, az_rad, el_rad)
    }
}

/// The broadcast Klobuchar model (IS-GPS-200 §20.3.3.5.2.5,
/// [`crate::models::atmosphere::klobuchar_l1_delay_m`]): the Î of the seed's eq. 7 and 9.
impl IonoModel for crate::models::atmosphere::KlobucharParams {
    fn l1_delay_m(&self, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> f64 {
        crate::models::atmosphere::klobuchar_l1_delay_m(self, t, rx, az_rad, el_rad)
    }

    /// The chain rule through the model
    /// ([`crate::models::atmosphere::klobuchar_l1_delay_and_rate_m`]).
    fn l1_delay_rate_m_s(
        &self,
        t: GpsTime,
        rx: &Geodetic,
        az_rad: f64,
        el_rad: f64,
        az_rate_rad_s: f64,
        el_rate_rad_s: f64,
    ) -> f64 {
        crate::models::atmosphere::klobuchar_l1_delay_and_rate_m(
            self,
            t,
            rx,
            az_rad,
            el_rad,
            az_rate_rad_s,
            el_rate_rad_s,
        )
        .1
    }

    /// One pass through the model for both (the value bit for bit
    /// [`crate::models::atmosphere::klobuchar_l1_delay_m`]'s).
    fn l1_delay_and_rate_m(
        &self,
        t: GpsTime,
        rx: &Geodetic,
        az_rad: f64,
        el_rad: f64,
        az_rate_rad_s: f64,
        el_rate_rad_s: f64,
    ) -> (f64, f64) {
        crate::models::atmosphere::klobuchar_l1_delay_and_rate_m(
            self,
            t,
            rx,
            az_rad,
            el_rad,
            az_rate_rad_s,
            el_rate_rad_s,
        )
    }
}

/// No ionospheric prediction (Î = 0): the line fit then carries the whole ionosphere.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoIonosphere;

impl IonoModel for NoIonosphere {
    fn l1_delay_m(&self, _t: GpsTime, _rx: &Geodetic, _az_rad: f64, _el_rad: f64) -> f64 {
        0.0
    }

    fn l1_delay_rate_m_s(&self, _: GpsTime, _: &Geodetic, _: f64, _: f64, _: f64, _: f64) -> f64 {
        0.0
    }

    fn l1_delay_and_rate_m(&self, _: GpsTime, _: &Geodetic, _: f64, _: f64, _: f64, _: f64) -> (f64, f64) {
        (0.0, 0.0)
    }
}

/// A predictor of the tropospheric delay (e.g. Saastamoinen with a mapping function). Used by
/// the base station **only** to reduce the spread of its clock estimate; the corrections keep
/// the troposphere (seed eq. 6).
pub trait TropoModel {
    /// Slant delay in metres for a receiver at `rx` and a satellite at elevation `el_rad`.
    fn slant_delay_m(&self, t: GpsTime, rx: &Geodetic, el_rad: f64) -> f64;
}

impl<F> TropoModel for F
where
    F: Fn(GpsTime, &Geodetic, f64) -> f64,
{
    fn slant_delay_m(&self, t: GpsTime, rx: &Geodetic, el_rad: f64) -> f64 {
        self(t, rx, el_rad)
    }
}

/// The estimator's standard troposphere (Saastamoinen zenith delays with the standard
/// atmosphere, Niell mapping with its seasonal term:
/// [`crate::models::atmosphere::tropo_slant_delay_at_m`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StandardTroposphere;

impl TropoModel for StandardTroposphere {
    fn slant_delay_m(&self, t: GpsTime, rx: &Geodetic, el_rad: f64) -> f64 {
        crate::models::atmosphere::tropo_slant_delay_at_m(t, rx, el_rad)
    }
}

/// No tropospheric prediction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoTroposphere;

impl TropoModel for NoTroposphere {
    fn slant_delay_m(&self, _t: GpsTime, _rx: &Geodetic, _el_rad: f64) -> f64 {
        0.0
    }
}

/// A site's NED rotation computed once for all its satellites: the two `sin_cos` of
/// [`Geodetic::rot_ned_from_ecef`] per satellite (and per atmosphere-rate step) were a
/// measurable share of the corrections' cost (BENCHMARKS.md, session 13).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SiteFrame {
    rot_ned_from_ecef: nalgebra::Matrix3<f64>,
}

impl SiteFrame {
    pub(crate) fn new(site: &Geodetic) -> Self {
        Self { rot_ned_from_ecef: site.rot_ned_from_ecef() }
    }

    /// [`crate::types::frames::azimuth_elevation`] (rad) with the site's rotation prepared:
    /// the same operations in the same order, so its values bit for bit
    /// (`site_frame_azimuth_elevation_equals_the_free_function_bit_for_bit`).
    pub(crate) fn azimuth_elevation(&self, site_ecef: &Ecef, target_ecef: &Ecef) -> (f64, f64) {
        let ned = self.rot_ned_from_ecef * (target_ecef.0 - site_ecef.0);
        let horiz = (ned.x * ned.x + ned.y * ned.y).sqrt();
        let el = (-ned.z).atan2(horiz);
        let az = ned.y.atan2(ned.x).rem_euclid(std::f64::consts::TAU);
        (az, el)
    }

    /// [`Self::azimuth_elevation`] (bit for bit) and the rates (rad/s) of azimuth and
    /// elevation for a target moving at `target_vel_m_s` (ECEF) seen from a fixed site: with
    /// n = R (x − s) in NED and ṅ = R ẋ, d atan2(y, x)/dt = (x ẏ − y ẋ)/(x² + y²), for the
    /// azimuth atan2(n_E, n_N) and the elevation atan2(−n_D, h), h = √(n_N² + n_E²),
    /// ḣ = (n_N ṅ_N + n_E ṅ_E)/h.
    pub(crate) fn azimuth_elevation_rates(
        &self,
        site_ecef: &Ecef,
        target_ecef: &Ecef,
        target_vel_m_s: &Ecef,
    ) -> ((f64, f64), (f64, f64)) {
        let ned = self.rot_ned_from_ecef * (target_ecef.0 - site_ecef.0);
        let horiz2 = ned.x * ned.x + ned.y * ned.y;
        let horiz = horiz2.sqrt();
        let el = (-ned.z).atan2(horiz);
        let az = ned.y.atan2(ned.x).rem_euclid(std::f64::consts::TAU);
        let rate = self.rot_ned_from_ecef * target_vel_m_s.0;
        let az_rate = (ned.x * rate.y - ned.y * rate.x) / horiz2;
        let horiz_rate = (ned.x * rate.x + ned.y * rate.y) / horiz;
        let el_rate = (horiz * -rate.z + ned.z * horiz_rate) / (horiz2 + ned.z * ned.z);
        ((az, el), (az_rate, el_rate))
    }
}
