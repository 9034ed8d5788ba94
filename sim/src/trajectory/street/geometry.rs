//! The street route's geometry: the raised-cosine longitudinal primitives along the path and
//! the horizontal path (straight passes and smoothstep-transition U-turns), and the road
//! height over it (the formulas are in the [`super`] module docs).

use super::StreetTrajectory;
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::{PI, TAU};

// ---------------------------------------------------------------------------------------
// Longitudinal primitives
// ---------------------------------------------------------------------------------------

/// Duration of a raised-cosine speed change of `dv` with peak acceleration ≤ `a_lim` and
/// peak jerk ≤ `j_lim`.
pub(super) fn ramp_duration(dv: f64, a_lim: f64, j_lim: f64) -> f64 {
    let dv = dv.abs();
    (2.0 * dv / a_lim).max((TAU * dv / j_lim).sqrt())
}

/// Distance covered by that speed change from `v0` to `v1`.
pub(super) fn ramp_distance(v0: f64, v1: f64, a_lim: f64, j_lim: f64) -> f64 {
    0.5 * (v0 + v1) * ramp_duration(v1 - v0, a_lim, j_lim)
}

/// One piece of the longitudinal profile s(t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Primitive {
    pub(super) t0_s: f64,
    pub(super) dur_s: f64,
    pub(super) s0_m: f64,
    pub(super) v0_m_s: f64,
    /// Speed change (0 for cruise/hold).
    pub(super) dv_m_s: f64,
}

impl Primitive {
    /// (s, ṡ, s̈, s⃛) at local time τ ∈ [0, dur].
    pub(super) fn eval(&self, tau_s: f64) -> [f64; 4] {
        let (v0, dv, d) = (self.v0_m_s, self.dv_m_s, self.dur_s);
        if dv == 0.0 {
            return [self.s0_m + v0 * tau_s, v0, 0.0, 0.0];
        }
        let w = TAU / d;
        let (sn, cs) = (w * tau_s).sin_cos();
        let s = self.s0_m + v0 * tau_s + dv * (tau_s * tau_s / (2.0 * d) - (1.0 - cs) / (w * w * d));
        let v = v0 + dv * (tau_s / d - sn / TAU);
        let a = dv / d * (1.0 - cs);
        let j = dv / d * w * sn;
        [s, v, a, j]
    }
    pub(super) fn end(&self) -> (f64, f64, f64) {
        let e = self.eval(self.dur_s);
        (self.t0_s + self.dur_s, e[0], e[1])
    }
}

// ---------------------------------------------------------------------------------------
// Path geometry
// ---------------------------------------------------------------------------------------

/// Cubic smoothstep and its integral/derivative, u ∈ [0, 1].
fn smoothstep(u: f64) -> f64 {
    u * u * (3.0 - 2.0 * u)
}

fn smoothstep_int(u: f64) -> f64 {
    u * u * u * (1.0 - 0.5 * u)
}

fn smoothstep_der(u: f64) -> f64 {
    6.0 * u * (1.0 - u)
}

/// Left U-turn geometry (curvature magnitude 1/r, transitions of `tr` m).
#[derive(Debug, Clone)]
pub(super) struct UTurn {
    pub(super) kappa: f64,
    pub(super) tr_m: f64,
    pub(super) len_m: f64,
    /// Knot spacing and (x, y) positions relative to the turn's start in its own frame
    /// (x along the initial heading, y to the right).
    pub(super) knot_m: f64,
    pub(super) knots: Vec<Vector2<f64>>,
}

const GL8_X: [f64; 8] = [
    -0.960_289_856_497_536_3,
    -0.796_666_477_413_626_7,
    -0.525_532_409_916_329,
    -0.183_434_642_495_649_8,
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];

