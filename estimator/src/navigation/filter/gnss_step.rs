//! The GNSS measurement step both rover filters share (the project design's "Estimator"; the design of
//! RTKLIB's one `ddres()` for every state layout, Takasu, RTKLIB 2.4.2 manual App. E.7).
//!
//! Each filter supplies only what is its own:
//! - its **state layout**: where the per-satellite bias block starts ([`BiasStates`]; the PVA
//!   filter's at 9, the INS's at 15) and how many kinematic ("core") error states precede it;
//! - its **antenna model** ([`AntennaPrior`]): the predicted antenna position and velocity
//!   and their Jacobian with respect to the core error states (PVA: identity blocks; INS:
//!   lever arm and attitude, eq. 38);
//! - its **feedback**: what it does with δx (PVA: x += δx; INS: closed-loop reset), and how
//!   its dynamics are inflated when they are seen not to fit ([`Inflation`]).
//!
//! Everything else is here, written once: double-difference formation at the antenna prior
//! ([`crate::navigation::double_difference`]), the H rows and residuals (eq. 14, 18, 36, 38), the bias states of
//! satellites that rise and set, the Neyman–Pearson screening and the update
//! ([`super::kalman::update`]), the adaptation to manoeuvres, the start consensus
//! ([`StartConsensus`]) and the persistent-rejection guard ([`RejectionGuard`]).
//!
//! **Manoeuvres versus outliers: a two-mode motion model.** A car is quiet most of the time
//! (standing, cruising: accelerations of a few 0.1 m/s²) and manoeuvres now and then (braking,
//! U-turns: several m/s²); "there is no optimal set of model parameters uniformly applicable
//! over all epochs" (seed §V-A). One Singer level loose enough for a U-turn makes the filter
//! conservative everywhere else (its NEES, docs/findings.md), and
//! one tight enough for cruising makes it coast through a U-turn: the predicted velocity is off
//! by more than γσ on *every* Doppler row at once, the residual test rejects them all, and the
//! filter follows its wrong prediction. So the
//! step carries two modes that share the state and the transition and differ only in the
//! interval's dynamic process noise: quiet (the filter's own Q) and manoeuvring (λ_m Q,
//! [`GnssStepOptions::max_inflation`]). Each epoch it predicts the manoeuvre probability μ
//! through a Markov chain ([`STAY_QUIET`], [`STAY_MANOEUVRE`]), weighs it by the likelihood
//! of the Doppler double differences under each mode's prior, and updates with the moment-
//! matched prior P = (1 − μ) P_q + μ P_m = P_q + μ (λ_m − 1) Q — the first-order generalized
//! pseudo-Bayesian estimator (GPB1) of Bar-Shalom, Li & Kirubarajan, *Estimation with
//! Applications to Tracking and Navigation*, §11.6.4, whose two mode-conditioned priors have
//! the same mean here, so that one update with the mixed covariance replaces the two.
//! The manoeuvring mode has two levels, λ_m and a hard λ_h = [`HARD_OVER_MANOEUVRE`] λ_m,
//! that share its Markov prior ([`HARD_SHARE`] of it on the hard level) and are weighed like
//! the modes, P = P_q + (μ_m (λ_m − 1) + μ_h (λ_h − 1)) Q: a three-model GPB1 whose two
//! manoeuvring models move together in the chain.
//! Only Doppler rows weigh the modes: a manoeuvre shows first in the velocity they all share,
//! and the seed's §IX-A outliers corrupt pseudoranges only. One faulty Doppler row must not
//! pass for a manoeuvre either, so the likelihood ratio is the smallest over the Doppler set
//! with each satellite (the pivot included) left out in turn. Then the ordinary per-row test runs under the mixed
//! covariance, so genuine outliers are still rejected.
//!
//! **Standing: a third mode, detected from the data.** A car at a red light stands exactly
//! still, and a quiet Singer prior would still add its (≈ 5 cm/s)² of velocity variance per
//! second: the Doppler rows, the best-modelled rows a receiver has, then look better than
//! they are (docs/findings.md, "Where the PVA's Doppler NIS is low"). Consumer receivers
//! answer with a "static hold"; an INS with a zero-velocity update (Groves, *Principles of
//! GNSS, Inertial, and Multisensor Integrated Navigation Systems*, 2nd ed., §15.3). Here the
//! test is on the epoch's own DD Dopplers, never on the filter's prediction: under the
//! hypothesis H0 "standing" the measured DD range rates z = G v + ε (G the rows' geometry,
//! ε ~ N(0, R)) have v = 0, and the generalized likelihood ratio of H0 against a free
//! velocity is T = zᵀR⁻¹G (GᵀR⁻¹G)⁻¹GᵀR⁻¹z ~ χ²₃ ([`StandstillTest`]; Kay, *Fundamentals of
//! Statistical Signal Processing, Vol. II: Detection Theory*, 1998, §7.7, the linear model).
//! The epoch is declared standing when T stays below χ²₃(1 − α): a standing car is missed
//! with probability α, and a moving one is held only if its speed is within a few σ of the
//! Doppler velocity (a few cm/s, [`StandstillTest`]). At a standing epoch the filter
//! conditions its motion states on the standstill before the GNSS rows see the prior
//! ([`Inflation::hold_still`]; the PVA's: `pva::PvaDynamics`), and the manoeuvring mode is
//! set to 0 (a standing car does not manoeuvre); the first moving epoch is weighed by the
//! two modes as before. The test reads the rows the update then uses, so the standing
//! epochs' Doppler NIS is that of rows whose velocity part passed T ≤ χ²₃(1 − α), lower than
//! the rest's by E[χ²₃ | χ²₃ ≤ 11.3] = 2.89 against 3 (0.015 of NIS per row over ~7 rows).
//!
//! Limitations: one update with the mixed prior instead of two mode-conditioned updates (GPB1,
//! not the IMM's per-mode estimates); the modes differ in process-noise level only; a car
//! creeping at a few cm/s can pass for standing.

use super::kalman::{self, LinearMeasurement, RowLabel, UpdateOutcome, Workspace};
use super::{Divergence, FilterError, MeasurementCounts};
use crate::analysis::consistency::chi2_quantile;
use crate::navigation::double_difference::{
    CorrectionErrorModel, DdCovariance, DdError, DdKind, DdOptions, DdSet, GnssEpoch,
};
use crate::navigation::lsq::PointFix;
use crate::navigation::outlier::NpTest;
use crate::types::frames::Ecef;
use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use nalgebra::{DMatrix, DVector, Vector3};

/// Fewest Doppler rows that weigh the motion modes (the likelihood ratio leaves one out; with
/// two rows, one faulty pivot Doppler corrupts both). With fewer, the filter assumes the
/// manoeuvring mode (`adapt_to_manoeuvre`).
pub const MISMATCH_MIN_ROWS: usize = 3;

/// Probability that a quiet car stays quiet from one epoch to the next (1 s: a mean sojourn
/// of about 33 s between manoeuvres; Bar-Shalom, Li & Kirubarajan §11.6.6 take 0.9–0.98).
pub const STAY_QUIET: f64 = 0.97;

/// The manoeuvring mode's second, hard, level: its process noise over the manoeuvring level's
/// (σ_a twice σ_m: with σ_m = 2 m/s², σ_h = 4 m/s², Singer's (1970) uniform acceleration
/// density between ±7 m/s², σ² = A_max²/3, a car's hardest braking and cornering). A brake
/// applied at 12 m/s³ reaches 4–5 m/s² within one 1-s epoch: under σ_m alone its Doppler rows
/// sit at 2–3σ, the residual test rejects half of them, and the position error it leaves is
/// then shared with the per-satellite multipath states, which decay over τ_M (seed 9009 of
/// the error-free drive: 1.3 m, docs/findings.md, session 14). Kept apart from σ_m rather
/// than raising it, because a single σ_m = 4 m/s² level fires on ordinary braking too and
/// costs the noisy default run 2.8 cm of H mean.
pub const HARD_OVER_MANOEUVRE: f64 = 4.0;

/// Share of the manoeuvring mode's prior probability on its hard level. A hard onset is the
/// exception among manoeuvres, and its Doppler likelihood ratio is large enough to select the
/// level from a small prior. The share was chosen by measurement (docs/findings.md, session
/// 14): 0.1 cost the noisy default run 6.6 mm of PVA H mean and its Doppler NIS 0.03, 0.01
/// costs 0.4 mm and still holds the error-free drive's H max under 1 m in every claims seed.
pub const HARD_SHARE: f64 = 0.01;

/// Probability that a manoeuvre goes on into the next epoch (mean duration about 7 s: a
/// braking to a traffic light, a U-turn).
pub const STAY_MANOEUVRE: f64 = 0.85;

/// The manoeuvre-mode probability μ a filter carries from one GNSS epoch to the next (module
/// docs); 0 at a (re)start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ManoeuvreMode {
    probability: f64,
}

impl ManoeuvreMode {
    /// The probability of the manoeuvring mode after the last epoch.
    pub fn probability(&self) -> f64 {
        self.probability
    }

    /// Its prediction over one epoch through the mode chain.
    fn predicted(&self) -> f64 {
        (1.0 - STAY_QUIET) * (1.0 - self.probability) + STAY_MANOEUVRE * self.probability
    }
}

/// Default size α of [`StandstillTest`]: a standing epoch is missed (left to the quiet mode,
/// harmless) one time in a hundred.
pub const DEFAULT_STANDSTILL_ALPHA: f64 = 0.01;

/// The standstill test of the module docs: the GLRT of "v = 0" on the epoch's DD range rates
/// against a free 3-D velocity, T = zᵀR⁻¹G (GᵀR⁻¹G)⁻¹GᵀR⁻¹z, χ²₃ under a standing antenna,
/// standing when T ≤ χ²₃(1 − α). A car moving at v is held with probability P(χ²₃(λ) ≤
/// χ²₃(1 − α)), λ = vᵀGᵀR⁻¹Gv: with the route's 7–9 DD Dopplers (σ ≈ 4 cm/s each) the
/// horizontal velocity σ is about 1.5 cm/s, so at α = 0.01 a speed of 0.1 m/s (λ ≈ 44) is
/// held with probability 2·10⁻⁴, 7 cm/s (λ ≈ 20) with 0.09 and 5 cm/s (λ ≈ 10) with 0.46
/// (the non-central χ²₃ by Monte Carlo, 2·10⁵ draws).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillTest {
    alpha: f64,
    threshold: f64,
}

impl StandstillTest {
    /// The test of size `alpha` ∈ (0, 1) (the probability of missing a standing epoch).
    pub fn new(alpha: f64) -> Result<Self, FilterError> {
        let bad =
            FilterError::Config { field: "standstill_alpha", value: alpha, reason: "must be in (0, 1)" };
        if !(alpha > 0.0 && alpha < 1.0) {
            return Err(bad);
        }
        match chi2_quantile(1.0 - alpha, 3.0) {
            Ok(threshold) if threshold.is_finite() => Ok(Self { alpha, threshold }),
            _ => Err(bad),
        }
    }

    /// The size α.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// The GLRT statistic T of the DD range-rate rows of `dd` with their noise block of `r`
    /// (the rows' order in `dd`), or None if they cannot test it (fewer than
    /// [`MISMATCH_MIN_ROWS`] rows, a non-finite value, R not positive definite).
    pub fn statistic(dd: &DdSet, r: &DMatrix<f64>) -> Option<f64> {
        Self::statistic_into(dd, r, &mut StandstillBuffers::default())
    }

    /// [`Self::statistic`] on reused buffers: the whitening by the Cholesky factor of the rows'
    /// R and the 3 × 3 normal equations with `kalman`'s kernels, each operation the one the
    /// nalgebra form (`gwᵀ gw`, `gwᵀ y`: products nalgebra does by `gemv`, every element the
    /// rows' products summed in row order) did, so T is the same to the bit
    /// (`standstill_statistic_on_reused_buffers_equals_nalgebra_bit_for_bit`), without the
    /// six allocations an epoch.
    pub(crate) fn statistic_into(dd: &DdSet, r: &DMatrix<f64>, buf: &mut StandstillBuffers) -> Option<f64> {
        let StandstillBuffers { rows, z, g, l } = buf;
        rows.clear();
        rows.extend(
            dd.rows.iter().enumerate().filter(|(_, row)| row.kind == DdKind::RangeRate).map(|(i, _)| i),
        );
        let m = rows.len();
        if m < MISMATCH_MIN_ROWS {
            return None;
        }
        z.clear();
        z.extend(rows.iter().map(|&a| dd.rows[a].z));
        // G column-major, m × 3.
        g.clear();
        g.resize(3 * m, 0.0);
        for (a, &i) in rows.iter().enumerate() {
            let geo = dd.rows[i].geometry();
            for k in 0..3 {
                g[a + k * m] = geo[k];
            }
        }
        if z.iter().chain(g.iter()).any(|v| !v.is_finite()) {
            return None;
        }
        l.clear();
        l.resize(m * m, 0.0);
        for (b, &rb) in rows.iter().enumerate() {
            for (a, &ra) in rows.iter().enumerate() {
                l[a + b * m] = r[(ra, rb)];
            }
        }
        if !kalman::cholesky_in_place(l, m) {
            return None;
        }
        // y = L⁻¹ z, Gw = L⁻¹ G.
        kalman::solve_lower_in_place(l, z);
        for col in g.chunks_exact_mut(m) {
            kalman::solve_lower_in_place(l, col);
        }
        let sum_rows =
            |u: &[f64], v: &[f64]| u.iter().zip(v).skip(1).fold(u[0] * v[0], |s, (a, b)| a * b + s);
        let mut n = [0.0; 9];
        let mut b = [0.0; 3];
        for i in 0..3 {
            let gi = &g[i * m..(i + 1) * m];
            for j in 0..3 {
                n[i + 3 * j] = sum_rows(gi, &g[j * m..(j + 1) * m]);
            }
            b[i] = sum_rows(gi, z);
        }
        if !kalman::cholesky_in_place(&mut n, 3) {
            return None;
        }
        let mut x = b;
        kalman::solve_lower_in_place(&n, &mut x);
        kalman::solve_lower_transposed_in_place(&n, &mut x);
        let t = kalman::dot(&b, &x);
        t.is_finite().then_some(t)
    }

    /// Whether the epoch's DD Dopplers show a standing antenna.
    pub fn is_standing(&self, dd: &DdSet, r: &DMatrix<f64>) -> bool {
        self.is_standing_into(dd, r, &mut StandstillBuffers::default())
    }

    /// [`Self::is_standing`] on reused buffers.
    pub(crate) fn is_standing_into(&self, dd: &DdSet, r: &DMatrix<f64>, buf: &mut StandstillBuffers) -> bool {
        Self::statistic_into(dd, r, buf).is_some_and(|t| t <= self.threshold)
    }
}

/// The standstill statistic's buffers (row indices, whitened z and G, the factor of R).
#[derive(Debug, Clone, Default)]
pub(crate) struct StandstillBuffers {
    rows: Vec<usize>,
    z: Vec<f64>,
    g: Vec<f64>,
    l: Vec<f64>,
}

/// Elevation floor of the multipath variance law, rad (keeps σ_M finite at the horizon).
const MP_MIN_EL_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The rover multipath model of one filter: per satellite a first-order Gauss–Markov
/// process with correlation time τ_M and stationary variance σ_M²(el) = σ_M0² (1 + a/sin² el)
/// (seed eq. 21; Farrell, *Aided Navigation*, §4.9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultipathModel {
    /// Correlation time τ_M, s.
    pub tau_s: f64,
    /// σ_M0 before the elevation factor, m.
    pub sigma0_m: f64,
    /// Elevation coefficient a.
    pub elevation_a: f64,
}

impl Default for MultipathModel {
    /// τ_M = 30 s, σ_M0 = 0.4 m, a = 1 (σ_M = 0.57 m at zenith, 0.89 m at 30°, 1.6 m at 15°,
    /// 2.3 m at 10°): the order of a car-roof patch antenna's code multipath (Kaplan & Hegarty,
    /// *Understanding GPS*, 2nd ed., §6.2.2; the exponential elevation law
    /// 3.0·e^{−el/15°} + 0.3 m), with a shorter correlation than a static antenna's 100–150 s
    /// because the geometry to the reflectors changes as the car moves.
    fn default() -> Self {
        Self { tau_s: 30.0, sigma0_m: 0.4, elevation_a: 1.0 }
    }
}

