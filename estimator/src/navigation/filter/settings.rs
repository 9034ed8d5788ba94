//! The rover filters' assumptions, as the user states them (a scenario's `[filter]` section).
//!
//! A filter knows only what a receiver's user could know: its elevation mask, its residual
//! threshold γ, its models of the rover's code/Doppler noise, multipath and dynamics, and the
//! IMU it was given a data sheet for. None of it is read from a simulated world's truth
//! settings; the defaults below come from data sheets and the literature, and a scenario may
//! deliberately get them wrong (`scenarios/mis-modelled.toml`) to measure what that costs.
//!
//! Deserialized into [`RawFilterSettings`] (`deny_unknown_fields`, every key optional), then
//! validated once into [`FilterSettings`] (private fields): an invalid value is an error naming
//! its field.
//!
//! Defaults and their sources:
//! - `elevation_mask_deg` = 10: RTKLIB's default `pos1-elmask` for kinematic DGPS, and the
//!   seed's receiver mask (§VI);
//! - `gamma` = 3: the NP threshold the seed recommends for its Fig. 3 trade-off (§IX-B);
//! - rover noise, C/N0 law σ² = σ0² 10^{(C0 − C/N0)/10} (Kaplan & Hegarty, *Understanding
//!   GPS*, 2nd ed., eq. 5.78 leading term and eq. 5.98 for the FLL): σ0 = 0.45 m code and
//!   [`DOPPLER_SIGMA0_M_S`] = 0.0191 m/s Doppler at C0 = 47 dB-Hz, the DLL (B_L = 0.5 Hz,
//!   0.5-chip correlator) and FLL (B = 2 Hz, 20 ms) jitter of a consumer L1 C/A receiver at
//!   that C/N0;
//! - rover multipath: τ_M = 30 s, σ_M0 = 0.4 m, a = 1 (σ_M = 0.57 m at zenith, 2.3 m at 10°):
//!   the order of a car-roof patch antenna's code multipath (Kaplan & Hegarty §6.2.2;
//!   shorter correlation than a static antenna's 100–150 s because the reflectors move);
//! - dynamics (PVA): Singer model τ_a = 3 s (Singer 1970; seed §V-A1) in two modes
//!   (`gnss_step` module docs): quiet σ_a = 0.1 m/s² horizontal, 0.02 m/s² vertical (a car
//!   standing or cruising), manoeuvring `manoeuvre_acc_sigma_m_s2` = 2 m/s² (braking at up
//!   to 5–8 m/s², U-turns at up to ~7 m/s² lateral, within 3σ);
//! - `manoeuvre_bias_consider_mu` = 1 (PVA): no Schmidt (consider) update of the bias states
//!   in manoeuvres; below 1 it costs the noisy claims seeds 0.5–2.5 cm of seed-mean H and
//!   leaves the error-free drive's worst seed at 4.0–5.3 cm (docs/findings.md, session 17);
//! - standstill (PVA): a GLRT of zero velocity on the epoch's DD Dopplers of size
//!   `standstill_alpha` = 0.01 (`gnss_step::StandstillTest`); at the first standing epoch
//!   the velocity is held at 0 with σ 3 mm/s per axis, at every one the acceleration with
//!   σ 0.001 m/s² (a car on its brakes sways by millimetres;
//!   [`PvaConfig::standstill_vel_sigma_m_s`]), and no motion noise is added while it stands;
//! - IMU (INS): the ADIS16360 data-sheet model of seed Appendix B
//!   ([`ImuErrorModel::adis16360`]); `"navigation"` selects [`ImuErrorModel::navigation_grade`];
//! - non-holonomic constraint point (INS): `nhc_lever_arm_m` = [0, 0, 0], the IMU over the
//!   rear axle; the installation's value, like the antenna lever arm
//!   ([`InsConfig::nhc_lever_arm_b_m`]).
//! - aged-correction error (`correction_error_*`) and the fresh correction's error from the
//!   base's multipath (`correction_fresh_*`, [`FreshCorrectionError`]): off (no such states).
//!   With the rover's own code-minus-carrier prior they make the PVA's NEES honest but cost
//!   accuracy at ℓ = 0, so they are opt-in (docs/findings.md, sessions 16–18, with the keys).

