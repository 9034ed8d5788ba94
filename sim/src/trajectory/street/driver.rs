//! The driver's speed fluctuation on the route's cruise segments: "acceleration noise".
//!
//! A human driver does not hold a cruise speed exactly: the spread of a car's acceleration in
//! steady driving is the traffic engineer's *acceleration noise*, the RMS of the acceleration
//! about its mean (Herman, Montroll, Potts & Rothery 1959, "Traffic dynamics: analysis of
//! stability in car following", *Operations Research* 7(1); Jones & Potts 1962, "The
//! measurement of acceleration noise — a traffic parameter", *Operations Research* 10(6)),
//! of the order of 0.1 m/s² in free-flowing traffic and larger in congestion. Residuals of
//! car-following fits to modern drone trajectories (the HighD data) are of the same order,
//! about 0.2 m/s² including the car-following response, correlated over a few seconds
//! (Zhang & Sun, MA-IDM, https://chengyuan-zhang.github.io/traffic-sim/models.html).
//!
//! ## Model
//! On each cruise primitive of a straight pass the displacement from the planned motion is a
//! sum of `N` sinusoids, δs(u) = Σ aₖ cos ωₖu + bₖ sin ωₖu (u from the segment's midpoint),
//! whose periods are drawn once per route, one in each of `N` equal logarithmic sub-bands of
//! `accel_noise_period_s` (5–60 s by default: slower than the car's throttle response,
//! faster than the cruise segments are long). With independent Gaussian coefficients this
//! is a stationary Gaussian process with equal acceleration variance per sub-band.
//! The planner's motion must be met exactly at both ends (position, speed, acceleration and
//! jerk: the lights, stops and U-turns stay where and when it put them, and the IMU truth,
//! which uses the jerk, stays continuous), so each segment's coefficients are drawn from
//! that process *conditioned* on the eight end constraints δs = δs' = δs'' = δs''' = 0 at
//! both ends: an exact Gaussian conditioning, which in whitened coordinates is the
//! orthogonal projection of a standard normal draw off the constraints' row space. The
//! conditioned process keeps the stationary one's band (no window's own frequencies) and
//! fades towards the segment ends on its own correlation scale. Each segment is then scaled
//! so that its expected mean-square acceleration is `accel_noise_m_s2²` (the configured
//! value is the acceleration noise of the cruise segments), and scaled down further, if
//! needed, so that the speed stays within [v/2, 1.01 × the speed limit]
//! ([`SPEED_LIMIT_MARGIN`]) by the rigorous bound |δv| ≤ Σ ωₖ √(aₖ² + bₖ²).
//!
//! Cruises shorter than twice the shortest period carry no fluctuation: such a segment is
//! a pause between two speed changes, and the conditioned process would be nearly empty.
//! U-turns (planned at the lateral-acceleration limit) and holds carry none either.
//!
//! Limitations: the fluctuation is independent from segment to segment and of the road
//! (no grade-dependent speed loss); the car-following part of the acceleration noise in
//! dense traffic is not modelled beyond the seeded slow zones.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;

/// Number of sinusoids of the driver's spectrum: 2N = 24 coefficients per segment, 16 of
/// them left free by the 8 end constraints.
const COMPONENTS: usize = 12;

/// How far the fluctuation may take the speed over the limit, as a fraction of it: 1 %, a
/// speedometer's reading error rather than a driver speeding (the route's own check of its
/// limits, `tests/acceptance/street_route.rs`, allows the same).
pub(super) const SPEED_LIMIT_MARGIN: f64 = 0.01;

/// The route's driver spectrum: the angular frequencies of its sinusoids, rad/s.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct DriverSpectrum {
    omega_rad_s: [f64; COMPONENTS],
    /// RMS acceleration of the stationary process, m/s².
    accel_rms_m_s2: f64,
    /// Shortest cruise that carries a fluctuation, s.
    min_cruise_s: f64,
}

/// The fluctuation on one cruise segment: δs(τ) = Σ aₖ cos ωₖu + bₖ sin ωₖu with
/// u = τ − τ_mid.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SpeedFluctuation {
    /// Midpoint of the segment in its local time, s.
    mid_s: f64,
    /// Per sinusoid: (ω rad/s, a m, b m).
    terms: [(f64, f64, f64); COMPONENTS],
    /// The sinusoids' phases at anchors across the segment, for [`SpeedFluctuation::eval`].
    anchors: PhaseAnchors,
}

