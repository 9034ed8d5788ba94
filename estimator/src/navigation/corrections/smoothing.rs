//! Carrier smoothing of the base pseudoranges (Hatch filter), optionally ionosphere-aided.
//!
//! # The filter
//!
//! Hatch, "The synergism of GPS code and carrier measurements", Proc. 3rd Int. Geodetic
//! Symposium on Satellite Doppler Positioning, Las Cruces, 1982; the form used by RTCA DO-229
//! (SBAS MOPS) and DO-245A (LAAS/GBAS MASPS), which fix a 100 s time constant. With Φ the carrier phase in
//! metres (λ·cycles, same sense as the range) and ρ the code:
//!
//! ρ̄_k = α ρ_k + (1 − α)(ρ̄_{k−1} + Φ_k − Φ_{k−1}),  α = max(Δt/τ, 1/n),
//!
//! n the number of epochs since the (re)start, so the filter starts as a growing-window mean
//! and settles to the exponential filter of time constant τ. Equivalently, with
//! χ = ρ − Φ (the code-minus-carrier, constant apart from noise, multipath and 2I):
//! ρ̄_k = Φ_k + χ̄_k, χ̄_k = χ̄_{k−1} + α(χ_k − χ̄_{k−1}). This module implements the χ form.
//! The carrier carries every geometric and clock term without lag, so only the code noise and
//! code multipath are filtered: for white code noise of variance σ² at 1 Hz the steady-state
//! variance is α/(2 − α)·σ² = σ²/(2τ − 1) (τ in seconds); a first-order Gauss–Markov
//! multipath of correlation time τ_M is attenuated much less (factor
//! α(1 + β)/((2 − α)(1 − β)), β = (1 − α)e^{−Δt/τ_M}: 0.55 for τ = 100 s, τ_M = 120 s).
//!
//! # Code–carrier divergence (single frequency)
//!
//! The ionosphere delays the code by +I and advances the carrier by −I (first order), so
//! χ = 2I + const and the filter output is ρ̄ = ρ − 2(I − Ī), Ī the exponentially filtered I.
//! For a delay changing at a rate İ the steady-state error is ≈ −2İτ (exactly −2İ(τ − Δt) for
//! the discrete filter; the "code–carrier divergence" of DO-245A / Hwang et al. below):
//! 0.2 m for İ = 1 mm/s and τ = 100 s. The error is common to base and
//! rover only if the rover smooths with the same filter (as in GBAS/SBAS, where the MOPS fixes
//! τ = 100 s for both). The rover here uses raw code, so the divergence is a correction error.
//!
//! **Ionosphere-aided (divergence-reduced) variant.** The base knows the broadcast Klobuchar
//! delay Î (it subtracts it anyway, seed eq. 7). Smoothing χ' = ρ − Φ − 2Î and adding 2Î back,
//! ρ̄ = Φ + 2Î + χ̄', leaves only the divergence of the residual I − Î: ≈ −2τ·d(I − Î)/dt
//! (Klobuchar removes roughly half of the delay, Klobuchar 1987, so roughly half of the rate).
//! A true divergence-free filter needs a second frequency (Hwang, McGraw & Bader, "Enhanced
//! differential GPS carrier-smoothed code processing using dual-frequency measurements",
//! Navigation 46(2), 1999); this is the single-frequency approximation.
//!
//! # Measured trade-off (why it is the default: `smoothing_tau_s` = 100 s, aided)
//!
//! On the default simulated world (tests/acceptance/corrections_world.rs, 2400 s static base, τ = 100 s,
//! aided, with the default troposphere model, against the seed's raw code): the
//! worst-satellite e_c mean + 1σ at ℓ = 500 s is 0.90 vs 1.43 m (1.11 m smoothed without
//! the troposphere model: the seed's Fig. 2a bound of 1 m needs both; RTCM-style 2.24 vs
//! 7.74 m), the truth RMS of ĉ(k; k) is 0.185 vs 0.205 m, and the base multipath variance
//! left in ĉ(t; t) is 0.67 vs 0.84 of the input. The divergence the rover's raw code does
//! not share is 0.06 m RMS (aided; 0.11 m plain, multipath off) with the world's ionosphere,
//! whose variation was checked against real dual-frequency data (tests/validation/iono_real.rs). On the
//! product chain (tests/acceptance/claims.rs, 16 seeds, default vs seed's corrections in separate runs)
//! the GNSS/INS mean horizontal error is 0.349 vs 0.362 m at ℓ = 0 and 0.442 vs 0.499 m at
//! ℓ = 500 s; PVA 0.837 vs 0.837 m and 0.759 vs 0.793 m (smoothing without the troposphere
//! model: INS 0.352 / 0.458, PVA 0.838 / 0.776 m). τ = 300 s is worse (its divergence grows
//! to 0.14 m RMS; multipath ratio 0.74 and INS 0.373 m at ℓ = 0, measured on the default
//! drive before the troposphere model became the default). The price: smoothing helps the
//! RTCM-style baseline most, and in the position domain it then matches the line fit up to
//! 500 s (tests/acceptance/claims.rs, `line_fit_better_than_rtcm_style_with_smoothed_base_code`). An
//! earlier world whose ionosphere residual changed 5–10× faster than the real one made the
//! divergence 0.23 m and smoothing a loss; that world is gone. On the real GEONET base (30 s)
//! the fit residual falls from 0.23 to 0.095 m.
//!
//! # Restarts
//!
//! The filter restarts (n = 1, ρ̄ = ρ) when
//! * the carrier phase is missing, or the interval since the last update exceeds the
//!   configured gap (the carrier is not known to be continuous across a gap);
//! * the receiver flags a loss of lock on the carrier since the previous observation
//!   ([`crate::types::observation::Observation::loss_of_lock`], the RINEX LLI bit 0, RINEX 3.05 Table A3):
//!   a cycle slip is possible, whatever its size;
//! * the code-minus-carrier innovation |χ_k − χ̄_{k−1}| exceeds the slip threshold: a cycle slip
//!   of many cycles, or a receiver clock jump seen by code and not by carrier.
//!
//! Limitations: an *unflagged* slip of a few cycles (≲ 1 m) is below the code noise and goes
//! undetected; real receivers flag slips with the loss-of-lock indicator, which the RINEX reader
//! returns, as the simulator's receiver does on every new track, slip and half-cycle removal
//! (`tests/acceptance/cycle_slips.rs`). The smoothed code is returned for the epoch's time tag;
//! nothing is predicted.