impl MultipathModel {
    /// Check the values; the error names the field.
    pub fn validate(&self) -> Result<(), FilterError> {
        let checks = [
            ("multipath.tau_s", self.tau_s, self.tau_s > 0.0 && self.tau_s.is_finite(), "must be > 0"),
            (
                "multipath.sigma0_m",
                self.sigma0_m,
                self.sigma0_m > 0.0 && self.sigma0_m.is_finite(),
                "must be > 0",
            ),
            (
                "multipath.elevation_a",
                self.elevation_a,
                self.elevation_a >= 0.0 && self.elevation_a.is_finite(),
                "must be >= 0",
            ),
        ];
        match checks.into_iter().find(|c| !c.2) {
            Some((field, value, _, reason)) => Err(FilterError::Config { field, value, reason }),
            None => Ok(()),
        }
    }

    /// Stationary variance at elevation `el_rad`, m².
    pub fn variance_m2(&self, el_rad: f64) -> f64 {
        let s = el_rad.max(MP_MIN_EL_RAD).sin();
        self.sigma0_m.powi(2) * (1.0 + self.elevation_a / (s * s))
    }
}

/// One tracked satellite's bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedSat {
    /// Satellite.
    pub sat: SatId,
    /// Last epoch at which it was measured.
    pub last_seen: GpsTime,
    /// Its latest elevation, rad.
    pub el_rad: f64,
    /// Age of its latest differential correction, s.
    pub correction_age_s: Option<f64>,
    /// Variance target of its correction-error state at the last prediction, m².
    pub ce_var_m2: f64,
}

/// The per-satellite bias block of a filter's state: for tracked satellite i the multipath
/// state at `offset + stride·i` and, with the aged-correction model active, its correction
/// error right after it (stride 2). Holds the bias estimates; the covariance stays with the
/// filter and is resized through these methods so both always agree.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasStates {
    offset: usize,
    multipath: MultipathModel,
    correction_error: CorrectionErrorModel,
    sats: Vec<TrackedSat>,
    est: Vec<f64>,
}

impl BiasStates {
    /// An empty block starting at state index `offset`.
    pub fn new(offset: usize, multipath: MultipathModel, correction_error: CorrectionErrorModel) -> Self {
        Self { offset, multipath, correction_error, sats: Vec::new(), est: Vec::new() }
    }

    /// States per satellite.
    pub fn stride(&self) -> usize {
        self.correction_error.states_per_satellite()
    }

    /// First state index of the block.
    pub fn offset(&self) -> usize {
        self.offset
    }

    /// Number of states in the block.
    pub fn n_states(&self) -> usize {
        self.est.len()
    }

    /// Tracked satellites in state order.
    pub fn sats(&self) -> impl ExactSizeIterator<Item = SatId> + '_ {
        self.sats.iter().map(|t| t.sat)
    }

    /// The bookkeeping of the tracked satellites, in state order.
    pub fn tracked(&self) -> &[TrackedSat] {
        &self.sats
    }

    /// Bias estimates, in state order.
    pub fn estimates(&self) -> &[f64] {
        &self.est
    }

    /// State index of `sat`'s multipath state.
    pub fn index(&self, sat: SatId) -> Option<usize> {
        self.sats.iter().position(|t| t.sat == sat).map(|i| self.offset + self.stride() * i)
    }

    /// Forget every satellite (the covariance must be rebuilt by the caller).
    pub fn clear(&mut self) {
        self.sats.clear();
        self.est.clear();
    }

    /// Add `sat`'s states at 0 with their stationary (multipath) and age-dependent
    /// (correction error) variances, uncorrelated with everything: the honest prior of a
    /// process of unknown phase. `p` grows by the stride.
    pub fn add(&mut self, sat: SatId, el_rad: f64, age_s: Option<f64>, t: GpsTime, p: &mut DMatrix<f64>) {
        let n = self.offset + self.est.len();
        let s = self.stride();
        let old = std::mem::replace(p, DMatrix::zeros(0, 0));
        *p = old.insert_rows(n, s, 0.0).insert_columns(n, s, 0.0);
        p[(n, n)] = self.multipath.variance_m2(el_rad);
        let ce = self.correction_error.variance_m2(age_s, el_rad);
        if s == 2 {
            p[(n + 1, n + 1)] = ce;
        }
        self.est.resize(self.est.len() + s, 0.0);
        self.sats.push(TrackedSat { sat, last_seen: t, el_rad, correction_age_s: age_s, ce_var_m2: ce });
    }

    fn remove(&mut self, i: usize, p: &mut DMatrix<f64>) {
        let s = self.stride();
        let k = self.offset + s * i;
        let old = std::mem::replace(p, DMatrix::zeros(0, 0));
        *p = old.remove_rows(k, s).remove_columns(k, s);
        self.est.drain(s * i..s * i + s);
        self.sats.remove(i);
    }

    /// Refresh elevation, correction age and last-seen time of the satellites in `epoch`, and
    /// remove those unseen for more than `drop_after_s` (their rows and columns of `p`).
    pub fn refresh(&mut self, epoch: &GnssEpoch, drop_after_s: f64, p: &mut DMatrix<f64>) {
        for m in &epoch.meas {
            if let Some(t) = self.sats.iter_mut().find(|t| t.sat == m.sat) {
                t.last_seen = epoch.t;
                t.el_rad = m.el_rad;
                t.correction_age_s = m.correction_age_s;
            }
        }
        let mut i = 0;
        while i < self.sats.len() {
            if epoch.t.seconds_since(self.sats[i].last_seen) > drop_after_s {
                self.remove(i, p);
            } else {
                i += 1;
            }
        }
    }

    /// Transition and process noise of the block over `dt_s`, written on the diagonal of
    /// `phi` and `q` (multipath: Φ = e^{−T/τ_M}, Q = σ_M²(el)(1 − e^{−2T/τ_M}); correction
    /// error: [`CorrectionErrorModel::discretize`] of its age-dependent variance), and the
    /// estimates' expected value propagated with the same Φ.
    pub fn predict(&mut self, dt_s: f64, phi: &mut DMatrix<f64>, q: &mut DMatrix<f64>) {
        let e = (-dt_s / self.multipath.tau_s).exp();
        let s = self.stride();
        for (i, t) in self.sats.iter_mut().enumerate() {
            let k = self.offset + s * i;
            phi[(k, k)] = e;
            q[(k, k)] = self.multipath.variance_m2(t.el_rad) * (1.0 - e * e);
            self.est[s * i] *= e;
            if s < 2 {
                continue;
            }
            let var_now = self.correction_error.variance_m2(t.correction_age_s, t.el_rad);
            let (phi_c, q_c) = self.correction_error.discretize(dt_s, t.ce_var_m2, var_now, t.el_rad);
            t.ce_var_m2 = var_now;
            phi[(k + 1, k + 1)] = phi_c;
            q[(k + 1, k + 1)] = q_c;
            self.est[s * i + 1] *= phi_c;
        }
    }

    /// Put every satellite's states back to their prior: estimates 0, stationary (multipath)
    /// and age-dependent (correction error) variances, uncorrelated with everything — as if
    /// each had just been added (a released lock: the old estimates absorbed its offset).
    pub fn reset_to_prior(&mut self, p: &mut DMatrix<f64>) {
        let s = self.stride();
        for (i, t) in self.sats.iter_mut().enumerate() {
            let k = self.offset + s * i;
            p.rows_mut(k, s).fill(0.0);
            p.columns_mut(k, s).fill(0.0);
            self.est[s * i..s * i + s].fill(0.0);
            p[(k, k)] = self.multipath.variance_m2(t.el_rad);
            if s == 2 {
                t.ce_var_m2 = self.correction_error.variance_m2(t.correction_age_s, t.el_rad);
                p[(k + 1, k + 1)] = t.ce_var_m2;
            }
        }
    }

    /// Add the block's part of a correction δx (indexed like the full state).
    pub fn apply(&mut self, dx: &DVector<f64>) {
        for (i, b) in self.est.iter_mut().enumerate() {
            *b += dx[self.offset + i];
        }
    }

    /// Whether every estimate is finite.
    pub fn is_finite(&self) -> bool {
        self.est.iter().all(|v| v.is_finite())
    }
}

/// A filter's prediction of its GNSS antenna and how it depends on the core error states.
#[derive(Debug, Clone, PartialEq)]
pub struct AntennaPrior {
    /// Predicted antenna position, ECEF, m.
    pub pos_m: Ecef,
    /// Predicted antenna velocity, ECEF axes, m/s.
    pub vel_m_s: Ecef,
    /// 6 × n_core Jacobian of [position; velocity] with respect to the core error states (the
    /// states before the bias block).
    pub jacobian: DMatrix<f64>,
}

/// How a filter inflates its dynamics when the step finds them mismatched: add
/// (`lambda` − 1) times the last interval's dynamic process noise to `p`. Returns false if
/// the filter has nothing to inflate.
pub trait Inflation {
    /// Inflate `p` for a mismatch factor `lambda` > 1.
    fn inflate(&mut self, p: &mut DMatrix<f64>, lambda: f64) -> bool;

    /// Whether this inflation is declared affine in λ — `inflate(P, λ)` = P + (λ − 1)·A with
    /// A independent of λ, and succeeding for every λ > 1 if for one — so that the two-mode
    /// weights may take the hard level's innovation covariance from the quiet and manoeuvring
    /// ones (S = H P Hᵀ + R is then affine in λ too) instead of a third inflation, at the
    /// cost of its last digits. False by default: the INS keeps the direct form (its
    /// [`ProcessNoiseInflation`] is affine, but `ins.pos` stays bit for bit).
    fn is_affine(&self) -> bool {
        false
    }

    /// At an epoch the [`StandstillTest`] declared standing: condition `p` on the filter's
    /// standstill model and return the state correction δx it implies and whether the two
    /// motion modes should still weigh the epoch, or None if the filter has none (then the
    /// epoch goes the two-mode way).
    fn hold_still(
        &mut self,
        _p: &mut DMatrix<f64>,
        _ws: &mut Workspace,
    ) -> Result<Option<(DVector<f64>, bool)>, FilterError> {
        Ok(None)
    }
}

/// The usual answer to a dynamics mismatch: (λ − 1) times the last interval's process noise
/// `q` of the first `core` states (the PVA's [p, v, a]: the Singer model with a λ times larger
/// jerk PSD; the INS's 15 inertial states: a λ times larger IMU noise). Nothing to inflate
/// before the first interval (`q` smaller than `core`).
#[derive(Debug, Clone, Copy)]
pub struct ProcessNoiseInflation<'a> {
    /// The interval's discrete process noise (at least `core` × `core`).
    pub q: &'a DMatrix<f64>,
    /// Number of leading (kinematic) states to inflate.
    pub core: usize,
}

impl Inflation for ProcessNoiseInflation<'_> {
    fn inflate(&mut self, p: &mut DMatrix<f64>, lambda: f64) -> bool {
        if self.q.nrows() < self.core || p.nrows() < self.core {
            return false;
        }
        for i in 0..self.core {
            for j in 0..self.core {
                p[(i, j)] += (lambda - 1.0) * self.q[(i, j)];
            }
        }
        true
    }
}

/// No adaptation (for a start from a vague prior).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoInflation;

impl Inflation for NoInflation {
    fn inflate(&mut self, _: &mut DMatrix<f64>, _: f64) -> bool {
        false
    }
}

/// Options of the shared step (each filter's configuration owns one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssStepOptions {
    /// Double-difference formation (mask, Doppler on/off).
    pub dd: DdOptions,
    /// DD noise covariance model.
    pub covariance: DdCovariance,
    /// Residual test.
    pub np: NpTest,
    /// The manoeuvring mode's factor λ_m on the interval's dynamic process noise (module
    /// docs); ≤ 1 disables the second mode.
    pub max_inflation: f64,
    /// The standstill test (module docs); None: no standing mode. It acts only for a filter
    /// with a standstill model ([`Inflation::hold_still`]).
    pub standstill: Option<StandstillTest>,
    /// The bias block's Schmidt (consider) update ([`schmidt_update`]): at an epoch whose
    /// manoeuvre probability μ after the two-mode weights exceeds this value, in [0, 1], the
    /// bias estimates are not updated, only their covariance with the other states. 1 (the
    /// default): never (μ ≤ 1). A filter without a manoeuvring mode (μ = 0) is never held.
    pub bias_consider_above_mu: f64,
}

impl GnssStepOptions {
    /// Default options with the manoeuvring mode's factor `max_inflation`: the mask and
    /// Doppler of [`DdOptions::default`], the full DD covariance, the default residual test.
    pub fn with_max_inflation(max_inflation: f64) -> Self {
        Self {
            dd: DdOptions::default(),
            covariance: DdCovariance::Full,
            np: NpTest::default(),
            max_inflation,
            standstill: None,
            bias_consider_above_mu: 1.0,
        }
    }

    /// Check the values; the error names the field (the residual test is valid by
    /// construction, [`NpTest::new`]).
    pub fn validate(&self) -> Result<(), FilterError> {
        if !(self.max_inflation >= 0.0 && self.max_inflation.is_finite()) {
            return Err(FilterError::Config {
                field: "max_inflation",
                value: self.max_inflation,
                reason: "must be >= 0 and finite",
            });
        }
        if !(0.0..=1.0).contains(&self.bias_consider_above_mu) {
            return Err(FilterError::Config {
                field: "bias_consider_above_mu",
                value: self.bias_consider_above_mu,
                reason: "must be in [0, 1]",
            });
        }
        Ok(())
    }
}

/// Outcome of one shared GNSS step.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssUpdate {
    /// Pseudorange pivot (None: too few satellites, no update).
    pub pivot: Option<SatId>,
    /// Row counts.
    pub counts: MeasurementCounts,
    /// The update (δx, screening, innovations), if rows were formed.
    pub outcome: Option<UpdateOutcome>,
    /// Process-noise inflation factor applied for a dynamics mismatch (1: none).
    pub inflation: f64,
    /// Whether the epoch was held as standing ([`StandstillTest`], [`Inflation::hold_still`]).
    pub standing: bool,
}

/// The shared GNSS step: form the double differences of `epoch` at the antenna prior, give
/// new satellites their bias states, build dz/H/R, adapt to a dynamics mismatch (module
/// docs), screen and update `p`. Returns δx (in the outcome) for the filter's feedback; the
/// bias block's part is *not* applied here.
#[allow(clippy::too_many_arguments)]
pub fn update(
    epoch: &GnssEpoch,
    antenna: &AntennaPrior,
    biases: &mut BiasStates,
    p: &mut DMatrix<f64>,
    opts: &GnssStepOptions,
    inflation: &mut dyn Inflation,
    mode: &mut ManoeuvreMode,
    ws: &mut Workspace,
) -> Result<GnssUpdate, FilterError> {
    // The step's buffers are taken out of the workspace for the step (the Kalman update
    // borrows the workspace while it reads the measurement they hold) and put back after it.
    let mut buf = std::mem::take(&mut ws.step);
    let upd = update_with_buffers(epoch, antenna, biases, p, opts, inflation, mode, ws, &mut buf);
    ws.step = buf;
    upd
}

/// Reused buffers of [`update`], kept in the filter's [`Workspace`]: the double differences,
/// the linearized measurement and the two-mode weights' matrices, so that a step at a steady
/// number of satellites allocates only its outputs (BENCHMARKS.md, session 16).
#[derive(Debug, Clone, Default)]
pub(crate) struct StepBuffers {
    dd: Option<DdSet>,
    meas: Option<LinearMeasurement>,
    adapt: AdaptBuffers,
    still: StandstillBuffers,
    /// The prior of an epoch with the bias block's consider update.
    consider_prior: DMatrix<f64>,
}

