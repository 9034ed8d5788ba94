//! Ionospheric delay truth: Klobuchar × (1 + scale error) + a smooth residual field in space
//! and time plus travelling ionospheric disturbances, mapped by the thin-shell slant factor.
//!
//! The estimator knows only the broadcast Klobuchar model (IS-GPS-200 §20.3.3.5.2.5,
//! `estimator::models::atmosphere::klobuchar_terms`), which removes roughly half of the real delay
//! (Klobuchar, "Ionospheric time-delay algorithm for single-frequency GPS users", IEEE TAES
//! 23(3), 1987). The truth seen by a receiver for a satellite at azimuth A, elevation E is
//!
//! I = (1 + s)·I_K(t, rx, A, E) + M(E)·[V(t, x) + W(t, x)],
//!
//! - s: per-scenario scale error, drawn once, s ~ N(0, σ_s²) (day-to-day variability of the
//!   diurnal amplitude that the broadcast coefficients do not follow);
//! - M(E) = 1/√(1 − (R_e cos E /(R_e + h_I))²): thin-shell slant factor (h_I = 350 km,
//!   Hofmann-Wellenhof et al., *GNSS*, eq. 5.89);
//! - x: the thin-shell pierce point's ground offset (km, north/east) from the reference point
//!   (the base), ψ = π/2 − E − asin(R_e cos E/(R_e + h_I)),
//!   φ_I = asin(sin φ cos ψ + cos φ sin ψ cos A), λ_I = λ + asin(sin ψ sin A / cos φ_I);
//! - V: the large-scale vertical residual, a stationary, homogeneous Gaussian random field
//!   with covariance σ_V²·exp(−Δt²/(2τ²))·exp(−|Δx|²/(2L²)): at every pierce point the same
//!   σ_V, smooth in time (the residual of a broadcast diurnal model follows the shape of the
//!   real diurnal curve, over hours) and in space (correlation length L). It is synthesised
//!   as a sum of random cosines (spectral representation, Shinozuka & Deodatis, Appl. Mech.
//!   Rev. 44(4), 1991): wavenumbers k ~ N(0, I/L²), frequencies ω ~ N(0, 1/τ²). All faster
//!   variation comes from W, whose size is stated, not from the tail of V's spectrum;
//! - W: medium-scale travelling ionospheric disturbances (MSTIDs), plane waves
//!   a·cos(k·x − ωt + φ) with wavelengths 100–300 km and periods 15–60 min (mid-latitude
//!   MSTIDs: Hernández-Pajares, Juan & Sanz, JGR 111, A07S11, 2006), direction uniform.
//!
//! Why a field rather than a zenith value plus linear gradients: a gradient multiplied by the
//! pierce-point offset (up to ~1000 km at 15° elevation) makes the residual of low satellites
//! several times larger than at zenith and its time variation (the gradient's) several times
//! faster, which no ionosphere shows. The earlier model did that; on GEONET base 3040
//! (dual-frequency real data, `tests/validation/iono_real.rs`) the line-fit extrapolation error that the
//! real ionosphere residual adds at ℓ = 500 s is 0.03–0.09 m per satellite, and the old world
//! gave 0.2–1.0 m. Local gradients are emergent: σ_V/L per axis from V, ≈ 2πσ_W/(λ√2) from W,
//! together ≈ 1 mm/km, within the 1–4 mm/km of mid-latitude quiet days (Wanninger 1993).
//!
//! Defaults: σ_s = 0.25; σ_V = 0.8 m (L1) with τ = 2 h and L = 1500 km;
//! σ_W = 0.01 m (0.06 TECU RMS) in 8 waves: a quiet day. With these the world's ionosphere adds
//! 1.3× the line-fit extrapolation error of the real GEONET hour (median over satellites and
//! 6 seeds 0.077 m vs 0.058 m at ℓ = 510 s; single seeds 0.08–0.10 m); a disturbed day with MSTIDs of 0.25–1 TECU is
//! `tid_vertical_sigma_m` = 0.04–0.16 (each 0.01 m adds ≈ 0.07 m to that median).
//! Base and rover pierce points to one satellite are 2.6 km apart: the residual is common but
//! not identical. The total is floored at 0 (no negative electron content).
//!
//! Limitations: single-layer model; no scintillation, storms or large-scale TIDs; the field is
//! frozen in the Earth-fixed frame apart from its own time variation; the carrier sees −I
//! (phase advance) and the Doppler omits the ionospheric rate (≲ 1 cm/s).

use super::tropo::OffsetOrigin;
use super::{in_range, ParamError};
use estimator::models::atmosphere::{klobuchar_terms_sin_cos, KlobucharParams};
use estimator::types::frames::{wgs84, Geodetic};
use estimator::types::time::GpsTime;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Number of random cosines of the large-scale residual field (enough for a near-Gaussian
/// marginal; the evaluation cost is one cosine each).
const FIELD_COMPONENTS: usize = 32;
/// Number of travelling-disturbance waves.
const TID_WAVES: usize = 8;
/// All waves of a delay: the field's, then the disturbances'.
const WAVES: usize = FIELD_COMPONENTS + TID_WAVES;

/// Parameters of the ionosphere truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IonoTruthConfig {
    /// σ of the per-scenario scale error of Klobuchar (dimensionless).
    pub scale_error_sigma: f64,
    /// Stationary σ of the vertical residual field V at any pierce point, m (L1).
    pub residual_vertical_sigma_m: f64,
    /// Correlation time of the residual field, s.
    pub residual_tau_s: f64,
    /// Spatial correlation length L of the residual field, km.
    pub residual_correlation_km: f64,
    /// σ of the vertical delay of all travelling disturbances together, m (L1).
    pub tid_vertical_sigma_m: f64,
    /// Shortest and longest TID wavelength, km.
    pub tid_wavelength_min_km: f64,
    /// Longest TID wavelength, km.
    pub tid_wavelength_max_km: f64,
    /// Shortest TID period, s.
    pub tid_period_min_s: f64,
    /// Longest TID period, s.
    pub tid_period_max_s: f64,
    /// Thin-shell height, m.
    pub shell_height_m: f64,
}

