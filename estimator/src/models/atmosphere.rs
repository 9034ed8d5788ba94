//! Atmospheric signal delays for GPS L1: broadcast Klobuchar ionosphere and a Saastamoinen
//! troposphere with the Niell (1996) mapping functions.
//!
//! # Ionosphere — Klobuchar (IS-GPS-200 §20.3.3.5.2.5, Figure 20-4)
//!
//! All angles in semicircles (1 semicircle = π rad), times in seconds. With receiver geodetic
//! latitude φ_u, longitude λ_u, satellite azimuth A and elevation E:
//!
//! - Earth-centred angle ψ = 0.0137/(E + 0.11) − 0.022
//! - pierce-point latitude φ_i = φ_u + ψ cos A, clamped to ±0.416
//! - pierce-point longitude λ_i = λ_u + ψ sin A / cos(φ_i π)
//! - geomagnetic latitude φ_m = φ_i + 0.064 cos((λ_i − 1.617) π)
//! - local time t = 4.32·10⁴ λ_i + t_GPS (mod 86400 s)
//! - obliquity factor F = 1 + 16 (0.53 − E)³
//! - amplitude AMP = Σ α_n φ_mⁿ (floored at 0), period PER = Σ β_n φ_mⁿ (floored at 72000 s)
//! - x = 2π (t − 50400)/PER; T_iono = F·[5 ns + AMP (1 − x²/2 + x⁴/24)] for |x| < 1.57,
//!   else F·5 ns (night-time floor).
//!
//! The delay is returned in metres (× c) on L1; the ionosphere delays code and advances
//! carrier by the same amount to first order. Our validation value comes from RTKLIB
//! `ionmodel` (see [`crate::references`]).
//!
//! # Troposphere — Saastamoinen zenith delays, standard atmosphere, Niell mapping
//!
//! Zenith hydrostatic delay (Saastamoinen 1972, as in Davis et al. 1985 and RTKLIB
//! `tropmodel`), with P in hPa, φ latitude, h height in km:
//! ZHD = 0.0022768 P / (1 − 0.00266 cos 2φ − 0.00028 h) m.
//! Zenith wet delay (Saastamoinen 1972, RTKLIB form), T in K, e partial water-vapour
//! pressure in hPa: ZWD = 0.002277 (1255/T + 0.05) e m, with
//! e = 6.108 RH exp((17.15 T − 4684)/(T − 38.45)) hPa (RTKLIB's saturation-pressure formula).
//!
//! Standard atmosphere (RTKLIB): P = 1013.25 (1 − 2.2557·10⁻⁵ h)^5.2568 hPa,
//! T = 15 − 6.5·10⁻³ h + 273.16 K (h in metres). The estimator's default uses relative
//! humidity [`DEFAULT_RELATIVE_HUMIDITY`] = 0.7, RTKLIB's `REL_HUMI`.
//!
//! Mapping: Niell (1996) hydrostatic and wet mapping functions, continued fractions
//! m(E) = (1 + a/(1 + b/(1 + c))) / (sin E + a/(sin E + b/(sin E + c))), with latitude-
//! interpolated coefficients (Niell 1996 Table 3), a seasonal term on the hydrostatic
//! coefficients (day of year, phase 28 d, half a year shifted in the south) and the
//! hydrostatic height correction. Unlike 1/sin E it stays finite at the horizon (≈ 37 at
//! E = 0 for the hydrostatic part) and is accurate to a few mm of slant delay down to 3°.
//! The slant delay is ZHD·m_h(E) + ZWD·m_w(E). [`rtklib_saastamoinen_slant_m`] reproduces
//! RTKLIB's own 1/cos z mapping for validation only.
//!
//! # Limitations
//! - Klobuchar removes ~50 % RMS of the ionospheric delay; it is a broadcast model, not truth.
//! - Standard atmosphere only (no measured meteorology); heights are clamped to
//!   [0, 11 km] for the atmosphere (troposphere lapse-rate layer), so the model overestimates
//!   the (small) delay above 11 km. Niell uses ellipsoidal height in place of orthometric.
//! - Elevations below 0 are clamped to 0 in the Niell mapping (the continued fraction is
//!   finite there); the Niell functions are validated down to 3°.
//! - [`tropo_slant_delay_m`] has no time argument and so uses the annual-mean hydrostatic
//!   coefficients; [`tropo_slant_delay_at_m`] includes the seasonal term.

use crate::types::frames::{Geodetic, SPEED_OF_LIGHT_M_S};
use crate::types::time::GpsTime;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Relative humidity used by the estimator's default troposphere (RTKLIB `REL_HUMI`).
pub const DEFAULT_RELATIVE_HUMIDITY: f64 = 0.7;
/// Highest height at which the standard-atmosphere lapse rate is applied, m (tropopause of
/// the standard atmosphere); higher receivers are evaluated at this height.
pub const STANDARD_ATMOSPHERE_MAX_HEIGHT_M: f64 = 11_000.0;