use super::gnss_step::{GnssStepOptions, MultipathModel, StandstillTest, DEFAULT_STANDSTILL_ALPHA};
use super::ins::model::ImuErrorModel;
use super::ins::InsConfig;
use super::pva::{PvaConfig, STANDSTILL_ACC_SIGMA_M_S2, STANDSTILL_VEL_SIGMA_M_S};
use crate::navigation::double_difference::{
    CorrectionElevationLaw, CorrectionErrorModel, DdOptions, FreshCorrectionError, NoiseModel,
};
use crate::navigation::outlier::{NpTest, DEFAULT_GAMMA};
use crate::types::frames::Body;
use serde::{Deserialize, Serialize};

/// The default rover Doppler σ0 at C0 = 47 dB-Hz, m/s: the FLL thermal jitter of Kaplan &
/// Hegarty, *Understanding GPS*, 2nd ed., eq. 5.98, σ_f = 1/(2πT) √(4 F B_n/(C/N0) ·
/// (1 + 1/(T C/N0))) Hz with F = 1 (above ~35 dB-Hz), B_n = 2 Hz, T = 20 ms, times λ_L1:
/// 0.1006 Hz, 0.0191 m/s (checked in a test). It was 0.02, a rounding up of the same
/// figure that made the Doppler rows, the best-modelled rows a receiver has, 9 % too
/// conservative in variance: the GNSS/INS's Doppler NIS per row 0.92 instead of 0.99
/// (docs/findings.md, session 10).
pub const DOPPLER_SIGMA0_M_S: f64 = 0.0191;

/// An invalid `[filter]` value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("filter.{field}: {reason} (got {value})")]
pub struct FilterSettingsError {
    /// Field name.
    pub field: &'static str,
    /// Offending value.
    pub value: f64,
    /// Why it was rejected.
    pub reason: &'static str,
}

/// The IMU error model the INS assumes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AssumedImu {
    /// ADIS16360 data-sheet model (seed Appendix B).
    #[default]
    Adis16360,
    /// Navigation grade (NV-IMU1000 class).
    Navigation,
}

impl AssumedImu {
    /// The error model.
    pub fn model(self) -> ImuErrorModel {
        match self {
            AssumedImu::Adis16360 => ImuErrorModel::adis16360(),
            AssumedImu::Navigation => ImuErrorModel::navigation_grade(),
        }
    }
}