const GL8_W: [f64; 8] = [
    0.101_228_536_290_376_3,
    0.222_381_034_453_374_5,
    0.313_706_645_877_887_3,
    0.362_683_783_378_362,
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

impl UTurn {
    pub(super) fn new(radius_m: f64, tr_m: f64) -> Self {
        let kappa = 1.0 / radius_m;
        // Heading change κ(arc + tr) = π.
        let arc = PI / kappa - tr_m;
        let len_m = arc + 2.0 * tr_m;
        let n = (len_m / 0.25).ceil().max(1.0) as usize;
        let knot_m = len_m / n as f64;
        let mut u = Self { kappa, tr_m, len_m, knot_m, knots: Vec::with_capacity(n + 1) };
        let mut p = Vector2::zeros();
        u.knots.push(p);
        for i in 0..n {
            p += u.integrate_dir(i as f64 * knot_m, (i + 1) as f64 * knot_m);
            u.knots.push(p);
        }
        u
    }

    /// Signed relative heading change (left turn: negative, clockwise-positive convention).
    pub(super) fn dpsi(&self, sig: f64) -> f64 {
        let (k, tr) = (self.kappa, self.tr_m);
        let sig = sig.clamp(0.0, self.len_m);
        let mag = if sig < tr {
            k * tr * smoothstep_int(sig / tr)
        } else if sig <= self.len_m - tr {
            k * (0.5 * tr + (sig - tr))
        } else {
            PI - k * tr * smoothstep_int((self.len_m - sig) / tr)
        };
        -mag
    }

    /// (κ, dκ/ds) at σ (negative: left).
    pub(super) fn curvature(&self, sig: f64) -> (f64, f64) {
        let (k, tr) = (self.kappa, self.tr_m);
        if sig < 0.0 || sig > self.len_m {
            (0.0, 0.0)
        } else if sig < tr {
            (-k * smoothstep(sig / tr), -k * smoothstep_der(sig / tr) / tr)
        } else if sig <= self.len_m - tr {
            (-k, 0.0)
        } else {
            let u = (self.len_m - sig) / tr;
            (-k * smoothstep(u), k * smoothstep_der(u) / tr)
        }
    }

    /// ∫ (cos Δψ, sin Δψ) dσ over [a, b] (8-point Gauss–Legendre; b − a ≤ knot spacing).
    pub(super) fn integrate_dir(&self, a: f64, b: f64) -> Vector2<f64> {
        let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
        let mut acc = Vector2::zeros();
        for i in 0..8 {
            let d = self.dpsi(m + h * GL8_X[i]);
            acc += GL8_W[i] * Vector2::new(d.cos(), d.sin());
        }
        acc * h
    }

    /// Position (x along the entry heading, y to its right) at σ.
    pub(super) fn pos(&self, sig: f64) -> Vector2<f64> {
        let sig = sig.clamp(0.0, self.len_m);
        let i = ((sig / self.knot_m).floor() as usize).min(self.knots.len() - 1);
        let s_i = i as f64 * self.knot_m;
        self.knots[i] + self.integrate_dir(s_i, sig)
    }
}

/// A section of the path in arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Section {
    pub(super) s0_m: f64,
    pub(super) len_m: f64,
    /// Start position in n0 (north, east), m.
    pub(super) p0: Vector2<f64>,
    /// Heading at the start, rad.
    pub(super) psi0: f64,
    pub(super) u_turn: bool,
    /// `(sin ψ0, cos ψ0)` and `(sin ψ0/2, cos ψ0/2)`, by the same calls as at each evaluation
    /// (so the same bits): the heading of a straight pass is fixed, and the 200 Hz IMU
    /// quadrature would otherwise recompute them at every node.
    pub(super) sin_cos_psi0: (f64, f64),
    pub(super) sin_cos_half_psi0: (f64, f64),
}

impl Section {
    pub(super) fn new(s0_m: f64, len_m: f64, p0: Vector2<f64>, psi0: f64, u_turn: bool) -> Self {
        Self {
            s0_m,
            len_m,
            p0,
            psi0,
            u_turn,
            sin_cos_psi0: psi0.sin_cos(),
            sin_cos_half_psi0: (psi0 * 0.5).sin_cos(),
        }
    }
}