/// Broadcast Klobuchar coefficients (IS-GPS-200 §20.3.3.5.1.7): `alpha` in s, s/semicircle,
/// s/semicircle², s/semicircle³; `beta` in s, s/semicircle, … (as in RINEX ION ALPHA/BETA).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KlobucharParams {
    /// Amplitude polynomial coefficients α₀…α₃.
    pub alpha: [f64; 4],
    /// Period polynomial coefficients β₀…β₃.
    pub beta: [f64; 4],
}

impl KlobucharParams {
    /// RTKLIB's default coefficients (`ion_default`, 2004/1/1), used when a file has none.
    pub const RTKLIB_DEFAULT: KlobucharParams = KlobucharParams {
        alpha: [0.1118e-07, -0.7451e-08, -0.5961e-07, 0.1192e-06],
        beta: [0.1167e+06, -0.2294e+06, -0.1311e+06, 0.1049e+07],
    };
}

/// Intermediate quantities of the Klobuchar model, for simulators and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KlobucharTerms {
    /// Geodetic latitude of the ionospheric pierce point (after the ±0.416 semicircle clamp), rad.
    pub ipp_lat_rad: f64,
    /// Longitude of the pierce point, rad, wrapped to (−π, π].
    pub ipp_lon_rad: f64,
    /// Geomagnetic latitude of the pierce point, rad.
    pub ipp_geomagnetic_lat_rad: f64,
    /// Local time at the pierce point, s in [0, 86400).
    pub local_time_s: f64,
    /// Obliquity (slant) factor F = 1 + 16 (0.53 − E)³.
    pub obliquity: f64,
    /// Vertical L1 delay at the pierce point, m.
    pub vertical_delay_m: f64,
    /// Slant L1 delay F·vertical, m.
    pub slant_delay_m: f64,
}

/// Full Klobuchar evaluation (IS-GPS-200 §20.3.3.5.2.5). `az_rad`, `el_rad` are the
/// satellite azimuth/elevation at the receiver. Negative elevations are clamped to 0.
pub fn klobuchar_terms(
    p: &KlobucharParams,
    t: GpsTime,
    rx: &Geodetic,
    az_rad: f64,
    el_rad: f64,
) -> KlobucharTerms {
    klobuchar_terms_sin_cos(p, t, rx, az_rad.sin_cos(), el_rad)
}

/// [`klobuchar_terms`] from the azimuth's (sine, cosine), for a caller that has them for
/// other terms of the same line of sight (the simulator's pierce point); the same
/// operations on the same operands.
pub fn klobuchar_terms_sin_cos(
    p: &KlobucharParams,
    t: GpsTime,
    rx: &Geodetic,
    (sin_az, cos_az): (f64, f64),
    el_rad: f64,
) -> KlobucharTerms {
    let e_sc = el_rad.max(0.0) / PI;
    let psi = 0.0137 / (e_sc + 0.11) - 0.022;
    let phi_u = rx.lat_rad / PI;
    let lam_u = rx.lon_rad / PI;
    let phi_i = (phi_u + psi * cos_az).clamp(-0.416, 0.416);
    let lam_i = lam_u + psi * sin_az / (phi_i * PI).cos();
    let phi_m = phi_i + 0.064 * ((lam_i - 1.617) * PI).cos();
    let local_time_s = (4.32e4 * lam_i + t.tow_s()).rem_euclid(86_400.0);
    let obliquity = 1.0 + 16.0 * (0.53 - e_sc).powi(3);
    let poly = |c: &[f64; 4]| c[0] + phi_m * (c[1] + phi_m * (c[2] + phi_m * c[3]));
    let amp_s = poly(&p.alpha).max(0.0);
    let per_s = poly(&p.beta).max(72_000.0);
    let x = 2.0 * PI * (local_time_s - 50_400.0) / per_s;
    let vertical_s =
        if x.abs() < 1.57 { 5e-9 + amp_s * (1.0 - x * x / 2.0 + x.powi(4) / 24.0) } else { 5e-9 };
    let vertical_delay_m = vertical_s * SPEED_OF_LIGHT_M_S;
    // Wrap the pierce-point longitude (semicircles) to (−1, 1].
    let lam_w = lam_i - 2.0 * ((lam_i + 1.0) / 2.0).ceil() + 2.0;
    KlobucharTerms {
        ipp_lat_rad: phi_i * PI,
        ipp_lon_rad: lam_w * PI,
        ipp_geomagnetic_lat_rad: phi_m * PI,
        local_time_s,
        obliquity,
        vertical_delay_m,
        slant_delay_m: obliquity * vertical_delay_m,
    }
}