use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use std::collections::BTreeMap;

/// Why a satellite's filter restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestartReason {
    /// First observation of the satellite (or first after it was forgotten).
    Start,
    /// No carrier phase at this epoch.
    NoCarrier,
    /// Interval since the previous update above the gap limit.
    Gap,
    /// Code-minus-carrier innovation above the slip threshold.
    Slip,
    /// The receiver flagged a loss of lock on the carrier (LLI bit 0).
    LossOfLock,
}

/// Restart counters of a [`HatchBank`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SmoothingCounters {
    /// Filter starts (first observation of a satellite).
    pub starts: u64,
    /// Restarts for a missing carrier.
    pub no_carrier: u64,
    /// Restarts after a data gap.
    pub gaps: u64,
    /// Restarts after a code-minus-carrier jump (cycle slip).
    pub slips: u64,
    /// Restarts on the receiver's loss-of-lock flag.
    pub loss_of_lock: u64,
}

/// One satellite's Hatch filter (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HatchFilter {
    t: GpsTime,
    /// χ̄: filtered code minus carrier (minus 2Î in the aided variant), m.
    chi_m: f64,
    /// Updates since the restart.
    n: u64,
}

/// Configuration of the filter bank.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HatchConfig {
    /// Time constant τ, s (> 0).
    pub tau_s: f64,
    /// Largest interval between updates that keeps the filter running, s.
    pub max_gap_s: f64,
    /// Innovation |χ − χ̄| that restarts the filter, m.
    pub slip_threshold_m: f64,
    /// Subtract 2Î from χ (ionosphere-aided variant).
    pub iono_aided: bool,
}

/// The output of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothed {
    /// Smoothed pseudorange ρ̄, m.
    pub pseudorange_m: f64,
    /// Updates since the last restart (1 right after a restart).
    pub n: u64,
    /// Set when this update restarted the filter.
    pub restart: Option<RestartReason>,
}

impl HatchFilter {}

/// One Hatch filter per satellite.
#[derive(Debug, Clone)]
pub struct HatchBank {
    config: HatchConfig,
    filters: BTreeMap<SatId, HatchFilter>,
    counters: SmoothingCounters,
}

impl HatchBank {
    /// An empty bank.
    pub fn new(config: HatchConfig) -> Self {
        Self { config, filters: BTreeMap::new(), counters: SmoothingCounters::default() }
    }

    /// Restart counters so far.
    pub fn counters(&self) -> SmoothingCounters {
        self.counters
    }

