//! ECEF strapdown inertial mechanization at the IMU rate.
//!
//! Integrates IMU increments into position, velocity and attitude in the WGS-84 ECEF frame
//! (Groves §5.2 and §5.5; Farrell ch. 11). The navigation state [`NavState`] holds the IMU
//! reference point's position `p` (ECEF, m), velocity with respect to the Earth `v` (ECEF axes,
//! m/s) and the attitude quaternion body (forward-right-down) → ECEF. The continuous model is
//!
//! ```text
//! ṗ = v
//! v̇ = C_eb f_ib^b + g(p) − 2 Ω_ie × v        (g = gravitation + centrifugal, frames::gravity_ecef_m_s2)
//! Ċ_eb = C_eb [ω_ib^b ×] − [Ω_ie ×] C_eb
//! ```
//!
//! ## Measurements
//! An [`ImuSample`] carries the *increments* over one sample interval `[t − T, t]`:
//! `Δθ = ∫ ω_ib^b dt` (rad) and `Δv = ∫ f_ib^b dt` (m/s), as a real strapdown IMU outputs them.
//! [`ImuSample::omega_ib_b_rad_s`] and [`ImuSample::f_ib_b_m_s2`] give the interval-average rates.
//!
//! ## Integration scheme (one step of length T, bias-compensated increments dθ, dv)
//! Two-sample algorithms with the previous interval's increments (Savage, *Strapdown
//! Analytics* 2nd ed., §7.1.1.1 and §7.2.2.2; Groves §5.5.1–5.5.2):
//! 1. Attitude: rotation vector with the coning correction
//!    `φ = dθ + (1/12) dθ_prev × dθ` (exact for linearly varying rate), body update
//!    `C_b(k)^b(k−1) = exp([φ×])`, Earth update `R_z(−ω_ie T)`:
//!    `q_eb(k) = q_z(−ω_ie T) ⊗ q_eb(k−1) ⊗ q(φ)`.
//! 2. Specific-force velocity increment resolved in the frame at `t_{k−1}`, with the exact
//!    rotation correction for constant rate over the interval (Groves eq. 5.97–5.98) and the
//!    two-sample sculling term:
//!    `Δv_b = [I + (1−cos θ)/θ² [φ×] + (1 − sin θ/θ)/θ² [φ×]²] dv
//!           + (1/12)(dθ_prev × dv + dv_prev × dθ)`, θ = |φ|;
//!    `Δv_e = C_eb(k−1) Δv_b − ½ T [Ω_ie×] C_eb(k−1) dv` (Earth rotation during the
//!    interval, Groves eq. 5.84).
//! 3. Velocity: `v_k = v_{k−1} + Δv_e + (g(p_mid) − 2 Ω_ie × v_mid) T`, gravity and Coriolis
//!    evaluated at the predicted mid-interval position and velocity (second order).
//! 4. Position: trapezoidal `p_k = p_{k−1} + ½ (v_{k−1} + v_k) T`, whose global error telescopes
//!    to `T²/12 · Δa` (bounded, ~µm for a car).
//!
//! For the first step of a run (no previous increments) the coning and sculling terms are
//! omitted; [`propagate`] is that single-sample step, [`Strapdown`] keeps the previous
//! increments. With exact increments of a car trajectory the scheme reproduces an 1800 s
//! route to millimetres (see the root `tests/acceptance/free_inertial.rs`).
//!
//! Limitations: no vibration-rectification terms beyond the two-sample level (not needed for
//! a 200 Hz car IMU); no size-effect or g-sensitivity compensation.

#[cfg(test)]
use crate::types::frames::gravity_ecef_m_s2;
use crate::types::frames::{earth_rate_ecef_rad_s, gravitation_ecef_m_s2, wgs84, Body, Ecef};
use crate::types::time::GpsTime;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Errors of the mechanization.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InsMechError {
    /// The sample interval is not a positive finite number.
    #[error("IMU sample at {t}: interval dt_s = {dt_s} must be positive and finite")]
    BadInterval {
        /// Time of the sample.
        t: GpsTime,
        /// Offending interval, s.
        dt_s: f64,
    },
    /// An increment or bias is NaN or infinite.
    #[error("IMU sample at {t}: non-finite increment or bias")]
    NonFinite {
        /// Time of the sample.
        t: GpsTime,
    },
}

/// One strapdown IMU output: angle and velocity increments over `[t − dt_s, t]`, body axes
/// (forward-right-down).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuSample {
    /// End of the sample interval (time of validity of the increments).
    pub t: GpsTime,
    /// Length of the sample interval, s.
    pub dt_s: f64,
    /// `∫ ω_ib^b dt` over the interval, rad.
    pub delta_theta_b_rad: Body,
    /// `∫ f_ib^b dt` over the interval, m/s.
    pub delta_v_b_m_s: Body,
}

impl ImuSample {
    /// A sample from interval-average rates (rad/s, m/s²).
    pub fn from_rates(t: GpsTime, dt_s: f64, omega_ib_b_rad_s: Body, f_ib_b_m_s2: Body) -> Self {
        Self {
            t,
            dt_s,
            delta_theta_b_rad: Body(omega_ib_b_rad_s.0 * dt_s),
            delta_v_b_m_s: Body(f_ib_b_m_s2.0 * dt_s),
        }
    }

    /// Interval-average angular rate of the body with respect to inertial space, rad/s.
    pub fn omega_ib_b_rad_s(&self) -> Body {
        Body(self.delta_theta_b_rad.0 / self.dt_s)
    }