/// Klobuchar's L1 slant delay (m, the value of [`klobuchar_l1_delay_m`] bit for bit: the same
/// operations in the same order) and its time derivative (m/s) for a satellite whose
/// azimuth and elevation change at `az_rate_rad_s`, `el_rate_rad_s`, the receiver fixed and
/// the GPS time advancing at 1 s/s: the chain rule through every step of IS-GPS-200
/// §20.3.3.5.2.5 (Figure 20-4). Where the model is clamped or floored (E < 0, |φ_i| > 0.416,
/// AMP < 0, PER < 72 000 s, the night-time |x| ≥ 1.57) the derivative is that of the flat
/// branch, 0; a central difference straddling one of those kinks differs from it there.
pub fn klobuchar_l1_delay_and_rate_m(
    p: &KlobucharParams,
    t: GpsTime,
    rx: &Geodetic,
    az_rad: f64,
    el_rad: f64,
    az_rate_rad_s: f64,
    el_rate_rad_s: f64,
) -> (f64, f64) {
    let e_sc = el_rad.max(0.0) / PI;
    let e_dot = if el_rad > 0.0 { el_rate_rad_s / PI } else { 0.0 };
    let psi_den = e_sc + 0.11;
    let psi = 0.0137 / psi_den - 0.022;
    let psi_dot = -0.0137 / (psi_den * psi_den) * e_dot;
    let phi_u = rx.lat_rad / PI;
    let lam_u = rx.lon_rad / PI;
    let (sin_az, cos_az) = (az_rad.sin(), az_rad.cos());
    let phi_raw = phi_u + psi * cos_az;
    let phi_i = phi_raw.clamp(-0.416, 0.416);
    let phi_i_dot =
        if phi_raw.abs() <= 0.416 { psi_dot * cos_az - psi * sin_az * az_rate_rad_s } else { 0.0 };
    let (sin_phi, cos_phi) = ((phi_i * PI).sin(), (phi_i * PI).cos());
    let lam_i = lam_u + psi * sin_az / cos_phi;
    let lam_i_dot = (psi_dot * sin_az + psi * cos_az * az_rate_rad_s) / cos_phi
        + psi * sin_az * sin_phi * PI * phi_i_dot / (cos_phi * cos_phi);
    let geomag_arg = (lam_i - 1.617) * PI;
    let phi_m = phi_i + 0.064 * geomag_arg.cos();
    let phi_m_dot = phi_i_dot - 0.064 * PI * geomag_arg.sin() * lam_i_dot;
    let local_time_s = (4.32e4 * lam_i + t.tow_s()).rem_euclid(86_400.0);
    let local_time_dot = 4.32e4 * lam_i_dot + 1.0;
    let obliquity = 1.0 + 16.0 * (0.53 - e_sc).powi(3);
    let obliquity_dot = -48.0 * (0.53 - e_sc) * (0.53 - e_sc) * e_dot;
    let poly = |c: &[f64; 4]| c[0] + phi_m * (c[1] + phi_m * (c[2] + phi_m * c[3]));
    let poly_dot = |c: &[f64; 4]| (c[1] + phi_m * (2.0 * c[2] + phi_m * 3.0 * c[3])) * phi_m_dot;
    let amp_raw = poly(&p.alpha);
    let (amp_s, amp_dot) =
        if amp_raw > 0.0 { (amp_raw, poly_dot(&p.alpha)) } else { (amp_raw.max(0.0), 0.0) };
    let per_raw = poly(&p.beta);
    let (per_s, per_dot) =
        if per_raw > 72_000.0 { (per_raw, poly_dot(&p.beta)) } else { (per_raw.max(72_000.0), 0.0) };
    let x = 2.0 * PI * (local_time_s - 50_400.0) / per_s;
    let x_dot = 2.0 * PI * local_time_dot / per_s - x * per_dot / per_s;
    let (vertical_s, vertical_dot) = if x.abs() < 1.57 {
        let shape = 1.0 - x * x / 2.0 + x.powi(4) / 24.0;
        (5e-9 + amp_s * shape, amp_dot * shape + amp_s * (x * x * x / 6.0 - x) * x_dot)
    } else {
        (5e-9, 0.0)
    };
    let vertical_delay_m = vertical_s * SPEED_OF_LIGHT_M_S;
    (
        obliquity * vertical_delay_m,
        (obliquity_dot * vertical_s + obliquity * vertical_dot) * SPEED_OF_LIGHT_M_S,
    )
}

/// Klobuchar L1 slant ionospheric delay, m (IS-GPS-200 §20.3.3.5.2.5).
pub fn klobuchar_l1_delay_m(p: &KlobucharParams, t: GpsTime, rx: &Geodetic, az_rad: f64, el_rad: f64) -> f64 {
    klobuchar_terms(p, t, rx, az_rad, el_rad).slant_delay_m
}

/// Surface meteorology: pressure, temperature, water-vapour partial pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meteo {
    /// Total pressure, hPa.
    pub pressure_hpa: f64,
    /// Temperature, K.
    pub temperature_k: f64,
    /// Partial pressure of water vapour, hPa.
    pub vapour_pressure_hpa: f64,
}

impl Meteo {
    /// RTKLIB's standard atmosphere at height `h_m` (clamped to [0, 11 km]) with relative
    /// humidity `rel_humidity` in [0, 1].
    pub fn standard(h_m: f64, rel_humidity: f64) -> Self {
        let h = h_m.clamp(0.0, STANDARD_ATMOSPHERE_MAX_HEIGHT_M);
        let pressure_hpa = 1013.25 * (1.0 - 2.2557e-5 * h).powf(5.2568);
        let temperature_k = 15.0 - 6.5e-3 * h + 273.16;
        Self {
            pressure_hpa,
            temperature_k,
            vapour_pressure_hpa: vapour_pressure_hpa(temperature_k, rel_humidity),
        }
    }
}