    /// The filter state of a satellite, if running.
    pub fn filter(&self, sat: SatId) -> Option<&HatchFilter> {
        self.filters.get(&sat)
    }

    /// Update `sat` at `t` with code `pseudorange_m`, carrier `carrier_m` (λ·cycles, `None` if
    /// not tracked), the receiver's loss-of-lock flag for that carrier and the predicted L1
    /// ionospheric delay `iono_m` (used only in the aided variant). Epochs must come in time
    /// order per satellite; an epoch at or before the last one restarts the filter as a gap.
    pub fn update(
        &mut self,
        sat: SatId,
        t: GpsTime,
        pseudorange_m: f64,
        carrier_m: Option<f64>,
        loss_of_lock: bool,
        iono_m: f64,
    ) -> Smoothed {
        let cfg = self.config;
        let Some(phi_m) = carrier_m.filter(|p| p.is_finite()) else {
            if self.filters.remove(&sat).is_some() {
                self.counters.no_carrier += 1;
            }
            return Smoothed { pseudorange_m, n: 0, restart: Some(RestartReason::NoCarrier) };
        };
        let aid_m = if cfg.iono_aided { 2.0 * iono_m } else { 0.0 };
        let chi = pseudorange_m - phi_m - aid_m;
        let restart = match self.filters.get(&sat) {
            None => Some(RestartReason::Start),
            Some(f) => {
                let dt = t.seconds_since(f.t);
                if !(dt > 0.0 && dt <= cfg.max_gap_s + 1e-6) {
                    Some(RestartReason::Gap)
                } else if loss_of_lock {
                    Some(RestartReason::LossOfLock)
                } else if (chi - f.chi_m).abs() > cfg.slip_threshold_m {
                    Some(RestartReason::Slip)
                } else {
                    None
                }
            }
        };
        let f = match restart {
            Some(r) => {
                match r {
                    RestartReason::Start => self.counters.starts += 1,
                    RestartReason::Gap => self.counters.gaps += 1,
                    RestartReason::Slip => self.counters.slips += 1,
                    RestartReason::NoCarrier => self.counters.no_carrier += 1,
                    RestartReason::LossOfLock => self.counters.loss_of_lock += 1,
                }
                HatchFilter { t, chi_m: chi, n: 1 }
            }
            None => {
                let prev = self.filters[&sat];
                let n = prev.n + 1;
                let dt = t.seconds_since(prev.t);
                let alpha = (dt / cfg.tau_s).max(1.0 / n as f64).min(1.0);
                HatchFilter { t, chi_m: prev.chi_m + alpha * (chi - prev.chi_m), n }
            }
        };
        self.filters.insert(sat, f);
        Smoothed { pseudorange_m: phi_m + aid_m + f.chi_m, n: f.n, restart }
    }

    /// Forget satellites not updated for longer than the gap limit at `t`.
    pub fn forget_stale(&mut self, t: GpsTime) {
        let gap = self.config.max_gap_s;
        self.filters.retain(|_, f| t.seconds_since(f.t) <= gap + 1e-6);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn cfg(tau_s: f64, iono_aided: bool) -> HatchConfig {
        HatchConfig { tau_s, max_gap_s: 10.0, slip_threshold_m: 10.0, iono_aided }
    }

    fn sat() -> SatId {
        SatId::gps(7).unwrap()
    }

    /// A ramp range seen by code (+ white noise σ) and carrier (+ ambiguity, no noise):
    /// the smoothed code follows the ramp without lag and its steady-state error variance is
    /// σ²/(2τ − 1) at 1 Hz. 20 000 steady-state epochs of a process with correlation ≈ τ
    /// epochs give ≈ 100 independent values: relative standard error ≈ √(2/100) = 0.14;
    /// bound 0.35.
    #[test]
    fn ramp_with_white_noise_reaches_the_steady_state_variance() {
        let (tau, sigma) = (100.0, 0.5);
        let mut bank = HatchBank::new(cfg(tau, false));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, sigma).unwrap();
        let t0 = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let amb_m = -123_456.789 * 0.19;
        let (mut se, mut sm, mut n) = (0.0, 0.0, 0);
        for k in 0..21_000 {
            let r = 2.2e7 + 650.0 * k as f64;
            let out = bank.update(
                sat(),
                t0.add_seconds(k as f64),
                r + noise.sample(&mut rng),
                Some(r + amb_m),
                false,
                0.0,
            );
            if k >= 1000 {
                let e = out.pseudorange_m - r;
                se += e * e;
                sm += e;
                n += 1;
            }
        }
        let var = se / n as f64;
        let expect = sigma * sigma / (2.0 * tau - 1.0);
        assert!((var / expect - 1.0).abs() < 0.35, "variance {var:.3e} vs {expect:.3e}");
        assert!((sm / n as f64).abs() < 0.02, "bias {}", sm / n as f64);
        assert_eq!(bank.counters().starts, 1);
    }