/// The coefficients of the sinusoids rotated to anchor times `u_j = j·step_s` across a
/// segment, so that the fluctuation at any u near an anchor needs only the sine and cosine
/// of a small angle ω(u − u_j) (angle addition, exact in real arithmetic):
/// a cos ω(u_j + r) + b sin ω(u_j + r) = A_j cos ωr + B_j sin ωr with A_j = a cos ωu_j +
/// b sin ωu_j, B_j = b cos ωu_j − a sin ωu_j, and b cos − a sin at u = B_j cos ωr − A_j sin ωr.
/// The anchors' sines and cosines are the library's, so no error accumulates from anchor to
/// anchor (each u is a pure function of its nearest anchor, not of earlier evaluations); the
/// small angle's by Taylor series. This replaces [`COMPONENTS`] `sin_cos` calls per route
/// evaluation (one per 200 Hz IMU sample, four near breakpoints) by a polynomial that
/// vectorizes across the sinusoids (BENCHMARKS.md, session 13).
#[derive(Debug, Clone, PartialEq)]
struct PhaseAnchors {
    /// Anchor spacing: a power of two (so u_j and u − u_j are exact) at most
    /// [`MAX_SMALL_ANGLE_RAD`] · 2 / ω_max, so |ωr| ≤ [`MAX_SMALL_ANGLE_RAD`], s.
    step_s: f64,
    /// `1 / step_s` (exact), 1/s.
    per_step: f64,
    /// Index j of the first anchor (u_j ≤ −h).
    first: i64,
    /// ω of each sinusoid and its square and cube, for the derivatives.
    omega: [[f64; COMPONENTS]; 3],
    /// Per anchor from `first` on: (A_j, B_j) of every sinusoid.
    rotated: Vec<[[f64; COMPONENTS]; 2]>,
}

/// Largest |ω (u − u_j)| of an anchored evaluation, rad: the Taylor series below are then
/// accurate to 2.4·10⁻¹⁸ (sine, next term x¹³/13!) and 4.3·10⁻²⁰ (cosine, x¹⁴/14!), far
/// below a double's rounding of values near 1.
pub(super) const MAX_SMALL_ANGLE_RAD: f64 = 0.25;

/// Taylor coefficients of sin x / x − 1 in x² (−1/3!, 1/5!, …, −1/11!).
pub(super) const SIN_SERIES: [f64; 5] =
    [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5_040.0, 1.0 / 362_880.0, -1.0 / 39_916_800.0];
/// Taylor coefficients of (cos x − 1) / x² in x² (−1/2!, 1/4!, …, 1/12!).
pub(super) const COS_SERIES: [f64; 6] =
    [-0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40_320.0, -1.0 / 3_628_800.0, 1.0 / 479_001_600.0];

/// Horner's rule for Σ cᵢ yⁱ.
pub(super) fn horner(c: &[f64], y: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * y + ci)
}

/// `x.sin_cos()` for |x| ≤ [`MAX_SMALL_ANGLE_RAD`] by the series above (within a rounding
/// or two of the library's, ≈ 75 instructions fewer than the library call in callgrind),
/// the library's beyond. For the car's pitch and roll and their halves (hundredths of a
/// radian), evaluated at every 200 Hz IMU sample.
pub(super) fn sin_cos_small(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() > MAX_SMALL_ANGLE_RAD {
        return x.sin_cos();
    }
    let x2 = x * x;
    (x + x * x2 * horner(&SIN_SERIES, x2), 1.0 + x2 * horner(&COS_SERIES, x2))
}