    /// Interval-average specific force, m/s².
    pub fn f_ib_b_m_s2(&self) -> Body {
        Body(self.delta_v_b_m_s.0 / self.dt_s)
    }
}

/// Strapdown navigation state of the IMU reference point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavState {
    /// Time of validity.
    pub t: GpsTime,
    /// Position, ECEF, m.
    pub pos_m: Ecef,
    /// Velocity with respect to the Earth, ECEF axes, m/s.
    pub vel_m_s: Ecef,
    /// Attitude: rotation body (forward-right-down) → ECEF.
    pub att_ecef_from_body: UnitQuaternion<f64>,
}

impl NavState {
    /// Position of a point at `lever_arm_b_m` (body axes, from the IMU reference point), e.g.
    /// the GNSS antenna phase centre: `p_a = p + C_eb l^b`.
    pub fn antenna_position_m(&self, lever_arm_b_m: &Body) -> Ecef {
        Ecef(self.pos_m.0 + self.att_ecef_from_body * lever_arm_b_m.0)
    }

    /// Earth-relative velocity of the point at `lever_arm_b_m`:
    /// `v_a = v + C_eb (ω_eb^b × l^b)` with `ω_eb^b = ω_ib^b − C_be ω_ie^e` (Groves eq. 14.1x,
    /// Farrell §11.x lever-arm compensation).
    pub fn antenna_velocity_m_s(&self, lever_arm_b_m: &Body, omega_ib_b_rad_s: &Body) -> Ecef {
        let omega_eb_b = omega_ib_b_rad_s.0 - self.att_ecef_from_body.inverse() * earth_rate_ecef_rad_s().0;
        Ecef(self.vel_m_s.0 + self.att_ecef_from_body * omega_eb_b.cross(&lever_arm_b_m.0))
    }
}

/// Previous bias-compensated increments kept for the two-sample coning/sculling terms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Previous {
    dtheta: Vector3<f64>,
    dv: Vector3<f64>,
}

/// Strapdown integrator with memory of the previous interval (two-sample coning and sculling).
#[derive(Debug, Clone, Default)]
pub struct Strapdown {
    prev: Option<Previous>,
    /// The Earth-rotation quaternion of the last interval length: a function of T alone, and
    /// T is the same at every sample of a fixed-rate IMU, so its sine and cosine are computed
    /// once instead of at every step (the same value, bit for bit).
    earth_turn: Option<(f64, UnitQuaternion<f64>)>,
    /// Gravity at the last step's mid-interval point, used for the next step's mid-point
    /// prediction ([`advance_impl`]).
    g_mid_prev: Option<Vector3<f64>>,
}

impl Strapdown {
    /// A fresh integrator (the first step is single-sample).
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the previous increments (e.g. after a data gap).
    pub fn reset(&mut self) {
        self.prev = None;
        self.g_mid_prev = None;
    }

    /// Advance `state` over `sample`, compensating the accelerometer and gyro biases (m/s²,
    /// rad/s, body axes). The result's time is `sample.t`.
    #[inline]
    pub fn step(
        &mut self,
        state: &NavState,
        sample: &ImuSample,
        bias_accel_m_s2: &Body,
        bias_gyro_rad_s: &Body,
    ) -> Result<NavState, InsMechError> {
        let mut next = *state;
        self.advance(&mut next, sample, bias_accel_m_s2, bias_gyro_rad_s)?;
        Ok(next)
    }

    /// [`Self::step`] in place: on an error `state` is left as it was. Why: the filter's
    /// state is advanced 200 times a second, and a step by value moved it (≈ 100 bytes) in
    /// and out through the result.
    #[inline]
    pub fn advance(
        &mut self,
        state: &mut NavState,
        sample: &ImuSample,
        bias_accel_m_s2: &Body,
        bias_gyro_rad_s: &Body,
    ) -> Result<(), InsMechError> {
        advance_dispatched(self, state, sample, bias_accel_m_s2, bias_gyro_rad_s)
    }

    /// [`Self::advance`]'s body, compiled for baseline x86-64 and with AVX2 (chosen at run
    /// time): AVX2 without FMA does the same IEEE operations (Rust never contracts a multiply
    /// and an add), so both give the same bits, but its three-operand instructions need none
    /// of the register copies that SSE2's two-operand ones cost (a quarter of the step's
    /// instructions on baseline x86-64, the ins_epoch bench).
    #[inline(always)]
    pub(crate) fn advance_body(
        &mut self,
        state: &mut NavState,
        sample: &ImuSample,
        bias_accel_m_s2: &Body,
        bias_gyro_rad_s: &Body,
    ) -> Result<(), InsMechError> {
        let q_earth = match self.earth_turn {
            Some((t_s, q)) if t_s.to_bits() == sample.dt_s.to_bits() => q,
            _ => {
                let q = earth_turn(sample.dt_s);
                self.earth_turn = Some((sample.dt_s, q));
                q
            }
        };
        let (cur, g_mid) = advance_impl(
            state,
            self.prev.as_ref(),
            sample,
            bias_accel_m_s2,
            bias_gyro_rad_s,
            &q_earth,
            self.g_mid_prev.as_ref(),
        )?;
        self.prev = Some(cur);
        self.g_mid_prev = Some(g_mid);
        Ok(())
    }
}

dispatched_kernel! {
/// [`Strapdown::advance`] by the receiver, so that the step's body is compiled for baseline
/// x86-64 and with AVX2 ([`Strapdown::advance_body`]).
fn advance_dispatched(
    s: &mut Strapdown,
    state: &mut NavState,
    sample: &ImuSample,
    bias_accel_m_s2: &Body,
    bias_gyro_rad_s: &Body,
) -> Result<(), InsMechError> {
    s.advance_body(state, sample, bias_accel_m_s2, bias_gyro_rad_s)
}
}

