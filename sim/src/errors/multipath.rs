//! Multipath on code and carrier: one first-order Gauss–Markov process per receiver–
//! satellite pair with an elevation-dependent standard deviation.
//!
//! Model (seed §III-C eq. (1) term M_r^s and §V: multipath as a Gauss–Markov state; the
//! elevation dependence is the usual exponential model, e.g. Rost & Wanninger / Hofmann-
//! Wellenhof *GNSS* §5.3.2):
//!
//! M(t) = σ(el(t)) · u(t),  σ(el) = σ₀ e^{−el/el₀} + σ_floor,
//! u_{k+1} = e^{−T/τ} u_k + √(1 − e^{−2T/τ}) w_k  (unit-variance GM, exact discretization).
//!
//! Writing the process as a unit GM scaled by σ(el) keeps the correlation time exact while the
//! satellite's elevation changes. The carrier has its own, much smaller, independent process
//! (a carrier multipath error is bounded by λ/4 ≈ 5 cm; centimetre-level σ₀).
//!
//! Defaults: base (choke-ring/geodetic antenna on a mast, survey receiver): σ₀ = 0.8 m,
//! el₀ = 15°, floor 0.1 m, τ = 120 s (seed §VI-A: L = 500 s was chosen as about four times
//! the base multipath correlation time). Rover (patch antenna on a car roof among buildings,
//! u-blox M8T class): σ₀ = 3.0 m, el₀ = 15°, floor 0.3 m, τ = 30 s (the reflecting geometry
//! changes as the car moves).
//!
//! Limitations: no deterministic reflector geometry, no NLOS bias (multipath is zero-mean).

use super::{in_range, ParamError};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Multipath parameters of one receiver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultipathConfig {
    /// Code multipath σ₀ of the exponential elevation model, m.
    pub code_sigma0_m: f64,
    /// Code multipath floor, m.
    pub code_floor_m: f64,
    /// Carrier multipath σ₀, m.
    pub carrier_sigma0_m: f64,
    /// Carrier multipath floor, m.
    pub carrier_floor_m: f64,
    /// Elevation scale el₀ of the exponential model, deg.
    pub el_scale_deg: f64,
    /// Correlation time τ, s.
    pub tau_s: f64,
}

impl MultipathConfig {
    /// Survey-grade base station (module docs).
    pub fn base() -> Self {
        Self {
            code_sigma0_m: 0.8,
            code_floor_m: 0.1,
            carrier_sigma0_m: 0.01,
            carrier_floor_m: 0.001,
            el_scale_deg: 15.0,
            tau_s: 120.0,
        }
    }

    /// Consumer rover on a car (module docs).
    pub fn rover() -> Self {
        Self {
            code_sigma0_m: 3.0,
            code_floor_m: 0.3,
            carrier_sigma0_m: 0.02,
            carrier_floor_m: 0.002,
            el_scale_deg: 15.0,
            tau_s: 30.0,
        }
    }

    /// No multipath at all.
    pub fn off() -> Self {
        Self {
            code_sigma0_m: 0.0,
            code_floor_m: 0.0,
            carrier_sigma0_m: 0.0,
            carrier_floor_m: 0.0,
            ..Self::base()
        }
    }

    /// Check every field (names as in the scenario file).
    ///
    /// Physical ranges: code multipath is bounded by the correlator (≤ ~half a chip, 150 m,
    /// for a wide correlator; 100 m here), carrier multipath by λ/4 ≈ 4.8 cm (Braasch, in
    /// Parkinson & Spilker 1996, ch. 14); the elevation scale within [1°, 90°]; τ from 0.1 s
    /// (a moving car) to a day (a static antenna's sidereal repeat).
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("code_sigma0_m", self.code_sigma0_m, 0.0, 100.0, "in [0, 100] m")?;
        in_range("code_floor_m", self.code_floor_m, 0.0, 100.0, "in [0, 100] m")?;
        in_range("carrier_sigma0_m", self.carrier_sigma0_m, 0.0, 0.048, "in [0, 0.048] m (λ/4)")?;
        in_range("carrier_floor_m", self.carrier_floor_m, 0.0, 0.048, "in [0, 0.048] m (λ/4)")?;
        in_range("el_scale_deg", self.el_scale_deg, 1.0, 90.0, "in [1, 90] deg")?;
        in_range("tau_s", self.tau_s, 0.1, 86_400.0, "in [0.1, 86400] s")?;
        Ok(())
    }

    /// Code multipath σ at elevation `el_rad`, m.
    pub fn code_sigma_m(&self, el_rad: f64) -> f64 {
        self.code_sigma0_m * (-el_rad.to_degrees().max(0.0) / self.el_scale_deg).exp() + self.code_floor_m
    }

    /// Carrier multipath σ at elevation `el_rad`, m.
    pub fn carrier_sigma_m(&self, el_rad: f64) -> f64 {
        self.carrier_sigma0_m * (-el_rad.to_degrees().max(0.0) / self.el_scale_deg).exp()
            + self.carrier_floor_m
    }
}