    /// The first epochs are a growing-window mean: after n updates of constant χ plus noise
    /// the output is the mean of the n code-minus-carrier values.
    #[test]
    fn start_is_a_growing_mean() {
        let mut bank = HatchBank::new(cfg(100.0, false));
        let t0 = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let codes = [10.0, 12.0, 8.0, 11.0];
        let mut out = None;
        for (k, c) in codes.iter().enumerate() {
            out = Some(bank.update(sat(), t0.add_seconds(k as f64), *c, Some(0.0), false, 0.0));
        }
        let o = out.unwrap();
        assert_eq!(o.n, 4);
        assert!((o.pseudorange_m - 10.25).abs() < 1e-12);
    }

    /// A gap longer than the limit, a missing carrier, a code–carrier jump and a loss-of-lock flag each restart the
    /// filter (output = raw code) and are counted.
    #[test]
    fn gap_missing_carrier_and_slip_restart() {
        let mut bank = HatchBank::new(cfg(100.0, false));
        let t0 = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        for k in 0..50 {
            bank.update(sat(), t0.add_seconds(k as f64), 5.0 + (k % 2) as f64, Some(0.0), false, 0.0);
        }
        let o = bank.update(sat(), t0.add_seconds(49.0 + 11.0), 7.0, Some(0.0), false, 0.0);
        assert_eq!(o.restart, Some(RestartReason::Gap));
        assert_eq!((o.pseudorange_m, o.n), (7.0, 1));
        let o = bank.update(sat(), t0.add_seconds(61.0), 7.5, None, false, 0.0);
        assert_eq!(o.restart, Some(RestartReason::NoCarrier));
        assert_eq!(o.pseudorange_m, 7.5);
        bank.update(sat(), t0.add_seconds(62.0), 7.0, Some(0.0), false, 0.0);
        let o = bank.update(sat(), t0.add_seconds(63.0), 7.0, Some(-20.0 * 0.19), false, 0.0);
        assert_eq!(o.restart, None, "a 20-cycle slip (3.8 m) is below the threshold");
        let o = bank.update(sat(), t0.add_seconds(64.0), 7.0, Some(-100.0 * 0.19), false, 0.0);
        assert_eq!(o.restart, Some(RestartReason::Slip));
        // A flagged loss of lock restarts even when the carrier shows no jump at all.
        let o = bank.update(sat(), t0.add_seconds(65.0), 8.0, Some(-100.0 * 0.19), true, 0.0);
        assert_eq!(o.restart, Some(RestartReason::LossOfLock));
        assert_eq!((o.pseudorange_m, o.n), (8.0, 1));
        let c = bank.counters();
        assert_eq!((c.starts, c.gaps, c.no_carrier, c.slips, c.loss_of_lock), (2, 1, 1, 1, 1));
    }

    /// Code–carrier divergence: an ionospheric delay growing at İ biases the plain filter by
    /// ≈ −2İτ in steady state; the aided variant with a perfect prediction Î = I removes it,
    /// and with Î = I/2 leaves half of it.
    #[test]
    fn divergence_is_minus_two_rate_tau_and_the_aided_filter_removes_it() {
        let (tau, rate) = (100.0, 1e-3);
        let t0 = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let run = |aided: bool, pred_fraction: f64| {
            let mut bank = HatchBank::new(cfg(tau, aided));
            let mut last = 0.0;
            for k in 0..2000 {
                let i = 3.0 + rate * k as f64;
                let r = 2.1e7 - 300.0 * k as f64;
                let o = bank.update(
                    sat(),
                    t0.add_seconds(k as f64),
                    r + i,
                    Some(r - i),
                    false,
                    pred_fraction * i,
                );
                last = o.pseudorange_m - (r + i);
            }
            last
        };
        // Exact steady state of the discrete filter: −2İ(τ − 1) with α = 1/τ at 1 Hz.
        let plain = run(false, 0.0);
        assert!((plain + 2.0 * rate * (tau - 1.0)).abs() < 1e-6, "plain divergence {plain}");
        assert!(run(true, 1.0).abs() < 1e-6);
        assert!((run(true, 0.5) - plain / 2.0).abs() < 1e-6);
    }
}