super::raw_config!(
    /// `[errors.iono]` as written (every key optional; defaults of [`IonoTruthConfig`]).
    IonoTruthRaw for IonoTruthConfig {
        /// σ of the Klobuchar scale error.
        scale_error_sigma: f64,
        /// σ of the vertical residual field, m.
        residual_vertical_sigma_m: f64,
        /// Correlation time of the residual field, s.
        residual_tau_s: f64,
        /// Spatial correlation length of the residual field, km.
        residual_correlation_km: f64,
        /// σ of the travelling disturbances' vertical delay, m.
        tid_vertical_sigma_m: f64,
        /// Shortest TID wavelength, km.
        tid_wavelength_min_km: f64,
        /// Longest TID wavelength, km.
        tid_wavelength_max_km: f64,
        /// Shortest TID period, s.
        tid_period_min_s: f64,
        /// Longest TID period, s.
        tid_period_max_s: f64,
        /// Thin-shell height, m.
        shell_height_m: f64,
    }
);

impl Default for IonoTruthConfig {
    fn default() -> Self {
        Self {
            scale_error_sigma: 0.25,
            residual_vertical_sigma_m: 0.8,
            residual_tau_s: 7200.0,
            residual_correlation_km: 1500.0,
            tid_vertical_sigma_m: 0.01,
            tid_wavelength_min_km: 100.0,
            tid_wavelength_max_km: 300.0,
            tid_period_min_s: 900.0,
            tid_period_max_s: 3600.0,
            shell_height_m: 350e3,
        }
    }
}

impl IonoTruthConfig {
    /// Check every field (names as in the scenario file) against its physical range: a
    /// Klobuchar scale error σ up to 100 % (the model removes ~50 % RMS, Klobuchar 1987); a
    /// vertical L1 delay up to 30 m (≈ 190 TECU, solar-maximum daytime); travelling
    /// disturbances of 10–5000 km and 1 min–1 day (Hocke & Schlegel 1996); a thin shell at
    /// 150–1000 km (F-region peak heights); τ from a minute to a week.
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("scale_error_sigma", self.scale_error_sigma, 0.0, 1.0, "in [0, 1]")?;
        in_range("residual_vertical_sigma_m", self.residual_vertical_sigma_m, 0.0, 30.0, "in [0, 30] m")?;
        in_range("residual_tau_s", self.residual_tau_s, 60.0, 604_800.0, "in [60, 604800] s")?;
        in_range(
            "residual_correlation_km",
            self.residual_correlation_km,
            10.0,
            20_000.0,
            "in [10, 20000] km",
        )?;
        in_range("tid_vertical_sigma_m", self.tid_vertical_sigma_m, 0.0, 5.0, "in [0, 5] m")?;
        in_range("tid_wavelength_min_km", self.tid_wavelength_min_km, 10.0, 5000.0, "in [10, 5000] km")?;
        in_range("tid_wavelength_max_km", self.tid_wavelength_max_km, 10.0, 5000.0, "in [10, 5000] km")?;
        in_range("tid_period_min_s", self.tid_period_min_s, 60.0, 86_400.0, "in [60, 86400] s")?;
        in_range("tid_period_max_s", self.tid_period_max_s, 60.0, 86_400.0, "in [60, 86400] s")?;
        if self.tid_wavelength_max_km < self.tid_wavelength_min_km {
            return Err(ParamError {
                field: "tid_wavelength_max_km",
                value: self.tid_wavelength_max_km,
                requirement: ">= tid_wavelength_min_km",
            });
        }
        if self.tid_period_max_s < self.tid_period_min_s {
            return Err(ParamError {
                field: "tid_period_max_s",
                value: self.tid_period_max_s,
                requirement: ">= tid_period_min_s",
            });
        }
        in_range("shell_height_m", self.shell_height_m, 150e3, 1000e3, "in [150 000, 1 000 000] m")?;
        Ok(())
    }
}

/// One plane wave a·cos(k_n·Δn + k_e·Δe − ω·t + φ) of a vertical-delay field.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Wave {
    amplitude_m: f64,
    k_north_rad_per_km: f64,
    k_east_rad_per_km: f64,
    omega_rad_per_s: f64,
    phase_rad: f64,
}

/// The waves of a field component by component (structure of arrays), in the order of
/// `field` then `tids`: the per-wave loops of [`WaveTable::sum`] run over plain arrays with
/// no branch, which the compiler evaluates two waves per instruction (SSE2, the baseline of
/// x86-64), where a loop over [`Wave`]s with a branch per cosine took them one at a time.
#[derive(Debug, Clone, PartialEq)]
struct WaveTable {
    amplitude_m: [f64; WAVES],
    k_north_rad_per_km: [f64; WAVES],
    k_east_rad_per_km: [f64; WAVES],
    omega_rad_per_s: [f64; WAVES],
    phase_rad: [f64; WAVES],
}