/// GPS L2 carrier frequency (IS-GPS-200 §3.3.1.1), Hz.
pub const GPS_L2_HZ: f64 = 1_227.60e6;

/// L1 ionospheric group delay from dual-frequency carrier phase, up to a per-arc constant, m.
///
/// Φᵢ = ρ − Iᵢ + λᵢNᵢ (m) with Iᵢ = 40.3·TEC/fᵢ², so Φ₁ − Φ₂ = I₁(γ − 1) + const with
/// γ = (f₁/f₂)² (the geometry-free combination; Misra & Enge, *GPS*, 2nd ed., 2006, ch. 5). The constant (ambiguities, inter-frequency biases) does not change
/// within a continuous arc, so differences and time series shapes of the result are the real
/// ionosphere with the carrier's millimetre noise. Phases in cycles with the RINEX sign
/// (growing with the range).
pub fn geometry_free_l1_iono_m(l1_cycles: f64, l2_cycles: f64) -> f64 {
    let gamma = (crate::types::frames::GPS_L1_HZ / GPS_L2_HZ).powi(2);
    let phi1_m = l1_cycles * crate::types::frames::GPS_L1_WAVELENGTH_M;
    let phi2_m = l2_cycles * crate::types::frames::SPEED_OF_LIGHT_M_S / GPS_L2_HZ;
    (phi1_m - phi2_m) / (gamma - 1.0)
}

/// Water-vapour partial pressure, hPa, from temperature (K) and relative humidity (0–1):
/// e = 6.108 RH exp((17.15 T − 4684)/(T − 38.45)) (RTKLIB `tropmodel`).
pub fn vapour_pressure_hpa(temperature_k: f64, rel_humidity: f64) -> f64 {
    6.108 * rel_humidity * ((17.15 * temperature_k - 4684.0) / (temperature_k - 38.45)).exp()
}

/// Saastamoinen zenith hydrostatic delay, m: 0.0022768 P/(1 − 0.00266 cos 2φ − 0.00028 h_km).
pub fn saastamoinen_zhd_m(pressure_hpa: f64, lat_rad: f64, h_m: f64) -> f64 {
    0.002_276_8 * pressure_hpa / (1.0 - 0.002_66 * (2.0 * lat_rad).cos() - 0.000_28 * h_m * 1e-3)
}

/// Saastamoinen zenith wet delay, m: 0.002277 (1255/T + 0.05) e.
pub fn saastamoinen_zwd_m(temperature_k: f64, vapour_pressure_hpa: f64) -> f64 {
    0.002_277 * (1255.0 / temperature_k + 0.05) * vapour_pressure_hpa
}

/// Zenith hydrostatic and wet delays (m) at `rx` for the given meteorology.
pub fn saastamoinen_zenith_m(rx: &Geodetic, met: &Meteo) -> (f64, f64) {
    let h = rx.h_m.clamp(0.0, STANDARD_ATMOSPHERE_MAX_HEIGHT_M);
    (
        saastamoinen_zhd_m(met.pressure_hpa, rx.lat_rad, h),
        saastamoinen_zwd_m(met.temperature_k, met.vapour_pressure_hpa),
    )
}

/// Niell (1996) Table 3 coefficients at |latitude| 15°, 30°, 45°, 60°, 75°.
const NMF_HYD_AVG: [[f64; 5]; 3] = [
    [1.276_993_4e-3, 1.268_323_0e-3, 1.246_539_7e-3, 1.219_604_9e-3, 1.204_599_6e-3],
    [2.915_369_5e-3, 2.915_229_9e-3, 2.928_844_5e-3, 2.902_256_5e-3, 2.902_491_2e-3],
    [62.610_505e-3, 62.837_393e-3, 63.721_774e-3, 63.824_265e-3, 64.258_455e-3],
];
const NMF_HYD_AMP: [[f64; 5]; 3] = [
    [0.0, 1.270_962_6e-5, 2.652_366_2e-5, 3.400_045_2e-5, 4.120_219_1e-5],
    [0.0, 2.141_497_9e-5, 3.016_077_9e-5, 7.256_272_2e-5, 11.723_375e-5],
    [0.0, 9.012_840_0e-5, 4.349_703_7e-5, 84.795_348e-5, 170.372_06e-5],
];
const NMF_WET: [[f64; 5]; 3] = [
    [5.802_189_7e-4, 5.679_484_7e-4, 5.811_801_9e-4, 5.972_754_2e-4, 6.164_169_3e-4],
    [1.427_526_8e-3, 1.513_862_5e-3, 1.457_275_2e-3, 1.500_742_8e-3, 1.759_908_2e-3],
    [4.347_296_1e-2, 4.672_951_0e-2, 4.390_893_1e-2, 4.462_698_2e-2, 5.473_603_8e-2],
];
/// Niell height-correction coefficients (a, b, c) and the rate per km.
const NMF_HT: [f64; 3] = [2.53e-5, 5.49e-3, 1.14e-3];

