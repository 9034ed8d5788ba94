//! Receiver clock: two-state (bias, drift) random process driven by the oscillator's
//! power-law noise coefficients.
//!
//! Model (Brown & Hwang, *Introduction to Random Signals and Applied Kalman Filtering*,
//! 4th ed., §9.3; van Dierendonck, *GPS Receivers*, in *GPS: Theory and Applications* vol. I,
//! ch. 8): bias b (s) and drift d (s/s),
//!
//! ḃ = d + w_b,  ḋ = w_d,  with white-noise spectral densities q₁ = h₀/2 (s) and
//! q₂ = 2π² h₋₂ (1/s), where h₀ (white frequency) and h₋₂ (random-walk frequency) are the
//! fractional-frequency power-law coefficients. The flicker term h₋₁ has no finite-state
//! representation and is omitted, as in Brown & Hwang's two-state model.
//!
//! Exact discretization over T: Φ = [[1, T], [0, 1]],
//! Q = [[q₁T + q₂T³/3, q₂T²/2], [q₂T²/2, q₂T]], sampled through its Cholesky factor.
//! The Allan variance of this process is σ²_y(τ) = h₀/(2τ) + (2π²/3) h₋₂ τ
//! ([`ClockConfig::allan_variance`]).
//!
//! Defaults (Brown & Hwang Table 9.1): TCXO h₀ = 2e-19 s, h₋₂ = 2e-20 /s (the rover: u-blox
//! M8T class); OCXO h₀ = 8e-20 s, h₋₂ = 4e-23 /s (the base: survey receiver).
//!
//! Limitations: no clock steering or millisecond jumps (receivers that steer their clock are
//! modelled by a small initial bias); no flicker floor; no acceleration sensitivity.

use super::{in_range, ParamError};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Oscillator parameters and initial state of a receiver clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockConfig {
    /// White-frequency coefficient h₀, s.
    pub h0_s: f64,
    /// Random-walk-frequency coefficient h₋₂, 1/s.
    pub h_minus2_per_s: f64,
    /// Clock bias at the first epoch, s.
    pub initial_bias_s: f64,
    /// Clock drift (fractional frequency offset) at the first epoch, s/s.
    pub initial_drift_s_s: f64,
}

super::raw_config!(
    /// `[clocks.base]` / `[clocks.rover]` as written (every key optional).
    ClockRaw for ClockConfig {
        /// White-frequency coefficient h₀, s.
        h0_s: f64,
        /// Random-walk-frequency coefficient h₋₂, 1/s.
        h_minus2_per_s: f64,
        /// Initial bias, s.
        initial_bias_s: f64,
        /// Initial drift, s/s.
        initial_drift_s_s: f64,
    }
);

impl ClockConfig {
    /// Temperature-compensated crystal oscillator (Brown & Hwang Table 9.1), with a 0.1 ms
    /// initial bias and a 5e-8 (15 m/s) frequency offset, typical of a consumer receiver.
    pub fn tcxo() -> Self {
        Self { h0_s: 2e-19, h_minus2_per_s: 2e-20, initial_bias_s: 1.0e-4, initial_drift_s_s: 5e-8 }
    }

    /// Oven-controlled crystal oscillator (Brown & Hwang Table 9.1), small initial offsets as
    /// for a survey receiver that steers its clock.
    pub fn ocxo() -> Self {
        Self { h0_s: 8e-20, h_minus2_per_s: 4e-23, initial_bias_s: 2.0e-6, initial_drift_s_s: 1e-9 }
    }