impl PhaseAnchors {
    /// Anchors covering u ∈ [−`half_s`, `half_s`] (and half a step beyond) for `terms`;
    /// none (every evaluation direct) if the segment would need more than `MAX_ANCHORS`.
    fn new(terms: &[(f64, f64, f64); COMPONENTS], half_s: f64) -> Self {
        /// Bounds the table (192 bytes an anchor); a validated configuration (shortest
        /// period ≥ 2 s: step ≥ 1/8 s) reaches it only on a single cruise of 35 h.
        const MAX_ANCHORS: f64 = 1e6;
        let omega_max = terms.iter().map(|t| t.0.abs()).fold(0.0, f64::max);
        let omega = [terms.map(|t| t.0), terms.map(|t| t.0 * t.0), terms.map(|t| t.0 * t.0 * t.0)];
        let limit_s = 2.0 * MAX_SMALL_ANGLE_RAD / omega_max;
        let none = Self { step_s: 0.0, per_step: 0.0, first: 0, omega, rotated: Vec::new() };
        if !(limit_s.is_finite() && limit_s > 0.0 && half_s.is_finite() && half_s >= 0.0) {
            return none;
        }
        // The largest power of two ≤ limit_s.
        let step_s = 2f64.powi(limit_s.log2().floor() as i32);
        let count = 2.0 * (half_s / step_s).ceil() + 1.0;
        if !(step_s > 0.0 && count <= MAX_ANCHORS) {
            return none;
        }
        let last = (half_s / step_s).ceil() as i64;
        let rotated = (-last..=last)
            .map(|j| {
                let u = j as f64 * step_s;
                let mut ab = [[0.0; COMPONENTS]; 2];
                for (k, &(w, a, b)) in terms.iter().enumerate() {
                    let (sn, cs) = (w * u).sin_cos();
                    ab[0][k] = a * cs + b * sn;
                    ab[1][k] = b * cs - a * sn;
                }
                ab
            })
            .collect();
        Self { step_s, per_step: 1.0 / step_s, first: -last, omega, rotated }
    }

    /// (δs, δṡ, δs̈, δs⃛) at `u_s` from the nearest anchor, or `None` outside the table.
    fn eval(&self, u_s: f64) -> Option<[f64; 4]> {
        let x = u_s * self.per_step;
        // Nearest integer by truncation (a conversion instruction; `round` is a library call
        // on the baseline x86-64 target); NaN and values beyond the table fail the lookup.
        if x.is_nan() || x.abs() >= 1e15 {
            return None;
        }
        let j = (x + 0.5f64.copysign(x)) as i64;
        let ab = self.rotated.get(usize::try_from(j - self.first).ok()?)?;
        let r = u_s - j as f64 * self.step_s;
        let (mut c0, mut s0) = ([0.0; COMPONENTS], [0.0; COMPONENTS]);
        for k in 0..COMPONENTS {
            let x = self.omega[0][k] * r;
            let x2 = x * x;
            let sn = x + x * x2 * horner(&SIN_SERIES, x2);
            let cs = 1.0 + x2 * horner(&COS_SERIES, x2);
            c0[k] = ab[0][k] * cs + ab[1][k] * sn;
            s0[k] = ab[1][k] * cs - ab[0][k] * sn;
        }
        let mut out = [0.0; 4];
        for k in 0..COMPONENTS {
            out[0] += c0[k];
            out[1] += self.omega[0][k] * s0[k];
            out[2] -= self.omega[1][k] * c0[k];
            out[3] -= self.omega[2][k] * s0[k];
        }
        Some(out)
    }
}

impl SpeedFluctuation {
    /// The fluctuation with coefficients `terms` on a segment of midpoint `mid_s`.
    fn new(mid_s: f64, terms: [(f64, f64, f64); COMPONENTS]) -> Self {
        Self { mid_s, terms, anchors: PhaseAnchors::new(&terms, mid_s) }
    }

    /// (δs, δṡ, δs̈, δs⃛) at local time `tau_s` of the segment: from the phase anchors
    /// inside the segment, directly (one `sin_cos` per sinusoid) elsewhere.
    pub(super) fn eval(&self, tau_s: f64) -> [f64; 4] {
        let u = tau_s - self.mid_s;
        self.anchors.eval(u).unwrap_or_else(|| self.eval_direct(tau_s))
    }

    /// (δs, δṡ, δs̈, δs⃛) at local time `tau_s`, each sinusoid's phase by the library's
    /// `sin_cos`.
    fn eval_direct(&self, tau_s: f64) -> [f64; 4] {
        let u = tau_s - self.mid_s;
        let mut out = [0.0; 4];
        for &(w, a, b) in &self.terms {
            let (sn, cs) = (w * u).sin_cos();
            let (c0, s0) = (a * cs + b * sn, b * cs - a * sn);
            out[0] += c0;
            out[1] += w * s0;
            out[2] -= w * w * c0;
            out[3] -= w * w * w * s0;
        }
        out
    }

    /// Upper bound of |δṡ| over all time, m/s.
    #[cfg(test)]
    fn speed_bound_m_s(&self) -> f64 {
        speed_bound_m_s(&self.terms)
    }