/// Linear interpolation of a Niell coefficient row in |latitude| (degrees), held constant
/// outside 15°–75°.
fn nmf_interp(row: &[f64; 5], abs_lat_deg: f64) -> f64 {
    if abs_lat_deg <= 15.0 {
        return row[0];
    }
    if abs_lat_deg >= 75.0 {
        return row[4];
    }
    let x = abs_lat_deg / 15.0 - 1.0; // 0 at 15°, 4 at 75°
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    row[i] * (1.0 - f) + row[i + 1] * f
}

/// Marini continued fraction normalised to 1 at zenith (Niell 1996 eq. 4).
fn marini(sin_el: f64, a: f64, b: f64, c: f64) -> f64 {
    (1.0 + a / (1.0 + b / (1.0 + c))) / (sin_el + a / (sin_el + b / (sin_el + c)))
}

/// [`marini`] and its derivative in sin E: with the denominator
/// D = s + a/(s + b/(s + c)), dD/ds = 1 − a (1 − b/(s + c)²)/(s + b/(s + c))², so
/// dm/ds = −m D′/D. The value is [`marini`]'s bit for bit (the same operations).
fn marini_and_slope(sin_el: f64, a: f64, b: f64, c: f64) -> (f64, f64) {
    let s = sin_el;
    let (inner, mid) = (s + c, s + b / (s + c));
    let den = s + a / mid;
    let m = (1.0 + a / (1.0 + b / (1.0 + c))) / den;
    let den_slope = 1.0 - a * (1.0 - b / (inner * inner)) / (mid * mid);
    (m, -m * den_slope / den)
}

/// Niell (1996) hydrostatic and wet mapping functions at elevation `el_rad` (clamped to
/// [0, π/2]). `season_cos` is cos(2π (doy − 28)/365.25) (half a year shifted for southern
/// latitudes); pass 0 for the annual mean. Returns (m_h, m_w).
pub fn niell_mapping(rx: &Geodetic, el_rad: f64, season_cos: f64) -> (f64, f64) {
    NiellSite::new(rx).mapping(el_rad, season_cos)
}

/// The site-only part of the Niell coefficients (latitude interpolation, height), computed
/// once per site: a receiver maps the delays of every satellite of an epoch from one place.
#[derive(Debug, Clone, Copy, PartialEq)]
struct NiellSite {
    hyd_avg: [f64; 3],
    hyd_amp: [f64; 3],
    wet: [f64; 3],
    h_m: f64,
}

impl NiellSite {
    fn new(rx: &Geodetic) -> Self {
        let lat = rx.lat_rad.to_degrees().abs();
        Self {
            hyd_avg: NMF_HYD_AVG.map(|row| nmf_interp(&row, lat)),
            hyd_amp: NMF_HYD_AMP.map(|row| nmf_interp(&row, lat)),
            wet: NMF_WET.map(|row| nmf_interp(&row, lat)),
            h_m: rx.h_m,
        }
    }

    /// (m_h, m_w) of [`niell_mapping`] and their derivatives in elevation (per rad): the
    /// values bit for bit those of [`Self::mapping`] (the same operations in the same order).
    /// Zero derivatives where the elevation is clamped (below 0, above π/2); the height
    /// correction's derivative is zero below its 3° floor.
    fn mapping_and_slope(&self, el_rad: f64, season_cos: f64) -> ((f64, f64), (f64, f64)) {
        let inside = (0.0..=PI / 2.0).contains(&el_rad);
        let el = el_rad.clamp(0.0, PI / 2.0);
        let (s, cos_el) = (el.sin(), if inside { el.cos() } else { 0.0 });
        let abc = |k: usize| self.hyd_avg[k] - self.hyd_amp[k] * season_cos;
        let (mh0, dmh0) = marini_and_slope(s, abc(0), abc(1), abc(2));
        let floor = 3f64.to_radians();
        let s_ht = el.max(floor).sin();
        let h_km = self.h_m.max(0.0) * 1e-3;
        let (m_ht, dm_ht) = marini_and_slope(s_ht, NMF_HT[0], NMF_HT[1], NMF_HT[2]);
        let dm = (1.0 / s_ht - m_ht) * h_km;
        let ddm = if el > floor { (-1.0 / (s_ht * s_ht) - dm_ht) * h_km * cos_el } else { 0.0 };
        let w = &self.wet;
        let (mw, dmw) = marini_and_slope(s, w[0], w[1], w[2]);
        ((mh0 + dm, mw), (dmh0 * cos_el + ddm, dmw * cos_el))
    }

