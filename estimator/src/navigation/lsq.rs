//! Single-epoch weighted least-squares fix from compensated measurements.
//!
//! Position and receiver clock from the DGNSS-compensated pseudoranges (eq. 12:
//! Δρ^s = R(p, p̂^s) + c·t_rb + M^s + η^s) by Gauss–Newton iteration from the Earth's centre
//! (or a given guess); then velocity and clock drift from the range rates (eq. 3 with the
//! satellite velocity known) by one linear solve at the converged position (Farrell §8.2,
//! Kaplan & Hegarty §7.3). Weights are 1/(σ_white² + σ_extra²) where σ_extra covers errors the
//! white-noise σ does not (multipath); the returned covariances are (Hᵀ W H)⁻¹ for those
//! weights. Used to initialize the rover filters without any truth.
//!
//! Fault exclusion (optional, on by default): when the weighted residual sum of squares
//! exceeds the χ²_{n−4} quantile at `exclusion_probability`, subsets with one or two
//! satellites left out are searched (RAIM fault detection and exclusion, Kaplan & Hegarty
//! §7.5.2, extended to two faults; see [`single_epoch_fix`]).
//! A filter initialized on an epoch carrying outliers would otherwise start metres off and,
//! with a residual gate, reject the good measurements that follow; with `require_consistent`
//! such an epoch yields [`LsqError::Inconsistent`] instead of a fix.
//!
//! Limitations: no receiver autonomous integrity check beyond the residual RMS; needs four
//! satellites with pseudoranges (and four with Doppler for the velocity).

use crate::analysis::consistency::{chi2_cdf, chi2_quantile};
use crate::navigation::double_difference::GnssEpoch;
use crate::navigation::filter::kalman;
use crate::types::frames::{wgs84, Ecef};
use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use nalgebra::{DVectorView, Matrix3, Matrix4, Vector3};

/// Options of the least-squares fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqOptions {
    /// Satellites under this elevation are not used, rad.
    pub elevation_mask_rad: f64,
    /// Extra pseudorange standard deviation added in quadrature to each σ (multipath), m.
    pub extra_pr_sigma_m: f64,
    /// Extra range-rate standard deviation, m/s.
    pub extra_rr_sigma_m_s: f64,
    /// Initial position guess (None: the Earth's centre).
    pub initial_pos_m: Option<Ecef>,
    /// χ² probability of the residual fault-detection test; `None` disables exclusion.
    pub exclusion_probability: Option<f64>,
    /// Fail with [`LsqError::Inconsistent`] when the residuals still fail the test after
    /// exclusion (used for filter initialization, which must not start on a faulty fix).
    pub require_consistent: bool,
    /// Search both one and two exclusions and keep the passing subset whose residuals are
    /// the most probable (the largest χ² p-value, so that subsets of different degrees of
    /// freedom compare); false: the first stage (one, then two exclusions) that passes.
    pub most_consistent_exclusion: bool,
}

impl Default for LsqOptions {
    fn default() -> Self {
        Self {
            elevation_mask_rad: 10f64.to_radians(),
            extra_pr_sigma_m: 1.0,
            extra_rr_sigma_m_s: 0.05,
            initial_pos_m: None,
            exclusion_probability: Some(0.999),
            require_consistent: false,
            most_consistent_exclusion: true,
        }
    }
}

/// A single-epoch fix.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFix {
    /// Epoch.
    pub t: GpsTime,
    /// Position, ECEF, m.
    pub pos_m: Ecef,
    /// Receiver clock (bias minus base residual, c·t_rb), m.
    pub clock_m: f64,
    /// Position covariance, m².
    pub cov_pos_m2: Matrix3<f64>,
    /// Velocity, ECEF, m/s (None with fewer than four Doppler measurements).
    pub vel_m_s: Option<Ecef>,
    /// Velocity covariance, m²/s².
    pub cov_vel_m2_s2: Option<Matrix3<f64>>,
    /// Satellites used for the position.
    pub sats_used: usize,
    /// RMS of the pseudorange residuals after convergence, m.
    pub rms_residual_m: f64,
    /// Satellites excluded by the fault-detection loop.
    pub excluded: Vec<SatId>,
}