/// Horizontal path state at arc length s.
#[derive(Debug, Clone, Copy)]
pub(super) struct PathPoint {
    pub(super) ne: Vector2<f64>,
    /// `ψ.sin_cos()` and `(ψ / 2).sin_cos()` of the heading ψ (cached per section on
    /// straight passes).
    pub(super) sin_cos_psi: (f64, f64),
    pub(super) sin_cos_half_psi: (f64, f64),
    pub(super) kappa: f64,
    pub(super) dkappa_ds: f64,
}

impl StreetTrajectory {
    /// The path at arc length `s_m`, its section found from `hint` (the last section) if
    /// given, else by a binary search (the same section either way).
    pub(super) fn path_at_hinted(&self, s_m: f64, hint: Option<&mut usize>) -> PathPoint {
        let s_max = self.sections.last().map(|s| s.s0_m + s.len_m).unwrap_or(0.0);
        let s = s_m.clamp(0.0, s_max);
        let i = match hint {
            Some(h) => crate::trajectory::piece_at(&self.sections, |sec| sec.s0_m, s, h),
            None => self.sections.partition_point(|sec| sec.s0_m <= s).saturating_sub(1),
        };
        let sec = &self.sections[i];
        let sig = s - sec.s0_m;
        let (sn, c) = sec.sin_cos_psi0;
        let fwd = Vector2::new(c, sn);
        let right = Vector2::new(-sn, c);
        if sec.u_turn {
            let local = self.u_turn.pos(sig);
            let (kappa, dk) = self.u_turn.curvature(sig);
            let psi = sec.psi0 + self.u_turn.dpsi(sig);
            PathPoint {
                ne: sec.p0 + fwd * local.x + right * local.y,
                sin_cos_psi: psi.sin_cos(),
                sin_cos_half_psi: (psi * 0.5).sin_cos(),
                kappa,
                dkappa_ds: dk,
            }
        } else {
            PathPoint {
                ne: sec.p0 + fwd * sig,
                sin_cos_psi: sec.sin_cos_psi0,
                sin_cos_half_psi: sec.sin_cos_half_psi0,
                kappa: 0.0,
                dkappa_ds: 0.0,
            }
        }
    }

    /// Down coordinate of the road at (N, E) and its gradient and Hessian.
    pub(super) fn road_down(&self, ne: &Vector2<f64>) -> (f64, Vector2<f64>, Matrix2<f64>) {
        let c = &self.cfg;
        let u = self.street_u;
        let x = u.dot(ne);
        let k = self.undulation_wavenumber_rad_m;
        let (sk, ck) = self.undulation_anchors.sin_cos(k, x);
        let h = c.grade * x + c.undulation_m * sk;
        let dh = c.grade + c.undulation_m * k * ck;
        let d2h = -c.undulation_m * k * k * sk;
        let d = -h + ne.x * ne.x / (2.0 * self.r_m) + ne.y * ne.y / (2.0 * self.r_n);
        let grad = -dh * u + Vector2::new(ne.x / self.r_m, ne.y / self.r_n);
        let hess = -d2h * u * u.transpose() + Matrix2::new(1.0 / self.r_m, 0.0, 0.0, 1.0 / self.r_n);
        (d, grad, hess)
    }
}

/// `(sin kx, cos kx)` of the road undulation's phase at anchors `x_j = j·step` along the
/// street (|k·step| ≤ 1/4 rad, from 1 km before the street's start to 1 km past its end):
/// at an along-street position x, the nearest anchor's pair rotated by the remainder's
/// angle `k(x − x_j)` (≤ 1/8 rad, the series of [`super::driver::sin_cos_small`]), the
/// angle-sum identity. The same to a few roundings of the phase as `(k x).sin_cos()`
/// (whose argument `k x` is itself rounded, ≈ 4·10⁻¹⁵ rad at 20 rad), ≈ 85 instructions
/// instead of the ≈ 190 of the library's separate sine and cosine that the 200 Hz IMU
/// record paid per evaluation (callgrind).
#[derive(Debug, Clone)]
pub(super) struct UndulationAnchors {
    step_m: f64,
    per_step: f64,
    first: i64,
    sin_cos: Vec<(f64, f64)>,
}