    /// (m_h, m_w) of [`niell_mapping`].
    fn mapping(&self, el_rad: f64, season_cos: f64) -> (f64, f64) {
        let el = el_rad.clamp(0.0, PI / 2.0);
        let s = el.sin();
        let abc = |k: usize| self.hyd_avg[k] - self.hyd_amp[k] * season_cos;
        let mh0 = marini(s, abc(0), abc(1), abc(2));
        // Height correction (Niell 1996 eq. 6): dm/dh = (1/sin E − f(E; a_ht, b_ht, c_ht)) per km.
        // At E = 0 the 1/sin E term is unbounded, so use the elevation floor of 3° the model is
        // validated to for the correction term only (its size is ~1e-4 per km there).
        let s_ht = el.max(3f64.to_radians()).sin();
        let dm = (1.0 / s_ht - marini(s_ht, NMF_HT[0], NMF_HT[1], NMF_HT[2])) * self.h_m.max(0.0) * 1e-3;
        let w = &self.wet;
        (mh0 + dm, marini(s, w[0], w[1], w[2]))
    }
}

/// Seasonal phase term for the Niell hydrostatic coefficients at `t`:
/// cos(2π (doy − 28)/365.25), half a year added south of the equator.
pub fn niell_season_cos(t: GpsTime, lat_rad: f64) -> f64 {
    let (y, _, _, _, _, _) = t.to_calendar();
    let jan1 = GpsTime::from_calendar(y, 1, 1, 0, 0, 0.0);
    let doy = 1.0 + t.seconds_since(jan1) / 86_400.0;
    let mut yr = (doy - 28.0) / 365.25;
    if lat_rad < 0.0 {
        yr += 0.5;
    }
    (2.0 * PI * yr).cos()
}

/// Tropospheric slant delay, m, with the estimator's model: standard atmosphere, relative
/// humidity [`DEFAULT_RELATIVE_HUMIDITY`], Saastamoinen zenith delays, Niell mapping with
/// annual-mean coefficients (no time argument).
pub fn tropo_slant_delay_m(rx: &Geodetic, el_rad: f64) -> f64 {
    TropoSite::new(rx).slant_delay_m(el_rad, 0.0)
}

/// As [`tropo_slant_delay_m`], including the Niell seasonal term for the date of `t`.
pub fn tropo_slant_delay_at_m(t: GpsTime, rx: &Geodetic, el_rad: f64) -> f64 {
    let site = TropoSite::new(rx);
    site.slant_delay_m(el_rad, site.season_cos(t))
}

/// The estimator's troposphere ([`tropo_slant_delay_m`], [`tropo_slant_delay_at_m`]) at one
/// receiver position: the standard atmosphere, the zenith delays and the site part of the
/// Niell coefficients, computed once. A receiver evaluates it for every satellite of an
/// epoch from the same position; the values are those of the free functions, bit for bit
/// (the same operations in the same order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TropoSite {
    zhd_m: f64,
    zwd_m: f64,
    lat_rad: f64,
    niell: NiellSite,
}

impl TropoSite {
    /// The site `rx`.
    pub fn new(rx: &Geodetic) -> Self {
        let met = Meteo::standard(rx.h_m, DEFAULT_RELATIVE_HUMIDITY);
        let (zhd_m, zwd_m) = saastamoinen_zenith_m(rx, &met);
        Self { zhd_m, zwd_m, lat_rad: rx.lat_rad, niell: NiellSite::new(rx) }
    }

    /// [`niell_season_cos`] of `t` at this site's latitude (one value per epoch).
    pub fn season_cos(&self, t: GpsTime) -> f64 {
        niell_season_cos(t, self.lat_rad)
    }

    /// Slant delay at `el_rad`, m; `season_cos` from [`Self::season_cos`], or 0 for the
    /// annual-mean coefficients.
    pub fn slant_delay_m(&self, el_rad: f64, season_cos: f64) -> f64 {
        let (mh, mw) = self.niell.mapping(el_rad, season_cos);
        self.zhd_m * mh + self.zwd_m * mw
    }

    /// [`Self::slant_delay_m`] (bit for bit) and its time derivative, m/s, for a satellite
    /// whose elevation changes at `el_rate_rad_s`: ZHD·m_h′(E)·Ė + ZWD·m_w′(E)·Ė, the
    /// derivatives of the Niell continued fractions ([`marini_and_slope`]) and of the height
    /// correction. The seasonal term's own drift is left out: |d(season_cos)/dt| ≤
    /// 2π/(365.25·86 400 s) = 2·10⁻⁷ s⁻¹ moves m_h's coefficients by ≤ 4·10⁻¹³ s⁻¹, and a
    /// slant delay by ≤ 10⁻⁸ m/s even at 5°.
    pub fn slant_delay_and_rate_m(&self, el_rad: f64, el_rate_rad_s: f64, season_cos: f64) -> (f64, f64) {
        let ((mh, mw), (dmh, dmw)) = self.niell.mapping_and_slope(el_rad, season_cos);
        (self.zhd_m * mh + self.zwd_m * mw, (self.zhd_m * dmh + self.zwd_m * dmw) * el_rate_rad_s)
    }
}