/// Why no fix was possible.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LsqError {
    /// Fewer than four usable pseudoranges.
    #[error("{available} usable pseudoranges at {t}: a fix needs four")]
    TooFewSatellites {
        /// Epoch.
        t: GpsTime,
        /// Usable measurements.
        available: usize,
    },
    /// The normal equations are singular (degenerate geometry).
    #[error("degenerate geometry at {0}")]
    Singular(GpsTime),
    /// The residuals still fail the fault-detection test after every possible exclusion.
    #[error("inconsistent fix at {t}: weighted residual sum {wss:.1} > {threshold:.1}")]
    Inconsistent {
        /// Epoch.
        t: GpsTime,
        /// Weighted residual sum of squares.
        wss: f64,
        /// χ² threshold.
        threshold: f64,
    },
    /// Gauss–Newton did not converge.
    #[error("least squares did not converge at {0}")]
    NoConvergence(GpsTime),
}

/// Solve the weighted normal equations (Hᵀ W H) x = Hᵀ W y (H n × 4, column-major, W the
/// diagonal `w`) by Cholesky; returns x and the factorization, whose
/// [`NormalFactor::covariance`] is (Hᵀ W H)⁻¹ where the caller needs it. On the stack: the products are summed as nalgebra 0.34 sums
/// `(H W)ᵀ * H` and `(H W)ᵀ * y` for four rows (one column of (H W)ᵀ after the other, the
/// first term not added to zero), and the factorization and solves are nalgebra's
/// operations ([`kalman::cholesky_in_place`]), so x and the covariance are what
/// `DMatrix::cholesky().solve()` / `.inverse()` gave, bit for bit (the default run and
/// `process` outputs are byte-identical).
fn weighted_solve(h: &[f64], w: &[f64], y: &[f64], t: GpsTime) -> Result<([f64; 4], NormalFactor), LsqError> {
    let n = w.len();
    debug_assert!(n > 0 && h.len() == 4 * n && y.len() == n);
    let hw = |k: usize, i: usize| h[k + n * i] * w[k];
    let sum = |i: usize, b: &[f64]| {
        let mut v = hw(0, i) * b[0];
        for (k, bk) in b.iter().enumerate().skip(1) {
            v += hw(k, i) * bk;
        }
        v
    };
    // The lower triangle only: the factorization and the solves read nothing above the
    // diagonal, so the upper entries (6 of 16 sums) would be computed for nothing.
    let mut l = [0.0; 16];
    for j in 0..4 {
        for i in j..4 {
            l[i + 4 * j] = sum(i, &h[n * j..n * (j + 1)]);
        }
    }
    if !kalman::cholesky_in_place(&mut l, 4) {
        return Err(LsqError::Singular(t));
    }
    let factor = NormalFactor { l };
    let mut x = [0.0; 4];
    for (i, v) in x.iter_mut().enumerate() {
        *v = sum(i, y);
    }
    factor.solve(&mut x);
    Ok((x, factor))
}

/// The Cholesky factor of a 4 × 4 normal matrix (column-major, lower triangle).
struct NormalFactor {
    l: [f64; 16],
}

impl NormalFactor {
    /// b ← (L Lᵀ)⁻¹ b (nalgebra's `Cholesky::solve_mut`).
    fn solve(&self, b: &mut [f64; 4]) {
        kalman::solve_lower_in_place(&self.l, b);
        kalman::solve_lower_transposed_in_place(&self.l, b);
    }

    /// The inverse, column by column from the identity (nalgebra's `Cholesky::inverse`).
    fn covariance(&self) -> Matrix4<f64> {
        let mut c = Matrix4::zeros();
        for j in 0..4 {
            let mut e = [0.0; 4];
            e[j] = 1.0;
            self.solve(&mut e);
            c.column_mut(j).copy_from_slice(&e);
        }
        c
    }
}

/// The fix of one epoch, with fault exclusion if enabled: if the all-satellite fix fails the
/// χ² residual test, every subset with one, then two satellites left out (keeping at least
/// six, i.e. two degrees of freedom) is tried and the passing subset with the smallest weighted residual sum is taken.
/// Searching subsets instead of removing the largest residual avoids the masking of two
/// simultaneous faults, which a vertical/clock shift can partly absorb (seed §IX-A corrupts
/// two satellites per epoch).
pub fn single_epoch_fix(epoch: &GnssEpoch, opts: &LsqOptions) -> Result<PointFix, LsqError> {
    let mut fix = single_epoch_position_fix(epoch, opts)?;
    let (vel, cov_vel) = velocity_fix(epoch, opts, &fix.excluded, &fix.pos_m.0);
    fix.vel_m_s = vel;
    fix.cov_vel_m2_s2 = cov_vel;
    Ok(fix)
}