/// The multipath process of one receiver–satellite pair (two unit GM processes).
#[derive(Debug, Clone, PartialEq)]
pub struct Multipath {
    cfg: MultipathConfig,
    code_unit: f64,
    carrier_unit: f64,
}

impl Multipath {
    /// Start from the stationary distribution.
    pub fn new(cfg: MultipathConfig, rng: &mut impl Rng) -> Result<Self, ParamError> {
        cfg.validate()?;
        Ok(Self { cfg, code_unit: rng.sample(StandardNormal), carrier_unit: rng.sample(StandardNormal) })
    }

    /// Advance both unit processes by `dt_s`.
    pub fn step(&mut self, dt_s: f64, rng: &mut impl Rng) {
        let phi = (-dt_s.abs() / self.cfg.tau_s).exp();
        let q = (1.0 - phi * phi).max(0.0).sqrt();
        let (w1, w2): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
        self.code_unit = phi * self.code_unit + q * w1;
        self.carrier_unit = phi * self.carrier_unit + q * w2;
    }

    /// Code multipath at elevation `el_rad`, m.
    pub fn code_m(&self, el_rad: f64) -> f64 {
        self.cfg.code_sigma_m(el_rad) * self.code_unit
    }

    /// Carrier multipath at elevation `el_rad`, m.
    pub fn carrier_m(&self, el_rad: f64) -> f64 {
        self.cfg.carrier_sigma_m(el_rad) * self.carrier_unit
    }
}

#[cfg(test)]
mod tests {
    use super::super::stats;
    use super::*;
    use crate::rng::stream;

    /// Long runs at a fixed elevation for the base (τ = 120 s) and the rover (τ = 30 s):
    /// sample variance ≈ σ(el)² and lag-τ autocorrelation ≈ e⁻¹, tolerances 5 standard
    /// errors from Bartlett's AR(1) formulas.
    #[test]
    fn multipath_variance_and_autocorrelation_at_tau() {
        let el_rad = 30f64.to_radians();
        for (name, cfg) in [("base", MultipathConfig::base()), ("rover", MultipathConfig::rover())] {
            let (n, pairs, dt_s) = (20 * cfg.tau_s as usize * 10, 24usize, 1.0);
            let lag = (cfg.tau_s / dt_s).round() as usize;
            let sigma = cfg.code_sigma_m(el_rad);
            let (mut ms, mut ac) = (0.0, 0.0);
            for k in 0..pairs {
                let mut rng = stream(3, &format!("test/multipath/{name}/G{k:02}"));
                let mut mp = Multipath::new(cfg, &mut rng).unwrap();
                let x: Vec<f64> = (0..n)
                    .map(|_| {
                        mp.step(dt_s, &mut rng);
                        mp.code_m(el_rad) / sigma
                    })
                    .collect();
                ms += stats::mean_square(&x) / pairs as f64;
                ac += stats::autocorrelation_zero_mean(&x, lag) / pairs as f64;
            }
            let phi = (-dt_s / cfg.tau_s).exp();
            let sd_ms = (stats::ar1_mean_square_variance(phi, n) / pairs as f64).sqrt();
            let sd_ac = (stats::ar1_autocorrelation_variance(phi, lag, n) / pairs as f64).sqrt();
            assert!((ms - 1.0).abs() < 5.0 * sd_ms, "{name}: var/σ² = {ms} (sd {sd_ms})");
            assert!((ac - (-1f64).exp()).abs() < 5.0 * sd_ac, "{name}: r(τ) = {ac} (sd {sd_ac})");
        }
    }

    #[test]
    fn sigma_decreases_with_elevation_to_the_floor() {
        let c = MultipathConfig::rover();
        assert!(c.code_sigma_m(5f64.to_radians()) > c.code_sigma_m(45f64.to_radians()));
        assert!((c.code_sigma_m(90f64.to_radians()) - c.code_floor_m) < 0.01);
        let mut bad = c;
        bad.tau_s = -3.0;
        assert_eq!(bad.validate().unwrap_err().field, "tau_s");
    }
}
