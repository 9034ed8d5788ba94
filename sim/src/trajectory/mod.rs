//! Rover trajectories: the source of the rover's true kinematic state.
//!
//! Every trajectory implements [`Trajectory`]: the GNSS world asks it for the antenna state at
//! each epoch and the IMU model asks it for the inertial truth at 200 Hz. [`Static`] (a
//! parked rover, the earlier phase's case) lives here; the street route with U-turns and
//! stops lives in its own module, and [`sampled`] interpolates a recorded motion (e.g. a
//! hardware simulator's motion log) between its samples.
//!
//! Frames: position, velocity and acceleration of the IMU reference point in ECEF;
//! attitude as the rotation body (forward-right-down) → ECEF; angular rate of the body with
//! respect to ECEF expressed in body axes.

pub mod sampled;
pub mod street;

use estimator::types::frames::{earth_rate_ecef_rad_s, gravity_ecef_m_s2, Body, Ecef, Geodetic};
use estimator::types::time::GpsTime;
use nalgebra::UnitQuaternion;

/// The true kinematic state of the vehicle (IMU reference point) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Time of validity.
    pub t: GpsTime,
    /// Position, ECEF, m.
    pub pos_m: Ecef,
    /// Velocity with respect to the Earth, ECEF axes, m/s.
    pub vel_m_s: Ecef,
    /// Acceleration with respect to the Earth (second derivative of `pos_m` in the rotating
    /// ECEF frame), m/s².
    pub acc_m_s2: Ecef,
    /// Attitude: rotation from body (forward-right-down) to ECEF axes.
    pub att_ecef_from_body: UnitQuaternion<f64>,
    /// Angular rate of the body with respect to ECEF, body axes, rad/s.
    pub omega_eb_b_rad_s: Body,
}

/// A source of truth for the rover.
pub trait Trajectory: Send + Sync {
    /// First instant covered.
    fn start(&self) -> GpsTime;
    /// Length covered, s.
    fn duration_s(&self) -> f64;
    /// True state at `t` (clamped to the covered interval).
    fn state_at(&self, t: GpsTime) -> TruthState;
    /// True state `tau_s` seconds after [`Trajectory::start`], without the nanosecond rounding
    /// of [`GpsTime`] (used by the IMU quadrature). Default: via [`Trajectory::state_at`].
    fn state_at_offset_s(&self, tau_s: f64) -> TruthState {
        self.state_at(self.start().add_seconds(tau_s))
    }
    /// Offsets from the start (s, increasing) where some derivative of the motion is
    /// discontinuous; the IMU quadrature splits its intervals there. Default: none.
    fn breakpoints_s(&self) -> Vec<f64> {
        Vec::new()
    }
    /// [`Trajectory::state_at_offset_s`], the same bits, for a caller that evaluates at
    /// nearby, mostly increasing offsets (the IMU record at 200 Hz) and carries `hint`, where
    /// the last evaluation stood, instead of a search per evaluation. Default: the plain one.
    fn state_at_offset_s_hinted(&self, tau_s: f64, hint: &mut EvalHint) -> TruthState {
        let _ = hint;
        self.state_at_offset_s(tau_s)
    }
}

/// Where a trajectory's last evaluation stood among its pieces (e.g. the street route's
/// longitudinal primitive and path section), for [`Trajectory::state_at_offset_s_hinted`].
/// Opaque; start from `EvalHint::default()`. Any hint gives the same state: it only saves the
/// search when the offset is in the same piece or the next.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EvalHint {
    pub(crate) piece: usize,
    pub(crate) section: usize,
}

/// The index of the piece covering `x` among `pieces` sorted by `start` (non-decreasing):
/// `pieces.partition_point(|p| start(p) <= x).saturating_sub(1)`, the answer of a binary
/// search, taken from `*hint` (the last answer) or the piece after it when one of them is
/// the answer, else searched; `*hint` is updated. The piece `i` is the answer iff
/// `start(i) <= x` (or `i` = 0) and not `start(i + 1) <= x` (or `i` is the last): the
/// predicate is monotone over sorted starts, and false everywhere for a NaN `x`.
#[inline]
pub(crate) fn piece_at<T>(pieces: &[T], start: impl Fn(&T) -> f64, x: f64, hint: &mut usize) -> usize {
    // The predicate of the binary search: the piece starts at or before x.
    let starts_by = |p: &T| start(p) <= x;
    let i = *hint;
    if let Some(p) = pieces.get(i) {
        if i == 0 || starts_by(p) {
            match pieces.get(i + 1) {
                None => return i,
                Some(next) if !starts_by(next) => return i,
                Some(_) => {
                    if pieces.get(i + 2).is_none_or(|after| !starts_by(after)) {
                        *hint = i + 1;
                        return i + 1;
                    }
                }
            }
        }
    }
    let found = pieces.partition_point(starts_by).saturating_sub(1);
    *hint = found;
    found
}