/// [`single_epoch_fix`] without the velocity: the same position, clock, covariance and
/// exclusion, with `vel_m_s` and `cov_vel_m2_s2` left `None`. For callers that use the
/// position only (the lock monitors, the receiver's reception-time iteration); the velocity
/// is a solve at the converged position that does not feed back into it.
pub fn single_epoch_position_fix(epoch: &GnssEpoch, opts: &LsqOptions) -> Result<PointFix, LsqError> {
    let fix = fix_without(epoch, opts, &[])?;
    let Some(prob) = opts.exclusion_probability else { return Ok(fix) };
    let test = |f: &PointFix, excl: &[SatId]| {
        let wss = fix_residuals(epoch, opts, f, excl).0;
        let dof = f.sats_used as f64 - 4.0;
        let threshold = if dof > 0.0 { chi2_threshold(prob, dof) } else { f64::INFINITY };
        (wss, threshold)
    };
    let (wss0, thr0) = test(&fix, &[]);
    if wss0 <= thr0 {
        return Ok(fix);
    }
    let sats: Vec<SatId> = usable(epoch, opts, &[]).map(|m| m.sat).collect();
    let guess = LsqOptions { initial_pos_m: Some(fix.pos_m), ..*opts };
    // Most consistent: ranked by the p-value 1 − F_χ²(wss; dof), across both stages.
    let mut most: Option<(f64, PointFix)> = None;
    for k in 1..=2usize {
        // Keep at least six satellites (two degrees of freedom): with one, a wrong pair can
        // pass the test with a fix tens of metres off.
        if sats.len() < 6 + k {
            break;
        }
        let mut best: Option<(f64, PointFix)> = None;
        let combos: Vec<Vec<SatId>> = if k == 1 {
            sats.iter().map(|&s| vec![s]).collect()
        } else {
            (0..sats.len())
                .flat_map(|a| ((a + 1)..sats.len()).map(move |b| (a, b)))
                .map(|(a, b)| vec![sats[a], sats[b]])
                .collect()
        };
        for excl in combos {
            let Ok(mut f) = fix_without(epoch, &guess, &excl) else { continue };
            let (wss, thr) = test(&f, &excl);
            if wss <= thr && best.as_ref().is_none_or(|(w, _)| wss < *w) {
                f.excluded = excl;
                best = Some((wss, f));
            }
        }
        let Some((wss, f)) = best else { continue };
        if !opts.most_consistent_exclusion {
            return Ok(f);
        }
        let p_value = 1.0 - chi2_cdf(wss, f.sats_used as f64 - 4.0);
        if most.as_ref().is_none_or(|(p, _)| p_value > *p) {
            most = Some((p_value, f));
        }
    }
    if let Some((_, f)) = most {
        return Ok(f);
    }
    if opts.require_consistent {
        Err(LsqError::Inconsistent { t: epoch.t, wss: wss0, threshold: thr0 })
    } else {
        Ok(fix)
    }
}

/// [`single_epoch_position_fix`] whose Gauss–Newton starts, where `opts` gives no initial
/// position, from the closed-form solution of the same pseudoranges ([`bancroft_position`])
/// instead of the Earth's centre: two iterations instead of about six, to the same converged
/// least-squares fix (the iteration stops at a step under 0.1 mm, from either start, so the
/// two fixes differ by rounding and by what that last step leaves: micrometres at most,
/// `closed_form_start_converges_to_the_earth_centre_fix`). A pure function of the epoch and
/// the options, as the lock monitors' shared fix must be
/// ([`crate::navigation::filter::replay::shared_position_fix`]). Where the closed form has
/// no solution (fewer than four satellites, a degenerate geometry), the Earth's centre.
pub fn single_epoch_position_fix_closed_form_start(
    epoch: &GnssEpoch,
    opts: &LsqOptions,
) -> Result<PointFix, LsqError> {
    if opts.initial_pos_m.is_some() {
        return single_epoch_position_fix(epoch, opts);
    }
    let start = bancroft_position(epoch, opts);
    single_epoch_position_fix(epoch, &LsqOptions { initial_pos_m: start, ..*opts })
}