impl UndulationAnchors {
    /// Anchors for wavenumber `k_rad_m` over a street of `length_m`; none (every evaluation
    /// by the library) for a table beyond a million anchors or a non-finite step.
    pub(super) fn new(k_rad_m: f64, length_m: f64) -> Self {
        const MARGIN_M: f64 = 1000.0;
        const MAX_ANCHORS: f64 = 1e6;
        let step_m = 0.25 / k_rad_m.abs();
        let none = Self { step_m: 0.0, per_step: 0.0, first: 0, sin_cos: Vec::new() };
        if !(step_m.is_finite() && step_m > 0.0 && length_m.is_finite()) {
            return none;
        }
        let (lo, hi) = ((-MARGIN_M / step_m).floor(), ((length_m + MARGIN_M) / step_m).ceil());
        let count = hi - lo;
        if count.is_nan() || count >= MAX_ANCHORS {
            return none;
        }
        let (first, last) = (lo as i64, hi as i64);
        let sin_cos = (first..=last).map(|j| (k_rad_m * (j as f64 * step_m)).sin_cos()).collect();
        Self { step_m, per_step: 1.0 / step_m, first, sin_cos }
    }

    /// `(sin kx, cos kx)` at `x_m`; `(k x).sin_cos()` outside the table.
    pub(super) fn sin_cos(&self, k_rad_m: f64, x_m: f64) -> (f64, f64) {
        let y = x_m * self.per_step;
        // Nearest anchor by truncation (as `driver::PhaseAnchors::eval`); NaN and positions
        // beyond the table take the library.
        let anchor = if y.is_nan() || y.abs() >= 1e15 {
            None
        } else {
            let j = (y + 0.5f64.copysign(y)) as i64;
            usize::try_from(j - self.first).ok().and_then(|i| self.sin_cos.get(i)).map(|&sc| (j, sc))
        };
        let Some((j, (sj, cj))) = anchor else {
            return (k_rad_m * x_m).sin_cos();
        };
        let (sr, cr) = super::driver::sin_cos_small(k_rad_m * (x_m - j as f64 * self.step_m));
        (sj * cr + cj * sr, cj * cr - sj * sr)
    }
}

/// Longest curvature transition of a U-turn, as a fraction of the half-circle length π r
/// (the rest is the constant-radius arc).
pub(super) const MAX_TRANSITION_FRACTION: f64 = 0.45;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn u_turn_heading_change_is_pi_and_symmetric() {
        let u = UTurn::new(8.0, 5.0);
        assert!((u.dpsi(u.len_m) + PI).abs() < 1e-12);
        let end = u.pos(u.len_m);
        // Symmetric turn: ends at the same along-street position, ~2r to the left.
        assert!(end.x.abs() < 1e-9, "{end}");
        assert!(-end.y > 16.0 && -end.y < 22.0, "{end}");
    }

    #[test]
    fn primitives_are_continuous() {
        let p = Primitive { t0_s: 0.0, dur_s: 3.0, s0_m: 10.0, v0_m_s: 2.0, dv_m_s: 6.0 };
        let e = p.eval(3.0);
        assert!((e[1] - 8.0).abs() < 1e-12 && e[2].abs() < 1e-12 && e[3].abs() < 1e-9);
        assert!((e[0] - (10.0 + 5.0 * 3.0)).abs() < 1e-12);
        // Derivatives by central differences.
        let h = 1e-5;
        for &t in &[0.3, 1.1, 2.5] {
            let (a, b) = (p.eval(t - h), p.eval(t + h));
            for i in 0..3 {
                assert!(((b[i] - a[i]) / (2.0 * h) - p.eval(t)[i + 1]).abs() < 1e-6);
            }
        }
    }
}