/// `[filter]` as written in a file; every key has the default of the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawFilterSettings {
    /// Satellites below this elevation are not used by the filters, deg in [0, 90).
    pub elevation_mask_deg: f64,
    /// Neyman–Pearson threshold γ, in (0, 100].
    pub gamma: f64,
    /// Code σ0 at the reference C/N0, m, in (0, 100].
    pub code_sigma_m: f64,
    /// Doppler (range-rate) σ0 at the reference C/N0, m/s, in (0, 10].
    pub doppler_sigma_m_s: f64,
    /// Reference C/N0 of the noise law, dB-Hz, in (0, 100].
    pub noise_cn0_ref_dbhz: f64,
    /// Multipath correlation time τ_M, s, in (0, 3600].
    pub multipath_tau_s: f64,
    /// Multipath σ_M0, m, in (0, 100].
    pub multipath_sigma_m: f64,
    /// Multipath elevation coefficient a, in [0, 100]: σ_M² = σ_M0² (1 + a / sin² el).
    pub multipath_elevation_a: f64,
    /// Singer acceleration correlation time τ_a, s, in (0, 600].
    pub acc_tau_s: f64,
    /// Singer stationary σ_a horizontal, m/s², in [0, 50].
    pub acc_sigma_horizontal_m_s2: f64,
    /// Singer stationary σ_a vertical, m/s², in [0, 10].
    pub acc_sigma_vertical_m_s2: f64,
    /// The PVA's manoeuvring mode: horizontal σ_a, m/s² (in [`acc_sigma_horizontal_m_s2`, 50]; the
    /// vertical level grows in the same ratio; equal to it: one mode only).
    pub manoeuvre_acc_sigma_m_s2: f64,
    /// The PVA's bias states take a Schmidt (consider) update at the epochs whose manoeuvre
    /// probability μ exceeds this value, in [0, 1] (1: never;
    /// [`GnssStepOptions::bias_consider_above_mu`]).
    pub manoeuvre_bias_consider_mu: f64,
    /// The PVA's standstill test: the probability α of missing a standing epoch, in [0, 1)
    /// (0: no standing mode).
    pub standstill_alpha: f64,
    /// The PVA's standstill hold: velocity σ per axis at the first standing epoch, m/s, in
    /// (0, 0.5].
    pub standstill_vel_sigma_m_s: f64,
    /// The PVA's standstill hold: acceleration σ per axis, m/s², in (0, 0.5].
    pub standstill_acc_sigma_m_s2: f64,
    /// The IMU error model the INS assumes: "adis16360" or "navigation".
    pub imu: AssumedImu,
    /// The INS's non-holonomic constraint point (the rear axle's centre) from the
    /// IMU, body axes forward-right-down, m, each in [−30, 30]
    /// ([`InsConfig::nhc_lever_arm_b_m`]).
    pub nhc_lever_arm_m: [f64; 3],
    /// Aged-correction error σ₀ of a fresh correction, m, in [0, 100]
    /// ([`CorrectionErrorModel`]; all three terms 0: no correction-error states).
    pub correction_error_sigma0_m: f64,
    /// Aged-correction error random-walk rate q, m²/s, in [0, 1].
    pub correction_error_random_walk_m2_s: f64,
    /// Aged-correction error rate-error growth k, m/s, in [0, 1].
    pub correction_error_growth_m_s: f64,
    /// The line-fit window the three terms above were measured with, s, in (0, 86400]: the
    /// filters carry them to the scenario's window
    /// ([`CorrectionErrorModel::scaled_to_window`]).
    pub correction_error_window_s: f64,
    /// The aged-correction error's elevation law: "inverse_sine_squared" (the three terms at
    /// zenith, mapped by 1/sin² el) or "uniform".
    pub correction_error_elevation_law: CorrectionElevationLaw,
    /// The fresh correction's error from the base's own multipath, σ_f(el) = f + h·e^{−el/e₀}
    /// ([`FreshCorrectionError`]): the floor f, m, in [0, 10] (f and h both 0: no such term).
    pub correction_fresh_floor_m: f64,
    /// Its horizon term h, m, in [0, 10].
    pub correction_fresh_horizon_m: f64,
    /// Its elevation scale e₀, degrees, in (0, 90].
    pub correction_fresh_el_scale_deg: f64,
    /// Its correlation time τ_f, s, in (0, 86400].
    pub correction_fresh_tau_s: f64,
}

impl Default for RawFilterSettings {
    fn default() -> Self {
        Self {
            elevation_mask_deg: 10.0,
            gamma: DEFAULT_GAMMA,
            code_sigma_m: 0.45,
            doppler_sigma_m_s: DOPPLER_SIGMA0_M_S,
            noise_cn0_ref_dbhz: 47.0,
            multipath_tau_s: MultipathModel::default().tau_s,
            multipath_sigma_m: MultipathModel::default().sigma0_m,
            multipath_elevation_a: MultipathModel::default().elevation_a,
            acc_tau_s: 3.0,
            acc_sigma_horizontal_m_s2: 0.1,
            acc_sigma_vertical_m_s2: 0.02,
            manoeuvre_acc_sigma_m_s2: 2.0,
            manoeuvre_bias_consider_mu: 1.0,
            standstill_alpha: DEFAULT_STANDSTILL_ALPHA,
            standstill_vel_sigma_m_s: STANDSTILL_VEL_SIGMA_M_S,
            standstill_acc_sigma_m_s2: STANDSTILL_ACC_SIGMA_M_S2,
            imu: AssumedImu::default(),
            nhc_lever_arm_m: [0.0; 3],
            correction_error_sigma0_m: CorrectionErrorModel::default().sigma0_m,
            correction_error_random_walk_m2_s: CorrectionErrorModel::default().random_walk_m2_s,
            correction_error_growth_m_s: CorrectionErrorModel::default().growth_m_s,
            correction_error_window_s: CorrectionErrorModel::default().tau_s,
            correction_error_elevation_law: CorrectionErrorModel::default().elevation_law,
            correction_fresh_floor_m: 0.0,
            correction_fresh_horizon_m: 0.0,
            correction_fresh_el_scale_deg: 15.0,
            correction_fresh_tau_s: 240.0,
        }
    }
}

/// The largest |component| of `nhc_lever_arm_m`, m: the length of an articulated bus, so
/// that only a typing error (a vehicle 1000× too long) is refused.
const MAX_NHC_LEVER_ARM_M: f64 = 30.0;

/// Validated filter assumptions.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterSettings {
    raw: RawFilterSettings,
    np: NpTest,
}