/// The receiver position solving the usable pseudoranges ρ_i = |s_i − r| + b in closed form
/// (Bancroft, "An algebraic solution of the GPS equations", IEEE Trans. Aerospace and
/// Electronic Systems 21(1), 1985): with a_i = (s_i, ρ_i), the Lorentz product
/// ⟨x, y⟩ = x₁y₁ + x₂y₂ + x₃y₃ − x₄y₄ and y = (r, b), every row reads
/// ⟨a_i, y⟩ = ⟨a_i, a_i⟩/2 + Λ with Λ = ⟨y, y⟩/2, so M y = u Λ + v by least squares over the
/// rows (B u = 1, B v = α; M = diag(1, 1, 1, −1)) and Λ solves
/// ⟨u, u⟩ Λ² + 2 (⟨u, v⟩ − 1) Λ + ⟨v, v⟩ = 0. Of the two roots, the position nearer the
/// Earth's surface (its distance from the WGS-84 semi-major axis: the wrong root is thousands
/// of kilometres off). Unweighted: a start for the Gauss–Newton, not the fix.
fn bancroft_position(epoch: &GnssEpoch, opts: &LsqOptions) -> Option<Ecef> {
    // One pass over the usable rows: the normal matrix BᵀB (lower triangle, column-major)
    // and the right-hand sides Bᵀ1, Bᵀα; the two solves share its factor.
    let mut normal = [0.0; 16];
    let (mut u, mut v) = ([0.0; 4], [0.0; 4]);
    let mut n = 0;
    for m in usable(epoch, opts, &[]) {
        let s = m.sat_pos_m.0;
        let a = [s.x, s.y, s.z, m.pseudorange_m];
        let alpha = 0.5 * (s.norm_squared() - a[3] * a[3]);
        for j in 0..4 {
            for i in j..4 {
                normal[i + 4 * j] += a[i] * a[j];
            }
            u[j] += a[j];
            v[j] += a[j] * alpha;
        }
        n += 1;
    }
    if n < 4 || !kalman::cholesky_in_place(&mut normal, 4) {
        return None;
    }
    for b in [&mut u, &mut v] {
        kalman::solve_lower_in_place(&normal, b);
        kalman::solve_lower_transposed_in_place(&normal, b);
    }
    let lorentz = |x: &[f64; 4], y: &[f64; 4]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2] - x[3] * y[3];
    let (qa, qb, qc) = (lorentz(&u, &u), lorentz(&u, &v) - 1.0, lorentz(&v, &v));
    let disc = qb * qb - qa * qc;
    if disc.is_nan() || disc < 0.0 || qa == 0.0 {
        return None;
    }
    let root = disc.sqrt();
    // M y = u Λ + v: the position is its first three components.
    let position = |lambda: f64| Vector3::new(u[0], u[1], u[2]) * lambda + Vector3::new(v[0], v[1], v[2]);
    let from_surface = |r: &Vector3<f64>| (r.norm() - wgs84::A_M).abs();
    let candidates = [(-qb + root) / qa, (-qb - root) / qa].map(position);
    let best = if from_surface(&candidates[0]) <= from_surface(&candidates[1]) {
        candidates[0]
    } else {
        candidates[1]
    };
    best.iter().all(|x| x.is_finite()).then_some(Ecef(best))
}

/// `chi2_quantile(prob, dof)` (∞ where it is undefined), remembered per thread: the fix of
/// every epoch tests with the same few (probability, degrees of freedom), and each quantile
/// is a root search over the incomplete gamma function.
fn chi2_threshold(prob: f64, dof: f64) -> f64 {
    thread_local! {
        static KNOWN: std::cell::RefCell<Vec<((u64, u64), f64)>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let key = (prob.to_bits(), dof.to_bits());
    KNOWN.with(|known| {
        if let Some(&(_, q)) = known.borrow().iter().find(|(k, _)| *k == key) {
            return q;
        }
        let q = chi2_quantile(prob, dof).unwrap_or(f64::INFINITY);
        let mut known = known.borrow_mut();
        // A handful of satellite counts per probability; the bound only guards odd callers.
        if known.len() < 256 {
            known.push((key, q));
        }
        q
    })
}

fn usable<'a>(
    epoch: &'a GnssEpoch,
    opts: &LsqOptions,
    excluded: &'a [SatId],
) -> impl Iterator<Item = &'a crate::navigation::double_difference::CompensatedMeasurement> + Clone {
    let mask = opts.elevation_mask_rad;
    epoch.meas.iter().filter(move |m| {
        m.el_rad >= mask
            && m.pseudorange_m.is_finite()
            && m.sigma_pr_m > 0.0
            && m.sat_pos_m.iter().all(|v| v.is_finite())
            && !excluded.contains(&m.sat)
    })
}