    /// Mean of δs̈² over the segment [0, `dur_s`] (exact, from the coefficients), m²/s⁴.
    #[cfg(test)]
    pub(super) fn mean_square_accel(&self, dur_s: f64) -> f64 {
        let h = 0.5 * dur_s;
        let coef: Vec<(f64, f64, f64)> =
            self.terms.iter().map(|&(w, a, b)| (w, -w * w * a, -w * w * b)).collect();
        let mut acc = 0.0;
        for &(wi, ai, bi) in &coef {
            for &(wj, aj, bj) in &coef {
                let (cc, ss) = cos_sin_integrals(wi, wj, h);
                acc += ai * aj * cc + bi * bj * ss;
            }
        }
        acc / dur_s
    }
}

/// Upper bound of |δṡ| = |Σ ωₖ(bₖ cos ωₖu − aₖ sin ωₖu)| over all time, m/s.
fn speed_bound_m_s(terms: &[(f64, f64, f64); COMPONENTS]) -> f64 {
    terms.iter().map(|&(w, a, b)| w * a.hypot(b)).sum()
}

/// (∫ cos ωᵢu cos ωⱼu du, ∫ sin ωᵢu sin ωⱼu du) over u ∈ [−h, h] (the cos·sin cross terms
/// vanish on a symmetric interval).
fn cos_sin_integrals(wi: f64, wj: f64, h: f64) -> (f64, f64) {
    // ∫ cos cu du over [−h, h] / 2 = sin(ch)/c, → h as c → 0.
    let half = |c: f64| if c.abs() * h < 1e-9 { h } else { (c * h).sin() / c };
    let (m, p) = (half(wi - wj), half(wi + wj));
    (m + p, m - p)
}

impl DriverSpectrum {
    /// The spectrum of one route: one period in each of [`COMPONENTS`] equal logarithmic
    /// sub-bands of [`period_s`](super::RouteConfigRaw::accel_noise_period_s).
    pub(super) fn draw(accel_rms_m_s2: f64, [t_min_s, t_max_s]: [f64; 2], rng: &mut impl Rng) -> Self {
        let ratio = t_max_s / t_min_s;
        let mut omega_rad_s = [0.0; COMPONENTS];
        for (k, w) in omega_rad_s.iter_mut().enumerate() {
            let x = (k as f64 + rng.random::<f64>()) / COMPONENTS as f64;
            *w = std::f64::consts::TAU / (t_min_s * ratio.powf(x));
        }
        Self { omega_rad_s, accel_rms_m_s2, min_cruise_s: 2.0 * t_min_s }
    }