/// Single-sample mechanization step (no coning/sculling terms, which need the previous
/// interval; use [`Strapdown`] for the two-sample algorithm). Bias-compensated.
pub fn propagate(
    state: &NavState,
    sample: &ImuSample,
    bias_accel_m_s2: &Body,
    bias_gyro_rad_s: &Body,
) -> Result<NavState, InsMechError> {
    let mut next = *state;
    advance_impl(&mut next, None, sample, bias_accel_m_s2, bias_gyro_rad_s, &earth_turn(sample.dt_s), None)?;
    Ok(next)
}

/// The Earth's rotation over an interval of `t_s`, as the frame update R_z(−ω_ie T).
fn earth_turn(t_s: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -wgs84::OMEGA_E_RAD_S * t_s)
}

/// One step of the module's scheme in place (on an error `state` is unchanged); returns the
/// increments for the next step's coning and sculling terms and the gravity at the
/// mid-interval point. `g_start` stands in for the gravity at the start of the interval,
/// which only predicts the mid-interval point: the previous step's mid-interval gravity, half
/// an interval (and any injected correction δp) away, differs from it by |Γ|·|Δp| ≤ 3e-6 s⁻²
/// × |Δp| and moves the predicted point by T²/8 of that (3e-6 s² at 200 Hz), so the
/// mid-interval gravity by ≈ 3e-17 m/s² per metre of Δp — far below the ADIS16360's
/// 0.05 m/s² of noise per sample — for one gravity evaluation per step instead of two.
///
/// Written on the components: every sum and product is nalgebra's (its `cross`, its 3- and
/// 4-element `norm_squared`, `UnitQuaternion * Vector3` as v + w t + q_v × t with
/// t = 2 q_v × v, the Hamilton product, `new_normalize`'s division by the norm) in its order,
/// so the step equals the operator form ([`step_impl`], the test reference) bit for bit, but
/// without its packing of three-vectors into two-lane registers (a third of the operator
/// form's 676 instructions a step were shuffles and register moves, the ins_epoch bench).
/// Products with the exact zeros of ω_ie = (0, 0, Ω) and of the Earth turn's quaternion
/// (0, 0, sin, cos) are left out: they add ±0, which changes at most the sign of an
/// exact-zero result.
#[inline(always)]
fn advance_impl(
    state: &mut NavState,
    prev: Option<&Previous>,
    sample: &ImuSample,
    bias_accel_m_s2: &Body,
    bias_gyro_rad_s: &Body,
    q_earth: &UnitQuaternion<f64>,
    g_start: Option<&Vector3<f64>>,
) -> Result<(Previous, Vector3<f64>), InsMechError> {
    let t_s = sample.dt_s;
    if !(t_s > 0.0 && t_s.is_finite()) {
        return Err(InsMechError::BadInterval { t: sample.t, dt_s: t_s });
    }
    let (th, vv, bg, ba) =
        (&sample.delta_theta_b_rad.0, &sample.delta_v_b_m_s.0, &bias_gyro_rad_s.0, &bias_accel_m_s2.0);
    let dtheta: V3 = [th.x - bg.x * t_s, th.y - bg.y * t_s, th.z - bg.z * t_s];
    let dv: V3 = [vv.x - ba.x * t_s, vv.y - ba.y * t_s, vv.z - ba.z * t_s];
    // x · 0 is ±0 for a finite x, NaN otherwise: the sum is 0 exactly when all six are finite.
    if dtheta.iter().chain(dv.iter()).fold(0.0, |acc, x| acc + x * 0.0) != 0.0 {
        return Err(InsMechError::NonFinite { t: sample.t });
    }

    // 1. Attitude (rotation vector with coning correction).
    let (phi, sculling) = match prev {
        Some(p) => {
            let (pth, pdv) = (p.dtheta.into(), p.dv.into());
            let coning = cross3(&pth, &dtheta);
            let (s1, s2) = (cross3(&pth, &dv), cross3(&pdv, &dtheta));
            (
                [dtheta[0] + coning[0] / 12.0, dtheta[1] + coning[1] / 12.0, dtheta[2] + coning[2] / 12.0],
                [(s1[0] + s2[0]) / 12.0, (s1[1] + s2[1]) / 12.0, (s1[2] + s2[2]) / 12.0],
            )
        }
        None => (dtheta, [0.0; 3]),
    };
    let q_old: [f64; 4] = state.att_ecef_from_body.coords.into();
    let q_body = small_rotation_coords(&phi);
    // q_z(−ω_ie T) ⊗ q_old over the turn's two nonzero components (sin, cos), then ⊗ q_body.
    let (e_s, e_c) = (q_earth.coords[2], q_earth.coords[3]);
    let q_eo = [
        e_c * q_old[0] - e_s * q_old[1],
        e_c * q_old[1] + e_s * q_old[0],
        e_c * q_old[2] + e_s * q_old[3],
        e_c * q_old[3] - e_s * q_old[2],
    ];
    let q = hamilton(&q_eo, &q_body);
    let n = ((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3])).sqrt();
    let q_new = Quaternion::new(q[3] / n, q[0] / n, q[1] / n, q[2] / n);

    // 2. Specific-force velocity increment in ECEF at t_{k-1}.
    let avg = rotation_average_times_coords(&phi, &dv);
    let dv_b = [avg[0] + sculling[0], avg[1] + sculling[1], avg[2] + sculling[2]];
    let c_old_dv = rotate(&q_old, &dv);
    let c_old_dv_b = rotate(&q_old, &dv_b);
    let (h_t, e) = (0.5 * t_s, earth_rate_cross(&c_old_dv));
    let dv_sf_e = [c_old_dv_b[0] - h_t * e[0], c_old_dv_b[1] - h_t * e[1], c_old_dv_b[2] - h_t * e[2]];

    // 3. Velocity with gravity and Coriolis at the predicted mid-interval point.
    let p0: V3 = state.pos_m.0.into();
    let v0: V3 = state.vel_m_s.0.into();
    let g0: V3 = match g_start {
        Some(g) => (*g).into(),
        None => gravity(&p0),
    };
    let cor0 = earth_rate_cross(&v0);
    let v_mid_pred: V3 = std::array::from_fn(|i| v0[i] + 0.5 * (dv_sf_e[i] + (g0[i] - 2.0 * cor0[i]) * t_s));
    // p(T/2) = p0 + v0 T/2 + a T²/8 with a T/2 ≈ v_mid − v0.
    let q_t = 0.25 * t_s;
    let p_mid: V3 = std::array::from_fn(|i| p0[i] + h_t * v0[i] + q_t * (v_mid_pred[i] - v0[i]));
    let g_mid = gravity(&p_mid);
    let cor_mid = earth_rate_cross(&v_mid_pred);
    let v1: V3 = std::array::from_fn(|i| v0[i] + dv_sf_e[i] + (g_mid[i] - 2.0 * cor_mid[i]) * t_s);

    // 4. Position (trapezoid).
    let p1: V3 = std::array::from_fn(|i| p0[i] + h_t * (v0[i] + v1[i]));

    state.t = sample.t;
    state.pos_m = Ecef(p1.into());
    state.vel_m_s = Ecef(v1.into());
    state.att_ecef_from_body = UnitQuaternion::new_unchecked(q_new);
    Ok((Previous { dtheta: dtheta.into(), dv: dv.into() }, g_mid.into()))
}