/// Weighted residual sum of squares and the satellite with the largest normalized residual.
fn fix_residuals(
    epoch: &GnssEpoch,
    opts: &LsqOptions,
    fix: &PointFix,
    excluded: &[SatId],
) -> (f64, Option<SatId>) {
    let mut wss = 0.0;
    let mut worst: Option<(f64, SatId)> = None;
    for m in usable(epoch, opts, excluded) {
        let r = m.pseudorange_m - ((fix.pos_m.0 - m.sat_pos_m.0).norm() + fix.clock_m);
        let z2 = r * r / (m.sigma_pr_m.powi(2) + opts.extra_pr_sigma_m.powi(2));
        wss += z2;
        if worst.is_none_or(|(w, _)| z2 > w) {
            worst = Some((z2, m.sat));
        }
    }
    (wss, worst.map(|w| w.1))
}

fn fix_without(epoch: &GnssEpoch, opts: &LsqOptions, excluded: &[SatId]) -> Result<PointFix, LsqError> {
    let t = epoch.t;
    let use_ = usable(epoch, opts, excluded);
    let n = use_.clone().count();
    if n < 4 {
        return Err(LsqError::TooFewSatellites { t, available: n });
    }
    // H (column-major), the weights and the residuals in one buffer: one allocation per fix
    // instead of a matrix, two vectors and a solution vector per iteration.
    let mut buf = vec![0.0; 6 * n];
    let (h, rest) = buf.split_at_mut(4 * n);
    let (w, res) = rest.split_at_mut(n);
    for (wi, m) in w.iter_mut().zip(use_.clone()) {
        *wi = 1.0 / (m.sigma_pr_m.powi(2) + opts.extra_pr_sigma_m.powi(2));
    }
    h[3 * n..].fill(1.0);
    let mut pos = opts.initial_pos_m.map_or(Vector3::zeros(), |p| p.0);
    let mut clk = 0.0;
    let mut cov = None;
    for _ in 0..MAX_ITERATIONS {
        for (i, m) in use_.clone().enumerate() {
            let d = pos - m.sat_pos_m.0;
            let r = d.norm();
            let u = d / r;
            h[i] = u.x;
            h[i + n] = u.y;
            h[i + 2 * n] = u.z;
            res[i] = m.pseudorange_m - (r + clk);
        }
        // The covariance is an output of the last iteration only: a non-converged fix is
        // an error, so it is not needed before.
        let (dx, chol) = weighted_solve(h, w, res, t)?;
        pos += Vector3::new(dx[0], dx[1], dx[2]);
        clk += dx[3];
        // The norm of a dynamic vector, as the `DVector` solution had it (nalgebra sums
        // dynamic and fixed sizes in different orders).
        if DVectorView::from_slice(&dx, 4).norm() < 1e-4 {
            cov = Some(chol.covariance());
            break;
        }
    }
    let Some(cov) = cov.filter(|_| pos.iter().all(|v| v.is_finite())) else {
        return Err(LsqError::NoConvergence(t));
    };
    for (i, m) in use_.enumerate() {
        res[i] = m.pseudorange_m - ((pos - m.sat_pos_m.0).norm() + clk);
    }
    let rms = (DVectorView::from_slice(res, n).norm_squared() / n as f64).sqrt();
    let cov_pos = cov.fixed_view::<3, 3>(0, 0).into_owned();
    Ok(PointFix {
        t,
        pos_m: Ecef(pos),
        clock_m: clk,
        cov_pos_m2: cov_pos,
        vel_m_s: None,
        cov_vel_m2_s2: None,
        sats_used: n,
        rms_residual_m: rms,
        excluded: Vec::new(),
    })
}

/// Gauss–Newton iterations of the position fix before it counts as not converged.
const MAX_ITERATIONS: usize = 20;