#[allow(clippy::too_many_arguments)]
fn update_with_buffers(
    epoch: &GnssEpoch,
    antenna: &AntennaPrior,
    biases: &mut BiasStates,
    p: &mut DMatrix<f64>,
    opts: &GnssStepOptions,
    inflation: &mut dyn Inflation,
    mode: &mut ManoeuvreMode,
    ws: &mut Workspace,
    buf: &mut StepBuffers,
) -> Result<GnssUpdate, FilterError> {
    let mut counts = MeasurementCounts { sats_input: epoch.meas.len(), ..Default::default() };
    let none = |counts| GnssUpdate { pivot: None, counts, outcome: None, inflation: 1.0, standing: false };
    let formed = match buf.dd.take() {
        Some(mut dd) => dd.form_into(epoch, &antenna.pos_m, &opts.dd).map(|()| dd),
        None => DdSet::form(epoch, &antenna.pos_m, &opts.dd),
    };
    let dd = match formed {
        Ok(dd) => buf.dd.insert(dd),
        Err(DdError::TooFewSatellites { available, .. }) => {
            counts.sats_usable = available;
            return Ok(none(counts));
        }
        Err(e) => return Err(e.into()),
    };
    counts.sats_usable = dd.sats_used.len();
    for &sat in &dd.sats_used {
        if biases.index(sat).is_none() {
            let m = epoch.meas.iter().find(|m| m.sat == sat);
            let (el, age) = m.map_or((0.5, None), |m| (m.el_rad, m.correction_age_s));
            biases.add(sat, el, age, epoch.t, p);
        }
    }
    let meas = buf.meas.get_or_insert_with(|| LinearMeasurement {
        dz: DVector::zeros(0),
        h: DMatrix::zeros(0, 0),
        r: DMatrix::zeros(0, 0),
        labels: Vec::new(),
    });
    linearize_into(dd, antenna, biases, p.nrows(), opts.covariance, &mut counts, meas);
    let held = match opts.standstill {
        Some(test) if test.is_standing_into(dd, &meas.r, &mut buf.still) => inflation.hold_still(p, ws)?,
        _ => None,
    };
    let adapt = &mut buf.adapt;
    let lambda = match &held {
        Some((dx, weigh)) => {
            // The rows see the held prior: their residuals move with its correction (exact for
            // the linear Doppler rows, the EKF's first order for the code rows).
            meas.dz -= &meas.h * dx;
            if *weigh {
                adapt_to_manoeuvre_with(meas, p, opts, inflation, mode, adapt)
            } else {
                mode.probability = 0.0;
                1.0
            }
        }
        None => adapt_to_manoeuvre_with(meas, p, opts, inflation, mode, adapt),
    };
    // The consider update needs the prior the screening saw; kept only when it applies.
    // μ may round above 1 by an ulp: 1 means never.
    let above = opts.bias_consider_above_mu;
    let consider = held.is_none() && above < 1.0 && mode.probability > above;
    if consider {
        buf.consider_prior.clone_from(p);
    }
    let mut out = kalman::update(p, meas, &opts.np, ws)?;
    if consider {
        schmidt_update(p, &buf.consider_prior, meas, &mut out, biases.offset())?;
    }
    if let Some((dx, _)) = &held {
        out.dx += dx;
    }
    for (i, l) in meas.labels.iter().enumerate() {
        match (l.kind, out.screening.accepted[i]) {
            (DdKind::Pseudorange, true) => counts.pr_used += 1,
            (DdKind::Pseudorange, false) => counts.pr_rejected += 1,
            (DdKind::RangeRate, true) => counts.rr_used += 1,
            (DdKind::RangeRate, false) => counts.rr_rejected += 1,
        }
    }
    Ok(GnssUpdate {
        pivot: Some(dd.pivot),
        counts,
        outcome: Some(out),
        inflation: lambda,
        standing: held.is_some(),
    })
}

/// The Schmidt (consider) update of the bias block (Schmidt 1966; Brown & Hwang,
/// *Introduction to Random Signals and Applied Kalman Filtering*, 4th ed., §9.2; Simon,
/// *Optimal State Estimation*, §7.4), redone from the prior `p0` on the rows `out` accepted:
/// the gain of the states before `bias_offset` is the optimal K = P Hᵀ S⁻¹, the bias block's
/// gain is 0, and P ← P − K H P − P Hᵀ Kᵀ + K S Kᵀ, the Joseph form, which holds for any gain:
/// the biases keep their covariance, their cross-covariance is updated, their estimates are
/// not. Why: in a manoeuvre the motion model is known not to fit, and within one epoch the
/// code rows cannot tell the position's lag from a pattern of bias differences, so an
/// ordinary update leaves part of the lag in the bias estimates, which then decay with
/// their own dynamics (docs/findings.md, sessions 15 and 17).
fn schmidt_update(
    p: &mut DMatrix<f64>,
    p0: &DMatrix<f64>,
    meas: &LinearMeasurement,
    out: &mut UpdateOutcome,
    bias_offset: usize,
) -> Result<(), FilterError> {
    let idx: Vec<usize> = (0..meas.labels.len()).filter(|&i| out.screening.accepted[i]).collect();
    let (n, k) = (p0.nrows(), idx.len());
    if k == 0 || out.s.shape() != (k, k) || out.innovations.len() != k {
        return Ok(());
    }
    let h = DMatrix::from_fn(k, n, |a, c| meas.h[(idx[a], c)]);
    let pht = p0 * h.transpose();
    let chol = out.s.clone().cholesky().ok_or(kalman::KalmanError::InnovationNotPositiveDefinite(k))?;
    let mut gain = chol.solve(&pht.transpose()).transpose();
    gain.rows_mut(bias_offset.min(n), n - bias_offset.min(n)).fill(0.0);
    let ks = &gain * &out.s;
    let mut updated = p0 - &gain * pht.transpose() - &pht * gain.transpose() + ks * gain.transpose();
    kalman::symmetrize(&mut updated);
    *p = updated;
    out.dx = &gain * &out.innovations;
    Ok(())
}

/// [`update`] with the filters' usual adaptation: with `adapt`, the manoeuvring mode inflates
/// the last interval's process noise `q` of the first `core` states
/// ([`ProcessNoiseInflation`]); without (a start from a vague prior), nothing
/// ([`NoInflation`]). The filter then applies the outcome's δx its own way.
#[allow(clippy::too_many_arguments)]
pub fn update_with_process_noise(
    epoch: &GnssEpoch,
    antenna: &AntennaPrior,
    biases: &mut BiasStates,
    p: &mut DMatrix<f64>,
    opts: &GnssStepOptions,
    (q, core, adapt): (&DMatrix<f64>, usize, bool),
    mode: &mut ManoeuvreMode,
    ws: &mut Workspace,
) -> Result<GnssUpdate, FilterError> {
    let mut inflate = ProcessNoiseInflation { q, core };
    let mut none = NoInflation;
    let inflation: &mut dyn Inflation = if adapt { &mut inflate } else { &mut none };
    update(epoch, antenna, biases, p, opts, inflation, mode, ws)
}

/// dz, H, R of the double differences: H = gᵀ J (J's position rows for pseudorange, its
/// velocity rows for Doppler) on the core states, +1/−1 on the bias states of the satellite
/// and the pivot for pseudorange rows.
/// Written into `meas`, whose buffers are reused when their sizes match.
fn linearize_into(
    dd: &DdSet,
    antenna: &AntennaPrior,
    biases: &BiasStates,
    n: usize,
    covariance: DdCovariance,
    counts: &mut MeasurementCounts,
    meas: &mut LinearMeasurement,
) {
    let m = dd.rows.len();
    let s = biases.stride();
    let core = antenna.jacobian.ncols();
    let LinearMeasurement { dz, h, r: noise, labels } = meas;
    if h.shape() == (m, n) {
        h.as_mut_slice().fill(0.0);
    } else {
        *h = DMatrix::zeros(m, n);
    }
    if dz.len() != m {
        *dz = DVector::zeros(m);
    }
    labels.clear();
    for (r, row) in dd.rows.iter().enumerate() {
        let g: Vector3<f64> = row.geometry();
        let mut pred = row.predicted(&antenna.pos_m, &antenna.vel_m_s);
        let base = match row.kind {
            DdKind::Pseudorange => {
                counts.pr_available += 1;
                // Both exist: every satellite of the set was just given its states.
                if let (Some(is), Some(ip)) = (biases.index(row.sat), biases.index(row.pivot)) {
                    for d in 0..s {
                        h[(r, is + d)] += 1.0;
                        h[(r, ip + d)] -= 1.0;
                        let o = biases.offset();
                        pred += biases.est[is + d - o] - biases.est[ip + d - o];
                    }
                }
                0
            }
            DdKind::RangeRate => {
                counts.rr_available += 1;
                3
            }
        };
        for c in 0..core {
            let j = &antenna.jacobian;
            h[(r, c)] = g[0] * j[(base, c)] + g[1] * j[(base + 1, c)] + g[2] * j[(base + 2, c)];
        }
        dz[r] = row.z - pred;
        labels.push(RowLabel { kind: row.kind, sat: row.sat, pivot: row.pivot });
    }
    dd.covariance_into(covariance, noise);
}

/// log N(z; 0, S) up to the constant (−∞ if S is not positive definite).
fn log_likelihood(z: &DVector<f64>, mut s: DMatrix<f64>) -> f64 {
    log_likelihood_in(z.as_slice(), s.as_mut_slice(), &mut Vec::new())
}

/// [`log_likelihood`] of z (length n) and S (n × n column-major, overwritten by its factor),
/// `y` the solve's buffer.
fn log_likelihood_in(z: &[f64], l: &mut [f64], y: &mut Vec<f64>) -> f64 {
    let n = z.len();
    // Factorized in place (nalgebra's factor bit for bit, `kalman::cholesky_in_place`); the
    // solve and the diagonal read only the factor's lower triangle.
    if !kalman::cholesky_in_place(l, n) {
        return f64::NEG_INFINITY;
    }
    let y = if (0..n).any(|i| l[i + i * n] == 0.0) {
        f64::INFINITY
    } else {
        y.clear();
        y.extend_from_slice(z);
        kalman::solve_lower_in_place(l, y);
        0.0 + kalman::dot(y, y)
    };
    let log_det: f64 = (0..n).map(|i| 2.0 * l[i + i * n].ln()).sum();
    -0.5 * (y + log_det)
}

/// The m Doppler DDs (one pivot) mapped to the DDs of the satellite set with satellite `left_out`
/// left out: for `left_out` < m a non-pivot satellite's row dropped, for `left_out` = m the pivot
/// itself, the rows re-differenced against the first non-pivot satellite (z_a = dz_{a+1} − dz_0,
/// S_ab = (S_{a+1,b+1} − S_{0,b+1}) − (S_{a+1,0} − S_{0,0})). A likelihood ratio of two modes is
/// invariant under any such linear map, so the smallest ratio over these does not depend on
/// which satellite is the pivot. Formed by selection and differences rather than as T dz and
/// T S Tᵀ with a 0/±1 matrix T: the same values, bit for bit, without the products.
fn leave_one_satellite_out(
    dz: &DVector<f64>,
    s: &DMatrix<f64>,
    left_out: usize,
) -> (DVector<f64>, DMatrix<f64>) {
    let m = dz.len();
    if left_out < m {
        let keep = |a: usize| if a < left_out { a } else { a + 1 };
        (
            DVector::from_fn(m - 1, |a, _| dz[keep(a)]),
            DMatrix::from_fn(m - 1, m - 1, |a, b| s[(keep(a), keep(b))]),
        )
    } else {
        (
            DVector::from_fn(m - 1, |a, _| dz[a + 1] - dz[0]),
            DMatrix::from_fn(m - 1, m - 1, |a, b| {
                (s[(a + 1, b + 1)] - s[(0, b + 1)]) - (s[(a + 1, 0)] - s[(0, 0)])
            }),
        )
    }
}

/// [`leave_one_satellite_out`] into `z` (m − 1) and `sub` ((m − 1)², column-major): the same
/// values.
fn leave_one_satellite_out_into(
    dz: &DVector<f64>,
    s: &DMatrix<f64>,
    left_out: usize,
    z: &mut Vec<f64>,
    sub: &mut Vec<f64>,
) {
    let m = dz.len();
    let d = m - 1;
    z.clear();
    sub.clear();
    // Column by column through S's slice (the same elements and differences).
    let ss = s.as_slice();
    if left_out < m {
        let keep = |a: usize| if a < left_out { a } else { a + 1 };
        z.extend((0..d).map(|a| dz[keep(a)]));
        for b in 0..d {
            let col = &ss[keep(b) * m..(keep(b) + 1) * m];
            sub.extend_from_slice(&col[..left_out]);
            sub.extend_from_slice(&col[left_out + 1..]);
        }
    } else {
        z.extend((0..d).map(|a| dz[a + 1] - dz[0]));
        let first = &ss[..m];
        for b in 0..d {
            let col = &ss[(b + 1) * m..(b + 2) * m];
            let (s0b, s00) = (col[0], first[0]);
            sub.extend(col[1..].iter().zip(&first[1..]).map(|(&sab, &sa0)| (sab - s0b) - (sa0 - s00)));
        }
    }
}

/// The buffers of [`leave_one_out_log_likelihoods_into`].
#[derive(Debug, Clone, Default)]
struct LeaveOneOutBuffers {
    l: Vec<f64>,
    w: Vec<f64>,
    e: Vec<f64>,
    z: Vec<f64>,
    sub: Vec<f64>,
    y: Vec<f64>,
}

/// Smallest share of the whole set's quadratic form that a leave-one-out set's own may keep
/// after the subtraction of [`leave_one_out_log_likelihoods`] (2⁻¹⁰: at most ten bits cancel).
const CANCELLATION_KEPT: f64 = 1.0 / 1024.0;

/// [`log_likelihood`] of each of the m + 1 sets of [`leave_one_satellite_out`], in that
/// order, from one factorization L Lᵀ of S when S is positive definite: dropping row a of
/// z ~ N(0, S) leaves the quadratic form zᵀS⁻¹z − w_a² / (S⁻¹)_aa with w = S⁻¹z and the
/// determinant det S · (S⁻¹)_aa (the Schur complement of the partitioned inverse; Golub &
/// Van Loan, *Matrix Computations*, 4th ed., §3.1 and §4.2), so each set costs O(m) once L,
/// w and diag S⁻¹ = ‖L⁻¹e_a‖² are known, instead of a factorization per set. A set whose
/// subtraction would cancel beyond [`CANCELLATION_KEPT`] of the quadratic form (the set
/// without a grossly outlying row) is factorized afresh, so a set's quadratic form keeps all
/// but at most ten bits of its precision (`leave_one_out_log_likelihoods_match_the_fresh_ones`
/// against [`log_likelihood`]); the pivot's re-differenced set, not a sub-block, likewise
/// from the ones vector spanning the differencing's null space. An S that is not positive
/// definite goes the per-set way of [`leave_one_out_by_factorization`].
#[cfg(test)]
fn leave_one_out_log_likelihoods(dz: &DVector<f64>, s: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::new();
    leave_one_out_log_likelihoods_into(dz, s, &mut LeaveOneOutBuffers::default(), &mut out);
    out
}