/// RTKLIB 2.5.1 `tropmodel` reproduced exactly, for validation: standard atmosphere with
/// relative humidity `rel_humidity`, Saastamoinen zenith delays, both mapped by 1/cos z.
/// Like RTKLIB it returns 0 for heights outside [−100 m, 10 km] or elevation ≤ 0. Not the
/// estimator's model: 1/cos z is unbounded at the horizon.
pub fn rtklib_saastamoinen_slant_m(rx: &Geodetic, el_rad: f64, rel_humidity: f64) -> f64 {
    if rx.h_m < -100.0 || rx.h_m > 1e4 || el_rad <= 0.0 {
        return 0.0;
    }
    let h = rx.h_m.max(0.0);
    let met = Meteo::standard(h, rel_humidity);
    let cos_z = (PI / 2.0 - el_rad).cos();
    (saastamoinen_zhd_m(met.pressure_hpa, rx.lat_rad, h)
        + saastamoinen_zwd_m(met.temperature_k, met.vapour_pressure_hpa))
        / cos_z
}

#[cfg(test)]
mod tests {
    /// Two epochs of a synthetic arc: range and ambiguities cancel, the change of the L1 delay
    /// is recovered exactly (Φ₂ sees γ·I₁).
    #[test]
    fn geometry_free_recovers_the_change_of_the_l1_delay() {
        use crate::types::frames::{GPS_L1_HZ, GPS_L1_WAVELENGTH_M, SPEED_OF_LIGHT_M_S};
        let gamma = (GPS_L1_HZ / super::GPS_L2_HZ).powi(2);
        let l2_m = SPEED_OF_LIGHT_M_S / super::GPS_L2_HZ;
        let phases = |range_m: f64, i1_m: f64| {
            ((range_m - i1_m) / GPS_L1_WAVELENGTH_M + 1234567.0, (range_m - gamma * i1_m) / l2_m - 7654321.0)
        };
        let (a1, a2) = phases(21_000_000.0, 3.0);
        let (b1, b2) = phases(21_004_000.0, 3.25);
        let d = super::geometry_free_l1_iono_m(b1, b2) - super::geometry_free_l1_iono_m(a1, a2);
        assert!((d - 0.25).abs() < 1e-6, "{d}");
    }

    use super::*;

    #[test]
    fn klobuchar_night_floor_and_obliquity_limits() {
        let p = KlobucharParams::RTKLIB_DEFAULT;
        let rx = Geodetic::from_deg(40.0, -100.0, 0.0);
        let t = GpsTime::from_week_tow(1590, 86_400.0 * 4.0 + 14.7 * 3600.0);
        let k = klobuchar_terms(&p, t, &rx, 0.0, PI / 2.0);
        // Zenith: F = 1 + 16·0.03³ ≈ 1.000432.
        assert!((k.obliquity - (1.0 + 16.0 * 0.03f64.powi(3))).abs() < 1e-12);
        assert!(k.vertical_delay_m >= 5e-9 * SPEED_OF_LIGHT_M_S - 1e-9);
        // Horizon obliquity: 1 + 16·0.53³ ≈ 3.38.
        let k0 = klobuchar_terms(&p, t, &rx, 0.0, 0.0);
        assert!((k0.obliquity - (1.0 + 16.0 * 0.53f64.powi(3))).abs() < 1e-12);
    }

    #[test]
    fn klobuchar_night_value_is_exactly_5ns() {
        let p = KlobucharParams::RTKLIB_DEFAULT;
        let rx = Geodetic::from_deg(0.0, 0.0, 0.0);
        // Zenith at lon 0: local time = tow mod 86400 (+ the tiny ψ offset). 02:00 local.
        let t = GpsTime::from_week_tow(1590, 2.0 * 3600.0);
        let k = klobuchar_terms(&p, t, &rx, 0.0, PI / 2.0);
        assert!((k.vertical_delay_m - 5e-9 * SPEED_OF_LIGHT_M_S).abs() < 1e-12);
    }

    #[test]
    fn klobuchar_ipp_moves_towards_azimuth() {
        let p = KlobucharParams::RTKLIB_DEFAULT;
        let rx = Geodetic::from_deg(34.0, -117.0, 0.0);
        let t = GpsTime::from_week_tow(1590, 0.0);
        let north = klobuchar_terms(&p, t, &rx, 0.0, 10f64.to_radians());
        let east = klobuchar_terms(&p, t, &rx, PI / 2.0, 10f64.to_radians());
        assert!(north.ipp_lat_rad > rx.lat_rad);
        assert!(east.ipp_lon_rad > rx.lon_rad);
        // ψ at 10°: 0.0137/(0.0556+0.11) − 0.022 ≈ 0.0607 semicircles ≈ 10.9°.
        let psi_deg = (north.ipp_lat_rad - rx.lat_rad).to_degrees();
        assert!((psi_deg - (0.0137 / (10.0 / 180.0 + 0.11) - 0.022) * 180.0).abs() < 1e-9);
    }