/// Velocity and clock drift at the converged position `pos_m` from the range rates of the
/// satellites the position used: ρ̇ = κ 1^s·(v − v^s) + c·ḃ  →  ρ̇ + κ 1^s·v^s = κ 1^s·v + c·ḃ,
/// with the light-time factor κ of `double_difference::range_rate_factor`. `None` with fewer
/// than four Doppler measurements or a degenerate geometry.
fn velocity_fix(
    epoch: &GnssEpoch,
    opts: &LsqOptions,
    excluded: &[SatId],
    pos_m: &Vector3<f64>,
) -> (Option<Ecef>, Option<Matrix3<f64>>) {
    let pos = *pos_m;
    let dop = usable(epoch, opts, excluded)
        .filter(|m| m.range_rate_m_s.is_some_and(f64::is_finite) && m.sigma_rr_m_s > 0.0);
    let k = dop.clone().count();
    if k < 4 {
        return (None, None);
    }
    let mut buf = vec![0.0; 6 * k];
    let (h, rest) = buf.split_at_mut(4 * k);
    let (wv, y) = rest.split_at_mut(k);
    for (i, m) in dop.enumerate() {
        wv[i] = 1.0 / (m.sigma_rr_m_s.powi(2) + opts.extra_rr_sigma_m_s.powi(2));
        let u = (pos - m.sat_pos_m.0).normalize();
        let ku =
            u * crate::navigation::double_difference::range_rate_factor(&u, &m.sat_pos_m, &m.sat_vel_m_s);
        h[i] = ku.x;
        h[i + k] = ku.y;
        h[i + 2 * k] = ku.z;
        h[i + 3 * k] = 1.0;
        y[i] = m.range_rate_m_s.unwrap_or(0.0) + ku.dot(&m.sat_vel_m_s.0);
    }
    match weighted_solve(h, wv, y, epoch.t) {
        Ok((v, chol)) => {
            let c = chol.covariance();
            (Some(Ecef::new(v[0], v[1], v[2])), Some(c.fixed_view::<3, 3>(0, 0).into_owned()))
        }
        Err(_) => (None, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::double_difference::CompensatedMeasurement;
    use crate::types::frames::Geodetic;
    use nalgebra::{DMatrix, DVector};
    use proptest::prelude::*;

    /// Nine satellites around a site, noise-free pseudoranges but for `outliers_m` added to
    /// the first ones (σ 0.5 m stated, 1 m extra in the fix).
    fn epoch_with_outliers(outliers_m: &[f64]) -> (GnssEpoch, Ecef) {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let p0 = site.to_ecef();
        let mut azel = crate::navigation::test_sky::AZEL_DEG.to_vec();
        azel.push((130.0, 15.0));
        let meas = crate::navigation::test_sky::satellites_around(&site, &azel)
            .into_iter()
            .enumerate()
            .map(|(i, (sat, sp, e))| CompensatedMeasurement {
                sat,
                pseudorange_m: (p0.0 - sp.0).norm() + 50.0 + outliers_m.get(i).copied().unwrap_or(0.0),
                range_rate_m_s: None,
                sat_pos_m: sp,
                sat_vel_m_s: Ecef::zeros(),
                el_rad: e,
                cn0_dbhz: None,
                sigma_pr_m: 0.5,
                sigma_rr_m_s: 0.05,
                correction_age_s: None,
            })
            .collect();
        (GnssEpoch { t: GpsTime::from_week_tow(2100, 0.0), meas }, p0)
    }

    /// Two outliers, 12 m and 3 m: leaving out the 12 m one passes the χ² test with the 3 m one
    /// still in (the first stage that passes, metres off); the most consistent subset over
    /// one and two exclusions leaves out both and is exact.
    #[test]
    fn the_most_consistent_exclusion_drops_both_outliers() {
        let (epoch, truth) = epoch_with_outliers(&[12.0, 3.0]);
        let first = LsqOptions { most_consistent_exclusion: false, ..LsqOptions::default() };
        let f1 = single_epoch_position_fix(&epoch, &first).unwrap();
        let f2 = single_epoch_position_fix(&epoch, &LsqOptions::default()).unwrap();
        let (e1, e2) = ((f1.pos_m.0 - truth.0).norm(), (f2.pos_m.0 - truth.0).norm());
        assert_eq!(f1.excluded.len(), 1, "first passing stage: {:?}, {e1} m", f1.excluded);
        assert!(e1 > 0.5, "one exclusion left the 3 m outlier in: {e1} m");
        let mut ex = f2.excluded.clone();
        ex.sort();
        assert_eq!(ex, vec![SatId::gps(1).unwrap(), SatId::gps(2).unwrap()], "{e2} m");
        assert!(e2 < 1e-3, "{e2} m");
    }

    /// The position fix as it was written before session 15, with `DMatrix`/`DVector`
    /// storage allocated per iteration and the `DMatrix` form of the normal equations:
    /// the reference the slice form must equal bit for bit.
    fn fix_without_dmatrix(epoch: &GnssEpoch, opts: &LsqOptions) -> Result<PointFix, LsqError> {
        let t = epoch.t;
        let use_: Vec<_> = usable(epoch, opts, &[]).collect();
        if use_.len() < 4 {
            return Err(LsqError::TooFewSatellites { t, available: use_.len() });
        }
        let n = use_.len();
        let w = DVector::from_iterator(
            n,
            use_.iter().map(|m| 1.0 / (m.sigma_pr_m.powi(2) + opts.extra_pr_sigma_m.powi(2))),
        );
        let mut pos = opts.initial_pos_m.map_or(Vector3::zeros(), |p| p.0);
        let mut clk = 0.0;
        let mut cov = None;
        let mut res = DVector::zeros(n);
        let mut h = DMatrix::zeros(n, 4);
        for _ in 0..MAX_ITERATIONS {
            for (i, m) in use_.iter().enumerate() {
                let d = pos - m.sat_pos_m.0;
                let r = d.norm();
                let u = d / r;
                h[(i, 0)] = u.x;
                h[(i, 1)] = u.y;
                h[(i, 2)] = u.z;
                h[(i, 3)] = 1.0;
                res[i] = m.pseudorange_m - (r + clk);
            }
            let hw = DMatrix::from_fn(n, 4, |i, j| h[(i, j)] * w[i]);
            let Some(chol) = (hw.transpose() * &h).cholesky() else { return Err(LsqError::Singular(t)) };
            let dx = chol.solve(&(hw.transpose() * &res));
            pos += Vector3::new(dx[0], dx[1], dx[2]);
            clk += dx[3];
            if dx.norm() < 1e-4 {
                cov = Some(chol.inverse());
                break;
            }
        }
        let Some(cov) = cov.filter(|_| pos.iter().all(|v| v.is_finite())) else {
            return Err(LsqError::NoConvergence(t));
        };
        for (i, m) in use_.iter().enumerate() {
            res[i] = m.pseudorange_m - ((pos - m.sat_pos_m.0).norm() + clk);
        }
        let rms = (res.norm_squared() / n as f64).sqrt();
        Ok(PointFix {
            t,
            pos_m: Ecef(pos),
            clock_m: clk,
            cov_pos_m2: cov.fixed_view::<3, 3>(0, 0).into_owned(),
            vel_m_s: None,
            cov_vel_m2_s2: None,
            sats_used: n,
            rms_residual_m: rms,
            excluded: Vec::new(),
        })
    }

    proptest! {
        /// From the closed-form start the Gauss–Newton reaches the Earth-centre start's fix:
        /// the same satellites and exclusions, the position within a micrometre and the
        /// clock within ten (each stops at a step under 0.1 mm, from metres and from 6 400 km
        /// away), the covariance to rounding; the closed form itself within metres of the
        /// fix (pseudorange errors of metres, outliers of tens, a clock of tens of km).
        #[test]
        fn closed_form_start_converges_to_the_earth_centre_fix(
            errs in proptest::collection::vec(-5.0f64..5.0, 10),
            n in 4usize..11,
            clock_m in -5e4f64..5e4,
            outlier_m in proptest::option::of(10.0f64..40.0),
        ) {
            let (mut epoch, _) = epoch_with_outliers(&[]);
            epoch.meas.truncate(n);
            for (m, e) in epoch.meas.iter_mut().zip(&errs) {
                m.pseudorange_m += clock_m + e;
            }
            if let Some(o) = outlier_m {
                epoch.meas[1].pseudorange_m += o;
            }
            let opts = LsqOptions::default();
            let start = bancroft_position(&epoch, &opts);
            let (got, want) =
                (single_epoch_position_fix_closed_form_start(&epoch, &opts), single_epoch_position_fix(&epoch, &opts));
            match (got, want) {
                (Ok(a), Ok(b)) => {
                    let start = start.expect("a closed form where the fix exists");
                    prop_assert!((start.0 - b.pos_m.0).norm() < 200.0, "start {} m off", (start.0 - b.pos_m.0).norm());
                    prop_assert!((a.pos_m.0 - b.pos_m.0).norm() < 1e-6, "{} m", (a.pos_m.0 - b.pos_m.0).norm());
                    prop_assert!((a.clock_m - b.clock_m).abs() < 1e-5);
                    prop_assert!((a.cov_pos_m2 - b.cov_pos_m2).abs().max() < 1e-9 * b.cov_pos_m2.abs().max());
                    prop_assert!((a.rms_residual_m - b.rms_residual_m).abs() < 1e-6);
                    prop_assert_eq!(a.sats_used, b.sats_used);
                    prop_assert_eq!(a.excluded, b.excluded);
                }
                (a, b) => prop_assert_eq!(a.is_err(), b.is_err()),
            }
        }
    }

    proptest! {
        /// The allocation-free fix equals the `DMatrix` one bit for bit (position, clock,
        /// covariance, RMS), from the Earth's centre and from a guess metres off, with
        /// pseudorange errors of metres and a receiver clock of tens of kilometres, on 4–10
        /// satellites with some under the mask.
        #[test]
        fn the_slice_fix_equals_the_dmatrix_fix_bit_for_bit(
            errs in proptest::collection::vec(-5.0f64..5.0, 10),
            n in 4usize..11,
            clock_m in -5e4f64..5e4,
            guess in proptest::option::of(proptest::array::uniform3(-30.0f64..30.0)),
        ) {
            let (mut epoch, truth) = epoch_with_outliers(&[]);
            epoch.meas.truncate(n);
            for (m, e) in epoch.meas.iter_mut().zip(&errs) {
                m.pseudorange_m += clock_m + e;
            }
            let opts = LsqOptions {
                initial_pos_m: guess.map(|g| Ecef::new(truth.x + g[0], truth.y + g[1], truth.z + g[2])),
                ..LsqOptions::default()
            };
            let (got, want) = (fix_without(&epoch, &opts, &[]), fix_without_dmatrix(&epoch, &opts));
            match (got, want) {
                (Ok(a), Ok(b)) => {
                    prop_assert_eq!(a.pos_m.0.map(f64::to_bits), b.pos_m.0.map(f64::to_bits));
                    prop_assert_eq!(a.clock_m.to_bits(), b.clock_m.to_bits());
                    prop_assert_eq!(a.cov_pos_m2.map(f64::to_bits), b.cov_pos_m2.map(f64::to_bits));
                    prop_assert_eq!(a.rms_residual_m.to_bits(), b.rms_residual_m.to_bits());
                    prop_assert_eq!(a.sats_used, b.sats_used);
                }
                (a, b) => prop_assert_eq!(a, b),
            }
        }
    }

    proptest! {
        /// The stack normal equations give nalgebra's `DMatrix` solution and covariance bit
        /// for bit (the formulation they replace), for 4–14 rows; a rank-deficient H is
        /// refused by both.
        #[test]
        fn weighted_solve_equals_the_dmatrix_formulation_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 64),
            n in 4usize..15,
            degenerate in proptest::bool::ANY,
        ) {
            let h = DMatrix::from_fn(n, 4, |i, j| if j == 3 { 1.0 } else { v[(3 * i + j) % 64] });
            let h = if degenerate { DMatrix::from_fn(n, 4, |i, j| if j == 2 { h[(i, 1)] } else { h[(i, j)] }) } else { h };
            let w = DVector::from_fn(n, |i, _| 0.5 + v[(7 * i + 5) % 64].abs());
            let y = DVector::from_fn(n, |i, _| 1e3 * v[(11 * i + 1) % 64]);
            let t = GpsTime::from_week_tow(2100, 0.0);
            let hw = DMatrix::from_fn(n, 4, |i, j| h[(i, j)] * w[i]);
            let reference = (hw.transpose() * &h).cholesky();
            match (weighted_solve(h.as_slice(), w.as_slice(), y.as_slice(), t), reference) {
                (Ok((x, factor)), Some(chol)) => {
                    let x0 = chol.solve(&(hw.transpose() * &y));
                    let c0 = chol.inverse();
                    let c = factor.covariance();
                    for (a, b) in x.iter().zip(x0.iter()) {
                        prop_assert_eq!(a.to_bits(), b.to_bits());
                    }
                    for (a, b) in c.iter().zip(c0.iter()) {
                        prop_assert_eq!(a.to_bits(), b.to_bits());
                    }
                }
                (Err(LsqError::Singular(_)), None) => {}
                (mine, theirs) => prop_assert!(false, "{:?} against {:?}", mine.map(|r| r.0), theirs.is_some()),
            }
        }
    }
}