/// [`leave_one_out_log_likelihoods`] into `out` (cleared), on reused buffers: the same
/// operations, so the same values bit for bit.
fn leave_one_out_log_likelihoods_into(
    dz: &DVector<f64>,
    s: &DMatrix<f64>,
    buf: &mut LeaveOneOutBuffers,
    out: &mut Vec<f64>,
) {
    out.clear();
    let m = dz.len();
    let LeaveOneOutBuffers { l, w, e, z, sub, y } = buf;
    l.clear();
    l.extend_from_slice(s.as_slice());
    if m < 2 || kalman::cholesky_columns(l, m, 0).is_err() {
        out.extend(leave_one_out_by_factorization(dz, s));
        return;
    }
    w.clear();
    w.extend_from_slice(dz.as_slice());
    kalman::solve_lower_in_place(l, w);
    let quad = kalman::dot(w, w);
    kalman::solve_lower_transposed_in_place(l, w);
    let log_det: f64 = (0..m).map(|i| 2.0 * l[i + i * m].ln()).sum();
    e.clear();
    e.resize(m, 0.0);
    for a in 0..m {
        // L⁻¹e_a is zero above row a, and the forward solve leaves those zeros and the rows
        // below exactly as they are (each adds (−0)·L_ij, an exact zero, L's entries below
        // the diagonal being finite where the factorization succeeded): so it is solved from
        // row a on, with the operations of `kalman::solve_lower_in_place` there.
        let e = &mut e[a..];
        e.fill(0.0);
        e[0] = 1.0;
        for i in a..m {
            let coeff = e[i - a] / l[i + i * m];
            e[i - a] = coeff;
            let neg = -coeff;
            for (y, &x) in e[i + 1 - a..].iter_mut().zip(&l[i * m + i + 1..(i + 1) * m]) {
                *y += neg * x;
            }
        }
        let inv_aa = kalman::dot(e, e);
        let drop = w[a] * w[a] / inv_aa;
        if quad - drop >= quad * CANCELLATION_KEPT && inv_aa.is_finite() && inv_aa > 0.0 {
            out.push(-0.5 * ((quad - drop) + (log_det + inv_aa.ln())));
        } else {
            leave_one_satellite_out_into(dz, s, a, z, sub);
            out.push(log_likelihood_in(z, sub, y));
        }
    }
    // The pivot's set D z (row a: z_{a+1} − z_0) is not a sub-vector, but D's null space is
    // the ones vector u: Dᵀ (D S Dᵀ)⁻¹ D = S⁻¹ − S⁻¹u uᵀS⁻¹ / uᵀS⁻¹u, so its quadratic form is
    // zᵀS⁻¹z − (uᵀw)² / uᵀS⁻¹u, and det D S Dᵀ = det S · uᵀS⁻¹u · det DDᵀ / uᵀu = det S · uᵀS⁻¹u
    // (DDᵀ = I + 11ᵀ: det m = uᵀu; the error-contrast identities of Harville, "Bayesian
    // inference for variance components using only error contrasts", Biometrika 61(2),
    // 1974): the same O(m) from L, w and uᵀS⁻¹u = ‖L⁻¹u‖², with the same cancellation guard,
    // instead of a fresh (m − 1)² factorization per mode. Equal to the fresh value to
    // rounding, not bit for bit.
    e.clear();
    e.resize(m, 1.0);
    kalman::solve_lower_in_place(l, e);
    let inv_uu = kalman::dot(e, e);
    let uw: f64 = w.iter().sum();
    let drop = uw * uw / inv_uu;
    if quad - drop >= quad * CANCELLATION_KEPT && inv_uu.is_finite() && inv_uu > 0.0 {
        out.push(-0.5 * ((quad - drop) + (log_det + inv_uu.ln())));
    } else {
        leave_one_satellite_out_into(dz, s, m, z, sub);
        out.push(log_likelihood_in(z, sub, y));
    }
}

/// [`log_likelihood`] of each of the m + 1 sets of [`leave_one_satellite_out`], in that
/// order. A set that drops row a < m has the matrix S without row and column a, whose
/// factor's first a columns are those of S's own factor without row a (column j of the
/// left-looking factorization reads only columns < j): they are copied from one factorization
/// of S and the rest continued ([`kalman::cholesky_columns`]), with the same operations as a
/// fresh factorization, so every value is [`log_likelihood`]'s bit for bit
/// (`leave_one_out_log_likelihoods_equal_the_fresh_ones_bit_for_bit`). The way for an S that is
/// not positive definite, where some sets may still be.
fn leave_one_out_by_factorization(dz: &DVector<f64>, s: &DMatrix<f64>) -> Vec<f64> {
    let m = dz.len();
    let d = m.saturating_sub(1);
    let mut full = s.as_slice().to_vec();
    let factored = match kalman::cholesky_columns(&mut full, m, 0) {
        Ok(()) => m,
        Err(c) => c,
    };
    let two_ln_diag: Vec<f64> = (0..factored).map(|i| 2.0 * full[i + i * m].ln()).collect();
    let mut sub = vec![0.0; d * d];
    let mut y = vec![0.0; d];
    let mut out = Vec::with_capacity(m + 1);
    for a in 0..m {
        let keep = |i: usize| if i < a { i } else { i + 1 };
        // The sub-factorization refuses the same pivot as the full one if it comes first.
        if factored < a {
            out.push(f64::NEG_INFINITY);
            continue;
        }
        for j in 0..d {
            let src = if j < a { &full } else { s.as_slice() };
            for i in j..d {
                sub[i + j * d] = src[keep(i) + keep(j) * m];
            }
        }
        if kalman::cholesky_columns(&mut sub, d, a).is_err() {
            out.push(f64::NEG_INFINITY);
            continue;
        }
        let quad = if (0..d).any(|i| sub[i + i * d] == 0.0) {
            f64::INFINITY
        } else {
            for (i, v) in y.iter_mut().enumerate() {
                *v = dz[keep(i)];
            }
            kalman::solve_lower_in_place(&sub, &mut y);
            0.0 + kalman::dot(&y, &y)
        };
        let log_det: f64 =
            (0..d).map(|i| if i < a { two_ln_diag[i] } else { 2.0 * sub[i + i * d].ln() }).sum();
        out.push(-0.5 * (quad + log_det));
    }
    let (z, s_pivot) = leave_one_satellite_out(dz, s, m);
    out.push(log_likelihood(&z, s_pivot));
    out
}

/// The Doppler rows of a measurement, H_d kept as each row's nonzero (column, value) pairs and
/// the columns any row touches (the core velocity states: a Doppler DD does not depend on the
/// bias states), so that S_d = H_d P H_dᵀ + R_d reads only those rows and columns of P.
/// Flat buffers, refilled in place ([`DopplerRows::fill`]).
#[derive(Debug, Clone, Default)]
struct DopplerRows {
    /// The rows' nonzero terms of H_d, each row's columns ascending, row after row.
    terms: Vec<(usize, f64)>,
    /// Each row's end in `terms`.
    ends: Vec<usize>,
    /// The columns with a nonzero term in some row, ascending.
    cols: Vec<usize>,
    /// Each term's column's index in `cols`.
    term_pos: Vec<usize>,
    used: Vec<bool>,
    rd: DMatrix<f64>,
    dz: DVector<f64>,
}

impl DopplerRows {
    #[cfg(test)]
    fn new(meas: &LinearMeasurement, rows: &[usize]) -> Self {
        let mut d = Self::default();
        d.fill(meas, rows);
        d
    }

    /// The rows `rows` of `meas`.
    fn fill(&mut self, meas: &LinearMeasurement, rows: &[usize]) {
        let n = meas.h.ncols();
        let k = rows.len();
        self.terms.clear();
        self.ends.clear();
        for &r in rows {
            self.terms.extend((0..n).filter(|&c| meas.h[(r, c)] != 0.0).map(|c| (c, meas.h[(r, c)])));
            self.ends.push(self.terms.len());
        }
        self.used.clear();
        self.used.resize(n, false);
        self.terms.iter().for_each(|&(c, _)| self.used[c] = true);
        self.cols.clear();
        self.cols.extend((0..n).filter(|&c| self.used[c]));
        let cols = &self.cols;
        self.term_pos.clear();
        self.term_pos.extend(self.terms.iter().map(|&(c, _)| cols.binary_search(&c).unwrap_or_default()));
        if self.rd.shape() != (k, k) {
            self.rd = DMatrix::zeros(k, k);
        }
        for (b, &rb) in rows.iter().enumerate() {
            for (a, &ra) in rows.iter().enumerate() {
                self.rd[(a, b)] = meas.r[(ra, rb)];
            }
        }
        if self.dz.len() != k {
            self.dz = DVector::zeros(k);
        }
        for (a, &r) in rows.iter().enumerate() {
            self.dz[a] = meas.dz[r];
        }
    }

    /// Row a's nonzero terms of H_d.
    fn row(&self, a: usize) -> &[(usize, f64)] {
        let start = if a == 0 { 0 } else { self.ends[a - 1] };
        &self.terms[start..self.ends[a]]
    }

    #[cfg(test)]
    fn innovation_covariance(&self, p: &DMatrix<f64>) -> DMatrix<f64> {
        let mut s = DMatrix::zeros(0, 0);
        self.innovation_covariance_into(p, &mut Vec::new(), &mut s);
        s
    }

    /// S = H_d P H_dᵀ + R_d into `s`, with exactly the operations of the dense formulation by
    /// [`kalman::gemm`] (H_d P as (P H_dᵀ)ᵀ, P symmetric, each sum over H_d's nonzero terms in
    /// column order from an exact zero, then R_d added): a term with a zero factor of H_d adds
    /// an exact zero there, and the rows of P H_dᵀ outside `cols` are never read, so the
    /// result is the dense one bit for bit (`doppler_covariance_equals_the_dense_products_bit_for_bit`)
    /// at a fraction of its cost (|cols| of P's n rows). `pht` is the product's buffer.
    fn innovation_covariance_into(&self, p: &DMatrix<f64>, pht: &mut Vec<f64>, s: &mut DMatrix<f64>) {
        let (k, c, n) = (self.ends.len(), self.cols.len(), p.nrows());
        // (P H_dᵀ) restricted to the rows `cols`: c × k, column-major. Through the slices
        // (the same products and sums, without a bounds-checked (row, column) index each).
        pht.clear();
        pht.resize(c * k, 0.0);
        let ps = p.as_slice();
        for (a, out) in pht.chunks_exact_mut(c.max(1)).enumerate().take(k) {
            let terms = self.row(a);
            for (o, &i) in out.iter_mut().zip(&self.cols) {
                let mut v = 0.0;
                for &(col, h) in terms {
                    v += ps[i + col * n] * h;
                }
                *o = v;
            }
        }
        if s.shape() != (k, k) {
            *s = DMatrix::zeros(k, k);
        }
        let (ss, rd) = (s.as_mut_slice(), self.rd.as_slice());
        let mut start = 0;
        for (b, &end) in self.ends.iter().enumerate() {
            let terms = &self.terms[start..end];
            let pos = &self.term_pos[start..end];
            for a in 0..k {
                let pa = &pht[a * c..(a + 1) * c];
                let mut v = 0.0;
                for (&(_, h), &ci) in terms.iter().zip(pos) {
                    v += pa[ci] * h;
                }
                ss[a + b * k] = v + rd[a + b * k];
            }
            start = end;
        }
    }
}

/// The buffers of [`adapt_to_manoeuvre_with`].
#[derive(Debug, Clone, Default)]
struct AdaptBuffers {
    rows: Vec<usize>,
    prior: DMatrix<f64>,
    doppler: DopplerRows,
    pht: Vec<f64>,
    s_q: DMatrix<f64>,
    s_m: DMatrix<f64>,
    s_h: DMatrix<f64>,
    ll_q: Vec<f64>,
    ll: Vec<f64>,
    loo: LeaveOneOutBuffers,
}

/// The two-mode adaptation of the module docs: update `mode`, inflate `p` to the mixed prior
/// and return the factor applied (1: none).
#[cfg(test)]
fn adapt_to_manoeuvre(
    meas: &LinearMeasurement,
    p: &mut DMatrix<f64>,
    opts: &GnssStepOptions,
    inflation: &mut dyn Inflation,
    mode: &mut ManoeuvreMode,
) -> f64 {
    adapt_to_manoeuvre_with(meas, p, opts, inflation, mode, &mut AdaptBuffers::default())
}

/// [`adapt_to_manoeuvre`] on reused buffers (the same operations).
fn adapt_to_manoeuvre_with(
    meas: &LinearMeasurement,
    p: &mut DMatrix<f64>,
    opts: &GnssStepOptions,
    inflation: &mut dyn Inflation,
    mode: &mut ManoeuvreMode,
    buf: &mut AdaptBuffers,
) -> f64 {
    let lambda_m = opts.max_inflation;
    if lambda_m <= 1.0 {
        return 1.0;
    }
    let prior_mu = mode.predicted();
    let AdaptBuffers { rows, prior, doppler, pht, s_q, s_m, s_h, ll_q, ll, loo } = buf;
    rows.clear();
    rows.extend((0..meas.labels.len()).filter(|&i| meas.labels[i].kind == DdKind::RangeRate));
    if rows.len() < MISMATCH_MIN_ROWS || rows.iter().any(|&i| !meas.dz[i].is_finite()) {
        // The Dopplers cannot tell the modes apart (a canyon, a blocked sky): a prior that
        // cannot be checked must cover the hardest motion the model admits, or the coast
        // under the quiet level turns a U-turn into an overconfident prior whose honest
        // rows the residual test then rejects when the sky opens. No likelihood to weigh, so
        // one inflation, straight to the manoeuvring mode's factor (written as the mixture's
        // 1 + μ(λ_m − 1) at μ = 1).
        let lambda = 1.0 + (lambda_m - 1.0);
        if !inflation.inflate(p, lambda) {
            return 1.0;
        }
        mode.probability = 1.0;
        return lambda;
    }
    let lambda_h = HARD_OVER_MANOEUVRE * lambda_m;
    if prior.shape() != p.shape() {
        *prior = DMatrix::zeros(p.nrows(), p.ncols());
    }
    prior.copy_from(&*p);
    if !inflation.inflate(p, lambda_m) {
        p.copy_from(&*prior);
        return 1.0;
    }
    doppler.fill(meas, rows);
    doppler.innovation_covariance_into(prior, pht, s_q);
    doppler.innovation_covariance_into(p, pht, s_m);
    p.copy_from(&*prior);
    // The hard level's prior: inflated by λ_h from the quiet prior (the Inflation adds
    // (λ − 1) Q to what it is given). For an affine inflation its S lies on the line through
    // the other two, S_h = S_q + (λ_h − 1)/(λ_m − 1) (S_m − S_q): an S, an inflation and an
    // n × n copy fewer, the same S but for rounding (a few ulps of S's largest entry:
    // `hard_level_s_from_the_two_others_equals_the_direct_inflation`).
    let has_h = if inflation.is_affine() {
        hard_level_covariance_into(s_q, s_m, lambda_m, lambda_h, s_h);
        true
    } else if inflation.inflate(p, lambda_h) {
        doppler.innovation_covariance_into(p, pht, s_h);
        p.copy_from(&*prior);
        true
    } else {
        p.copy_from(&*prior);
        false
    };
    leave_one_out_log_likelihoods_into(&doppler.dz, s_q, loo, ll_q);
    let mut log_ratio = |s: &DMatrix<f64>| {
        leave_one_out_log_likelihoods_into(&doppler.dz, s, loo, ll);
        ll.iter().zip(ll_q.iter()).map(|(m, q)| m - q).fold(f64::INFINITY, f64::min)
    };
    let r_m = log_ratio(&*s_m);
    let r_h = if has_h { log_ratio(&*s_h) } else { f64::NEG_INFINITY };
    // Posterior weights μ_i = c_i Λ_i / Σ c_j Λ_j (log domain, relative to the quiet mode),
    // with the manoeuvring prior c split between its two levels (1 − ρ_h, ρ_h).
    let (mu_m, mu_h) = {
        let lq = (1.0 - prior_mu).ln();
        let lm = (prior_mu * (1.0 - HARD_SHARE)).ln() + r_m;
        let lh = (prior_mu * HARD_SHARE).ln() + r_h;
        let top = lq.max(lm).max(lh);
        if !top.is_finite() {
            (prior_mu, 0.0)
        } else {
            let (eq, em, eh) = ((lq - top).exp(), (lm - top).exp(), (lh - top).exp());
            let sum = eq + em + eh;
            let (mm, mh) = (em / sum, eh / sum);
            if mm.is_finite() && mh.is_finite() {
                (mm, mh)
            } else {
                (prior_mu, 0.0)
            }
        }
    };
    mode.probability = mu_m + mu_h;
    let lambda = 1.0 + mu_m * (lambda_m - 1.0) + mu_h * (lambda_h - 1.0);
    if !inflation.inflate(p, lambda) {
        p.copy_from(&*prior);
        return 1.0;
    }
    lambda
}

/// The innovation covariance at the hard level λ_h on the line through the quiet one (λ = 1)
/// and the manoeuvring one (λ_m), for an inflation affine in λ ([`Inflation::is_affine`]).
#[cfg(test)]
fn hard_level_covariance(
    s_q: &DMatrix<f64>,
    s_m: &DMatrix<f64>,
    lambda_m: f64,
    lambda_h: f64,
) -> DMatrix<f64> {
    let mut s_h = DMatrix::zeros(0, 0);
    hard_level_covariance_into(s_q, s_m, lambda_m, lambda_h, &mut s_h);
    s_h
}

/// [`hard_level_covariance`] into `s_h`.
fn hard_level_covariance_into(
    s_q: &DMatrix<f64>,
    s_m: &DMatrix<f64>,
    lambda_m: f64,
    lambda_h: f64,
    s_h: &mut DMatrix<f64>,
) {
    let f = (lambda_h - 1.0) / (lambda_m - 1.0);
    if s_h.shape() != s_q.shape() {
        *s_h = DMatrix::zeros(s_q.nrows(), s_q.ncols());
    }
    for ((h, &q), &m) in s_h.iter_mut().zip(s_q.iter()).zip(s_m.iter()) {
        *h = q + f * (m - q);
    }
}