    /// The fluctuation of a cruise of `dur_s` at `v_m_s` under the speed limit
    /// `limit_m_s`, or `None` if the cruise is too short.
    pub(super) fn segment(
        &self,
        dur_s: f64,
        v_m_s: f64,
        limit_m_s: f64,
        rng: &mut impl Rng,
    ) -> Option<SpeedFluctuation> {
        if dur_s < self.min_cruise_s || self.accel_rms_m_s2 == 0.0 {
            return None;
        }
        let n = 2 * COMPONENTS;
        // Whitened basis: column 2k is cos ωₖu, 2k+1 sin ωₖu, each scaled by its stationary
        // displacement σ (unit total acceleration variance, equal per sinusoid).
        let sigma = |k: usize| 1.0 / ((COMPONENTS as f64).sqrt() * self.omega_rad_s[k].powi(2));
        let h = 0.5 * dur_s;
        // Constraint rows (normalised): derivative d ∈ 0..4 of δs at u = ±h.
        let mut c_t = DMatrix::<f64>::zeros(n, 8);
        for (r, (u, d)) in [-h, h].into_iter().flat_map(|u| (0..4).map(move |d| (u, d))).enumerate() {
            for k in 0..COMPONENTS {
                let w = self.omega_rad_s[k];
                let phase = w * u + d as f64 * std::f64::consts::FRAC_PI_2;
                let scale = w.powi(d) * sigma(k);
                c_t[(2 * k, r)] = scale * phase.cos();
                c_t[(2 * k + 1, r)] = scale * phase.sin();
            }
            let norm = c_t.column(r).norm();
            c_t.column_mut(r).unscale_mut(norm);
        }
        let q = c_t.qr().q();
        let z = DVector::<f64>::from_fn(n, |_, _| rng.sample(StandardNormal));
        // z − Q Qᵀ z, twice (re-orthogonalisation keeps the constraints at rounding level).
        let mut zc = &z - &q * (q.transpose() * &z);
        zc -= &q * (q.transpose() * &zc);
        let mut terms: [(f64, f64, f64); COMPONENTS] =
            std::array::from_fn(|k| (self.omega_rad_s[k], sigma(k) * zc[2 * k], sigma(k) * zc[2 * k + 1]));
        // Expected mean-square acceleration over the segment: tr(P G) with P = I − QQᵀ and
        // G the Gram matrix of the whitened acceleration basis, from the same formula as a
        // realisation's (E[zcᵀ G zc] = tr(P G) = Σᵢ (P G)ᵢᵢ).
        let mut g = DMatrix::<f64>::zeros(n, n);
        for i in 0..COMPONENTS {
            for j in 0..COMPONENTS {
                let (wi, wj) = (self.omega_rad_s[i], self.omega_rad_s[j]);
                let (cc, ss) = cos_sin_integrals(wi, wj, h);
                let s = (wi * wi * sigma(i)) * (wj * wj * sigma(j)) / dur_s;
                g[(2 * i, 2 * j)] = s * cc;
                g[(2 * i + 1, 2 * j + 1)] = s * ss;
            }
        }
        let p = DMatrix::<f64>::identity(n, n) - &q * q.transpose();
        let expected_ms = (&p * &g).trace();
        if expected_ms.is_nan() || expected_ms <= 0.0 {
            return None;
        }
        let mut gain = self.accel_rms_m_s2 / expected_ms.sqrt();
        let allowed = (0.5 * v_m_s).min((1.0 + SPEED_LIMIT_MARGIN) * limit_m_s - v_m_s).max(0.0);
        let bound = gain * speed_bound_m_s(&terms);
        if bound > allowed {
            gain *= allowed / bound;
        }
        for t in &mut terms {
            t.1 *= gain;
            t.2 *= gain;
        }
        Some(SpeedFluctuation::new(h, terms))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn segment_meets_the_plan_at_both_ends_and_is_smooth_inside() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let sp = DriverSpectrum::draw(0.1, [5.0, 60.0], &mut rng);
        for dur in [10.0, 17.3, 42.0, 120.0, 400.0] {
            let f = sp.segment(dur, 12.0, 17.88, &mut rng).expect("long enough");
            for tau in [0.0, dur] {
                let e = f.eval(tau);
                // Position to 10 nm, speed, acceleration and jerk to rounding.
                assert!(e[0].abs() < 1e-8, "dur {dur}, τ {tau}: δs {}", e[0]);
                for (d, x) in e.iter().enumerate().skip(1) {
                    assert!(x.abs() < 1e-9, "dur {dur}, τ {tau}: derivative {d} = {x}");
                }
            }
            // Each of δṡ, δs̈, δs⃛ is the derivative of the one before (central differences).
            let h = 1e-4;
            for i in 1..20 {
                let tau = dur * i as f64 / 20.0;
                let (a, b, c) = (f.eval(tau - h), f.eval(tau + h), f.eval(tau));
                for d in 0..3 {
                    let fd = (b[d] - a[d]) / (2.0 * h);
                    assert!((fd - c[d + 1]).abs() < 1e-6, "dur {dur}, τ {tau}, d {d}: {fd} vs {}", c[d + 1]);
                }
            }
            assert!(f.speed_bound_m_s() <= 6.0 + 1e-12, "half the speed at most");
        }
        assert!(sp.segment(9.9, 12.0, 17.88, &mut rng).is_none(), "shorter than two shortest periods");
        let off = DriverSpectrum::draw(0.0, [5.0, 60.0], &mut rng);
        assert!(off.segment(100.0, 12.0, 17.88, &mut rng).is_none());
    }