impl Default for FilterSettings {
    fn default() -> Self {
        // The raw defaults are valid by construction (checked in a test).
        Self::try_from(RawFilterSettings::default()).unwrap_or_else(|_| unreachable!())
    }
}

/// The accepted range of each number of `[filter]` but γ (whose range is [`NpTest::new`]'s)
/// and the mask: (field, value, lowest, lowest allowed, highest, message). The upper bounds are far beyond
/// any receiver, vehicle or antenna the models stand for, so that only a typing error (a value
/// 1000× off) is refused: a code σ0 of 100 m is a receiver without a DLL, a Doppler σ0 of
/// 10 m/s one without an FLL (Kaplan & Hegarty eq. 5.78, 5.98); multipath σ_M0 of 100 m is
/// 10× the largest code multipath of a C/A receiver (about a chip's tenth, Kaplan & Hegarty
/// §6.2.2) and a = 100 makes it 10 km at 10°; a correlation time of an hour is a static
/// antenna's at most (τ_M) and far beyond a car's manoeuvre (τ_a, 10 min); 50 m/s² (5 g)
/// horizontally and 10 m/s² (1 g, the road left behind) vertically are beyond any car; a
/// standstill missed half the time (α = 0.5) is no test, and a standing car held to 0.5 m/s
/// or 0.5 m/s² is not standing.
type Range = (&'static str, f64, f64, bool, f64, &'static str);

fn ranges(raw: &RawFilterSettings) -> [Range; 22] {
    [
        (
            "correction_fresh_tau_s",
            raw.correction_fresh_tau_s,
            0.0,
            false,
            86400.0,
            "must be a finite number in (0, 86400]",
        ),
        (
            "correction_fresh_floor_m",
            raw.correction_fresh_floor_m,
            0.0,
            true,
            10.0,
            "must be a finite number in [0, 10]",
        ),
        (
            "correction_fresh_horizon_m",
            raw.correction_fresh_horizon_m,
            0.0,
            true,
            10.0,
            "must be a finite number in [0, 10]",
        ),
        (
            "correction_fresh_el_scale_deg",
            raw.correction_fresh_el_scale_deg,
            0.0,
            false,
            90.0,
            "must be a finite number in (0, 90]",
        ),
        (
            "manoeuvre_bias_consider_mu",
            raw.manoeuvre_bias_consider_mu,
            0.0,
            true,
            1.0,
            "must be a finite number in [0, 1]",
        ),
        (
            "correction_error_sigma0_m",
            raw.correction_error_sigma0_m,
            0.0,
            true,
            100.0,
            "must be a finite number in [0, 100]",
        ),
        (
            "correction_error_random_walk_m2_s",
            raw.correction_error_random_walk_m2_s,
            0.0,
            true,
            1.0,
            "must be a finite number in [0, 1]",
        ),
        (
            "correction_error_growth_m_s",
            raw.correction_error_growth_m_s,
            0.0,
            true,
            1.0,
            "must be a finite number in [0, 1]",
        ),
        (
            "correction_error_window_s",
            raw.correction_error_window_s,
            0.0,
            false,
            86400.0,
            "must be a finite number in (0, 86400]",
        ),
        ("standstill_alpha", raw.standstill_alpha, 0.0, true, 0.5, "must be a finite number in [0, 0.5]"),
        (
            "standstill_vel_sigma_m_s",
            raw.standstill_vel_sigma_m_s,
            0.0,
            false,
            0.5,
            "must be a finite number in (0, 0.5]",
        ),
        (
            "standstill_acc_sigma_m_s2",
            raw.standstill_acc_sigma_m_s2,
            0.0,
            false,
            0.5,
            "must be a finite number in (0, 0.5]",
        ),
        ("code_sigma_m", raw.code_sigma_m, 0.0, false, 100.0, "must be a finite number in (0, 100]"),
        ("doppler_sigma_m_s", raw.doppler_sigma_m_s, 0.0, false, 10.0, "must be a finite number in (0, 10]"),
        (
            "noise_cn0_ref_dbhz",
            raw.noise_cn0_ref_dbhz,
            0.0,
            false,
            100.0,
            "must be a finite number in (0, 100]",
        ),
        ("multipath_tau_s", raw.multipath_tau_s, 0.0, false, 3600.0, "must be a finite number in (0, 3600]"),
        (
            "multipath_sigma_m",
            raw.multipath_sigma_m,
            0.0,
            false,
            100.0,
            "must be a finite number in (0, 100]",
        ),
        (
            "multipath_elevation_a",
            raw.multipath_elevation_a,
            0.0,
            true,
            100.0,
            "must be a finite number in [0, 100]",
        ),
        ("acc_tau_s", raw.acc_tau_s, 0.0, false, 600.0, "must be a finite number in (0, 600]"),
        (
            "acc_sigma_horizontal_m_s2",
            raw.acc_sigma_horizontal_m_s2,
            0.0,
            true,
            50.0,
            "must be a finite number in [0, 50]",
        ),
        (
            "acc_sigma_vertical_m_s2",
            raw.acc_sigma_vertical_m_s2,
            0.0,
            true,
            10.0,
            "must be a finite number in [0, 10]",
        ),
        (
            "manoeuvre_acc_sigma_m_s2",
            raw.manoeuvre_acc_sigma_m_s2,
            0.0,
            true,
            50.0,
            "must be a finite number in [0, 50]",
        ),
    ]
}