impl WaveTable {
    /// The table of `waves` (exactly [`WAVES`] of them: `field` then `tids`).
    fn new<'a>(waves: impl Iterator<Item = &'a Wave>) -> Self {
        let mut t = Self {
            amplitude_m: [0.0; WAVES],
            k_north_rad_per_km: [0.0; WAVES],
            k_east_rad_per_km: [0.0; WAVES],
            omega_rad_per_s: [0.0; WAVES],
            phase_rad: [0.0; WAVES],
        };
        let mut n = 0;
        for (i, w) in waves.take(WAVES).enumerate() {
            t.amplitude_m[i] = w.amplitude_m;
            t.k_north_rad_per_km[i] = w.k_north_rad_per_km;
            t.k_east_rad_per_km[i] = w.k_east_rad_per_km;
            t.omega_rad_per_s[i] = w.omega_rad_per_s;
            t.phase_rad[i] = w.phase_rad;
            n = i + 1;
        }
        debug_assert_eq!(n, WAVES);
        t
    }

    /// Σ a·cos(k_n·Δn + k_e·Δe − ω·t + φ) over the waves in table order: each term and the
    /// sum the same operations on the same operands as the sum of `Wave::value` with
    /// [`cos_wave`] (test `wave_table_sum_equals_the_wave_by_wave_sum_bit_for_bit`).
    fn sum(&self, t_s: f64, dn_km: f64, de_km: f64) -> f64 {
        let mut arg = [0.0; WAVES];
        for (i, a) in arg.iter_mut().enumerate() {
            *a = self.k_north_rad_per_km[i] * dn_km + self.k_east_rad_per_km[i] * de_km
                - self.omega_rad_per_s[i] * t_s
                + self.phase_rad[i];
        }
        let mut value = [0.0; WAVES];
        for (i, v) in value.iter_mut().enumerate() {
            *v = self.amplitude_m[i] * cos_wave_reduced(arg[i]);
        }
        // The phases cos_wave_reduced does not cover (never met with the configured waves).
        for (i, v) in value.iter_mut().enumerate() {
            if arg[i].is_nan() || arg[i].abs() > COS_WAVE_MAX_ARG {
                *v = self.amplitude_m[i] * cos_wave(arg[i]);
            }
        }
        value.iter().sum()
    }

    /// [`WaveTable::sum`] (the same bits) and the phases of its waves.
    fn sum_and_phases(&self, t_s: f64, dn_km: f64, de_km: f64) -> (f64, WavePhases) {
        let mut arg = [0.0; WAVES];
        for (i, a) in arg.iter_mut().enumerate() {
            *a = self.k_north_rad_per_km[i] * dn_km + self.k_east_rad_per_km[i] * de_km
                - self.omega_rad_per_s[i] * t_s
                + self.phase_rad[i];
        }
        let mut phases = WavePhases { t_s, dn_km, de_km, sin: [0.0; WAVES], cos: [0.0; WAVES] };
        for (i, &a) in arg.iter().enumerate() {
            (phases.sin[i], phases.cos[i]) = sin_cos_wave_reduced(a);
        }
        for (i, &a) in arg.iter().enumerate() {
            if a.is_nan() || a.abs() > COS_WAVE_MAX_ARG {
                (phases.sin[i], phases.cos[i]) = (a.sin(), cos_wave(a));
            }
        }
        let mut value = [0.0; WAVES];
        for (i, v) in value.iter_mut().enumerate() {
            *v = self.amplitude_m[i] * phases.cos[i];
        }
        (value.iter().sum(), phases)
    }

    /// The sum at a time and place near those of `phases`, each wave by angle addition from
    /// its phase there: cos(x + δ) = cos x cos δ − sin x sin δ, with δ = k_n·ΔΔn + k_e·ΔΔe −
    /// ω·Δt and cos δ, sin δ by their Taylor series to δ⁸ / δ⁹ (remainder < |δ|¹⁰/10! ≤
    /// 2.8·10⁻¹⁷ for |δ| ≤ [`NEAR_PHASE_MAX_RAD`]; a wave further away is evaluated itself).
    /// Over the ±0.5 s of the atmosphere rates δ is 10⁻⁴–10⁻² rad; the result is the direct
    /// sum's within a few units in the last place of each term (test
    /// `wave_sum_near_a_phase_equals_the_direct_sum_within_ten_femtometres`).
    fn sum_near(&self, phases: &WavePhases, t_s: f64, dn_km: f64, de_km: f64) -> f64 {
        let (ddn, dde, dt) = (dn_km - phases.dn_km, de_km - phases.de_km, t_s - phases.t_s);
        let mut delta = [0.0; WAVES];
        for (i, d) in delta.iter_mut().enumerate() {
            *d = self.k_north_rad_per_km[i] * ddn + self.k_east_rad_per_km[i] * dde
                - self.omega_rad_per_s[i] * dt;
        }
        let mut value = [0.0; WAVES];
        for (i, v) in value.iter_mut().enumerate() {
            let (d, d2) = (delta[i], delta[i] * delta[i]);
            let cos_d =
                1.0 + d2 * (-1.0 / 2.0 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40_320.0))));
            let sin_d = d
                * (1.0
                    + d2 * (-1.0 / 6.0
                        + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5_040.0 + d2 * (1.0 / 362_880.0)))));
            *v = self.amplitude_m[i] * (phases.cos[i] * cos_d - phases.sin[i] * sin_d);
        }
        for (i, v) in value.iter_mut().enumerate() {
            if delta[i].is_nan() || delta[i].abs() > NEAR_PHASE_MAX_RAD {
                let arg = self.k_north_rad_per_km[i] * dn_km + self.k_east_rad_per_km[i] * de_km
                    - self.omega_rad_per_s[i] * t_s
                    + self.phase_rad[i];
                *v = self.amplitude_m[i] * cos_wave(arg);
            }
        }
        value.iter().sum()
    }
}

/// Largest phase step [`WaveTable::sum_near`] takes by angle addition, rad.
const NEAR_PHASE_MAX_RAD: f64 = 0.1;

/// The sines and cosines of a delay's waves and the time and pierce-point offset they were
/// taken at ([`IonoTruth::delay_and_phases`]), for the delays next to it.
#[derive(Debug, Clone, PartialEq)]
pub struct WavePhases {
    t_s: f64,
    dn_km: f64,
    de_km: f64,
    sin: [f64; WAVES],
    cos: [f64; WAVES],
}

/// π/2 in three 33-bit parts (the constants `pio2_1`, `pio2_2`, `pio2_3` of fdlibm's
/// `__ieee754_rem_pio2`, Sun Microsystems 1993; written here in their shortest round-trip
/// form, the same doubles): `n·PIO2_1` and `n·PIO2_2` are exact for |n| < 2^20.
const PIO2_1: f64 = 1.570_796_326_734_125_6;
const PIO2_2: f64 = 6.077_100_506_303_966e-11;
const PIO2_3: f64 = 2.022_266_248_711_166_5e-21;
/// Largest |x| [`cos_wave`] reduces itself (n < 2^16); beyond it the library's cosine.
const COS_WAVE_MAX_ARG: f64 = 1e5;

/// cos x for the waves' phases, within 2.3e-16 (one unit in the last place of 1) of the
/// library's `cos` (test `wave_cosine_is_the_library_cosine_to_a_few_ulps`), i.e. below
/// 1e-16 m of delay per wave. A delay takes 40 cosines and an observation three delays (the
/// carrier rate's ±0.5 s): about 4 million per default run, with the library's cosine more
/// than half of the ionosphere truth's time in a profile of `dgnss run`. Cody–Waite reduction
/// `x = n·π/2 + r`, |r| ≤ π/4 (Cody & Waite, *Software Manual for the Elementary Functions*,
/// 1980, ch. 8), then the Taylor series of cos r or sin r to the r¹⁶ / r¹⁷ term: the
/// remainder |r|¹⁸/18! < 3e-18.
fn cos_wave(x: f64) -> f64 {
    // NaN and huge phases (not met with the configured periods and spans) go to the library.
    if x.is_nan() || x.abs() > COS_WAVE_MAX_ARG {
        return x.cos();
    }
    cos_wave_reduced(x)
}