type V3 = [f64; 3];

/// a × b, nalgebra's `cross`.
#[inline(always)]
fn cross3(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// ω_ie × v for ω_ie = (0, 0, Ω) (`earth_rate_ecef_rad_s`): nalgebra's cross without the
/// products with the two exact zeros.
#[inline(always)]
fn earth_rate_cross(v: &V3) -> V3 {
    let w = wgs84::OMEGA_E_RAD_S;
    [-(w * v[1]), w * v[0], 0.0]
}

/// The Hamilton product a ⊗ b of quaternions stored as nalgebra stores them, [i, j, k, w],
/// summed as nalgebra's `Quaternion * Quaternion`.
#[inline(always)]
fn hamilton(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
        a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
        a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
        a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2],
    ]
}

/// The unit quaternion `q` ([i, j, k, w]) applied to v, nalgebra's `UnitQuaternion * Vector3`:
/// t = 2 (q_v × v), then w t + q_v × t + v.
#[inline(always)]
fn rotate(q: &[f64; 4], v: &V3) -> V3 {
    let qv = [q[0], q[1], q[2]];
    let c = cross3(&qv, v);
    let t = [c[0] * 2.0, c[1] * 2.0, c[2] * 2.0];
    let c2 = cross3(&qv, &t);
    [t[0] * q[3] + c2[0] + v[0], t[1] * q[3] + c2[1] + v[1], t[2] * q[3] + c2[2] + v[2]]
}

/// Gravity (gravitation plus centrifugal), `frames::gravity_ecef_m_s2` with its
/// ω_ie × (ω_ie × p) on the nonzero components: (−Ω(Ω x), −Ω(Ω y), 0).
#[inline(always)]
fn gravity(p: &V3) -> V3 {
    let g = gravitation_ecef_m_s2(&Ecef(Vector3::from(*p))).0;
    let w = wgs84::OMEGA_E_RAD_S;
    [g.x + w * (w * p[0]), g.y + w * (w * p[1]), g.z]
}

/// [`small_rotation`] on the components, [i, j, k, w] (the same operations).
#[inline(always)]
fn small_rotation_coords(phi: &V3) -> [f64; 4] {
    let th2 = (phi[0] * phi[0] + phi[1] * phi[1]) + phi[2] * phi[2];
    if th2 >= 1e-2 {
        return UnitQuaternion::from_scaled_axis(Vector3::from(*phi)).coords.into();
    }
    let h = 0.25 * th2;
    let c = 1.0 - h * (0.5 - h * (1.0 / 24.0 - h * (1.0 / 720.0 - h / 40_320.0)));
    let s = 0.5 * (1.0 - h * (1.0 / 6.0 - h * (1.0 / 120.0 - h * (1.0 / 5_040.0 - h / 362_880.0))));
    [s * phi[0], s * phi[1], s * phi[2], c]
}

/// [`rotation_average_times`] on the components (the same operations).
#[inline(always)]
fn rotation_average_times_coords(phi: &V3, v: &V3) -> V3 {
    let th2 = (phi[0] * phi[0] + phi[1] * phi[1]) + phi[2] * phi[2];
    let (a, b) = if th2 < 1e-2 {
        (
            0.5 - th2 * (1.0 / 24.0 - th2 * (1.0 / 720.0 - th2 / 40_320.0)),
            1.0 / 6.0 - th2 * (1.0 / 120.0 - th2 * (1.0 / 5_040.0 - th2 / 362_880.0)),
        )
    } else {
        let th = th2.sqrt();
        ((1.0 - th.cos()) / th2, (1.0 - th.sin() / th) / th2)
    };
    let c = cross3(phi, v);
    let cc = cross3(phi, &c);
    [v[0] + a * c[0] + b * cc[0], v[1] + a * c[1] + b * cc[1], v[2] + a * c[2] + b * cc[2]]
}