    /// Check every field (names as in the scenario file).
    ///
    /// Physical ranges: h₀ and h₋₂ at most 10⁴ times a TCXO's (Brown & Hwang Table 9.1), a
    /// start within the 1 ms a receiver steers its clock to (u-blox clock-steering jumps are
    /// 1 ms) and a frequency offset within 10 ppm (TCXO tolerance ±2.5 ppm, with margin).
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("h0_s", self.h0_s, 0.0, 2e-15, "in [0, 2e-15] s")?;
        in_range("h_minus2_per_s", self.h_minus2_per_s, 0.0, 2e-16, "in [0, 2e-16] 1/s")?;
        in_range("initial_bias_s", self.initial_bias_s, -1e-3, 1e-3, "in [-1e-3, 1e-3] s")?;
        in_range("initial_drift_s_s", self.initial_drift_s_s, -1e-5, 1e-5, "in [-1e-5, 1e-5] s/s")?;
        Ok(())
    }

    /// Bias spectral density q₁ = h₀/2, s²/s.
    pub fn q_bias_s(&self) -> f64 {
        self.h0_s / 2.0
    }

    /// Drift spectral density q₂ = 2π² h₋₂, (s/s)²/s.
    pub fn q_drift_per_s(&self) -> f64 {
        2.0 * PI * PI * self.h_minus2_per_s
    }

    /// Discrete process covariance over `dt_s`: (Q_bb s², Q_bd s²/s, Q_dd (s/s)²).
    pub fn discrete_q(&self, dt_s: f64) -> (f64, f64, f64) {
        let (q1, q2, t) = (self.q_bias_s(), self.q_drift_per_s(), dt_s);
        (q1 * t + q2 * t.powi(3) / 3.0, q2 * t * t / 2.0, q2 * t)
    }

    /// Theoretical Allan variance σ²_y(τ) = h₀/(2τ) + (2π²/3) h₋₂ τ.
    pub fn allan_variance(&self, tau_s: f64) -> f64 {
        self.h0_s / (2.0 * tau_s) + 2.0 * PI * PI / 3.0 * self.h_minus2_per_s * tau_s
    }
}

/// The state of one receiver clock.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceiverClock {
    cfg: ClockConfig,
    bias_s: f64,
    drift_s_s: f64,
}

impl ReceiverClock {
    /// A clock at its configured initial state.
    pub fn new(cfg: ClockConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        Ok(Self { cfg, bias_s: cfg.initial_bias_s, drift_s_s: cfg.initial_drift_s_s })
    }

    /// Clock bias (receiver time − GPS time), s.
    pub fn bias_s(&self) -> f64 {
        self.bias_s
    }

    /// Step the bias by `jump_s` (clock steering, `crate::faults`); the drift is unchanged.
    pub fn jump(&mut self, jump_s: f64) {
        self.bias_s += jump_s;
    }

    /// Clock drift, s/s.
    pub fn drift_s_s(&self) -> f64 {
        self.drift_s_s
    }

    /// The configuration.
    pub fn config(&self) -> &ClockConfig {
        &self.cfg
    }

    /// Advance by `dt_s` with the exact discretization (module docs).
    pub fn step(&mut self, dt_s: f64, rng: &mut impl Rng) {
        let (qbb, qbd, qdd) = self.cfg.discrete_q(dt_s);
        // Cholesky of the 2×2 covariance.
        let l11 = qbb.max(0.0).sqrt();
        let l21 = if l11 > 0.0 { qbd / l11 } else { 0.0 };
        let l22 = (qdd - l21 * l21).max(0.0).sqrt();
        let (w1, w2): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
        self.bias_s += self.drift_s_s * dt_s + l11 * w1;
        self.drift_s_s += l21 * w1 + l22 * w2;
    }
}