/// Default window of [`StartConsensus`]: ten fixes (10 s at 1 Hz), chosen by measurement on
/// the outlier grid (docs/findings.md, session 11): with five (and a spherical radius) the INS
/// still started up to 250 s late at μ = 6 m, twenty no earlier than ten; a third of the rover
/// multipath's correlation time, so the window's fixes share one satellite geometry.
pub const DEFAULT_CONSENSUS_WINDOW: usize = 10;

/// Start protection (seed §IX-A: a filter started metres off rejects the good data that
/// follow): of the last `window` least-squares fixes, `needed` (the newest included) must
/// agree with the newest one, each carried to it with the mean of its own and the newest
/// velocity (exact for constant acceleration: a car pulling away at 2 m/s² moves 4 m more in
/// 2 s than v·Δt predicts). Agreement: within `radius_m` horizontally and within `radius_m`
/// times the newest fix's VDOP/HDOP ratio vertically (the ratio of its vertical to its
/// per-axis horizontal σ, at least 1; Misra & Enge, *Global Positioning System*, 2nd ed.,
/// §6.1.2: a fix's vertical error is the larger by that ratio, about 2 with a 10° mask).
///
/// Why `needed` of `window` and not `needed` consecutive fixes: under two outliers per
/// epoch the fixes that escape them are rare and isolated, and a run of consecutive good ones
/// rarer still — the filters started 200–300 s late, from whichever fixes happened to agree
/// (docs/findings.md). Counting confirmations in a sliding window is the M-of-N logic of
/// track confirmation (Blackman & Popoli, *Design and Analysis of Modern Tracking Systems*,
/// Artech House 1999), which keeps the protection (`needed` fixes must still agree) without
/// asking for an unbroken run. On clean data the first `needed` fixes agree and nothing
/// changes.
#[derive(Debug, Clone, PartialEq)]
pub struct StartConsensus {
    needed: usize,
    window: usize,
    radius_m: f64,
    step_s: f64,
    history: Vec<(GpsTime, Ecef, Option<Ecef>)>,
    last_interval_s: Option<f64>,
    rate_s: f64,
}

impl StartConsensus {
    /// Require `needed` (≥ 1) agreeing fixes within `radius_m` among the last `window` (at
    /// least `needed`), spread over at most `window · step` seconds (older fixes are
    /// forgotten), where the step is `step_s` or the data's own epoch interval when that is
    /// longer (a 30 s receiver) — once two consecutive intervals agree within 10 %, so that
    /// one gap is not mistaken for a rate.
    pub fn new(needed: usize, window: usize, radius_m: f64, step_s: f64) -> Self {
        let needed = needed.max(1);
        let window = window.max(needed);
        Self { needed, window, radius_m, step_s, history: Vec::new(), last_interval_s: None, rate_s: 0.0 }
    }

    /// Fixes needed.
    pub fn needed(&self) -> usize {
        self.needed
    }

    /// Add `fix` and return how many of the kept fixes (itself included) agree with it.
    pub fn push(&mut self, fix: &PointFix) -> usize {
        let t = fix.t;
        if let Some(dt) = self.history.last().map(|(tf, _, _)| t.seconds_since(*tf)) {
            if self.last_interval_s.is_some_and(|prev| (dt - prev).abs() <= 0.1 * dt) {
                self.rate_s = dt;
            }
            self.last_interval_s = Some(dt);
        }
        let max_span_s = self.window as f64 * self.step_s.max(self.rate_s);
        self.history.retain(|(tf, _, _)| t.seconds_since(*tf) <= max_span_s && *tf < t);
        self.history.push((t, fix.pos_m, fix.vel_m_s));
        while self.history.len() > self.window {
            self.history.remove(0);
        }
        let c_ne = fix.pos_m.to_geodetic().rot_ned_from_ecef();
        let c = c_ne * fix.cov_pos_m2 * c_ne.transpose();
        let per_axis_h = 0.5 * (c[(0, 0)] + c[(1, 1)]);
        let ratio =
            if per_axis_h > 0.0 && c[(2, 2)].is_finite() { (c[(2, 2)] / per_axis_h).sqrt() } else { 1.0 };
        let radius_v_m = self.radius_m * ratio.max(1.0);
        self.history
            .iter()
            .filter(|(tf, p, v)| {
                let dt = t.seconds_since(*tf);
                let v_mean = match (v, fix.vel_m_s) {
                    (Some(a), Some(b)) => 0.5 * (a.0 + b.0),
                    (Some(a), None) => a.0,
                    (None, Some(b)) => b.0,
                    (None, None) => Vector3::zeros(),
                };
                let d = c_ne * (p.0 + v_mean * dt - fix.pos_m.0);
                d.xy().norm() <= self.radius_m && d.z.abs() <= radius_v_m
            })
            .count()
    }

    /// Whether `fix` (added) completes the consensus.
    pub fn agrees(&mut self, fix: &PointFix) -> bool {
        self.push(fix) >= self.needed
    }

    /// Forget the fixes.
    pub fn clear(&mut self) {
        self.history.clear();
        self.last_interval_s = None;
        self.rate_s = 0.0;
    }
}

/// Re-initialization after `max_epochs` consecutive epochs in which the residual test
/// rejected more than half of the pseudorange rows (a filter metres off rejects the good data
/// and never recovers by itself); 0 disables it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RejectionGuard {
    max_epochs: usize,
    run: usize,
}

impl RejectionGuard {
    /// A guard tripping after `max_epochs` such epochs (0: never).
    pub fn new(max_epochs: usize) -> Self {
        Self { max_epochs, run: 0 }
    }

    /// Count this epoch; the divergence to restart for once the run is long enough.
    pub fn observe(&mut self, c: &MeasurementCounts) -> Option<Divergence> {
        if c.pr_available > 0 && 2 * c.pr_rejected > c.pr_available {
            self.run += 1;
        } else {
            self.run = 0;
        }
        (self.max_epochs > 0 && self.run >= self.max_epochs)
            .then_some(Divergence::PersistentRejection { epochs: self.run })
    }

    /// Start counting afresh.
    pub fn reset(&mut self) {
        self.run = 0;
    }
}

/// Options of the [`LockMonitor`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LockMonitorOptions {
    /// Span of least-squares fixes the robust offset is taken over, s.
    pub window_s: f64,
    /// Fewest fixes in the window for a test.
    pub min_fixes: usize,
    /// False-alarm probability of one test (χ²₃ on the median offset).
    pub false_alarm: f64,
    /// Smallest offset (horizontal or vertical) that counts as a lock, m: the start
    /// consensus radius, i.e. a state the start would not have accepted.
    pub min_offset_m: f64,
    /// Consecutive failing tests before the lock is released.
    pub sustain_epochs: usize,
    /// The filter must also have rejected more than this fraction of its pseudorange rows
    /// over the window: a locked state cannot explain the good rows and rejects them, a
    /// state near the truth rejects the outliers only.
    pub min_rejected_fraction: f64,
}

impl Default for LockMonitorOptions {
    /// 120 s of fixes (four multipath correlation times, so that the effective sample size
    /// is not one), at least 60 of them, α = 10⁻⁴ per test, 3 m, 10 consecutive tests, 40 %
    /// of the code rows rejected (under the seed's 9 % outlier rate a pivot outlier spoils
    /// every double difference, so a correct state rejects about 17 %; the locks of the
    /// outlier Monte Carlo rejected 50–56 % over the window, its false alarms without this
    /// condition 19–33 %: docs/findings.md).
    fn default() -> Self {
        Self {
            window_s: 120.0,
            min_fixes: 60,
            false_alarm: 1e-4,
            min_offset_m: 3.0,
            sustain_epochs: 10,
            min_rejected_fraction: 0.4,
        }
    }
}

impl LockMonitorOptions {
    /// Check the values; the error names the field.
    pub fn validate(&self) -> Result<(), FilterError> {
        let checks = [
            ("lock_monitor.window_s", self.window_s, self.window_s > 0.0 && self.window_s.is_finite()),
            ("lock_monitor.false_alarm", self.false_alarm, self.false_alarm > 0.0 && self.false_alarm < 1.0),
            (
                "lock_monitor.min_offset_m",
                self.min_offset_m,
                self.min_offset_m >= 0.0 && self.min_offset_m.is_finite(),
            ),
            ("lock_monitor.min_fixes", self.min_fixes as f64, self.min_fixes >= 3),
            (
                "lock_monitor.min_rejected_fraction",
                self.min_rejected_fraction,
                (0.0..1.0).contains(&self.min_rejected_fraction),
            ),
        ];
        match checks.into_iter().find(|c| !c.2) {
            Some((field, value, _)) => Err(FilterError::Config { field, value, reason: "out of range" }),
            None => Ok(()),
        }
    }
}

/// What the [`LockMonitor`] found: the robust offset of the filter's antenna from the recent
/// least-squares fixes and that offset's covariance, both ECEF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LockRelease {
    /// Median of (fix − filter) over the window, ECEF, m: add it to the position.
    pub offset_m: Vector3<f64>,
    /// Covariance of that median (the fixes' scatter and correlation), ECEF, m².
    pub cov_m2: nalgebra::Matrix3<f64>,
    /// The test statistic (χ²₃ under no lock).
    pub statistic: f64,
}

impl LockRelease {
    /// Apply the release to a filter's covariance: the position block (rows and columns
    /// `pos..pos + 3`) becomes the median's covariance, uncorrelated with every other state,
    /// and the per-satellite bias states go back to their priors (the old estimates absorbed
    /// the offset). The caller moves its position by [`Self::offset_m`] and resets its guard.
    pub fn reset_covariance(&self, p: &mut DMatrix<f64>, pos: usize, biases: &mut BiasStates) -> Divergence {
        p.rows_mut(pos, 3).fill(0.0);
        p.columns_mut(pos, 3).fill(0.0);
        for a in 0..3 {
            for b in 0..3 {
                p[(pos + a, pos + b)] = 0.5 * (self.cov_m2[(a, b)] + self.cov_m2[(b, a)]);
            }
        }
        biases.reset_to_prior(p);
        Divergence::PositionLock { offset_m: self.offset_m.norm(), statistic: self.statistic }
    }
}

/// Position-lock monitor (seed §IX-A's failure mode: a filter started metres off under
/// persistent outliers has a tight position covariance, explains the good rows through its
/// per-satellite bias states or rejects them, and keeps the offset for 10³ s). Independent
/// of the filter's own innovations, it compares the filter's antenna position with the
/// single-epoch least-squares fixes ([`crate::navigation::lsq`], with their fault exclusion)
/// over a window: d_k = fix_k − filter_k in local NED, its component-wise median m and
/// robust scale σ = 1.4826 MAD. Fix errors are correlated in time (multipath, τ ≈ 30 s), so
/// the median's variance is that of a dependent Gaussian sequence — the Bahadur
/// representation of the median with the arcsine law for the sign correlation (Van Vleck &
/// Middleton, Proc. IEEE 54(1), 1966): var(m) = (π σ² / 2N) Σ_{|k|<N} (2/π) arcsin ρ^{|k|},
/// with ρ the window's own lag-one autocorrelation (of the residuals clipped at 3σ, so that
/// spoiled fixes do not set it; ρ and σ² corrected for their small-sample bias, see
/// `median_variance`) — plus the filter's own position covariance. Under no lock
/// T = Σ_j m_j² / var_j is about χ²₃. A test fails when T exceeds its 1 − α quantile, the
/// offset is larger than `min_offset_m` horizontally or vertically, and the filter rejected
/// more than `min_rejected_fraction` of its code rows over the window (the lock's own
/// symptom). `sustain_epochs` consecutive failures release the lock: the caller moves its
/// position by the median and resets its position covariance to the median's and its bias
/// states to their priors.
///
/// The stated α is optimistic on strongly correlated fixes: 120 samples of a τ = 30 s
/// process hold about two independent values, and even with the bias corrections the
/// offset test alone fired once in 20 runs of 3000 epochs at σ = 1.5 m per axis (the unit
/// tests); the floor and the rejection condition are what keep it quiet on clean data.
/// Limitations: it sees offsets of metres only (the fixes' scatter under outliers is 2–6
/// m); a lock below the floor, or one the fixes share (a common error of every
/// satellite), is not seen.
#[derive(Debug, Clone, PartialEq)]
pub struct LockMonitor {
    opts: LockMonitorOptions,
    threshold: f64,
    /// The window's (time, NED offset, rejected, available code rows), oldest first (every
    /// fix is younger than the ones kept before it).
    history: std::collections::VecDeque<(GpsTime, Vector3<f64>, usize, usize)>,
    /// Each NED component of the window's offsets in ascending order (`f64::total_cmp`):
    /// the medians without a sort per epoch.
    sorted: [Vec<f64>; 3],
    /// Rejected and available code rows summed over the window.
    rows: (usize, usize),
    run: usize,
}

impl LockMonitor {
    /// A monitor with validated options.
    pub fn new(opts: LockMonitorOptions) -> Result<Self, FilterError> {
        opts.validate()?;
        let threshold =
            crate::analysis::consistency::chi2_quantile(1.0 - opts.false_alarm, 3.0).map_err(|_| {
                FilterError::Config {
                    field: "lock_monitor.false_alarm",
                    value: opts.false_alarm,
                    reason: "out of range",
                }
            })?;
        Ok(Self {
            opts,
            threshold,
            history: std::collections::VecDeque::new(),
            sorted: Default::default(),
            rows: (0, 0),
            run: 0,
        })
    }

    /// Take a window entry out of the sorted components and the row sums.
    fn forget(&mut self, (_, d, rejected, available): (GpsTime, Vector3<f64>, usize, usize)) {
        for (sorted, x) in self.sorted.iter_mut().zip(d.iter()) {
            if let Ok(i) = sorted.binary_search_by(|y| y.total_cmp(x)) {
                sorted.remove(i);
            }
        }
        self.rows.0 -= rejected;
        self.rows.1 -= available;
    }

    /// Add this epoch's fix and the filter's antenna position with its covariance (ECEF);
    /// the release once the lock has been seen for `sustain_epochs` tests.
    pub fn observe(
        &mut self,
        fix: &PointFix,
        filter_pos_m: &Ecef,
        filter_cov_m2: &nalgebra::Matrix3<f64>,
        counts: &MeasurementCounts,
    ) -> Option<LockRelease> {
        let t = fix.t;
        let c_ne = filter_pos_m.to_geodetic().rot_ned_from_ecef();
        let d = c_ne * (fix.pos_m.0 - filter_pos_m.0);
        if !d.iter().all(|v| v.is_finite()) {
            return None;
        }
        // The window keeps the fixes older than this one and at most `window_s` old: with
        // the entries in time order, a suffix and a prefix.
        while self.history.back().is_some_and(|(tf, ..)| *tf >= t) {
            let old = self.history.pop_back()?;
            self.forget(old);
        }
        while self.history.front().is_some_and(|(tf, ..)| t.seconds_since(*tf) > self.opts.window_s) {
            let old = self.history.pop_front()?;
            self.forget(old);
        }
        self.history.push_back((t, d, counts.pr_rejected, counts.pr_available));
        for (sorted, x) in self.sorted.iter_mut().zip(d.iter()) {
            let i = sorted.partition_point(|y| y.total_cmp(x).is_lt());
            sorted.insert(i, *x);
        }
        self.rows.0 += counts.pr_rejected;
        self.rows.1 += counts.pr_available;
        let n = self.history.len();
        if n < self.opts.min_fixes {
            self.run = 0;
            return None;
        }
        let median = Vector3::from_fn(|j, _| median_of_sorted(&self.sorted[j]));
        let big = median.xy().norm() > self.opts.min_offset_m || median.z.abs() > self.opts.min_offset_m;
        let rejected_fraction = self.rows.0 as f64 / self.rows.1.max(1) as f64;
        let rejecting = rejected_fraction > self.opts.min_rejected_fraction;
        // A test fails only with a large offset and a rejecting filter; the statistic (the
        // median's variance: a scale and an autocorrelation sum over the window) is needed
        // only then.
        let p_ned = c_ne * filter_cov_m2 * c_ne.transpose();
        let mut var = Vector3::zeros();
        let mut statistic = 0.0;
        if big && rejecting {
            for j in 0..3 {
                let xs: Vec<f64> = self.history.iter().map(|(_, d, ..)| d[j]).collect();
                let m = median[j];
                let sigma = 1.4826 * median_abs_deviation_of_sorted(&self.sorted[j], m);
                var[j] = median_variance(&xs, m, sigma) + p_ned[(j, j)].max(0.0);
            }
            statistic = (0..3).map(|j| median[j] * median[j] / var[j].max(1e-12)).sum();
        }
        if big && rejecting && statistic > self.threshold {
            self.run += 1;
        } else {
            self.run = 0;
        }
        if self.run < self.opts.sustain_epochs {
            return None;
        }
        let c_en = c_ne.transpose();
        let var_m: Vector3<f64> = var - Vector3::from_fn(|j, _| p_ned[(j, j)].max(0.0));
        let cov_ned = nalgebra::Matrix3::from_diagonal(&var_m.map(|v| v.max(1e-4)));
        self.clear();
        Some(LockRelease { offset_m: c_en * median, cov_m2: c_en * cov_ned * c_ne, statistic })
    }