/// [`cos_wave`] for |x| ≤ [`COS_WAVE_MAX_ARG`] without a branch (any value elsewhere, which
/// the caller replaces). The quadrant n = round(2x/π) is made from the truncation and the
/// exact fraction y − trunc(y) (rounding half away from zero, as `f64::round`): x86-64's
/// baseline has no rounding instruction, and `round` is a library call that would keep the
/// waves' loop from being vectorized.
#[inline]
fn cos_wave_reduced(x: f64) -> f64 {
    sin_cos_wave_reduced(x).1
}

/// Taylor coefficients of cos x − 1 in powers of x² (x², x⁴, …, x¹⁶) and of sin x / x − 1
/// (x², …, x¹⁶): the wave series after the quadrant reduction to |x| ≤ π/4.
const COS_SERIES: [f64; 8] = [
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
];
/// See [`COS_SERIES`].
const SIN_SERIES: [f64; 8] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5_040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];

/// (sin x, cos x) for |x| ≤ [`COS_WAVE_MAX_ARG`], the cosine exactly [`cos_wave_reduced`]'s
/// and the sine from the same reduction and series: the phases the delays of the atmosphere
/// rates start from ([`WavePhases`]).
#[inline]
fn sin_cos_wave_reduced(x: f64) -> (f64, f64) {
    const C: [f64; 8] = COS_SERIES;
    const S: [f64; 8] = SIN_SERIES;
    let y = x * std::f64::consts::FRAC_2_PI;
    // |y| < 2^16 here: the truncation fits an i32, and y − trunc(y) is exact.
    let trunc = y as i32;
    let fraction = y - f64::from(trunc);
    let q = trunc + i32::from(fraction >= 0.5) - i32::from(fraction <= -0.5);
    let n = f64::from(q);
    let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
    let z = r * r;
    // Both series side by side and the quadrant chosen without a branch: the quadrants of
    // the waves' phases are random, and a mispredicted branch per wave cost more than the
    // second polynomial.
    let (mut pc, mut ps) = (C[7], S[7]);
    for k in (0..7).rev() {
        pc = pc * z + C[k];
        ps = ps * z + S[k];
    }
    let (cos_r, sin_r) = (1.0 + z * pc, r + r * z * ps);
    // x = n·π/2 + r, |n| ≤ 63 662 (q = n exactly): cos x = cos r, −sin r, −cos r, sin r for
    // n ≡ 0, 1, 2, 3 (mod 4) (two's complement: the low bits are n mod 4 for negative n too);
    // the sign flips for n ≡ 1, 2, i.e. where bit 1 of n + 1 is set.
    let q = q as i64 as u64;
    let v = if q & 1 == 1 { sin_r } else { cos_r };
    let cos = f64::from_bits(v.to_bits() ^ ((q.wrapping_add(1) & 2) << 62));
    // sin x = sin r, cos r, −sin r, −cos r for n ≡ 0, 1, 2, 3 (mod 4): bit 1 of n flips it.
    let u = if q & 1 == 1 { cos_r } else { sin_r };
    (f64::from_bits(u.to_bits() ^ ((q & 2) << 62)), cos)
}

/// Thin-shell slant factor M(E) = 1/√(1 − (R_e cos E/(R_e + h))²).
pub fn thin_shell_slant_factor(el_rad: f64, shell_height_m: f64) -> f64 {
    let x = wgs84::A_M * el_rad.max(0.0).cos() / (wgs84::A_M + shell_height_m);
    1.0 / (1.0 - x * x).sqrt()
}

/// Thin-shell ionospheric pierce point (latitude, longitude on the shell; height = shell).
pub fn pierce_point(rx: &Geodetic, az_rad: f64, el_rad: f64, shell_height_m: f64) -> Geodetic {
    pierce_point_and_slant_factor(&IonoSite::new(rx), az_rad.sin_cos(), el_rad, shell_height_m).0
}

/// [`pierce_point`] and [`thin_shell_slant_factor`] of one line of sight, from the site's and
/// the azimuth's sines and cosines: the same operations on the same operands as the two
/// functions, R_e cos E/(R_e + h) taken once for both.
fn pierce_point_and_slant_factor(
    site: &IonoSite,
    (sin_az, cos_az): (f64, f64),
    el_rad: f64,
    shell_height_m: f64,
) -> (Geodetic, f64) {
    let el = el_rad.max(0.0);
    let x = wgs84::A_M * el.cos() / (wgs84::A_M + shell_height_m);
    let psi = std::f64::consts::FRAC_PI_2 - el - x.asin();
    let (sin_psi, cos_psi) = psi.sin_cos();
    let lat = (site.sin_lat * cos_psi + site.cos_lat * sin_psi * cos_az).asin();
    let lon = site.rx.lon_rad + (sin_psi * sin_az / lat.cos()).asin();
    (Geodetic { lat_rad: lat, lon_rad: lon, h_m: shell_height_m }, 1.0 / (1.0 - x * x).sqrt())
}

/// A receiver position and the sine and cosine of its latitude, for the ionospheric delays of
/// all the satellites it sees at one instant ([`IonoTruth::delay_and_phases`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IonoSite {
    rx: Geodetic,
    sin_lat: f64,
    cos_lat: f64,
}

impl IonoSite {
    /// The site at `rx`.
    pub fn new(rx: &Geodetic) -> Self {
        let (sin_lat, cos_lat) = rx.lat_rad.sin_cos();
        Self { rx: *rx, sin_lat, cos_lat }
    }
}

/// One slant ionospheric delay split into its parts, m (L1 group delay).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IonoDelay {
    /// The broadcast Klobuchar slant delay (what the estimator can compute), m.
    pub klobuchar_m: f64,
    /// True slant delay, m.
    pub slant_m: f64,
    /// Pierce point on the thin shell.
    pub ipp: Geodetic,
}

/// The true ionosphere of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct IonoTruth {
    cfg: IonoTruthConfig,
    klobuchar: KlobucharParams,
    /// The reference point (its ground point: the offsets are taken at zero height).
    origin: OffsetOrigin,
    epoch: GpsTime,
    scale_error: f64,
    field: Vec<Wave>,
    tids: Vec<Wave>,
    /// `field` and `tids` as [`WaveTable`].
    waves: WaveTable,
}