/// The unit quaternion of the rotation vector φ, (cos(θ/2), sin(θ/2)/θ · φ) with θ = |φ|,
/// as nalgebra's `from_scaled_axis`. For θ < 0.1 rad (20 rad/s at 200 Hz) both factors are
/// their Taylor series in h = θ²/4 to h⁴, whose omitted h⁵ terms are below 3e-20: no square
/// root and no sine or cosine per IMU sample. The result is a unit quaternion to rounding
/// (the attitude update renormalizes it anyway).
#[cfg(test)]
fn small_rotation(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let th2 = phi.norm_squared();
    if th2 >= 1e-2 {
        return UnitQuaternion::from_scaled_axis(*phi);
    }
    let h = 0.25 * th2;
    let c = 1.0 - h * (0.5 - h * (1.0 / 24.0 - h * (1.0 / 720.0 - h / 40_320.0)));
    let s = 0.5 * (1.0 - h * (1.0 / 6.0 - h * (1.0 / 120.0 - h * (1.0 / 5_040.0 - h / 362_880.0))));
    UnitQuaternion::new_unchecked(Quaternion::new(c, s * phi.x, s * phi.y, s * phi.z))
}

/// `(1/T)∫₀ᵀ exp([φ τ/T ×]) dτ · v = v + a [φ×] v + b [φ×]² v` with
/// `a = (1−cos θ)/θ²`, `b = (1 − sin θ/θ)/θ²`: the average body-attitude change over an
/// interval of constant rate (Groves eq. 5.97) applied to `v` by two cross products. For
/// θ < 0.1 rad (20 rad/s at 200 Hz) a and b are their Taylor series to θ⁶, whose omitted
/// θ⁸ terms are below 6e-15 relative; the closed forms lose ~1e-16/θ² relative to
/// cancellation there (2e-11 at a car's 0.5 rad/s).
#[cfg(test)]
fn rotation_average_times(phi: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let th2 = phi.norm_squared();
    let (a, b) = if th2 < 1e-2 {
        (
            0.5 - th2 * (1.0 / 24.0 - th2 * (1.0 / 720.0 - th2 / 40_320.0)),
            1.0 / 6.0 - th2 * (1.0 / 120.0 - th2 * (1.0 / 5_040.0 - th2 / 362_880.0)),
        )
    } else {
        let th = th2.sqrt();
        ((1.0 - th.cos()) / th2, (1.0 - th.sin() / th) / th2)
    };
    let c = phi.cross(v);
    v + a * c + b * phi.cross(&c)
}