impl TryFrom<RawFilterSettings> for FilterSettings {
    type Error = FilterSettingsError;
    fn try_from(raw: RawFilterSettings) -> Result<Self, Self::Error> {
        let err = |field, value, reason| Err(FilterSettingsError { field, value, reason });
        let np = match NpTest::new(raw.gamma) {
            Ok(np) => np,
            Err(_) => return err("gamma", raw.gamma, "must be a finite number in (0, 100]"),
        };
        for (field, v, lo, lo_ok, hi, reason) in ranges(&raw) {
            if !(v.is_finite() && (v > lo || (lo_ok && v == lo)) && v <= hi) {
                return err(field, v, reason);
            }
        }
        if let Some(v) =
            raw.nhc_lever_arm_m.iter().copied().find(|v| !v.is_finite() || v.abs() > MAX_NHC_LEVER_ARM_M)
        {
            return err("nhc_lever_arm_m", v, "each component must be a finite number in [-30, 30] m");
        }
        if !(0.0..90.0).contains(&raw.elevation_mask_deg) {
            return err("elevation_mask_deg", raw.elevation_mask_deg, "must be in [0, 90)");
        }
        if raw.manoeuvre_acc_sigma_m_s2 < raw.acc_sigma_horizontal_m_s2 {
            let m = raw.manoeuvre_acc_sigma_m_s2;
            return err("manoeuvre_acc_sigma_m_s2", m, "must be >= acc_sigma_horizontal_m_s2");
        }
        Ok(Self { raw, np })
    }
}

impl FilterSettings {
    /// As written (validated).
    pub fn raw(&self) -> &RawFilterSettings {
        &self.raw
    }

    /// The same settings with another γ (a CLI override), validated.
    pub fn with_gamma(&self, gamma: f64) -> Result<Self, FilterSettingsError> {
        Self::try_from(RawFilterSettings { gamma, ..self.raw.clone() })
    }

    /// The same settings assuming another IMU (valid by construction).
    pub fn with_imu(&self, imu: AssumedImu) -> Self {
        Self { raw: RawFilterSettings { imu, ..self.raw.clone() }, np: self.np }
    }

    /// The rover noise model the filters assume.
    pub fn noise(&self) -> NoiseModel {
        NoiseModel::Cn0 {
            sigma0_pr_m: self.raw.code_sigma_m,
            sigma0_rr_m_s: self.raw.doppler_sigma_m_s,
            cn0_ref_dbhz: self.raw.noise_cn0_ref_dbhz,
        }
    }

    /// The double-difference options (mask; Doppler on).
    pub fn dd(&self) -> DdOptions {
        DdOptions { elevation_mask_rad: self.raw.elevation_mask_deg.to_radians(), ..DdOptions::default() }
    }

    /// The residual test.
    pub fn np(&self) -> NpTest {
        self.np
    }

    /// The rover multipath model both filters assume.
    pub fn multipath(&self) -> MultipathModel {
        let r = &self.raw;
        MultipathModel {
            tau_s: r.multipath_tau_s,
            sigma0_m: r.multipath_sigma_m,
            elevation_a: r.multipath_elevation_a,
        }
    }