/// Non-overlapping Allan variance of phase (time-error) samples `x_s` taken every `tau0_s`,
/// at averaging time m·τ₀: Σ (x_{k+2m} − 2x_{k+m} + x_k)² / (2 (mτ₀)² M), over k = 0, m, 2m, …
/// (IEEE Std 1139-2008 eq. (C.8) with non-overlapping windows).
pub fn allan_variance_from_phase(x_s: &[f64], tau0_s: f64, m: usize) -> Option<f64> {
    if m == 0 || x_s.len() < 2 * m + 1 {
        return None;
    }
    let tau = m as f64 * tau0_s;
    let (mut sum, mut count) = (0.0, 0usize);
    let mut k = 0;
    while k + 2 * m < x_s.len() {
        let d = x_s[k + 2 * m] - 2.0 * x_s[k + m] + x_s[k];
        sum += d * d;
        count += 1;
        k += m;
    }
    Some(sum / (2.0 * tau * tau * count as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn innovations(cfg: ClockConfig, n: usize, dt_s: f64, id: &str) -> Vec<(f64, f64)> {
        let mut rng = stream(5, id);
        let mut c = ReceiverClock::new(cfg).unwrap();
        (0..n)
            .map(|_| {
                let (b0, d0) = (c.bias_s(), c.drift_s_s());
                c.step(dt_s, &mut rng);
                (c.bias_s() - b0 - d0 * dt_s, c.drift_s_s() - d0)
            })
            .collect()
    }

    /// The one-step innovations x_{k+1} − Φx_k have the covariance Q of the exact
    /// discretization: variances within 5 standard errors (√(2/N)·Q_ii) and the
    /// correlation coefficient within 5/√N of its theoretical value.
    #[test]
    fn clock_innovation_covariance_matches_discrete_q() {
        for (name, cfg, dt_s) in [("tcxo", ClockConfig::tcxo(), 1.0), ("ocxo", ClockConfig::ocxo(), 10.0)] {
            let n = 50_000;
            let w = innovations(cfg, n, dt_s, &format!("test/clock/{name}"));
            let (qbb, qbd, qdd) = cfg.discrete_q(dt_s);
            let vb = w.iter().map(|(b, _)| b * b).sum::<f64>() / n as f64;
            let vd = w.iter().map(|(_, d)| d * d).sum::<f64>() / n as f64;
            let cbd = w.iter().map(|(b, d)| b * d).sum::<f64>() / n as f64;
            let tol = 5.0 * (2.0 / n as f64).sqrt();
            assert!((vb / qbb - 1.0).abs() < tol, "{name}: bias innovation var ratio {}", vb / qbb);
            assert!((vd / qdd - 1.0).abs() < tol, "{name}: drift innovation var ratio {}", vd / qdd);
            let rho = cbd / (vb * vd).sqrt();
            let rho_th = qbd / (qbb * qdd).sqrt();
            assert!((rho - rho_th).abs() < 5.0 / (n as f64).sqrt(), "{name}: corr {rho} vs {rho_th}");
        }
    }

    /// Allan variance of the simulated bias matches h₀/(2τ) + (2π²/3)h₋₂τ at τ = 1, 10 and
    /// 100 s. Tolerance: 5 standard errors with an equivalent number of degrees of freedom
    /// taken conservatively as half the number of second differences (they are correlated).
    #[test]
    fn tcxo_allan_variance_matches_power_law_model() {
        let cfg = ClockConfig::tcxo();
        let (clocks, n) = (16usize, 20_001usize);
        let series: Vec<Vec<f64>> = (0..clocks)
            .map(|k| {
                let mut rng = stream(9, &format!("test/allan/{k}"));
                let mut c = ReceiverClock::new(cfg).unwrap();
                (0..n)
                    .map(|_| {
                        let b = c.bias_s();
                        c.step(1.0, &mut rng);
                        b
                    })
                    .collect()
            })
            .collect();
        for m in [1usize, 10, 100] {
            let avar: f64 = series.iter().map(|x| allan_variance_from_phase(x, 1.0, m).unwrap()).sum::<f64>()
                / clocks as f64;
            let terms = clocks * ((n - 1) / m - 1);
            let dof = terms as f64 / 2.0;
            let tol = 5.0 * (2.0 / dof).sqrt();
            let th = cfg.allan_variance(m as f64);
            assert!((avar / th - 1.0).abs() < tol, "tau {m} s: AVAR {avar:e} vs {th:e} (tol {tol})");
        }
    }

    #[test]
    fn invalid_clock_rejected_with_field_name() {
        let mut c = ClockConfig::tcxo();
        c.h0_s = -1.0;
        assert_eq!(ReceiverClock::new(c).unwrap_err().field, "h0_s");
    }
}