impl IonoTruth {
    /// Draw the scale error, the residual field and the disturbances, referenced to the
    /// zenith of `reference` (the base station) and to `epoch` (time origin of the waves'
    /// phases); `klobuchar` are the broadcast coefficients the truth is a perturbation of.
    pub fn new(
        cfg: IonoTruthConfig,
        klobuchar: KlobucharParams,
        reference: Geodetic,
        epoch: GpsTime,
        rng: &mut impl Rng,
    ) -> Result<Self, ParamError> {
        cfg.validate()?;
        let scale_error = cfg.scale_error_sigma * rng.sample::<f64, _>(StandardNormal);
        let two_pi = std::f64::consts::TAU;
        let a_field = cfg.residual_vertical_sigma_m * (2.0 / FIELD_COMPONENTS as f64).sqrt();
        let field: Vec<Wave> = (0..FIELD_COMPONENTS)
            .map(|_| Wave {
                amplitude_m: a_field,
                k_north_rad_per_km: rng.sample::<f64, _>(StandardNormal) / cfg.residual_correlation_km,
                k_east_rad_per_km: rng.sample::<f64, _>(StandardNormal) / cfg.residual_correlation_km,
                omega_rad_per_s: rng.sample::<f64, _>(StandardNormal) / cfg.residual_tau_s,
                phase_rad: two_pi * rng.random::<f64>(),
            })
            .collect();
        let a_tid = cfg.tid_vertical_sigma_m * (2.0 / TID_WAVES as f64).sqrt();
        let uniform = |rng: &mut dyn rand::RngCore, lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let tids: Vec<Wave> = (0..TID_WAVES)
            .map(|_| {
                let wavelength_km = uniform(rng, cfg.tid_wavelength_min_km, cfg.tid_wavelength_max_km);
                let period_s = uniform(rng, cfg.tid_period_min_s, cfg.tid_period_max_s);
                let azimuth = uniform(rng, 0.0, two_pi);
                let k = two_pi / wavelength_km;
                Wave {
                    amplitude_m: a_tid,
                    k_north_rad_per_km: k * azimuth.cos(),
                    k_east_rad_per_km: k * azimuth.sin(),
                    omega_rad_per_s: two_pi / period_s,
                    phase_rad: uniform(rng, 0.0, two_pi),
                }
            })
            .collect();
        let origin = OffsetOrigin::new(&Geodetic { h_m: 0.0, ..reference });
        let waves = WaveTable::new(field.iter().chain(&tids));
        Ok(Self { cfg, klobuchar, origin, epoch, scale_error, field, tids, waves })
    }

    /// The drawn scale error s.
    pub fn scale_error(&self) -> f64 {
        self.scale_error
    }

    /// The configuration.
    pub fn config(&self) -> &IonoTruthConfig {
        &self.cfg
    }

    /// The vertical residual V + W at time `t` above the ground point `(dn_km, de_km)` from
    /// the reference, m.
    pub fn vertical_residual_m(&self, t: GpsTime, dn_km: f64, de_km: f64) -> f64 {
        self.waves.sum(t.seconds_since(self.epoch), dn_km, de_km)
    }

    /// True L1 slant delay at `t` for a receiver at `rx` seeing a satellite at `az_rad`,
    /// `el_rad`.
    pub fn delay(&self, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> IonoDelay {
        let site = IonoSite::new(rx);
        self.delay_with(t, &site, az_rad, el_rad, |t_s, dn_km, de_km| (self.waves.sum(t_s, dn_km, de_km), ()))
            .0
    }

    /// [`IonoTruth::delay`] (the same bits) and its waves' phases, for
    /// [`IonoTruth::delay_near`].
    pub fn delay_and_phases(
        &self,
        t: GpsTime,
        site: &IonoSite,
        az_rad: f64,
        el_rad: f64,
    ) -> (IonoDelay, WavePhases) {
        self.delay_with(t, site, az_rad, el_rad, |t_s, dn_km, de_km| {
            self.waves.sum_and_phases(t_s, dn_km, de_km)
        })
    }

    /// [`IonoTruth::delay`] at a time and line of sight near those of `phases` (the carrier's
    /// ±0.5 s), the residual field by angle addition from them ([`WaveTable::sum_near`]):
    /// within 10⁻¹⁴ m of the direct evaluation.
    pub fn delay_near(
        &self,
        phases: &WavePhases,
        t: GpsTime,
        site: &IonoSite,
        az_rad: f64,
        el_rad: f64,
    ) -> IonoDelay {
        let near = |t_s, dn_km, de_km| (self.waves.sum_near(phases, t_s, dn_km, de_km), ());
        self.delay_with(t, site, az_rad, el_rad, near).0
    }

    /// The delay with the vertical residual V + W (and anything else) from
    /// `residual(t_s, Δn_km, Δe_km)`. The azimuth's sine and cosine serve both the
    /// Klobuchar terms and the pierce point, the site's latitude's every line of sight.
    fn delay_with<X>(
        &self,
        t: GpsTime,
        site: &IonoSite,
        az_rad: f64,
        el_rad: f64,
        residual: impl FnOnce(f64, f64, f64) -> (f64, X),
    ) -> (IonoDelay, X) {
        let az_sin_cos = az_rad.sin_cos();
        let k = klobuchar_terms_sin_cos(&self.klobuchar, t, &site.rx, az_sin_cos, el_rad);
        let (ipp, m) = pierce_point_and_slant_factor(site, az_sin_cos, el_rad, self.cfg.shell_height_m);
        let ground = Geodetic { h_m: 0.0, ..ipp };
        let (dn_km, de_km) = self.origin.offset_km(&ground);
        let (vertical, extra) = residual(t.seconds_since(self.epoch), dn_km, de_km);
        let slant_m = ((1.0 + self.scale_error) * k.slant_delay_m + m * vertical).max(0.0);
        (IonoDelay { klobuchar_m: k.slant_delay_m, slant_m, ipp }, extra)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::errors::tropo::horizontal_offset_km;
    use crate::rng::stream;
    use rand::SeedableRng;

    #[test]
    fn pierce_point_at_zenith_is_overhead_and_moves_toward_the_satellite() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let z = pierce_point(&rx, 0.0, std::f64::consts::FRAC_PI_2, 350e3);
        assert!((z.lat_rad - rx.lat_rad).abs() < 1e-12 && (z.lon_rad - rx.lon_rad).abs() < 1e-12);
        let n = pierce_point(&rx, 0.0, 30f64.to_radians(), 350e3);
        // At 30° elevation the pierce point is ~550 km away on the ground (ψ ≈ 5°).
        let (dn, de) = horizontal_offset_km(&rx, &Geodetic { h_m: 0.0, ..n });
        assert!((450.0..650.0).contains(&dn) && de.abs() < 1e-6, "{dn} {de}");
        assert!((thin_shell_slant_factor(0.0, 350e3) - 3.1414).abs() < 1e-3);
        assert!((thin_shell_slant_factor(std::f64::consts::FRAC_PI_2, 350e3) - 1.0).abs() < 1e-12);
    }

    /// The residual field is homogeneous: over many scenario draws its standard deviation is
    /// √(σ_V² + σ_W²) at the reference zenith and 900 km away (the pierce point of a 16°
    /// satellite) alike (the old linear-gradient model gave 2.5× more there), and its
    /// one-hour change is smooth: the RMS of the second difference over 500 s steps is a small
    /// fraction of σ. 400 draws: relative standard error of a σ estimate ≈ 1/√800 ≈ 3.5 %,
    /// accept ±15 %.
    #[test]
    fn residual_field_is_homogeneous_with_the_configured_sigma() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let cfg = IonoTruthConfig::default();
        let expected = cfg.residual_vertical_sigma_m.hypot(cfg.tid_vertical_sigma_m);
        let (mut near, mut far, mut curv) = (0.0, 0.0, 0.0);
        let n = 400;
        for k in 0..n {
            let truth =
                IonoTruth::new(cfg, KlobucharParams::RTKLIB_DEFAULT, rx, t0, &mut stream(k, "iono")).unwrap();
            let t = t0.add_seconds(1000.0);
            near += truth.vertical_residual_m(t, 0.0, 0.0).powi(2);
            far += truth.vertical_residual_m(t, 640.0, -640.0).powi(2);
            let v = |dt: f64| truth.vertical_residual_m(t.add_seconds(dt), 0.0, 0.0);
            curv += (v(500.0) - 2.0 * v(0.0) + v(-500.0)).powi(2);
        }
        let (near, far, curv) = ((near / n as f64).sqrt(), (far / n as f64).sqrt(), (curv / n as f64).sqrt());
        println!("σ at zenith {near:.3} m, 900 km away {far:.3} m (expected {expected:.3}); second difference over 500 s {curv:.3} m");
        for s in [near, far] {
            assert!((s / expected - 1.0).abs() < 0.15, "{s} vs {expected}");
        }
        assert!(curv < 0.1 * expected, "second difference {curv}");
    }