/// The step as nalgebra's operators wrote it until session 18 (the reference [`advance_impl`]
/// equals bit for bit; tests only). One step; also returns the gravity at the mid-interval point. `g_start` stands in for the
/// gravity at the start of the interval, which only predicts the mid-interval point: the
/// previous step's mid-interval gravity, half an interval (and any injected correction δp)
/// away, differs from it by |Γ|·|Δp| ≤ 3e-6 s⁻² × |Δp| and moves the predicted point by T²/8
/// of that (3e-6 s² at 200 Hz), so the mid-interval gravity by ≈ 3e-17 m/s² per metre of
/// Δp — far below the ADIS16360's 0.05 m/s² of noise per sample — for one gravity evaluation
/// per step instead of two. Inlined into [`Strapdown::step`]: as a call it passed the state,
/// the sample and the result (≈ 200 bytes) through memory at every IMU sample.
#[cfg(test)]
fn step_impl(
    state: &NavState,
    prev: Option<&Previous>,
    sample: &ImuSample,
    bias_accel_m_s2: &Body,
    bias_gyro_rad_s: &Body,
    q_earth: &UnitQuaternion<f64>,
    g_start: Option<&Vector3<f64>>,
) -> Result<(NavState, Previous, Vector3<f64>), InsMechError> {
    let t_s = sample.dt_s;
    if !(t_s > 0.0 && t_s.is_finite()) {
        return Err(InsMechError::BadInterval { t: sample.t, dt_s: t_s });
    }
    let dtheta = sample.delta_theta_b_rad.0 - bias_gyro_rad_s.0 * t_s;
    let dv = sample.delta_v_b_m_s.0 - bias_accel_m_s2.0 * t_s;
    if !(dtheta.iter().chain(dv.iter()).all(|x| x.is_finite())) {
        return Err(InsMechError::NonFinite { t: sample.t });
    }

    // 1. Attitude (rotation vector with coning correction).
    let (phi, sculling) = match prev {
        Some(p) => {
            (dtheta + p.dtheta.cross(&dtheta) / 12.0, (p.dtheta.cross(&dv) + p.dv.cross(&dtheta)) / 12.0)
        }
        None => (dtheta, Vector3::zeros()),
    };
    let q_old = state.att_ecef_from_body;
    let q_body = small_rotation(&phi);
    let q_new = UnitQuaternion::new_normalize((q_earth * q_old * q_body).into_inner());

    // 2. Specific-force velocity increment in ECEF at t_{k-1}.
    let dv_b = rotation_average_times(&phi, &dv) + sculling;
    let omega_ie = earth_rate_ecef_rad_s().0;
    let c_old_dv = q_old * dv;
    let dv_sf_e = q_old * dv_b - 0.5 * t_s * omega_ie.cross(&c_old_dv);

    // 3. Velocity with gravity and Coriolis at the predicted mid-interval point.
    let p0 = state.pos_m.0;
    let v0 = state.vel_m_s.0;
    let g0 = match g_start {
        Some(g) => *g,
        None => gravity_ecef_m_s2(&state.pos_m).0,
    };
    let v_mid_pred = v0 + 0.5 * (dv_sf_e + (g0 - 2.0 * omega_ie.cross(&v0)) * t_s);
    // p(T/2) = p0 + v0 T/2 + a T²/8 with a T/2 ≈ v_mid − v0.
    let p_mid = Ecef(p0 + 0.5 * t_s * v0 + 0.25 * t_s * (v_mid_pred - v0));
    let g_mid = gravity_ecef_m_s2(&p_mid).0;
    let v1 = v0 + dv_sf_e + (g_mid - 2.0 * omega_ie.cross(&v_mid_pred)) * t_s;

    // 4. Position (trapezoid).
    let p1 = p0 + 0.5 * t_s * (v0 + v1);

    let next = NavState { t: sample.t, pos_m: Ecef(p1), vel_m_s: Ecef(v1), att_ecef_from_body: q_new };
    Ok((next, Previous { dtheta, dv }, g_mid))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::frames::{skew, Geodetic};
    use nalgebra::Matrix3;

    /// Exact IMU output of a vehicle at rest on the Earth with attitude `q`.
    fn at_rest_sample(t: GpsTime, dt_s: f64, pos: &Ecef, q: &UnitQuaternion<f64>) -> ImuSample {
        let f_b = q.inverse() * (-gravity_ecef_m_s2(pos).0);
        let w_b = q.inverse() * earth_rate_ecef_rad_s().0;
        ImuSample::from_rates(t, dt_s, Body(w_b), Body(f_b))
    }

    /// The series rotation equals nalgebra's closed form to a few units of rounding for
    /// 0 < θ < 0.1 rad (an error in the coefficients up to h³ would show by orders of
    /// magnitude), and is it above.
    #[test]
    fn small_rotation_matches_from_scaled_axis() {
        for k in 0..400 {
            let mag = 0.1 * (k as f64 / 400.0).powi(3) + 1e-300 * f64::from(u8::from(k == 0));
            let axis =
                Vector3::new((k as f64 * 0.7).sin(), (k as f64 * 1.3).cos(), 0.4 - (k % 7) as f64 * 0.1);
            let phi = axis.normalize() * mag;
            let want = UnitQuaternion::from_scaled_axis(phi);
            let got = small_rotation(&phi);
            let d = (got.coords - want.coords).abs().max();
            assert!(d <= 4.0 * f64::EPSILON, "θ {mag}: {d}");
            assert!((got.coords.norm() - 1.0).abs() <= 4.0 * f64::EPSILON);
        }
        let big = Vector3::new(0.3, -0.2, 0.1);
        assert_eq!(small_rotation(&big), UnitQuaternion::from_scaled_axis(big));
    }

    #[test]
    fn vehicle_at_rest_stays_at_rest_for_an_hour() {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let pos = site.to_ecef();
        let c_en = site.rot_ned_from_ecef().transpose();
        let q_nb = UnitQuaternion::from_euler_angles(0.02, -0.01, 1.3);
        let q =
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(c_en)) * q_nb;
        let mut s = NavState { t: GpsTime::EPOCH, pos_m: pos, vel_m_s: Ecef::zeros(), att_ecef_from_body: q };
        let mut mech = Strapdown::new();
        let dt = 0.005;
        let sample = at_rest_sample(GpsTime::EPOCH, dt, &pos, &q);
        for k in 1..=720_000 {
            let smp = ImuSample { t: GpsTime::from_nanos(k * 5_000_000), ..sample };
            s = mech.step(&s, &smp, &Body::zeros(), &Body::zeros()).unwrap();
        }
        // Fixed in the Earth: ECEF attitude and position must not change. Tolerance: f64
        // round-off (~1e-16 relative per step, 7.2e5 steps) amplified by the unstable vertical
        // channel, whose growth over 1 h is cosh(3600 s / 570 s) ≈ 280 (τ = √(R/2g)).
        assert!((s.pos_m.0 - pos.0).norm() < 1e-2, "drift {} m", (s.pos_m.0 - pos.0).norm());
        assert!(s.vel_m_s.norm() < 1e-5);
        assert!(s.att_ecef_from_body.angle_to(&q) < 1e-9);
    }

    #[test]
    fn bias_compensation_removes_a_known_bias() {
        let site = Geodetic::from_deg(10.0, 20.0, 0.0);
        let pos = site.to_ecef();
        let q = UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1);
        let s0 = NavState { t: GpsTime::EPOCH, pos_m: pos, vel_m_s: Ecef::zeros(), att_ecef_from_body: q };
        let clean = at_rest_sample(GpsTime::from_nanos(5_000_000), 0.005, &pos, &q);
        let ba = Body::new(0.01, -0.02, 0.03);
        let bg = Body::new(1e-4, 2e-4, -3e-4);
        let biased = ImuSample {
            delta_theta_b_rad: Body(clean.delta_theta_b_rad.0 + bg.0 * 0.005),
            delta_v_b_m_s: Body(clean.delta_v_b_m_s.0 + ba.0 * 0.005),
            ..clean
        };
        let a = propagate(&s0, &clean, &Body::zeros(), &Body::zeros()).unwrap();
        let b = propagate(&s0, &biased, &ba, &bg).unwrap();
        assert!((a.pos_m.0 - b.pos_m.0).norm() < 1e-9);
        assert!((a.vel_m_s.0 - b.vel_m_s.0).norm() < 1e-12);
        assert!(a.att_ecef_from_body.angle_to(&b.att_ecef_from_body) < 1e-13);
    }

    /// The remembered Earth turn equals the one computed at the step, bit for bit, also
    /// when the interval changes and changes back (a dropped sample, a second IMU rate).
    #[test]
    fn remembered_earth_turn_equals_the_fresh_one_bit_for_bit() {
        let pos = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let q = UnitQuaternion::from_euler_angles(0.02, -0.01, 1.1);
        let mut state = NavState {
            t: GpsTime::from_week_tow(2100, 0.0),
            pos_m: pos,
            vel_m_s: Ecef::new(3.0, -1.0, 0.5),
            att_ecef_from_body: q,
        };
        let (mut s, mut prev, mut g_mid) = (Strapdown::new(), None, None);
        for (k, dt) in [0.005, 0.005, 0.0075, 0.005, 0.01, 0.005].into_iter().enumerate() {
            let mut sample = at_rest_sample(state.t.add_seconds(dt), dt, &pos, &q);
            sample.delta_theta_b_rad.0.x += 1e-4 * k as f64;
            sample.delta_v_b_m_s.0.y += 2e-3 * k as f64;
            let (ba, bg) = (Body::new(1e-3, 0.0, -2e-3), Body::new(0.0, 1e-5, 0.0));
            let fresh = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -wgs84::OMEGA_E_RAD_S * dt);
            let (want, cur, g) =
                step_impl(&state, prev.as_ref(), &sample, &ba, &bg, &fresh, g_mid.as_ref()).unwrap();
            let got = s.step(&state, &sample, &ba, &bg).unwrap();
            assert_eq!(got, want, "step {k}, dt {dt}");
            (state, prev, g_mid) = (got, Some(cur), Some(g));
        }
    }

    /// The step on the components equals the operator form bit for bit over a run of
    /// irregular samples: rotations across the series' 0.1 rad boundary, a first step without
    /// the previous increments, a changing interval, biases, speeds of a car and beyond.
    #[test]
    fn advance_equals_the_operator_form_bit_for_bit() {
        let pos = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let q = UnitQuaternion::from_euler_angles(0.02, -0.01, 1.1);
        let mut state = NavState {
            t: GpsTime::from_week_tow(2100, 0.0),
            pos_m: pos,
            vel_m_s: Ecef::new(13.0, -21.0, 0.5),
            att_ecef_from_body: q,
        };
        let (mut s, mut prev, mut g_mid) = (Strapdown::new(), None, None);
        let bits = |n: &NavState| {
            let c = n.att_ecef_from_body.coords;
            [n.pos_m.x, n.pos_m.y, n.pos_m.z, n.vel_m_s.x, n.vel_m_s.y, n.vel_m_s.z, c[0], c[1], c[2], c[3]]
                .map(f64::to_bits)
        };
        let mut big = 0;
        for k in 0..3000u32 {
            let x = f64::from(k);
            let dt = if k % 500 == 7 { 0.0075 } else { 0.005 };
            // Rotation rates up to ≈ 30 rad/s (φ up to ≈ 0.15 rad at 200 Hz) now and then.
            let rate = if k % 97 < 3 { 30.0 } else { 1.5 };
            let w = Vector3::new((0.37 * x).sin(), (0.21 * x + 1.0).cos(), (0.13 * x).sin() - 0.2) * rate;
            let f = Vector3::new(2.0 * (0.05 * x).sin(), 3.0 * (0.11 * x).cos(), -9.8 + (0.7 * x).sin());
            let sample = ImuSample::from_rates(state.t.add_seconds(dt), dt, Body(w), Body(f));
            let (ba, bg) = (Body::new(1e-3, -2e-4, -2e-3), Body::new(3e-5, 1e-5, -4e-5));
            big += usize::from((w * dt).norm_squared() >= 1e-2);
            if k == 1500 {
                // After a reset the step is single-sample again (no previous increments).
                s.reset();
                (prev, g_mid) = (None, None);
            }
            let fresh = earth_turn(dt);
            let (want, cur, g) =
                step_impl(&state, prev.as_ref(), &sample, &ba, &bg, &fresh, g_mid.as_ref()).unwrap();
            let mut got = state;
            s.advance(&mut got, &sample, &ba, &bg).unwrap();
            assert_eq!(bits(&got), bits(&want), "step {k}");
            assert_eq!(got.t, want.t);
            (state, prev, g_mid) = (got, Some(cur), Some(g));
        }
        assert!(big > 50, "only {big} steps on the closed-form branch");
        // The Earth turn's quaternion has the two exact zeros the step leaves out.
        let e = earth_turn(0.005).coords;
        assert!(e[0] == 0.0 && e[1] == 0.0 && e[2] < 0.0 && e[3] > 0.0);
        // An error leaves the state as it was.
        let bad = ImuSample {
            dt_s: f64::NAN,
            ..ImuSample::from_rates(state.t, 0.005, Body::zeros(), Body::zeros())
        };
        let before = state;
        assert!(s.advance(&mut state, &bad, &Body::zeros(), &Body::zeros()).is_err());
        assert_eq!(bits(&state), bits(&before));
    }

    #[test]
    fn rejects_bad_interval() {
        let s0 = NavState {
            t: GpsTime::EPOCH,
            pos_m: Geodetic::from_deg(0.0, 0.0, 0.0).to_ecef(),
            vel_m_s: Ecef::zeros(),
            att_ecef_from_body: UnitQuaternion::identity(),
        };
        let bad = ImuSample {
            t: GpsTime::EPOCH,
            dt_s: 0.0,
            delta_theta_b_rad: Body::zeros(),
            delta_v_b_m_s: Body::zeros(),
        };
        assert!(matches!(
            propagate(&s0, &bad, &Body::zeros(), &Body::zeros()),
            Err(InsMechError::BadInterval { .. })
        ));
    }

    /// The closed form of the rotation average, as a matrix (the test reference).
    fn rotation_average_closed_form(phi: &Vector3<f64>) -> Matrix3<f64> {
        let th2 = phi.norm_squared();
        let th = th2.sqrt();
        let s = skew(phi);
        Matrix3::identity() + (1.0 - th.cos()) / th2 * s + (1.0 - th.sin() / th) / th2 * s * s
    }

    #[test]
    fn rotation_average_matches_numerical_average() {
        let v = Vector3::new(0.7, -1.9, 9.8);
        for phi in [Vector3::new(0.3, -0.2, 0.5), Vector3::new(0.05, 0.06, -0.04)] {
            let n = 2000;
            let mut acc = Matrix3::zeros();
            for i in 0..n {
                let tau = (i as f64 + 0.5) / n as f64;
                acc += UnitQuaternion::from_scaled_axis(phi * tau).to_rotation_matrix().into_inner();
            }
            acc /= n as f64;
            // Midpoint rule error ~ θ²/(24 n²).
            assert!((acc * v - rotation_average_times(&phi, &v)).norm() < 1e-7 * v.norm(), "{phi}");
        }
        let small = Vector3::new(1e-6, 2e-6, -1e-6);
        let exact = v + 0.5 * small.cross(&v);
        // Second-order term |φ|²/6 ≈ 1e-12 is what separates the two.
        assert!((rotation_average_times(&small, &v) - exact).norm() < 1e-11 * v.norm());
    }

    /// The series branch (θ < 0.1 rad) equals the closed form to its cancellation error: at
    /// θ = 0.1 − ε both are accurate (cancellation 1e-14), and below the series is the
    /// better of the two.
    #[test]
    fn rotation_average_series_matches_the_closed_form() {
        let v = Vector3::new(0.7, -1.9, 9.8);
        let axis = Vector3::new(0.3, -0.8, 0.52).normalize();
        for th in [0.0999, 0.05, 0.01, 2.5e-3] {
            let phi = axis * th;
            let d = (rotation_average_times(&phi, &v) - rotation_average_closed_form(&phi) * v).norm();
            // The closed form's cancellation error, ~1e-16/θ² relative in a and b, times
            // their weights θ and θ² in the result.
            assert!(d < 4e-16 * v.norm() / th + 1e-15 * v.norm(), "θ {th}: {d:e}");
        }
    }

    /// Gravity carried from the previous step's mid-point for the mid-point prediction moves
    /// the step by far less than the noise of any IMU: after a 100 m jump of the state (an
    /// injected correction much larger than any), the step differs from the one with fresh
    /// gravity by < 1e-12 m and m/s.
    #[test]
    fn carried_gravity_changes_a_step_by_nothing_measurable() {
        let pos = Geodetic::from_deg(33.97, -117.33, 250.0).to_ecef();
        let q = UnitQuaternion::from_euler_angles(0.02, -0.01, 1.1);
        let state = NavState {
            t: GpsTime::EPOCH,
            pos_m: pos,
            vel_m_s: Ecef::new(12.0, -5.0, 0.3),
            att_ecef_from_body: q,
        };
        let sample = at_rest_sample(GpsTime::from_nanos(5_000_000), 0.005, &pos, &q);
        let turn = earth_turn(0.005);
        let z = Body::zeros();
        let (fresh, _, _) = step_impl(&state, None, &sample, &z, &z, &turn, None).unwrap();
        let far = gravity_ecef_m_s2(&Ecef(pos.0 + Vector3::new(60.0, -50.0, 60.0))).0;
        let (carried, _, _) = step_impl(&state, None, &sample, &z, &z, &turn, Some(&far)).unwrap();
        assert!((fresh.pos_m.0 - carried.pos_m.0).norm() < 1e-12);
        assert!((fresh.vel_m_s.0 - carried.vel_m_s.0).norm() < 1e-12);
        assert!(
            fresh.pos_m != carried.pos_m
                || fresh.vel_m_s != carried.vel_m_s
                || far == gravity_ecef_m_s2(&pos).0
        );
    }

    #[test]
    fn lever_arm_of_a_rotating_vehicle() {
        // Vehicle at rest in ECEF but yawing at 0.5 rad/s: the antenna 1 m ahead moves at
        // 0.5 m/s to the right of the body.
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let c_en = site.rot_ned_from_ecef().transpose();
        let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(c_en));
        let s = NavState {
            t: GpsTime::EPOCH,
            pos_m: site.to_ecef(),
            vel_m_s: Ecef::zeros(),
            att_ecef_from_body: q,
        };
        let w_ib = Body(Vector3::new(0.0, 0.0, 0.5) + q.inverse() * earth_rate_ecef_rad_s().0);
        let lever = Body::new(1.0, 0.0, 0.0);
        let v = s.antenna_velocity_m_s(&lever, &w_ib);
        let v_body = q.inverse() * v.0;
        assert!((v_body - Vector3::new(0.0, 0.5, 0.0)).norm() < 1e-12);
        let p = s.antenna_position_m(&lever);
        // ECEF coordinates of 6.4e6 m carry ~1e-9 m of round-off.
        assert!(((p.0 - s.pos_m.0).norm() - 1.0).abs() < 1e-8);
    }
}