    /// The aged-correction error model both filters assume, for corrections fitted over
    /// `window_s` (a scenario's line-fit window; the terms as written for their own window).
    pub fn correction_error(&self, window_s: f64) -> CorrectionErrorModel {
        let r = &self.raw;
        CorrectionErrorModel {
            sigma0_m: r.correction_error_sigma0_m,
            random_walk_m2_s: r.correction_error_random_walk_m2_s,
            growth_m_s: r.correction_error_growth_m_s,
            tau_s: r.correction_error_window_s,
            elevation_law: r.correction_error_elevation_law,
            fresh: Some(FreshCorrectionError {
                floor_m: r.correction_fresh_floor_m,
                horizon_m: r.correction_fresh_horizon_m,
                el_scale_deg: r.correction_fresh_el_scale_deg,
                tau_s: r.correction_fresh_tau_s,
            })
            .filter(|f| f.is_active()),
        }
        .scaled_to_window(window_s)
    }

    /// The shared GNSS step's options with the manoeuvring factor `max_inflation`.
    fn step(&self, max_inflation: f64) -> GnssStepOptions {
        GnssStepOptions { dd: self.dd(), np: self.np, ..GnssStepOptions::with_max_inflation(max_inflation) }
    }

    /// The PVA configuration: these assumptions over [`PvaConfig::default`]'s other options.
    pub fn pva(&self) -> PvaConfig {
        let r = &self.raw;
        let tau = r.acc_tau_s;
        PvaConfig {
            acc_tau_s: tau,
            acc_psd_horizontal_m2_s5: 2.0 * r.acc_sigma_horizontal_m_s2.powi(2) / tau,
            acc_psd_vertical_m2_s5: 2.0 * r.acc_sigma_vertical_m_s2.powi(2) / tau,
            multipath: self.multipath(),
            correction_error: self.correction_error(r.correction_error_window_s),
            // λ_m scales the jerk PSD, so σ_a scales with its square root; a quiet level of 0
            // leaves nothing to scale.
            step: GnssStepOptions {
                // α = 0 (no test) or a valid α (the ranges above), so `ok()` drops nothing else.
                standstill: (r.standstill_alpha > 0.0)
                    .then(|| StandstillTest::new(r.standstill_alpha).ok())
                    .flatten(),
                bias_consider_above_mu: r.manoeuvre_bias_consider_mu,
                ..self.step(if r.acc_sigma_horizontal_m_s2 > 0.0 {
                    (r.manoeuvre_acc_sigma_m_s2 / r.acc_sigma_horizontal_m_s2).powi(2)
                } else {
                    1.0
                })
            },
            standstill_vel_sigma_m_s: r.standstill_vel_sigma_m_s,
            standstill_acc_sigma_m_s2: r.standstill_acc_sigma_m_s2,
            ..PvaConfig::default()
        }
    }