    #[test]
    fn invalid_wave_ranges_are_rejected() {
        let bad = IonoTruthConfig { tid_period_max_s: 100.0, ..IonoTruthConfig::default() };
        assert_eq!(bad.validate().unwrap_err().field, "tid_period_max_s");
        let bad = IonoTruthConfig { tid_wavelength_max_km: f64::NAN, ..IonoTruthConfig::default() };
        assert_eq!(bad.validate().unwrap_err().field, "tid_wavelength_max_km");
    }

    /// Over many scenario draws, the broadcast model removes roughly half of the delay:
    /// RMS(truth − Klobuchar) / RMS(truth) between 0.25 and 0.75.
    #[test]
    fn klobuchar_removes_roughly_half() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0); // 12:00 local
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..400 {
            let mut rng = stream(k, "iono");
            let truth =
                IonoTruth::new(IonoTruthConfig::default(), KlobucharParams::RTKLIB_DEFAULT, rx, t, &mut rng)
                    .unwrap();
            for (az, el) in [(0.3, 0.4), (2.0, 1.2), (4.0, 0.25)] {
                let d = truth.delay(t, &rx, az, el);
                num += (d.slant_m - d.klobuchar_m).powi(2);
                den += d.slant_m.powi(2);
            }
        }
        let ratio = (num / den).sqrt();
        assert!((0.25..0.75).contains(&ratio), "{ratio}");
    }

    /// The default field (Klobuchar's RTKLIB default coefficients) for a receiver at `rx`
    /// from `t0`, drawn from `seed`'s stream `label`.
    fn default_truth(rx: Geodetic, t0: GpsTime, seed: u64, label: &str) -> IonoTruth {
        IonoTruth::new(
            IonoTruthConfig::default(),
            KlobucharParams::RTKLIB_DEFAULT,
            rx,
            t0,
            &mut stream(seed, label),
        )
        .unwrap()
    }

    /// Phases for the wave cosine's tests: `n` of log-uniform magnitude 10^`exp` with random
    /// signs (seeded), then each multiple kπ/4, |k| ≤ `edges`, and its two neighbouring
    /// doubles (the quadrant edges, where the reduction must not slip).
    fn test_phases(seed: u64, n: usize, exp: std::ops::Range<f64>, edges: i32) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut xs: Vec<f64> = (0..n)
            .map(|_| {
                let x = 10f64.powf(rng.random_range(exp.clone()));
                if rng.random::<bool>() {
                    x
                } else {
                    -x
                }
            })
            .collect();
        for k in -edges..=edges {
            let edge = f64::from(k) * std::f64::consts::FRAC_PI_4;
            xs.extend([edge, edge.next_up(), edge.next_down()]);
        }
        xs
    }

    #[test]
    fn wave_cosine_is_the_library_cosine_to_a_few_ulps() {
        // Phases over the whole reduced range (log-uniform magnitudes 1e-8..1e5, both signs),
        // next to multiples of π/4 and π/2 (the quadrant edges), and the special values.
        let mut xs = test_phases(16, 400_000, -8.0..5.0, 4000);
        for k in -4000..=4000 {
            let edge = f64::from(k) * std::f64::consts::FRAC_PI_4;
            xs.extend([edge + 1e-9, edge - 1e-9]);
        }
        xs.extend([0.0, -0.0, COS_WAVE_MAX_ARG, -COS_WAVE_MAX_ARG, 63_661.977_236_758_13]);
        let mut worst = 0.0f64;
        for &x in &xs {
            let d = (cos_wave(x) - x.cos()).abs();
            assert!(d <= 2.3e-16, "x = {x:e}: {} vs {}", cos_wave(x), x.cos());
            worst = worst.max(d);
        }
        println!("max |cos_wave − cos| = {worst:.2e} over {} phases", xs.len());
        // Beyond the reduced range and for non-finite phases: the library's own.
        for x in [2e5, -1e12, f64::INFINITY, f64::NAN] {
            assert_eq!(cos_wave(x).to_bits(), x.cos().to_bits(), "{x}");
        }
    }

    #[test]
    fn delay_with_the_wave_cosine_equals_the_library_one_below_a_nanometre() {
        // The default scenario's field (several seeds) over a day and pierce points up to
        // 1500 km away, against the same sum with the library's cosine: the difference must
        // stay below 1e-9 m (a nanometre, vs the millimetre carrier noise).
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0);
        let mut worst = 0.0f64;
        for seed in 0..6 {
            let truth = default_truth(rx, t0, seed, "iono/init");
            for i in 0..2000 {
                let t_s = 43.2 * f64::from(i);
                let (dn, de) = (1500.0 * (0.37 * f64::from(i)).sin(), 1500.0 * (0.23 * f64::from(i)).cos());
                let library: f64 = truth
                    .field
                    .iter()
                    .chain(&truth.tids)
                    .map(|w| {
                        let arg = w.k_north_rad_per_km * dn + w.k_east_rad_per_km * de
                            - w.omega_rad_per_s * t_s
                            + w.phase_rad;
                        w.amplitude_m * arg.cos()
                    })
                    .sum();
                let d = (truth.vertical_residual_m(t0.add_seconds(t_s), dn, de) - library).abs();
                worst = worst.max(d);
            }
        }
        println!("max |vertical residual difference| = {worst:.2e} m");
        assert!(worst < 1e-9, "{worst} m");
    }

    /// The wave cosine as it was before the branch-free quadrant (verbatim): `f64::round`
    /// and the library fallback inside.
    fn reference_cos_wave(x: f64) -> f64 {
        const C: [f64; 8] = super::COS_SERIES;
        const S: [f64; 8] = super::SIN_SERIES;
        if x.is_nan() || x.abs() > COS_WAVE_MAX_ARG {
            return x.cos();
        }
        let n = (x * std::f64::consts::FRAC_2_PI).round();
        let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
        let z = r * r;
        let (mut pc, mut ps) = (C[7], S[7]);
        for k in (0..7).rev() {
            pc = pc * z + C[k];
            ps = ps * z + S[k];
        }
        let (cos_r, sin_r) = (1.0 + z * pc, r + r * z * ps);
        let q = n as i64 as u64;
        let v = if q & 1 == 1 { sin_r } else { cos_r };
        f64::from_bits(v.to_bits() ^ ((q.wrapping_add(1) & 2) << 62))
    }

    /// The residual as it was summed before the wave table (verbatim): wave by wave.
    fn reference_vertical_residual_m(truth: &IonoTruth, t: GpsTime, dn_km: f64, de_km: f64) -> f64 {
        let t_s = t.seconds_since(truth.epoch);
        truth
            .field
            .iter()
            .chain(&truth.tids)
            .map(|w| {
                let arg = w.k_north_rad_per_km * dn_km + w.k_east_rad_per_km * de_km
                    - w.omega_rad_per_s * t_s
                    + w.phase_rad;
                w.amplitude_m * reference_cos_wave(arg)
            })
            .sum()
    }

    /// The branch-free quadrant gives the old cosine's bits: random phases over the whole
    /// range, both sides of every quadrant edge, the exact ties of 2x/π (half-integers, where
    /// rounding half away from zero matters), ±0, the range's ends, NaN and beyond the range.
    #[test]
    fn branch_free_wave_cosine_equals_the_rounded_one_bit_for_bit() {
        let mut xs = test_phases(12, 300_000, -10.0..5.0, 3000);
        let mut ties = 0;
        for k in (-63_000..63_000).step_by(7) {
            let half = f64::from(k) + 0.5;
            let mut x = half / std::f64::consts::FRAC_2_PI;
            for _ in 0..4 {
                x = x.next_down();
            }
            for _ in 0..9 {
                if x * std::f64::consts::FRAC_2_PI == half {
                    xs.push(x);
                    ties += 1;
                }
                x = x.next_up();
            }
        }
        assert!(ties > 1000, "only {ties} exact ties found");
        xs.extend([0.0, -0.0, COS_WAVE_MAX_ARG, -COS_WAVE_MAX_ARG, 2e5, -1e12, f64::INFINITY, f64::NAN]);
        for &x in &xs {
            assert_eq!(cos_wave(x).to_bits(), reference_cos_wave(x).to_bits(), "x = {x:e}");
        }
    }

    /// The table's sum is the wave-by-wave sum, bit for bit: default fields of several seeds
    /// over a day, at pierce points up to 2 000 km from the reference, and at phases beyond
    /// the reduced range (a time far from the waves' epoch), where the library's cosine
    /// takes over for some waves.
    #[test]
    fn wave_table_sum_equals_the_wave_by_wave_sum_bit_for_bit() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for seed in 0..8 {
            let truth = default_truth(rx, t0, seed, "iono/init");
            for i in 0..20_000 {
                let t_s =
                    if i % 1000 == 999 { 3e8 * rng.random::<f64>() } else { rng.random_range(0.0..86_400.0) };
                let (dn, de) = (rng.random_range(-2000.0..2000.0), rng.random_range(-2000.0..2000.0));
                let t = t0.add_seconds(t_s);
                let (a, b) =
                    (truth.vertical_residual_m(t, dn, de), reference_vertical_residual_m(&truth, t, dn, de));
                assert_eq!(a.to_bits(), b.to_bits(), "seed {seed}, t {t_s} s, ({dn}, {de}) km: {a} vs {b}");
            }
        }
    }

    /// The delay that also hands out its phases is the delay, bit for bit, and the phases
    /// are the library's sine and cosine of each wave's argument to a few units in the last
    /// place.
    #[test]
    fn delay_and_phases_is_the_delay_bit_for_bit() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for seed in 0..4 {
            let truth = default_truth(rx, t0, seed, "iono");
            for _ in 0..5000 {
                let t = t0.add_seconds(rng.random_range(0.0..86_400.0));
                let (az, el) = (rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(0.05..1.57));
                let (d, p) = truth.delay_and_phases(t, &IonoSite::new(&rx), az, el);
                assert_eq!(format!("{d:?}"), format!("{:?}", truth.delay(t, &rx, az, el)));
                for (i, w) in truth.field.iter().chain(&truth.tids).enumerate() {
                    let arg = w.k_north_rad_per_km * p.dn_km + w.k_east_rad_per_km * p.de_km
                        - w.omega_rad_per_s * p.t_s
                        + w.phase_rad;
                    assert!(
                        (p.sin[i] - arg.sin()).abs() <= 2.3e-16 && (p.cos[i] - arg.cos()).abs() <= 2.3e-16,
                        "{arg}"
                    );
                }
            }
        }
    }

    /// The delay as it was before [`IonoSite`] (verbatim): the Klobuchar terms, the pierce
    /// point and the slant factor each with its own sines and cosines.
    fn reference_delay(truth: &IonoTruth, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> IonoDelay {
        let k = estimator::models::atmosphere::klobuchar_terms(&truth.klobuchar, t, rx, az_rad, el_rad);
        let h = truth.cfg.shell_height_m;
        let el = el_rad.max(0.0);
        let psi = std::f64::consts::FRAC_PI_2 - el - (wgs84::A_M * el.cos() / (wgs84::A_M + h)).asin();
        let lat = (rx.lat_rad.sin() * psi.cos() + rx.lat_rad.cos() * psi.sin() * az_rad.cos()).asin();
        let lon = rx.lon_rad + (psi.sin() * az_rad.sin() / lat.cos()).asin();
        let ipp = Geodetic { lat_rad: lat, lon_rad: lon, h_m: h };
        let (dn_km, de_km) = truth.origin.offset_km(&Geodetic { h_m: 0.0, ..ipp });
        let vertical = truth.waves.sum(t.seconds_since(truth.epoch), dn_km, de_km);
        let m = thin_shell_slant_factor(el_rad, h);
        let slant_m = ((1.0 + truth.scale_error) * k.slant_delay_m + m * vertical).max(0.0);
        IonoDelay { klobuchar_m: k.slant_delay_m, slant_m, ipp }
    }

    /// The delays from a site's sines and cosines are the per-delay ones bit for bit: sites
    /// over the globe (the Klobuchar latitude clamp and the longitude wrap), any azimuth,
    /// elevations from below the horizon (clamped) to the zenith.
    #[test]
    fn delays_from_a_site_are_the_plain_ones_bit_for_bit() {
        let t0 = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        for seed in 0..3 {
            let truth = default_truth(Geodetic::from_deg(33.97, -117.33, 250.0), t0, seed, "iono");
            for _ in 0..20_000 {
                let rx = Geodetic {
                    lat_rad: rng.random_range(-1.5..1.5),
                    lon_rad: rng.random_range(-3.2..3.2),
                    h_m: rng.random_range(-100.0..3000.0),
                };
                let t = t0.add_seconds(rng.random_range(0.0..86_400.0));
                let (az, el) =
                    (rng.random_range(-0.1..6.4), rng.random_range(-0.2..std::f64::consts::FRAC_PI_2));
                let want = format!("{:?}", reference_delay(&truth, t, &rx, az, el));
                let site = IonoSite::new(&rx);
                let (d, p) = truth.delay_and_phases(t, &site, az, el);
                assert_eq!(format!("{d:?}"), want);
                assert_eq!(format!("{:?}", truth.delay(t, &rx, az, el)), want);
                let near = truth.delay_near(&p, t, &site, az, el);
                assert_eq!(near.klobuchar_m.to_bits(), d.klobuchar_m.to_bits());
                assert_eq!(format!("{:?}", near.ipp), format!("{:?}", d.ipp));
                let pp = pierce_point(&rx, az, el, truth.cfg.shell_height_m);
                assert_eq!(format!("{pp:?}"), format!("{:?}", d.ipp));
            }
        }
    }

    /// The sum by angle addition from a nearby phase against the direct sum: the default
    /// field (several seeds) over a day, pierce points up to 2 000 km out, steps of up to
    /// ±0.6 s and ±1 km (what the carrier's ±0.5 s take: 10⁻⁴–10⁻² rad per wave), and steps
    /// of 100 km and 1 h, where δ nears the 0.1 rad limit or passes it (those waves are
    /// evaluated directly). The bound, 10⁻¹⁴ m, is a few units in the last place of the sum
    /// (|V + W| up to ≈ 3 m); dropping the δ⁸ term of the cosine (7·10⁻¹⁴ m at δ = 0.1)
    /// fails it.
    #[test]
    fn wave_sum_near_a_phase_equals_the_direct_sum_within_ten_femtometres() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 20, 0, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut worst = 0.0f64;
        for seed in 0..6 {
            let truth = default_truth(rx, t0, seed, "iono/init");
            for i in 0..20_000 {
                let t_s = rng.random_range(0.0..86_400.0);
                let (dn, de) = (rng.random_range(-2000.0..2000.0), rng.random_range(-2000.0..2000.0));
                let (_, phases) = truth.waves.sum_and_phases(t_s, dn, de);
                let (step_s, step_km) = if i % 100 == 99 { (3600.0, 100.0) } else { (0.6, 1.0) };
                let t1 = t_s + rng.random_range(-step_s..step_s);
                let (dn1, de1) =
                    (dn + rng.random_range(-step_km..step_km), de + rng.random_range(-step_km..step_km));
                let d = (truth.waves.sum_near(&phases, t1, dn1, de1) - truth.waves.sum(t1, dn1, de1)).abs();
                worst = worst.max(d);
            }
        }
        println!("max |sum near − direct sum| = {worst:.2e} m");
        assert!(worst < 1e-14, "{worst} m");
    }

    #[test]
    fn offsets_from_the_cached_origin_equal_the_plain_function_bit_for_bit() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let origin = OffsetOrigin::new(&rx);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20_000 {
            let p = Geodetic {
                lat_rad: rx.lat_rad + rng.random_range(-0.3..0.3),
                lon_rad: rx.lon_rad + rng.random_range(-7.0..7.0),
                h_m: rng.random_range(0.0..400e3),
            };
            let (a, b) = (origin.offset_km(&p), horizontal_offset_km(&rx, &p));
            assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()), "{p:?}");
        }
    }
}