    #[test]
    fn niell_is_one_at_zenith_and_finite_at_horizon() {
        let rx = Geodetic::from_deg(45.0, 10.0, 0.0);
        let (mh, mw) = niell_mapping(&rx, PI / 2.0, 0.0);
        assert!((mh - 1.0).abs() < 1e-12 && (mw - 1.0).abs() < 1e-12);
        let (mh0, mw0) = niell_mapping(&rx, 0.0, 0.0);
        assert!(mh0.is_finite() && mh0 > 30.0 && mh0 < 45.0, "{mh0}");
        assert!(mw0.is_finite() && mw0 > 30.0 && mw0 < 80.0, "{mw0}");
        // At 30°, close to 1/sin (≈ 2) within 1 %.
        let (mh30, _) = niell_mapping(&rx, 30f64.to_radians(), 0.0);
        assert!((mh30 - 2.0).abs() < 0.02, "{mh30}");
    }

    #[test]
    fn niell_5deg_published_magnitude() {
        // Niell (1996) Fig./tables: hydrostatic mapping ≈ 10.15 at 5° for mid latitudes.
        let rx = Geodetic::from_deg(45.0, 0.0, 0.0);
        let (mh, mw) = niell_mapping(&rx, 5f64.to_radians(), 0.0);
        assert!((mh - 10.15).abs() < 0.1, "{mh}");
        assert!((mw - 10.6).abs() < 0.3, "{mw}");
    }

    #[test]
    fn tropo_slant_monotone_and_reasonable() {
        let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
        let z = tropo_slant_delay_m(&rx, PI / 2.0);
        assert!(z > 2.2 && z < 2.6, "{z}");
        let mut prev = f64::INFINITY;
        for el_deg in 0..=90 {
            let d = tropo_slant_delay_m(&rx, (el_deg as f64).to_radians());
            assert!(d.is_finite() && d <= prev + 1e-9, "{el_deg}: {d}");
            prev = d;
        }
        assert!(tropo_slant_delay_m(&rx, 5f64.to_radians()) < 30.0);
    }

    /// The value-and-rate forms return the plain models' values bit for bit, and their rates
    /// are the elevation/azimuth/time derivatives: against a fine central difference
    /// (h = 10⁻⁶ rad in angle, 1 ms in time; its rounding ε·30 m/2·10⁻⁶ ≈ 3·10⁻⁹ m/rad)
    /// within 10⁻⁷ of each rate's scale, across elevations 1°–89° (the Niell height term's 3°
    /// floor included) and a day of local times; no elevation rate where the elevation is
    /// clamped (E < 0).
    #[test]
    fn analytic_rates_match_fine_differences_and_values_are_the_models_bit_for_bit() {
        let p = KlobucharParams::RTKLIB_DEFAULT;
        let rx = Geodetic::from_deg(40.0, -100.0, 400.0);
        let site = TropoSite::new(&rx);
        let season = site.season_cos(GpsTime::from_week_tow(1590, 0.0));
        for el_deg in [1.0, 2.9, 3.1, 5.0, 10.0, 25.0, 45.0, 70.0, 89.0] {
            let el = f64::to_radians(el_deg);
            let (value, rate) = site.slant_delay_and_rate_m(el, 1.0, season);
            assert_eq!(value.to_bits(), site.slant_delay_m(el, season).to_bits());
            let h = 1e-6;
            let fine = (site.slant_delay_m(el + h, season) - site.slant_delay_m(el - h, season)) / (2.0 * h);
            assert!((rate - fine).abs() <= 1e-7 * fine.abs().max(1.0), "{el_deg}°: {rate} vs {fine}");
            for hour in 0..24 {
                let t = GpsTime::from_week_tow(1590, 86_400.0 + 3600.0 * hour as f64);
                let az = 0.7 + 0.25 * hour as f64;
                let (az_rate, el_rate) = (2e-4, -1.5e-4);
                let (v, r) = klobuchar_l1_delay_and_rate_m(&p, t, &rx, az, el, az_rate, el_rate);
                assert_eq!(v.to_bits(), klobuchar_l1_delay_m(&p, t, &rx, az, el).to_bits());
                let dt = 1e-3;
                let at = |d: f64| {
                    klobuchar_l1_delay_m(&p, t.add_seconds(d), &rx, az + az_rate * d, el + el_rate * d)
                };
                let fine = (at(dt) - at(-dt)) / (2.0 * dt);
                assert!((r - fine).abs() <= 1e-7 * fine.abs().max(1e-4), "{el_deg}° {hour} h: {r} vs {fine}");
            }
        }
        assert_eq!(site.slant_delay_and_rate_m(-0.1, 1.0, season).1, 0.0);
        let t = GpsTime::from_week_tow(1590, 86_400.0);
        // Below the horizon only the time moves the (clamped) delay.
        let below = |el_rate: f64| klobuchar_l1_delay_and_rate_m(&p, t, &rx, 1.0, -0.1, 0.0, el_rate).1;
        assert_eq!(below(1.0), below(0.0));
    }

    #[test]
    fn seasonal_term_sign() {
        let t = GpsTime::from_calendar(2010, 1, 28, 0, 0, 0.0);
        assert!((niell_season_cos(t, 0.5) - 1.0).abs() < 1e-9);
        assert!((niell_season_cos(t, -0.5) + 1.0).abs() < 1e-9);
    }
}