    /// The anchored evaluation against the direct one (the library's `sin_cos` of every
    /// phase), relative to each derivative's scale Σ ωₖᵈ (|aₖ| + |bₖ|): on segments from the
    /// shortest to a 20-minute cruise, of the default band and of the widest one the
    /// configuration allows, at every anchor's two half-way points (the largest small angle)
    /// and at random times. Both evaluations round each phase ωu (the direct one) or ωu_j and
    /// ωr (the anchored one) to half an ulp of at most ω_max·h, so they may differ by an ulp
    /// of that phase; the sums of 12 rounded terms add a few ε more. With ω_max·h from
    /// 6 rad (the shortest segment: 8.9·10⁻¹⁶) to 10³ rad (1.1·10⁻¹³) this bound is tight
    /// where the segments are short: a sine series two terms shorter (x⁷/7! last, an error
    /// of up to 1.6·10⁻¹³) exceeds it by 2.4 times on the shortest segment.
    #[test]
    fn anchored_evaluation_equals_the_direct_one_to_rounding() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut worst = 0.0f64;
        let mut anchored = 0usize;
        for band in [[5.0, 60.0], [2.0, 300.0]] {
            let sp = DriverSpectrum::draw(0.3, band, &mut rng);
            for dur in [2.0 * band[0], 17.3, 42.0, 120.0, 400.0, 1_200.0] {
                let f = sp.segment(dur, 12.0, 17.88, &mut rng).expect("long enough");
                let scale: [f64; 4] = std::array::from_fn(|d| {
                    f.terms.iter().map(|&(w, a, b)| w.powi(d as i32) * (a.abs() + b.abs())).sum()
                });
                let max_phase = f.terms.iter().map(|t| t.0).fold(0.0, f64::max) * f.mid_s;
                let tolerance = (max_phase.next_up() - max_phase) + 16.0 * f64::EPSILON;
                let step = f.anchors.step_s;
                assert!(step > 0.0 && !f.anchors.rotated.is_empty(), "dur {dur}: no anchors");
                let halfway = (0..f.anchors.rotated.len()).flat_map(|i| {
                    [-0.5, 0.5].map(|e| f.mid_s + ((f.anchors.first + i as i64) as f64 + e) * step)
                });
                let random = (0..20_000).map(|_| rng.random::<f64>() * dur);
                for tau in
                    halfway.chain(random).chain([0.0, dur, f.mid_s]).filter(|t| (0.0..=dur).contains(t))
                {
                    let (got, want) = (f.eval(tau), f.eval_direct(tau));
                    anchored += usize::from(f.anchors.eval(tau - f.mid_s).is_some());
                    for d in 0..4 {
                        let rel = (got[d] - want[d]).abs() / scale[d];
                        worst = worst.max(rel / tolerance);
                        assert!(
                            rel <= tolerance,
                            "dur {dur}, τ {tau}, d {d}: {} vs {} ({rel:e} > {tolerance:e})",
                            got[d],
                            want[d]
                        );
                    }
                }
            }
        }
        assert!(anchored > 100_000, "{anchored} anchored evaluations");
        eprintln!("largest deviation: {worst:.3} of the bound");
    }

    /// Outside its table (beyond the segment by more than half a step, NaN) the fluctuation
    /// is evaluated directly, bit for bit.
    #[test]
    fn evaluation_outside_the_anchors_is_the_direct_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sp = DriverSpectrum::draw(0.1, [5.0, 60.0], &mut rng);
        let f = sp.segment(50.0, 12.0, 17.88, &mut rng).expect("long enough");
        for tau in [-1.0, 51.0, 1e300, -1e300, f64::INFINITY] {
            assert!(f.anchors.eval(tau - f.mid_s).is_none(), "τ {tau}");
            assert_eq!(format!("{:?}", f.eval(tau)), format!("{:?}", f.eval_direct(tau)), "τ {tau}");
        }
        assert!(f.eval(f64::NAN).iter().all(|x| x.is_nan()));
    }

    #[test]
    fn mean_square_acceleration_matches_its_expectation() {
        // Over many segments of one length, the sample mean of the per-segment mean-square
        // acceleration is the configured σ² (each segment's expectation). The segments' mean
        // squares spread by about 50 % (1σ, measured on the route), so over 400 segments the
        // RMS has a relative standard error of about 1.3 %: 5 % is > 3σ.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let sp = DriverSpectrum::draw(0.1, [5.0, 60.0], &mut rng);
        for dur in [12.0, 35.0, 90.0] {
            let n = 400;
            let ms: f64 = (0..n)
                .map(|_| sp.segment(dur, 12.0, 17.88, &mut rng).unwrap().mean_square_accel(dur))
                .sum::<f64>()
                / n as f64;
            assert!((ms.sqrt() / 0.1 - 1.0).abs() < 0.05, "dur {dur}: RMS {}", ms.sqrt());
            // The quadrature of a realisation agrees with the closed form.
            let f = sp.segment(dur, 12.0, 17.88, &mut rng).unwrap();
            let m = 20_000;
            let q: f64 =
                (0..m).map(|i| f.eval(dur * (i as f64 + 0.5) / m as f64)[2].powi(2)).sum::<f64>() / m as f64;
            assert!((q / f.mean_square_accel(dur) - 1.0).abs() < 1e-4, "dur {dur}: {q}");
        }
    }
}