impl TruthState {
    /// Angular rate of the body with respect to inertial space, body axes:
    /// `ω_ib^b = ω_eb^b + C_be ω_ie^e` (Groves eq. 2.48), rad/s — what an ideal gyro triad senses.
    pub fn omega_ib_b_rad_s(&self) -> Body {
        Body(self.omega_eb_b_rad_s.0 + self.att_ecef_from_body.inverse() * earth_rate_ecef_rad_s().0)
    }

    /// Specific force in body axes, `f^b = C_be (r̈^e + 2 ω_ie × v^e − g^e(r))` with `g` the
    /// WGS-84 gravity (gravitation + centrifugal) of [`gravity_ecef_m_s2`] (Groves eq. 5.34
    /// solved for f), m/s² — what an ideal accelerometer triad senses.
    pub fn f_ib_b_m_s2(&self) -> Body {
        let w = earth_rate_ecef_rad_s().0;
        let f_e = self.acc_m_s2.0 + 2.0 * w.cross(&self.vel_m_s.0) - gravity_ecef_m_s2(&self.pos_m).0;
        Body(self.att_ecef_from_body.inverse() * f_e)
    }

    /// Position and Earth-relative velocity of a point at `lever_arm_b_m` (body axes, from
    /// the IMU reference point), e.g. the GNSS antenna: `p + C_eb l`, `v + C_eb (ω_eb^b × l)`.
    pub fn at_lever_arm(&self, lever_arm_b_m: &Body) -> (Ecef, Ecef) {
        let q = self.att_ecef_from_body;
        (
            Ecef(self.pos_m.0 + q * lever_arm_b_m.0),
            Ecef(self.vel_m_s.0 + q * self.omega_eb_b_rad_s.0.cross(&lever_arm_b_m.0)),
        )
    }
}

/// A rover parked at a fixed geodetic point, facing a fixed heading.
#[derive(Debug, Clone)]
pub struct Static {
    start: GpsTime,
    duration_s: f64,
    pos_m: Ecef,
    att: UnitQuaternion<f64>,
}

impl Static {
    /// Parked at `site`, body x axis pointing at `heading_rad` (clockwise from north), level.
    pub fn new(start: GpsTime, duration_s: f64, site: Geodetic, heading_rad: f64) -> Self {
        let c_en = site.rot_ned_from_ecef().transpose();
        let c_nb = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), heading_rad);
        let c_eb = nalgebra::Rotation3::from_matrix_unchecked(c_en * c_nb.matrix());
        Self { start, duration_s, pos_m: site.to_ecef(), att: UnitQuaternion::from_rotation_matrix(&c_eb) }
    }
}

impl Trajectory for Static {
    fn start(&self) -> GpsTime {
        self.start
    }
    fn duration_s(&self) -> f64 {
        self.duration_s
    }
    fn state_at(&self, t: GpsTime) -> TruthState {
        TruthState {
            t,
            pos_m: self.pos_m,
            vel_m_s: Ecef::zeros(),
            acc_m_s2: Ecef::zeros(),
            att_ecef_from_body: self.att,
            omega_eb_b_rad_s: Body::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hinted piece search answers as `partition_point` for sorted starts with repeats,
    /// keys before, between, on and after them, NaN, and any hint (stale, past the end).
    #[test]
    fn piece_at_answers_as_the_binary_search() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut checked = 0;
        for len in 0..12usize {
            for _ in 0..40 {
                let mut starts: Vec<f64> = (0..len).map(|_| f64::from(rng.random_range(0..8u8))).collect();
                starts.sort_by(f64::total_cmp);
                let mut keys: Vec<f64> = (-2..20).map(|k| f64::from(k) * 0.5).collect();
                keys.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0]);
                let mut hint = rng.random_range(0..len + 3);
                for round in 0..3 {
                    for &x in &keys {
                        if round == 2 {
                            hint = rng.random_range(0..len + 3);
                        }
                        let expected = starts.partition_point(|&s| s <= x).saturating_sub(1);
                        assert_eq!(piece_at(&starts, |&s| s, x, &mut hint), expected, "{starts:?} {x}");
                        assert_eq!(hint, expected);
                        checked += 1;
                    }
                    keys.reverse();
                }
            }
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn static_heading_east_points_body_x_east() {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let s = Static::new(GpsTime::EPOCH, 10.0, site, 90f64.to_radians());
        let x_ecef = s.state_at(GpsTime::EPOCH).att_ecef_from_body * nalgebra::Vector3::x();
        let x_ned = site.rot_ned_from_ecef() * x_ecef;
        assert!((x_ned - nalgebra::Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }
}