    /// The INS configuration for an installation with this lever arm and IMU sample interval.
    pub fn ins(&self, lever_arm_b_m: Body, imu_dt_s: f64) -> InsConfig {
        let r = &self.raw;
        InsConfig {
            imu: r.imu.model(),
            lever_arm_b_m,
            imu_dt_s,
            multipath: self.multipath(),
            correction_error: self.correction_error(r.correction_error_window_s),
            step: self.step(InsConfig::default().step.max_inflation),
            nhc_lever_arm_b_m: Body::new(r.nhc_lever_arm_m[0], r.nhc_lever_arm_m[1], r.nhc_lever_arm_m[2]),
            ..InsConfig::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `correction_error_*` keys give the named model, carried to another window, and
    /// reach both filters; the default is no correction-error states.
    #[test]
    fn correction_error_keys_select_the_model() {
        assert!(!FilterSettings::default().correction_error(500.0).is_active());
        let t: RawFilterSettings = toml::from_str(
            "correction_error_sigma0_m = 0.0429\ncorrection_error_random_walk_m2_s = 6.20e-5\n\
             correction_error_growth_m_s = 3.24e-4\ncorrection_error_elevation_law = \"inverse_sine_squared\"\n",
        )
        .unwrap();
        let s = FilterSettings::try_from(t).unwrap();
        let z = CorrectionErrorModel::base_monitor_zenith();
        assert_eq!(s.correction_error(500.0), z);
        assert_eq!(s.correction_error(120.0), z.scaled_to_window(120.0));
        assert_eq!(s.pva().correction_error, z);
        assert_eq!(s.ins(Body::zeros(), 0.005).correction_error, z);
    }

    /// The `correction_fresh_*` keys: no term unless f or h is set, then the law with its τ_f
    /// in both filters' model (unscaled by the window: it is the base's published curve).
    #[test]
    fn fresh_correction_keys_reach_both_filters() {
        assert_eq!(FilterSettings::default().correction_error(500.0).fresh, None);
        let t: RawFilterSettings = toml::from_str(
            "correction_fresh_floor_m = 0.0964\ncorrection_fresh_horizon_m = 1.332\n\
             correction_fresh_el_scale_deg = 10.5\ncorrection_fresh_tau_s = 240.0\n",
        )
        .unwrap();
        let s = FilterSettings::try_from(t).unwrap();
        let want =
            FreshCorrectionError { floor_m: 0.0964, horizon_m: 1.332, el_scale_deg: 10.5, tau_s: 240.0 };
        assert_eq!(s.correction_error(120.0).fresh, Some(want));
        assert_eq!(s.pva().correction_error.fresh, Some(want));
        assert_eq!(s.ins(Body::zeros(), 0.005).correction_error.fresh, Some(want));
        assert!(s.pva().correction_error.is_active());
        let bad = RawFilterSettings { correction_fresh_tau_s: 0.0, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "correction_fresh_tau_s");
        let bad = RawFilterSettings { correction_fresh_horizon_m: 11.0, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "correction_fresh_horizon_m");
    }

    /// The defaults are valid and reproduce the filters' own defaults (one home per value).
    #[test]
    fn defaults_are_valid_and_match_the_filters() {
        let s = FilterSettings::default();
        assert_eq!(s.pva(), PvaConfig::default());
        let ins = s.ins(Body::zeros(), 0.005);
        assert_eq!(ins, InsConfig::default());
    }

    /// The default Doppler σ0 is Kaplan & Hegarty's eq. 5.98 FLL jitter at the module docs'
    /// loop parameters, to its printed precision.
    #[test]
    fn default_doppler_sigma_is_the_fll_jitter_of_the_stated_loop() {
        let (b_n_hz, t_s, cn0_dbhz) = (2.0, 0.02, 47.0);
        let cn0 = 10f64.powf(cn0_dbhz / 10.0);
        let sigma_hz =
            (4.0 * b_n_hz / cn0 * (1.0 + 1.0 / (t_s * cn0))).sqrt() / (2.0 * std::f64::consts::PI * t_s);
        let sigma_m_s = sigma_hz * crate::types::frames::GPS_L1_WAVELENGTH_M;
        assert!((sigma_m_s - DOPPLER_SIGMA0_M_S).abs() < 5e-5, "{sigma_m_s}");
        assert_eq!(RawFilterSettings::default().doppler_sigma_m_s, DOPPLER_SIGMA0_M_S);
    }

    #[test]
    fn invalid_values_name_their_field() {
        let bad = RawFilterSettings { elevation_mask_deg: 90.0, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "elevation_mask_deg");
        let bad = RawFilterSettings { code_sigma_m: -1.0, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "code_sigma_m");
        assert_eq!(FilterSettings::default().with_gamma(0.0).unwrap_err().field, "gamma");
        let t: RawFilterSettings = toml::from_str("imu = \"navigation\"\ngamma = 4.0\n").unwrap();
        assert_eq!(t.imu, AssumedImu::Navigation);
        assert!(toml::from_str::<RawFilterSettings>("gama = 4.0\n").is_err(), "unknown keys are errors");
        let bad = RawFilterSettings { nhc_lever_arm_m: [0.0, f64::NAN, 0.0], ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "nhc_lever_arm_m");
        let bad = RawFilterSettings { nhc_lever_arm_m: [-1000.0, 0.0, 0.0], ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "nhc_lever_arm_m");
        let bad = RawFilterSettings { correction_error_growth_m_s: -1e-4, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "correction_error_growth_m_s");
        let bad = RawFilterSettings { correction_error_window_s: 0.0, ..Default::default() };
        assert_eq!(FilterSettings::try_from(bad).unwrap_err().field, "correction_error_window_s");
        let t: RawFilterSettings = toml::from_str("nhc_lever_arm_m = [-1.2, 0.0, 0.3]\n").unwrap();
        let ins = FilterSettings::try_from(t).unwrap().ins(Body::zeros(), 0.005);
        assert_eq!(ins.nhc_lever_arm_b_m, Body::new(-1.2, 0.0, 0.3));
    }
}