    /// Forget the fixes (at every (re)start: the offsets refer to the old state).
    pub fn clear(&mut self) {
        self.history.clear();
        self.sorted.iter_mut().for_each(Vec::clear);
        self.rows = (0, 0);
        self.run = 0;
    }
}

/// Median of a non-empty slice (NaN-free).
#[cfg(test)]
fn median_of(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    median_of_sorted(&v)
}

/// Median of a non-empty ascending slice.
fn median_of_sorted(v: &[f64]) -> f64 {
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median of |x − m| over a non-empty ascending, NaN-free slice: the deviations below m and
/// those from m up are each ordered, so they are merged outward from m up to the middle rank
/// instead of sorted (the same values as sorting them, so the same median bit for bit).
fn median_abs_deviation_of_sorted(v: &[f64], m: f64) -> f64 {
    let n = v.len();
    let mut below = v.partition_point(|&x| x < m);
    let mut above = below;
    let (mut prev, mut cur) = (0.0, 0.0);
    for _ in 0..=n / 2 {
        let left = (below > 0).then(|| (v[below - 1] - m).abs());
        let right = (above < n).then(|| (v[above] - m).abs());
        prev = cur;
        match (left, right) {
            (Some(l), Some(r)) if l <= r => {
                cur = l;
                below -= 1;
            }
            (Some(l), None) => {
                cur = l;
                below -= 1;
            }
            (_, Some(r)) => {
                cur = r;
                above += 1;
            }
            (None, None) => break,
        }
    }
    if n % 2 == 1 {
        cur
    } else {
        0.5 * (prev + cur)
    }
}

/// Variance of the median `m` of the time series `xs` (scale `sigma`) under first-order
/// autocorrelation ([`LockMonitor`]'s formula).
fn median_variance(xs: &[f64], m: f64, sigma: f64) -> f64 {
    let n = xs.len();
    let clip = 3.0 * sigma.max(1e-9);
    let r: Vec<f64> = xs.iter().map(|x| (x - m).clamp(-clip, clip)).collect();
    let c0: f64 = r.iter().map(|v| v * v).sum();
    let c1: f64 = r.windows(2).map(|w| w[0] * w[1]).sum();
    // The lag-one estimate is biased low by (1 + 4ρ)/N (Kendall, Biometrika 41, 1954), a
    // third of ρ's distance to 1 for a τ = 30 s process in 120 samples: corrected.
    let rho_hat = if c0 > 0.0 { c1 / c0 } else { 0.0 };
    let rho = (rho_hat + (1.0 + 4.0 * rho_hat) / n as f64).clamp(0.0, 0.999);
    // The window's own scale is biased low too: E[s²] ≈ σ² (1 − f/N) with f = (1 + ρ)/(1 − ρ)
    // the mean's variance factor (Bayley & Hammersley, JRSS Suppl. 8, 1946); corrected, with
    // f at most N/2 so that a window of one correlation time still counts twice its scale.
    let f = ((1.0 + rho) / (1.0 - rho)).min(0.5 * n as f64);
    let scale2 = sigma * sigma * n as f64 / (n as f64 - f);
    let mut sum = 1.0;
    let mut rk = rho;
    for _ in 1..n {
        if rk < 1e-6 {
            break;
        }
        sum += 2.0 * (2.0 / std::f64::consts::PI) * rk.asin();
        rk *= rho;
    }
    std::f64::consts::PI * scale2 / (2.0 * n as f64) * sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::double_difference::{CompensatedMeasurement, DdRow};

    fn sat(prn: u8) -> SatId {
        SatId::gps(prn).unwrap()
    }

    fn mp() -> MultipathModel {
        MultipathModel::default()
    }

    /// Removing a satellite deletes its own states only: every other satellite's estimates,
    /// variances and correlations (with each other and with the core states) are kept at their
    /// shifted indices; one added later is appended at 0 with its prior variance(s),
    /// uncorrelated. Both strides (correction-error model off and on).
    #[test]
    fn bias_states_follow_their_satellite_on_removal_and_addition() {
        let core = 4;
        for model in [CorrectionErrorModel::none(), CorrectionErrorModel::base_monitor()] {
            let mut b = BiasStates::new(core, mp(), model);
            let s = b.stride();
            let t0 = GpsTime::from_week_tow(2000, 0.0);
            let mut p = DMatrix::<f64>::identity(core, core);
            for (i, prn) in [3u8, 7, 11, 19].iter().enumerate() {
                b.add(sat(*prn), 0.3 + 0.1 * i as f64, Some(10.0), t0, &mut p);
            }
            let n = core + 4 * s;
            assert_eq!(p.shape(), (n, n));
            // Give every state a distinct value and correlation.
            let dx = DVector::from_fn(n, |i, _| 1.0 + i as f64);
            b.apply(&dx);
            let p0 =
                DMatrix::from_fn(n, n, |i, j| if i == j { 10.0 + i as f64 } else { 0.01 * (i + j) as f64 });
            p.copy_from(&p0);
            let est0 = b.estimates().to_vec();
            // G07 unseen for 10 s: dropped by the refresh; the others are seen.
            let t1 = t0.add_seconds(10.0);
            let seen = |prn: u8| CompensatedMeasurement {
                sat: sat(prn),
                pseudorange_m: 2e7,
                range_rate_m_s: None,
                sat_pos_m: Ecef::new(2e7, 0.0, 0.0),
                sat_vel_m_s: Ecef::zeros(),
                el_rad: 0.7,
                cn0_dbhz: None,
                sigma_pr_m: 1.0,
                sigma_rr_m_s: 0.1,
                correction_age_s: Some(3.0),
            };
            let epoch = GnssEpoch { t: t1, meas: vec![seen(3), seen(11), seen(19)] };
            b.refresh(&epoch, 5.0, &mut p);
            assert_eq!(b.sats().collect::<Vec<_>>(), vec![sat(3), sat(11), sat(19)]);
            assert_eq!(b.tracked()[1].el_rad, 0.7);
            assert_eq!(b.tracked()[1].correction_age_s, Some(3.0));
            let old: Vec<usize> = (0..core)
                .chain([0usize, 2, 3].iter().flat_map(|&i| (0..s).map(move |d| core + s * i + d)))
                .collect();
            assert_eq!(p.nrows(), old.len());
            for (a, &oa) in old.iter().enumerate() {
                if a >= core {
                    assert_eq!(b.estimates()[a - core], est0[oa - core]);
                }
                for (c, &oc) in old.iter().enumerate() {
                    assert_eq!(p[(a, c)], p0[(oa, oc)], "P[{a},{c}] (was [{oa},{oc}])");
                }
            }
            // Back again: appended at the end, at 0, prior variance, uncorrelated.
            b.add(sat(7), 0.6, Some(60.0), t1, &mut p);
            let k = b.index(sat(7)).unwrap();
            assert_eq!(k, core + 3 * s);
            assert_eq!(p[(k, k)], mp().variance_m2(0.6));
            if s == 2 {
                assert_eq!(p[(k + 1, k + 1)], model.variance_m2(Some(60.0), 0.6));
            }
            for d in 0..s {
                assert_eq!(b.estimates()[k - core + d], 0.0);
                for j in 0..k {
                    assert_eq!(p[(k + d, j)], 0.0);
                    assert_eq!(p[(j, k + d)], 0.0);
                }
            }
        }
    }

    fn fix(t_s: f64, x_m: f64, v_m_s: f64) -> PointFix {
        PointFix {
            t: GpsTime::from_week_tow(2000, t_s),
            pos_m: Ecef::new(x_m, 0.0, 0.0),
            clock_m: 0.0,
            cov_pos_m2: nalgebra::Matrix3::identity(),
            vel_m_s: Some(Ecef::new(v_m_s, 0.0, 0.0)),
            cov_vel_m2_s2: None,
            sats_used: 8,
            rms_residual_m: 0.5,
            excluded: Vec::new(),
        }
    }

    /// The consensus carries each fix with the mean velocity (exact under constant
    /// acceleration), forgets fixes older than its span, and a spoiled fix breaks it.
    #[test]
    fn start_consensus_agrees_on_consistent_fixes_only() {
        let mut c = StartConsensus::new(3, 3, 3.0, 10.0);
        // 2 m/s² from rest: x = t², v = 2t. v·Δt alone would be 4 m off over 2 s.
        assert!(!c.agrees(&fix(0.0, 0.0, 0.0)));
        assert!(!c.agrees(&fix(1.0, 1.0, 2.0)));
        assert!(c.agrees(&fix(2.0, 4.0, 4.0)));
        c.clear();
        assert!(!c.agrees(&fix(10.0, 0.0, 0.0)));
        assert!(!c.agrees(&fix(11.0, 0.0, 0.0)));
        assert_eq!(c.push(&fix(12.0, 8.0, 0.0)), 1, "an 8 m jump agrees with nothing but itself");
        // Older than 3 × 10 s: forgotten.
        let mut c = StartConsensus::new(2, 2, 3.0, 10.0);
        assert!(!c.agrees(&fix(0.0, 0.0, 0.0)));
        assert!(!c.agrees(&fix(100.0, 0.0, 0.0)));
        assert!(c.agrees(&fix(101.0, 0.0, 0.0)));
        // A 30 s receiver: once its rate is seen twice, its fixes stay within the span.
        let mut c = StartConsensus::new(3, 3, 3.0, 10.0);
        let n: Vec<usize> = [0.0, 30.0, 60.0, 90.0].iter().map(|&t| c.push(&fix(t, 0.0, 0.0))).collect();
        assert_eq!(n, [1, 2, 3, 3]);
    }

    /// A fix at rest `ned_m` from a site at 34° N, 117° W, with position variances `var_ned_m2`
    /// (north, east, down).
    fn fix_ned(t_s: f64, ned_m: Vector3<f64>, var_ned_m2: Vector3<f64>) -> PointFix {
        let site = crate::types::frames::Geodetic { lat_rad: 0.593, lon_rad: -2.048, h_m: 250.0 };
        let c_en = site.rot_ned_from_ecef().transpose();
        let mut f = fix(t_s, 0.0, 0.0);
        f.pos_m = Ecef(site.to_ecef().0 + c_en * ned_m);
        f.vel_m_s = Some(Ecef::zeros());
        f.cov_pos_m2 = c_en * nalgebra::Matrix3::from_diagonal(&var_ned_m2) * c_en.transpose();
        f
    }

    /// Under outliers at every epoch the good fixes come isolated: three of five agree, never
    /// three in a row. Consecutive counting (window = needed) never starts; three of the last
    /// five does, at the fifth fix, and a spoiled newest fix agrees only with itself.
    #[test]
    fn start_consensus_counts_agreeing_fixes_in_its_window() {
        let one = Vector3::new(1.0, 1.0, 1.0);
        let at = |n: f64, e: f64| Vector3::new(n, e, 0.0);
        let seq = [at(0.0, 0.0), at(8.0, 0.0), at(0.5, 0.0), at(0.0, -7.0), at(0.0, 0.5)];
        let mut consecutive = StartConsensus::new(3, 3, 3.0, 10.0);
        let mut windowed = StartConsensus::new(3, 5, 3.0, 10.0);
        let mut got = Vec::new();
        for (k, ned) in seq.iter().enumerate() {
            let f = fix_ned(k as f64, *ned, one);
            assert!(!consecutive.agrees(&f), "fix {k}: no three consecutive fixes agree");
            got.push(windowed.push(&f));
        }
        assert_eq!(got, [1, 1, 2, 1, 3]);
        assert_eq!(windowed.push(&fix_ned(5.0, at(-9.0, 0.0), one)), 1);
        // Fixes older than the window's span are forgotten however many agree.
        let mut w = StartConsensus::new(3, 5, 3.0, 10.0);
        assert_eq!(w.push(&fix_ned(0.0, at(0.0, 0.0), one)), 1);
        assert_eq!(w.push(&fix_ned(1.0, at(0.0, 0.0), one)), 2);
        assert_eq!(w.push(&fix_ned(60.0, at(0.0, 0.0), one)), 1);
    }

    /// The vertical agreement radius is the horizontal one times the newest fix's VDOP/HDOP
    /// ratio (never less than the horizontal radius): 5 m of height disagree for a fix with
    /// equal σ per axis and agree for one whose vertical σ is twice its horizontal; the
    /// horizontal radius does not grow with it.
    #[test]
    fn start_consensus_vertical_radius_follows_the_fix_geometry() {
        let pair = |second: Vector3<f64>, var: Vector3<f64>| {
            let mut c = StartConsensus::new(2, 2, 3.0, 10.0);
            c.push(&fix_ned(0.0, Vector3::zeros(), var));
            c.push(&fix_ned(1.0, second, var))
        };
        let (even, tall) = (Vector3::new(1.0, 1.0, 1.0), Vector3::new(1.0, 1.0, 4.0));
        assert_eq!(pair(Vector3::new(0.0, 0.0, 5.0), even), 1);
        assert_eq!(pair(Vector3::new(0.0, 0.0, 5.0), tall), 2);
        assert_eq!(pair(Vector3::new(0.0, 0.0, 6.5), tall), 1);
        assert_eq!(pair(Vector3::new(3.5, 0.0, 0.0), tall), 1);
        assert_eq!(pair(Vector3::new(2.0, 2.0, 0.0), even), 2);
        // A fix whose vertical σ is the smaller keeps the horizontal radius vertically.
        assert_eq!(pair(Vector3::new(0.0, 0.0, 3.5), Vector3::new(4.0, 4.0, 1.0)), 1);
    }

    #[test]
    fn rejection_guard_trips_after_a_run_and_resets() {
        let bad = MeasurementCounts { pr_available: 6, pr_rejected: 4, ..Default::default() };
        let good = MeasurementCounts { pr_available: 6, pr_rejected: 3, ..Default::default() };
        let mut g = RejectionGuard::new(3);
        assert!(g.observe(&bad).is_none());
        assert!(g.observe(&bad).is_none());
        assert!(g.observe(&good).is_none(), "half is not most");
        assert!(g.observe(&bad).is_none());
        assert!(g.observe(&bad).is_none());
        assert_eq!(g.observe(&bad), Some(Divergence::PersistentRejection { epochs: 3 }));
        assert!(RejectionGuard::new(0).observe(&bad).is_none(), "0 disables");
    }

    /// A lock-monitor scenario: the filter sits at `offset_ned_m` from the truth (ECEF
    /// positions at 40° N, 88° W), the fixes scatter about the truth as an AR(1) sequence
    /// with σ `sigma_m` per axis and lag-one correlation `rho`, and the filter rejects
    /// `rejected` of 8 code rows per epoch. Returns the epoch of the first release and it.
    fn run_lock_monitor(
        offset_ned_m: Vector3<f64>,
        sigma_m: f64,
        rho: f64,
        rejected: usize,
        epochs: usize,
        seed: u64,
    ) -> Option<(usize, LockRelease)> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let site = crate::types::frames::Geodetic { lat_rad: 0.7, lon_rad: -1.53, h_m: 250.0 };
        let truth = site.to_ecef();
        let c_en = site.rot_ned_from_ecef().transpose();
        let filter = Ecef(truth.0 + c_en * offset_ned_m);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let w = Normal::new(0.0, sigma_m * (1.0 - rho * rho).sqrt()).unwrap();
        let mut e = Vector3::from_fn(|_, _| Normal::new(0.0, sigma_m).unwrap().sample(&mut rng));
        let mut mon = LockMonitor::new(LockMonitorOptions::default()).unwrap();
        let counts = MeasurementCounts { pr_available: 8, pr_rejected: rejected, ..Default::default() };
        let p = nalgebra::Matrix3::identity() * 0.35f64.powi(2);
        for k in 0..epochs {
            e = e * rho + Vector3::from_fn(|_, _| w.sample(&mut rng));
            let mut f = fix(k as f64, 0.0, 0.0);
            f.pos_m = Ecef(truth.0 + c_en * e);
            if let Some(rel) = mon.observe(&f, &filter, &p, &counts) {
                return Some((k, rel));
            }
        }
        None
    }

    /// An 8 m lock under fixes scattered by 3 m (white: outliers at every epoch) is released
    /// once the window holds its minimum of fixes and the test has failed for the sustained
    /// span, by the fixes' median offset (within 1 m) with a covariance that covers it.
    #[test]
    fn lock_monitor_releases_a_lock_by_the_median_offset() {
        let offset = Vector3::new(-6.0, 4.0, 3.0);
        let (k, rel) = run_lock_monitor(offset, 3.0, 0.0, 4, 400, 1).expect("a release");
        let opts = LockMonitorOptions::default();
        assert_eq!(k + 1, opts.min_fixes + opts.sustain_epochs - 1, "released at epoch {k}");
        let site = crate::types::frames::Geodetic { lat_rad: 0.7, lon_rad: -1.53, h_m: 250.0 };
        let back = site.rot_ned_from_ecef() * rel.offset_m;
        assert!((back + offset).norm() < 1.0, "offset {back:?} against {:?}", -offset);
        let sigma = (rel.cov_m2.trace() / 3.0).sqrt();
        assert!(sigma > 0.2 && sigma < 1.0, "σ of the median {sigma}");
    }

    /// No release without a lock: fixes correlated like multipath (τ = 30 s at 1 Hz, σ 1 m
    /// per axis) about a filter on the truth, in 20 runs of 3000 epochs, neither with the
    /// rejections of a clean filter (0 of 8) nor with the filter rejecting half its rows (the
    /// offset test alone; at σ 1.5 m one run of the 20 fires on it, so on correlated fixes
    /// that poor the rejection condition is what holds); nor for a real 5 m offset while
    /// the filter rejects only the outliers' share (1 of 8); nor for an offset under the
    /// floor however significant.
    #[test]
    fn lock_monitor_holds_still_without_a_lock() {
        let rho = (-1.0f64 / 30.0).exp();
        for rejected in [0, 4] {
            let fired: Vec<_> = (0..20)
                .filter_map(|seed| {
                    run_lock_monitor(Vector3::zeros(), 1.0, rho, rejected, 3000, seed).map(|r| (seed, r))
                })
                .collect();
            assert!(fired.is_empty(), "{rejected} of 8 rejected: {fired:?}");
        }
        assert!(run_lock_monitor(Vector3::zeros(), 1.5, rho, 0, 3000, 18).is_none());
        assert!(run_lock_monitor(Vector3::new(4.0, 3.0, 0.0), 3.0, 0.0, 1, 1000, 7).is_none());
        assert!(run_lock_monitor(Vector3::new(2.0, 0.0, 2.5), 0.3, 0.0, 4, 1000, 7).is_none());
    }

    /// The monitor's sorted windows give the medians and the MAD of sorting the window
    /// afresh, bit for bit: odd and even sizes, repeated values, values equal to the median,
    /// signed zeros, and windows that slide (entries inserted and removed in time order).
    #[test]
    fn sorted_window_median_and_mad_equal_the_sorts_bit_for_bit() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut window: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
        let mut sorted: Vec<f64> = Vec::new();
        for k in 0..600 {
            // Coarse values repeat; a few are signed zeros.
            let x = match k % 7 {
                0 => (next() * 4.0).round() * 0.25,
                1 => -0.0,
                2 => 0.0,
                _ => next() * 3.0,
            };
            window.push_back(x);
            sorted.insert(sorted.partition_point(|y| y.total_cmp(&x).is_lt()), x);
            if window.len() > 1 + k % 121 {
                let old = window.pop_front().unwrap();
                let i = sorted.binary_search_by(|y| y.total_cmp(&old)).unwrap();
                sorted.remove(i);
            }
            let xs: Vec<f64> = window.iter().copied().collect();
            let m = median_of(&xs);
            assert_eq!(median_of_sorted(&sorted).to_bits(), m.to_bits(), "median, k = {k}");
            let dev: Vec<f64> = xs.iter().map(|x| (x - m).abs()).collect();
            assert_eq!(
                median_abs_deviation_of_sorted(&sorted, m).to_bits(),
                median_of(&dev).to_bits(),
                "MAD, k = {k}, n = {}",
                xs.len()
            );
        }
    }

    /// The median's variance: π σ² / 2N for independent samples (the Gaussian efficiency of
    /// the median), larger under correlation, as the arcsine sum says.
    #[test]
    fn median_variance_is_the_gaussian_one_and_grows_with_correlation() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let n = Normal::new(0.0, 1.0).unwrap();
        let white: Vec<f64> = (0..2000).map(|_| n.sample(&mut rng)).collect();
        let v = median_variance(&white, 0.0, 1.0);
        let expect = std::f64::consts::PI / (2.0 * 2000.0);
        assert!((v / expect - 1.0).abs() < 0.15, "white: {v} against {expect}");
        let mut x = 0.0;
        let rho: f64 = 0.9;
        let ar: Vec<f64> = (0..2000)
            .map(|_| {
                x = rho * x + (1.0 - rho * rho).sqrt() * n.sample(&mut rng);
                x
            })
            .collect();
        let v_ar = median_variance(&ar, 0.0, 1.0);
        // The arcsine sum of ρ = 0.9 is about 13 (the mean's (1 + ρ)/(1 − ρ) is 19).
        assert!(v_ar / expect > 9.0 && v_ar / expect < 17.0, "AR(1): {} × the white", v_ar / expect);
    }

    /// Eight DD range-rate rows of a spread sky (one pivot at the zenith) with the full DD
    /// covariance of σ 2 cm/s undifferenced Dopplers at rover and base (σ² 2·(0.02)² each),
    /// measuring the antenna velocity `vel_m_s` plus the noise `eps` (undifferenced, per satellite).
    fn doppler_set(vel_m_s: Vector3<f64>, eps: &[f64]) -> (DdSet, DMatrix<f64>) {
        let var = 2.0 * 0.02f64.powi(2);
        let los = |az: f64, el: f64| -Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
        let pivot = los(0.0, 90f64.to_radians());
        let rows: Vec<DdRow> = (0..8)
            .map(|i| {
                let (az, el) = ((45.0 * i as f64).to_radians(), (15.0 + 8.0 * i as f64).to_radians());
                let los_sat = los(az, el);
                let g = los_sat - pivot;
                DdRow {
                    kind: DdKind::RangeRate,
                    sat: sat(i as u8 + 2),
                    pivot: sat(1),
                    z: g.dot(&vel_m_s) + eps[i + 1] - eps[0],
                    los_sat,
                    los_pivot: pivot,
                    rate_factor: (1.0, 1.0),
                    sat_pos_m: Ecef(Vector3::zeros()),
                    pivot_pos_m: Ecef(Vector3::zeros()),
                    var_sat: var,
                    var_pivot: var,
                }
            })
            .collect();
        let dd = DdSet {
            t: GpsTime::from_week_tow(2000, 0.0),
            pivot: sat(1),
            doppler_pivot: Some(sat(1)),
            rows,
            sats_used: (1..10).map(sat).collect(),
        };
        let r = dd.covariance(DdCovariance::Full);
        (dd, r)
    }

    /// The standstill GLRT is χ²₃ at rest: over 4000 noisy standing epochs its mean is 3 within
    /// 5 standard errors (√6/√4000 each) and it misses about α of them (binomial, 5σ); a car
    /// at 0.2 m/s is never held (this sky's velocity σ along x is larger than the route's), one
    /// at 3 cm/s sometimes; too few rows test nothing.
    #[test]
    fn standstill_test_is_chi2_3_at_rest_and_refuses_motion() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let test = StandstillTest::new(DEFAULT_STANDSTILL_ALPHA).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let noise = Normal::new(0.0, (2.0 * 0.02f64.powi(2)).sqrt()).unwrap();
        let n = 4000;
        let (mut sum, mut missed, mut slow_held) = (0.0, 0usize, 0usize);
        for _ in 0..n {
            let eps: Vec<f64> = (0..9).map(|_| noise.sample(&mut rng)).collect();
            let (dd, r) = doppler_set(Vector3::zeros(), &eps);
            let t = StandstillTest::statistic(&dd, &r).unwrap();
            sum += t;
            missed += (!test.is_standing(&dd, &r)) as usize;
            let (dd, r) = doppler_set(Vector3::new(0.2, 0.0, 0.0), &eps);
            assert!(!test.is_standing(&dd, &r), "0.2 m/s held");
            let (dd, r) = doppler_set(Vector3::new(0.03, 0.0, 0.0), &eps);
            slow_held += test.is_standing(&dd, &r) as usize;
        }
        let mean = sum / n as f64;
        assert!((mean - 3.0).abs() < 5.0 * (6.0 / n as f64).sqrt(), "mean T {mean}");
        let a = DEFAULT_STANDSTILL_ALPHA;
        let sd = (a * (1.0 - a) / n as f64).sqrt();
        assert!((missed as f64 / n as f64 - a).abs() < 5.0 * sd, "missed {missed} of {n}");
        assert!(slow_held > 0 && slow_held < n, "3 cm/s held {slow_held} of {n}");
        let (mut dd, r) = doppler_set(Vector3::zeros(), &[0.0; 9]);
        dd.rows.truncate(2);
        assert_eq!(StandstillTest::statistic(&dd, &r), None);
        assert!(StandstillTest::new(0.0).is_err() && StandstillTest::new(1.0).is_err());
    }

    /// The statistic as nalgebra computed it before it ran on reused buffers.
    fn statistic_nalgebra(dd: &DdSet, r: &DMatrix<f64>) -> Option<f64> {
        let rows: Vec<usize> = dd
            .rows
            .iter()
            .enumerate()
            .filter(|(_, row)| row.kind == DdKind::RangeRate)
            .map(|(i, _)| i)
            .collect();
        let m = rows.len();
        if m < MISMATCH_MIN_ROWS {
            return None;
        }
        let z = DVector::from_fn(m, |a, _| dd.rows[rows[a]].z);
        let g = DMatrix::from_fn(m, 3, |a, k| dd.rows[rows[a]].geometry()[k]);
        if z.iter().chain(g.iter()).any(|v| !v.is_finite()) {
            return None;
        }
        let l = DMatrix::from_fn(m, m, |a, b| r[(rows[a], rows[b])]).cholesky()?;
        let l = l.l();
        let y = l.solve_lower_triangular(&z)?;
        let gw = l.solve_lower_triangular(&g)?;
        let n = gw.transpose() * &gw;
        let b = gw.transpose() * y;
        let t = b.dot(&n.cholesky()?.solve(&b));
        t.is_finite().then_some(t)
    }

    /// The standstill statistic on one reused buffer equals the nalgebra form bit for bit, at
    /// rest and moving, with 9, 5 and 3 rows in turn (the buffers grow and shrink).
    #[test]
    fn standstill_statistic_on_reused_buffers_equals_nalgebra_bit_for_bit() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
        let noise = Normal::new(0.0, 0.03).unwrap();
        let mut buf = StandstillBuffers::default();
        let mut compared = 0;
        for k in 0..300 {
            let eps: Vec<f64> = (0..9).map(|_| noise.sample(&mut rng)).collect();
            let v = Vector3::new(0.05 * (k % 5) as f64, -0.02 * (k % 3) as f64, 0.01);
            let (mut dd, r) = doppler_set(v, &eps);
            dd.rows.truncate([9, 5, 3][k % 3]);
            let theirs = statistic_nalgebra(&dd, &r);
            let mine = StandstillTest::statistic_into(&dd, &r, &mut buf);
            assert_eq!(mine.map(f64::to_bits), theirs.map(f64::to_bits), "draw {k}");
            compared += theirs.is_some() as usize;
        }
        assert!(compared >= 200, "{compared} statistics compared");
    }

    struct Scale;
    impl Inflation for Scale {
        fn inflate(&mut self, p: &mut DMatrix<f64>, lambda: f64) -> bool {
            p[(0, 0)] *= lambda;
            true
        }
    }

    /// The process-noise inflation of the first 9 states, declared affine or not.
    struct Declared<'a> {
        q: &'a DMatrix<f64>,
        affine: bool,
    }
    impl Inflation for Declared<'_> {
        fn inflate(&mut self, p: &mut DMatrix<f64>, lambda: f64) -> bool {
            ProcessNoiseInflation { q: self.q, core: 9 }.inflate(p, lambda)
        }
        fn is_affine(&self) -> bool {
            self.affine
        }
    }

    proptest::proptest! {
        /// The hard level's S from the quiet and manoeuvring ones equals the S of the direct
        /// inflation by λ_h but for rounding, and the two-mode adaptation with it the direct
        /// one's. S's bound: S_m − S_q carries the two products' roundings (each ≤ k ε of the
        /// sums' magnitude, k ≤ 3 terms per row and column), times f = (λ_h − 1)/(λ_m − 1) ≈ 4:
        /// ≤ 100 ε of S_h's largest entry (2.8 ε seen in 256 cases). The adaptation's λ, μ
        /// and P, through the hard level's log-likelihoods and their exponentials, within
        /// 10⁻⁹ (λ relative 1.4·10⁻¹², μ 2.4·10⁻¹⁴, P 2.1·10⁻¹³ seen, with μ from 0.005 to
        /// 0.94); a wrong line (f off by 10⁻¹², say) fails the S bound.
        #[test]
        fn hard_level_s_from_the_two_others_equals_the_direct_inflation(
            v in proptest::collection::vec(-1.0f64..1.0, 400),
            m in 3usize..9,
            off in 0.0f64..0.5,
            prior_mu in 0.01f64..0.99,
        ) {
            let n = 9 + m;
            let a = DMatrix::from_fn(n, n, |i, j| v[(i * n + j) % v.len()]);
            let p0 = (&a * a.transpose()) * 0.01 + DMatrix::identity(n, n) * 1e-3;
            let b = DMatrix::from_fn(9, 9, |i, j| v[(3 * i + 5 * j + 11) % v.len()]);
            let q = (&b * b.transpose()) * 1e-4 + DMatrix::identity(9, 9) * 1e-5;
            let h = DMatrix::from_fn(m, n, |r, c| match c {
                3..=5 => v[(7 * r + 3 * c + 1) % v.len()] + if c - 3 == r % 3 { 1.0 } else { 0.0 },
                _ => 0.0,
            });
            let meas = LinearMeasurement {
                dz: DVector::from_fn(m, |i, _| off * v[(13 * i + 2) % v.len()]),
                h,
                r: DMatrix::from_fn(m, m, |i, j| if i == j { 1e-3 } else { 2e-4 }),
                labels: (0..m)
                    .map(|i| RowLabel { kind: DdKind::RangeRate, sat: sat(i as u8 + 2), pivot: sat(1) })
                    .collect(),
            };
            let lambda_m = crate::navigation::filter::pva::DEFAULT_MAX_INFLATION;
            let lambda_h = HARD_OVER_MANOEUVRE * lambda_m;
            let rows: Vec<usize> = (0..m).collect();
            let doppler = DopplerRows::new(&meas, &rows);
            let inflated = |lambda: f64| {
                let mut p = p0.clone();
                ProcessNoiseInflation { q: &q, core: 9 }.inflate(&mut p, lambda);
                doppler.innovation_covariance(&p)
            };
            let (s_q, s_m, s_h) = (doppler.innovation_covariance(&p0), inflated(lambda_m), inflated(lambda_h));
            let line = hard_level_covariance(&s_q, &s_m, lambda_m, lambda_h);
            let scale = s_h.amax();
            proptest::prop_assert!((&line - &s_h).amax() <= 100.0 * f64::EPSILON * scale, "{}", (&line - &s_h).amax() / scale);
            let adapt = |affine: bool| {
                let (mut p, mut mode) = (p0.clone(), ManoeuvreMode { probability: prior_mu });
                let lambda = adapt_to_manoeuvre(&meas, &mut p, &opts(lambda_m), &mut Declared { q: &q, affine }, &mut mode);
                (lambda, mode.probability(), p)
            };
            let ((l1, mu1, p1), (l2, mu2, p2)) = (adapt(true), adapt(false));
            proptest::prop_assert!((l1 - l2).abs() <= 1e-9 * l2, "λ {l1} vs {l2}");
            proptest::prop_assert!((mu1 - mu2).abs() <= 1e-9, "μ {mu1} vs {mu2}");
            proptest::prop_assert!((&p1 - &p2).amax() <= 1e-9 * p2.amax());
        }
    }

    fn doppler_rows(dz: Vec<f64>) -> LinearMeasurement {
        let rows = dz.len();
        let label = |i: u8| RowLabel { kind: DdKind::RangeRate, sat: sat(i + 2), pivot: sat(1) };
        LinearMeasurement {
            dz: DVector::from_vec(dz),
            // Distinct geometry per row, as satellites have (identical rows would cancel in
            // the re-differenced set without the pivot).
            h: DMatrix::from_fn(rows, 1, |i, _| 1.0 + 0.5 * i as f64),
            r: DMatrix::identity(rows, rows) * 1e-4,
            labels: (0..rows as u8).map(label).collect(),
        }
    }

    /// The two-mode weights on buffers reused across epochs of changing size (rows set and
    /// rise; a grossly outlying row sends a leave-one-out set to a fresh factorization) equal
    /// those on fresh buffers bit for bit: the same λ, μ and P at every epoch.
    #[test]
    fn two_mode_weights_on_reused_buffers_equal_fresh_ones_bit_for_bit() {
        let mut buf = AdaptBuffers::default();
        let (mut fresh, mut reused) = (ManoeuvreMode::default(), ManoeuvreMode::default());
        let sets = [
            vec![0.03, -0.02, 0.01, 0.04, 0.0, 0.02],
            vec![1.0, 1.5, 2.0, 2.5],
            vec![0.0, 0.01, -0.01, 0.0, 5.0],
            vec![0.01, -0.01, 0.005, 0.02, -0.03, 0.0, 0.01],
        ];
        for dz in sets {
            let meas = doppler_rows(dz);
            let (mut pa, mut pb) = (DMatrix::from_element(1, 1, 0.01), DMatrix::from_element(1, 1, 0.01));
            let la = adapt_to_manoeuvre(&meas, &mut pa, &opts(400.0), &mut Scale, &mut fresh);
            let lb = adapt_to_manoeuvre_with(&meas, &mut pb, &opts(400.0), &mut Scale, &mut reused, &mut buf);
            assert_eq!(la.to_bits(), lb.to_bits());
            assert_eq!(fresh.probability().to_bits(), reused.probability().to_bits());
            assert_eq!(pa, pb);
        }
    }

    fn opts(max_inflation: f64) -> GnssStepOptions {
        GnssStepOptions::with_max_inflation(max_inflation)
    }

    /// The consider update: the kinematic states take the optimal update's correction, the
    /// bias block keeps its estimates and covariance, and P is the Joseph form of that gain,
    /// larger than the optimal update's (a suboptimal gain) by a positive semidefinite term.
    #[test]
    fn schmidt_update_holds_the_bias_block_and_is_the_joseph_form_of_its_gain() {
        let (n, core, m) = (6, 3, 4);
        let a = DMatrix::from_fn(n, n, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 1.0 } else { 0.0 }
        });
        let p0 = &a * a.transpose();
        let h = DMatrix::from_fn(m, n, |i, j| match (i, j) {
            (_, j) if j < core => ((i + 2 * j) % 3) as f64 - 1.0 + 0.3 * j as f64,
            (i, j) if j - core == i % 3 => 1.0,
            (i, j) if j - core == (i + 1) % 3 => -1.0,
            _ => 0.0,
        });
        let r = DMatrix::from_fn(m, m, |i, j| if i == j { 0.5 } else { 0.1 });
        let dz = DVector::from_fn(m, |i, _| 0.3 * i as f64 - 0.4);
        let labels = vec![RowLabel { kind: DdKind::Pseudorange, sat: sat(1), pivot: sat(2) }; m];
        let meas = LinearMeasurement { dz, h: h.clone(), r: r.clone(), labels };
        let np = NpTest::disabled();
        let mut full = p0.clone();
        let out_full = kalman::update(&mut full, &meas, &np, &mut Workspace::default()).expect("update");
        let mut p = p0.clone();
        let mut out = kalman::update(&mut p, &meas, &np, &mut Workspace::default()).expect("update");
        schmidt_update(&mut p, &p0, &meas, &mut out, core).expect("consider");
        for i in 0..core {
            assert!((out.dx[i] - out_full.dx[i]).abs() < 1e-12, "kinematic δx {i}");
        }
        assert!(out.dx.rows(core, n - core).iter().all(|&v| v == 0.0), "bias δx {:?}", out.dx);
        for i in core..n {
            for j in core..n {
                assert!((p[(i, j)] - p0[(i, j)]).abs() < 1e-12, "bias covariance ({i}, {j})");
            }
        }
        let s = &h * &p0 * h.transpose() + &r;
        let mut k = &p0 * h.transpose() * s.try_inverse().expect("S");
        k.rows_mut(core, n - core).fill(0.0);
        let i_kh = DMatrix::identity(n, n) - &k * &h;
        let joseph = &i_kh * &p0 * i_kh.transpose() + &k * &r * k.transpose();
        assert!((&p - &joseph).amax() < 1e-12, "Joseph form {}", (&p - &joseph).amax());
        let excess = (&p - &full).symmetric_eigenvalues();
        assert!(excess.iter().all(|&e| e > -1e-12), "P − P_opt {excess:?}");
    }

    /// A velocity prior 1 m/s off with σ 0.1 m/s (every Doppler row ≥ 10σ off) is a manoeuvre:
    /// μ → 1 and the prior takes nearly the manoeuvre mode's λ_m; rows that fit the quiet
    /// prior keep μ near its predicted value and inflate by little; one bad row among five
    /// is not a manoeuvre (the leave-one-out ratio); no inflation without a second mode.
    #[test]
    fn two_mode_adaptation_follows_the_doppler_likelihood_and_ignores_one_bad_row() {
        let p0 = DMatrix::from_element(1, 1, 0.01);
        let mut p = p0.clone();
        let mut mode = ManoeuvreMode::default();
        let off: Vec<f64> = (0..5).map(|i| 1.0 + 0.5 * i as f64).collect();
        let lambda = adapt_to_manoeuvre(&doppler_rows(off), &mut p, &opts(400.0), &mut Scale, &mut mode);
        assert!(mode.probability() > 0.999 && lambda > 399.0, "μ {} λ {lambda}", mode.probability());
        assert!((p[(0, 0)] - 0.01 * lambda).abs() < 1e-12);
        // After a manoeuvre the chain keeps it probable; quiet rows bring μ back down, one
        // epoch's evidence against the chain's 0.85 not at once.
        let mut mus = Vec::new();
        for _ in 0..3 {
            let mut p = p0.clone();
            adapt_to_manoeuvre(&doppler_rows(vec![0.0; 5]), &mut p, &opts(400.0), &mut Scale, &mut mode);
            mus.push(mode.probability());
        }
        assert!(mus[0] < 0.5 && mus[1] < mus[0] && mus[2] < 0.01, "μ {mus:?}");
        let mut p = p0.clone();
        let mut quiet = ManoeuvreMode::default();
        let lambda = adapt_to_manoeuvre(
            &doppler_rows(vec![0.0, 0.0, 0.0, 0.0, 1.0]),
            &mut p,
            &opts(400.0),
            &mut Scale,
            &mut quiet,
        );
        assert!(quiet.probability() < 0.03 && lambda < 13.0, "μ {} λ {lambda}", quiet.probability());
        let mut p = p0.clone();
        assert_eq!(
            adapt_to_manoeuvre(&doppler_rows(vec![1.0; 5]), &mut p, &opts(1.0), &mut Scale, &mut quiet),
            1.0
        );
        assert_eq!(p, p0);
        assert_eq!(
            adapt_to_manoeuvre(
                &doppler_rows(vec![1.0; 5]),
                &mut p,
                &opts(400.0),
                &mut NoInflation,
                &mut quiet
            ),
            1.0
        );
        assert_eq!(p, p0);
    }

    proptest::proptest! {
        /// The Doppler S from its nonzero terms equals the dense products of `kalman::gemm`
        /// (as the two-mode weights formed it before) bit for bit: Doppler rows on the
        /// velocity states (some with exact zeros), pseudorange rows that it must skip, a
        /// dense symmetric P with bias states.
        #[test]
        fn doppler_covariance_equals_the_dense_products_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 400),
            m in 3usize..8,
        ) {
            let n = 9 + m;
            let a = DMatrix::from_fn(n, n, |i, j| v[(i * n + j) % v.len()]);
            let p = &a * a.transpose() + DMatrix::identity(n, n);
            let rows = 2 * m;
            let h = DMatrix::from_fn(rows, n, |r, c| {
                let x = v[(7 * r + 3 * c + 1) % v.len()];
                match (r % 2, c) {
                    (0, 0..=2) => x,
                    (0, c) if c == 9 + r / 2 => 1.0,
                    (0, 9) => -1.0,
                    (1, 3..=5) if x.abs() > 0.1 => x,
                    _ => 0.0,
                }
            });
            let r = DMatrix::from_fn(rows, rows, |i, j| if i == j { 2.0 } else { 0.5 });
            let meas = LinearMeasurement {
                dz: DVector::from_fn(rows, |i, _| v[i]),
                h,
                r,
                labels: (0..rows)
                    .map(|i| RowLabel {
                        kind: if i % 2 == 0 { DdKind::Pseudorange } else { DdKind::RangeRate },
                        sat: sat(2),
                        pivot: sat(1),
                    })
                    .collect(),
            };
            let idx: Vec<usize> = (0..rows).filter(|i| i % 2 == 1).collect();
            let hd = DMatrix::from_fn(idx.len(), n, |a, b| meas.h[(idx[a], b)]);
            let rd = DMatrix::from_fn(idx.len(), idx.len(), |a, b| meas.r[(idx[a], idx[b])]);
            let mut pht = DMatrix::zeros(n, idx.len());
            kalman::gemm(&mut pht, 1.0, &p, &hd, true, 0.0);
            let mut dense = DMatrix::zeros(idx.len(), idx.len());
            kalman::gemm(&mut dense, 1.0, &pht.transpose(), &hd, true, 0.0);
            let dense = dense + rd;
            let sparse = DopplerRows::new(&meas, &idx).innovation_covariance(&p);
            let bits = |s: &DMatrix<f64>| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            proptest::prop_assert_eq!(bits(&sparse), bits(&dense));
        }

        /// The leave-one-out sets by selection and differences equal T dz and T S Tᵀ with the
        /// 0/±1 map T, as the two-mode weights were first written, bit for bit.
        #[test]
        fn leave_one_out_sets_equal_the_linear_maps(
            v in proptest::collection::vec(-3.0f64..3.0, 12..40),
            m in 2usize..12,
        ) {
            let a = DMatrix::from_fn(m, m, |i, j| v[(i * m + j) % v.len()]);
            let s = &a * a.transpose() + DMatrix::identity(m, m) * 0.1;
            let dz = DVector::from_fn(m, |i, _| v[(3 * i + 1) % v.len()]);
            for left_out in 0..=m {
                let t = if left_out < m {
                    DMatrix::from_fn(m - 1, m, |a, b| {
                        f64::from(u8::from(b == if a < left_out { a } else { a + 1 }))
                    })
                } else {
                    DMatrix::from_fn(m - 1, m, |a, b| {
                        f64::from(u8::from(b == a + 1)) - f64::from(u8::from(b == 0))
                    })
                };
                let (z, sub) = leave_one_satellite_out(&dz, &s, left_out);
                proptest::prop_assert_eq!(&z, &(&t * &dz));
                proptest::prop_assert_eq!(&sub, &(&t * &s * t.transpose()));
                // The buffered form: the same values, bit for bit.
                let (mut zb, mut subb) = (vec![f64::NAN; 3], vec![f64::NAN; 5]);
                leave_one_satellite_out_into(&dz, &s, left_out, &mut zb, &mut subb);
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                proptest::prop_assert_eq!(bits(&zb), bits(z.as_slice()));
                proptest::prop_assert_eq!(bits(&subb), bits(sub.as_slice()));
            }
        }

        /// The leave-one-out log-likelihoods from one factorization continued per set equal
        /// a fresh factorization of every set, bit for bit, also where S or some of its
        /// subsets are not positive definite.
        #[test]
        fn leave_one_out_log_likelihoods_equal_the_fresh_ones_bit_for_bit(
            v in proptest::collection::vec(-3.0f64..3.0, 12..40),
            m in 2usize..12,
            spoil in 0usize..24,
        ) {
            let a = DMatrix::from_fn(m, m, |i, j| v[(i * m + j) % v.len()]);
            let mut s = &a * a.transpose() + DMatrix::identity(m, m) * 0.1;
            if spoil < m {
                s[(spoil, spoil)] = -s[(spoil, spoil)];
            }
            let dz = DVector::from_fn(m, |i, _| v[(3 * i + 1) % v.len()]);
            let fast = leave_one_out_by_factorization(&dz, &s);
            proptest::prop_assert_eq!(fast.len(), m + 1);
            for (left_out, got) in fast.iter().enumerate() {
                let (z, sub) = leave_one_satellite_out(&dz, &s, left_out);
                let want = log_likelihood(&z, sub);
                proptest::prop_assert_eq!(got.to_bits(), want.to_bits(), "set {}", left_out);
            }
        }

        /// The leave-one-out log-likelihoods from one factorization and the partitioned
        /// inverse equal a fresh factorization of every set to a few units of the last
        /// digit of the terms summed, with an outlying row (the cancelling set factorized
        /// afresh), on ill-conditioned S, and exactly (−∞ included) where S is not positive
        /// definite.
        #[test]
        fn leave_one_out_log_likelihoods_match_the_fresh_ones(
            v in proptest::collection::vec(-3.0f64..3.0, 12..40),
            m in 2usize..12,
            spoil in 0usize..24,
            outlier in 0usize..24,
            eps in proptest::prop_oneof![proptest::strategy::Just(0.1), proptest::strategy::Just(1e-6)],
        ) {
            let a = DMatrix::from_fn(m, m, |i, j| v[(i * m + j) % v.len()]);
            let mut s = &a * a.transpose() + DMatrix::identity(m, m) * eps;
            let mut dz = DVector::from_fn(m, |i, _| v[(3 * i + 1) % v.len()]);
            if outlier < m {
                dz[outlier] *= 1e6;
            }
            let spoilt = spoil < m;
            if spoilt {
                s[(spoil, spoil)] = -s[(spoil, spoil)];
            }
            let fast = leave_one_out_log_likelihoods(&dz, &s);
            proptest::prop_assert_eq!(fast.len(), m + 1);
            for (left_out, got) in fast.iter().enumerate() {
                let (z, sub) = leave_one_satellite_out(&dz, &s, left_out);
                let want = log_likelihood(&z, sub.clone());
                if spoilt || !want.is_finite() {
                    proptest::prop_assert_eq!(got.to_bits(), want.to_bits(), "set {}", left_out);
                    continue;
                }
                // The terms' own size: the quadratic form of the whole set and the log
                // determinant's sum of magnitudes (condition number of S included).
                let cond = {
                    let e = s.clone().symmetric_eigenvalues();
                    e.max() / e.min()
                };
                let quad_all = {
                    let c = s.clone().cholesky().unwrap();
                    dz.dot(&c.solve(&dz))
                };
                let scale = quad_all + (0..m).map(|i| s[(i, i)].ln().abs()).sum::<f64>() + 1.0;
                let tol = 64.0 * f64::EPSILON * cond * scale;
                proptest::prop_assert!(
                    (got - want).abs() <= tol,
                    "set {}: {} vs {} (tol {})", left_out, got, want, tol
                );
            }
        }
    }
}
