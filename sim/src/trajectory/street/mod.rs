//! A car driven back and forth along a city street: U-turns at both ends, traffic lights,
//! other traffic — the rover of the seed's experiment (seed §VI-A, Appendix A: Columbia Ave.
//! near Iowa Ave., Riverside CA, four round trips, predominantly east–west, two traffic
//! lights, nearly 1 g of horizontal acceleration at times).
//!
//! ## Geometry
//! The street is a straight segment of `length_m` starting at `start` with azimuth
//! `heading_deg`. Everything is built in the local NED frame `n0` at `start` (fixed to the
//! Earth) and rotated into ECEF with the constant `C_e,n0`, so ECEF velocity and acceleration
//! are exact derivatives of the ECEF position. The path is parametrized by horizontal arc
//! length `s`: straight passes alternate with left U-turns (right-hand traffic) whose curvature
//! rises from 0 to `1/r` and back along cubic smoothstep transitions (κ and dκ/ds continuous,
//! so lateral acceleration and roll rate are continuous); the turn is symmetric and returns to
//! the same along-street position, offset sideways by its width (the opposite lane). The road
//! height is `h(x) = h0 + grade·x + A sin(2πx/λ)` along the street, plus the ellipsoid
//! curvature term `N²/2R_M + E²/2R_N` in the down coordinate so the road follows the
//! ellipsoid (Groves §2.4).
//!
//! ## Longitudinal motion
//! Speed changes are raised-cosine acceleration pulses `a(τ) = Δv/D (1 − cos 2πτ/D)`
//! (acceleration and jerk continuous, jerk bounded by `2πΔv/D²`); their duration is the
//! longer of `2|Δv|/a_lim` and `√(2π|Δv|/j_lim)`. Between constraints the car cruises. The
//! plan is made pass by pass, event by event: each traffic light is green or red at the
//! moment the car would reach its stop line without stopping (cycle `cycle_s`, red for the
//! first `red_s` of each cycle after `offset_s`); on red the car brakes to a stop at the line
//! and leaves `reaction_s` after the light turns green. The seeded traffic component draws,
//! per pass, the cruise speed (fraction of the limit), an optional extra stop (car ahead
//! turning, pedestrian) and an optional slow zone (following a slower car); per stop the
//! braking level, per U-turn its speed. On the cruise segments of the straight passes the
//! driver's speed fluctuates ("acceleration noise", `accel_noise_m_s2`): a band-limited
//! displacement that vanishes with its first three derivatives at both ends of each segment,
//! so the plan's times and places are kept (model and sources in `driver.rs`).
//!
//! ## Attitude
//! Heading ψ from the path tangent, pitch θ = atan(−dD/ds) + k_p·s̈ (grade plus dive/squat),
//! roll φ = −k_r·ṡ²κ (body roll away from the turn); body axes forward-right-down;
//! `C_n0,b = R_z(ψ) R_y(θ) R_x(φ)`. The angular rate is the exact Euler-angle kinematics of
//! these analytic angles (Groves eq. 2.56): `ω_eb^b = [φ̇ − ψ̇ sinθ, θ̇ cosφ + ψ̇ sinφ cosθ,
//! −θ̇ sinφ + ψ̇ cosφ cosθ]`.
//!
//! Limitations: a straight street (no bends between the ends); no lane changes; the
//! suspension is quasi-static (no pitch/roll oscillation); traffic is a stochastic caricature.

mod config;
mod driver;
mod geometry;
mod planner;

pub use config::{RouteConfig, RouteConfigRaw, RouteError, TrafficLight};

use super::{piece_at, EvalHint, Trajectory, TruthState};
use driver::{sin_cos_small, DriverSpectrum, SpeedFluctuation};
use estimator::types::frames::{Body, Ecef, Geodetic};
use estimator::types::time::GpsTime;
use geometry::{Primitive, Section, UTurn, UndulationAnchors};
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector2, Vector3};
use planner::u_turn_speed_and_transition;
use rand::{Rng, SeedableRng};
use std::f64::consts::{PI, TAU};

/// Why the car stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    /// At the stop line of traffic light `i` (index into the config's lights).
    Light(usize),
    /// Traffic (a random extra stop).
    Traffic,
}

/// A traffic light met on a pass, and what the car did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightEncounter {
    /// Light index.
    pub light: usize,
    /// Pass index (0-based; even passes go from `start` outwards).
    pub pass: usize,
    /// Route time at which the car would have reached the stop line without stopping, s.
    pub arrival_if_not_stopping_s: f64,
    /// Whether the light was red then (the car stopped).
    pub stopped: bool,
    /// Route time the car left the stop line (stopped) or passed it, s.
    pub departure_s: f64,
}

/// A stop (speed zero) of the car during the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRecord {
    /// Reason.
    pub kind: StopKind,
    /// Route time of arrival, s.
    pub from_s: f64,
    /// Route time of departure, s.
    pub to_s: f64,
    /// Arc length at the stop, m.
    pub s_m: f64,
}

/// The street route as a [`Trajectory`].
#[derive(Debug, Clone)]
pub struct StreetTrajectory {
    start: GpsTime,
    duration_s: f64,
    cfg: RouteConfigRaw,
    origin: Geodetic,
    origin_ecef: Ecef,
    c_e_n0: Matrix3<f64>,
    q_e_n0: UnitQuaternion<f64>,
    r_m: f64,
    r_n: f64,
    street_u: Vector2<f64>,
    /// `2π / undulation_wavelength_m`, rad/m.
    undulation_wavenumber_rad_m: f64,
    /// `(sin kx, cos kx)` of the undulation's phase at anchors along the street, for
    /// [`StreetTrajectory::undulation_sin_cos`].
    undulation_anchors: UndulationAnchors,
    u_turn: UTurn,
    sections: Vec<Section>,
    prims: Vec<Primitive>,
    /// Per primitive: the truth while the car holds still (a hold's longitudinal state does
    /// not depend on time, so neither does anything but `t`), `None` for a moving one. Most
    /// of a parked or light-stopped stretch's IMU quadrature nodes land here.
    hold_states: Vec<Option<TruthState>>,
    /// Per primitive: the driver's speed fluctuation on a cruise of a straight pass, added
    /// to the primitive's motion (all `None` with `accel_noise_m_s2` = 0).
    fluctuations: Vec<Option<SpeedFluctuation>>,
    breakpoints_s: Vec<f64>,
    u_turn_count: usize,
    drive_end_s: f64,
    encounters: Vec<LightEncounter>,
    stops: Vec<StopRecord>,
}

impl StreetTrajectory {
    /// Build the route from a validated config; `seed` drives the traffic component (use one
    /// stream per scenario, e.g. `sim::rng::stream(seed, "route/traffic")`). The route is a
    /// pure function of (config, rng state). The driver's speed fluctuation draws from its
    /// own stream, keyed by the next 32 bytes of `rng` after the plan: the traffic draws are
    /// those of the same route without it.
    pub fn new(start: GpsTime, cfg: &RouteConfig, rng: &mut impl Rng) -> Result<Self, RouteError> {
        let mut traj = Self::planned(start, cfg, rng)?;
        traj.fluctuations = vec![None; traj.prims.len()];
        if traj.cfg.accel_noise_m_s2 > 0.0 {
            let mut driver = rand_chacha::ChaCha8Rng::from_seed(rng.random());
            let spectrum =
                DriverSpectrum::draw(traj.cfg.accel_noise_m_s2, traj.cfg.accel_noise_period_s, &mut driver);
            traj.fluctuations = traj
                .prims
                .iter()
                .map(|p| {
                    let cruise = p.dv_m_s == 0.0 && p.v0_m_s > 0.0;
                    let mid_s_m = p.s0_m + 0.5 * p.v0_m_s * p.dur_s;
                    (cruise && !traj.in_u_turn(mid_s_m))
                        .then(|| spectrum.segment(p.dur_s, p.v0_m_s, traj.cfg.speed_limit_m_s, &mut driver))
                        .flatten()
                })
                .collect();
            traj.breakpoints_s = traj.compute_breakpoints();
        }
        traj.hold_states = traj
            .prims
            .iter()
            .map(|p| {
                let holds = p.v0_m_s == 0.0 && p.dv_m_s == 0.0;
                holds.then(|| traj.state_from_longitudinal(p.eval(0.0), start, None))
            })
            .collect();
        Ok(traj)
    }

    /// How long the route [`StreetTrajectory::new`] builds from the same (config, rng state)
    /// drives, s, from its plan alone: the driver's speed fluctuation keeps the plan's times
    /// and places, so the fluctuation (drawing its segments was ~12 M instructions, 0.3 % of
    /// a default `dgnss run`) is not made. The same errors as `new`, which fails only in the
    /// plan.
    pub fn planned_duration_s(
        start: GpsTime,
        cfg: &RouteConfig,
        rng: &mut impl Rng,
    ) -> Result<f64, RouteError> {
        Ok(Self::planned(start, cfg, rng)?.duration_s)
    }

    /// The route's plan (sections, primitives, stops), without the driver's fluctuation and
    /// the held states.
    fn planned(start: GpsTime, cfg: &RouteConfig, rng: &mut impl Rng) -> Result<Self, RouteError> {
        let c = cfg.values().clone();
        let origin = cfg.start();
        let c_e_n0 = origin.rot_ned_from_ecef().transpose();
        let q_e_n0 = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_e_n0));
        let h0 = c.heading_deg.to_radians();
        let street_u = Vector2::new(h0.cos(), h0.sin());
        let right = Vector2::new(-h0.sin(), h0.cos());

        let (_, tr) = u_turn_speed_and_transition(&c);
        let u_turn = UTurn::new(c.u_turn_radius_m, tr);
        let u_end = u_turn.pos(u_turn.len_m);
        // Lateral offset of the return lane (to the left = −right).
        let width_m = -u_end.y;

        // Sections: pass 0 outwards on the right lane, U-turn, pass 1 back, U-turn, ...
        let passes = 2 * c.round_trips as usize;
        let mut sections = Vec::new();
        let mut s_acc = 0.0;
        for k in 0..passes {
            let outward = k % 2 == 0;
            let p0 = if outward { Vector2::zeros() } else { street_u * c.length_m - right * width_m };
            // Pass k runs with heading h0 − kπ (each left U-turn turns by −π).
            let psi0 = h0 - PI * k as f64;
            sections.push(Section::new(s_acc, c.length_m, p0, psi0, false));
            s_acc += c.length_m;
            if k + 1 < passes {
                let p_end = p0 + Vector2::new(psi0.cos(), psi0.sin()) * c.length_m;
                sections.push(Section::new(s_acc, u_turn.len_m, p_end, psi0, true));
                s_acc += u_turn.len_m;
            }
        }

        let mut traj = Self {
            start,
            duration_s: 0.0,
            origin,
            origin_ecef: origin.to_ecef(),
            c_e_n0,
            q_e_n0,
            r_m: origin.meridian_radius_m() + origin.h_m,
            r_n: origin.prime_vertical_radius_m() + origin.h_m,
            street_u,
            undulation_wavenumber_rad_m: TAU / c.undulation_wavelength_m,
            undulation_anchors: UndulationAnchors::new(TAU / c.undulation_wavelength_m, c.length_m),
            u_turn,
            sections,
            prims: Vec::new(),
            hold_states: Vec::new(),
            fluctuations: Vec::new(),
            breakpoints_s: Vec::new(),
            u_turn_count: passes - 1,
            drive_end_s: 0.0,
            encounters: Vec::new(),
            stops: Vec::new(),
            cfg: c,
        };
        traj.plan(rng)?;
        Ok(traj)
    }

    /// Whether arc length `s_m` lies on a U-turn section.
    fn in_u_turn(&self, s_m: f64) -> bool {
        let i = self.sections.partition_point(|sec| sec.s0_m <= s_m).saturating_sub(1);
        self.sections.get(i).is_some_and(|sec| sec.u_turn)
    }

    /// (s, ṡ, s̈, s⃛) of primitive `i` at its local time `tau_s`, with the driver's
    /// fluctuation.
    fn prim_eval(&self, i: usize, tau_s: f64) -> [f64; 4] {
        let mut e = self.prims[i].eval(tau_s);
        if let Some(f) = self.fluctuations.get(i).and_then(Option::as_ref) {
            let d = f.eval(tau_s);
            for (x, dx) in e.iter_mut().zip(d) {
                *x += dx;
            }
        }
        e
    }

    /// First route time the car reaches arc length `s_m` (bisection inside the primitive;
    /// the driver's fluctuation keeps each cruise's end points, and s(t) increasing).
    fn time_at_arc(&self, s_m: f64) -> Option<f64> {
        let i = self
            .prims
            .iter()
            .position(|p| p.end().1 >= s_m && p.s0_m <= s_m && (p.v0_m_s > 0.0 || p.dv_m_s > 0.0))?;
        let p = &self.prims[i];
        let (mut lo, mut hi) = (0.0, p.dur_s);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.prim_eval(i, mid)[0] < s_m {
                lo = mid
            } else {
                hi = mid
            }
        }
        Some(p.t0_s + 0.5 * (lo + hi))
    }

    /// Index of the primitive covering route time `tau_s` (already clamped to the route).
    fn prim_index(&self, tau_s: f64) -> usize {
        self.prims.partition_point(|p| p.t0_s <= tau_s).saturating_sub(1)
    }

    /// (s, ṡ, s̈, s⃛) at route time `tau_s` from primitive `i` (that of the clamped time);
    /// outside the route the car is parked.
    fn longitudinal(&self, i: usize, tau_s: f64) -> [f64; 4] {
        let tau = tau_s.clamp(0.0, self.duration_s);
        let p = &self.prims[i];
        let mut e = self.prim_eval(i, (tau - p.t0_s).clamp(0.0, p.dur_s));
        if tau_s < 0.0 || tau_s > self.duration_s {
            e[1] = 0.0;
            e[2] = 0.0;
            e[3] = 0.0;
        }
        e
    }

    /// Full truth at route time `tau_s` (seconds after [`Trajectory::start`]), without the
    /// nanosecond rounding of [`GpsTime`]; used for the IMU quadrature.
    pub fn state_at_offset(&self, tau_s: f64) -> TruthState {
        let i = self.prim_index(tau_s.clamp(0.0, self.duration_s));
        self.state_in_primitive(i, tau_s, None)
    }

    /// [`StreetTrajectory::state_at_offset`] with the primitive and the path section found
    /// from `hint` (the same indices, so the same bits): the two binary searches were ≈ 6 %
    /// of the route's evaluation in the 200 Hz IMU record (callgrind).
    pub fn state_at_offset_hinted(&self, tau_s: f64, hint: &mut EvalHint) -> TruthState {
        let tau = tau_s.clamp(0.0, self.duration_s);
        let i = piece_at(&self.prims, |p| p.t0_s, tau, &mut hint.piece);
        self.state_in_primitive(i, tau_s, Some(&mut hint.section))
    }

    /// The truth at route time `tau_s` from primitive `i` (that of the clamped time).
    fn state_in_primitive(&self, i: usize, tau_s: f64, section_hint: Option<&mut usize>) -> TruthState {
        let t = self.start.add_seconds(tau_s);
        if let Some(held) = self.hold_states.get(i).copied().flatten().filter(|_| !tau_s.is_nan()) {
            return TruthState { t, ..held };
        }
        self.state_from_longitudinal(self.longitudinal(i, tau_s), t, section_hint)
    }

    /// The truth at time tag `t` for the longitudinal state (s, ṡ, s̈, s⃛).
    fn state_from_longitudinal(
        &self,
        [s, sd, sdd, sddd]: [f64; 4],
        t: GpsTime,
        section_hint: Option<&mut usize>,
    ) -> TruthState {
        let pp = self.path_at_hinted(s, section_hint);
        let (sp, cp) = pp.sin_cos_psi;
        let t_hat = Vector2::new(cp, sp);
        let n_hat = Vector2::new(-sp, cp);
        let (d, grad, hess) = self.road_down(&pp.ne);
        // Horizontal kinematics.
        let v_h = t_hat * sd;
        let a_h = t_hat * sdd + n_hat * (sd * sd * pp.kappa);
        let tht = (hess * t_hat).dot(&t_hat);
        let d_dot = grad.dot(&v_h);
        let d_ddot = sd * sd * tht + grad.dot(&a_h);
        let pos_n0 = Vector3::new(pp.ne.x, pp.ne.y, d);
        let vel_n0 = Vector3::new(v_h.x, v_h.y, d_dot);
        let acc_n0 = Vector3::new(a_h.x, a_h.y, d_ddot);
        // Attitude.
        let ds = grad.dot(&t_hat); // dD/ds
        let dds_dt = sd * (tht + grad.dot(&n_hat) * pp.kappa);
        let kp = self.cfg.pitch_gain_rad_per_m_s2;
        let kr = self.cfg.roll_gain_rad_per_m_s2;
        let theta = (-ds).atan() + kp * sdd;
        let theta_dot = -dds_dt / (1.0 + ds * ds) + kp * sddd;
        let phi = -kr * sd * sd * pp.kappa;
        let phi_dot = -kr * (2.0 * sd * sdd * pp.kappa + sd * sd * sd * pp.dkappa_ds);
        let psi_dot = pp.kappa * sd;
        // sin(±0) = ±0 and cos(±0) = 1 exactly (IEEE 754): on straight passes φ is a signed
        // zero and its sine and cosine need no call.
        // Pitch and roll are small angles: their sines and cosines by the series of
        // `sin_cos_small` (two library calls were ≈ 4 % of the IMU record).
        let (sf, cf) = if phi == 0.0 { (phi, 1.0) } else { sin_cos_small(phi) };
        let half_phi = phi * 0.5;
        let sin_cos_half_phi = if half_phi == 0.0 { (half_phi, 1.0) } else { sin_cos_small(half_phi) };
        let (st, ct) = sin_cos_small(theta);
        let omega_eb_b = Body::new(
            phi_dot - psi_dot * st,
            theta_dot * cf + psi_dot * sf * ct,
            -theta_dot * sf + psi_dot * cf * ct,
        );
        let q_n0_b =
            quat_from_half_angle_sin_cos(sin_cos_half_phi, sin_cos_small(theta * 0.5), pp.sin_cos_half_psi);
        TruthState {
            t,
            pos_m: Ecef(self.origin_ecef.0 + self.c_e_n0 * pos_n0),
            vel_m_s: Ecef(self.c_e_n0 * vel_n0),
            acc_m_s2: Ecef(self.c_e_n0 * acc_n0),
            att_ecef_from_body: self.q_e_n0 * q_n0_b,
            omega_eb_b_rad_s: omega_eb_b,
        }
    }

    /// Route time at which the car parks at the end of the last pass, s.
    pub fn drive_end_s(&self) -> f64 {
        self.drive_end_s
    }

    /// Number of U-turns on the route.
    pub fn u_turn_count(&self) -> usize {
        self.u_turn_count
    }

    /// Every traffic-light encounter and the decision taken.
    pub fn light_encounters(&self) -> &[LightEncounter] {
        &self.encounters
    }

    /// Every stop of the car (lights and traffic).
    pub fn stops(&self) -> &[StopRecord] {
        &self.stops
    }

    /// Width of a U-turn (lateral offset between the two lanes), m.
    pub fn u_turn_width_m(&self) -> f64 {
        -self.u_turn.pos(self.u_turn.len_m).y
    }

    /// Geodetic origin of the route (its start).
    pub fn origin(&self) -> Geodetic {
        self.origin
    }
}

/// `R_z(ψ) R_y(θ) R_x(φ)` as a unit quaternion from the sines and cosines of the half angles
/// (φ/2, θ/2, ψ/2): nalgebra 0.34's `UnitQuaternion::from_euler_angles`, term for term in the
/// same order (so the same bits), with the sines and cosines supplied by the caller so that
/// the fixed heading of a straight pass and a zero roll cost no trigonometric call.
fn quat_from_half_angle_sin_cos(
    (sr, cr): (f64, f64),
    (sp, cp): (f64, f64),
    (sy, cy): (f64, f64),
) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ))
}

impl Trajectory for StreetTrajectory {
    fn start(&self) -> GpsTime {
        self.start
    }
    fn duration_s(&self) -> f64 {
        self.duration_s
    }
    fn state_at(&self, t: GpsTime) -> TruthState {
        let mut s = self.state_at_offset(t.seconds_since(self.start));
        s.t = t;
        s
    }
    fn state_at_offset_s(&self, tau_s: f64) -> TruthState {
        self.state_at_offset(tau_s)
    }
    fn state_at_offset_s_hinted(&self, tau_s: f64, hint: &mut EvalHint) -> TruthState {
        self.state_at_offset_hinted(tau_s, hint)
    }
    fn breakpoints_s(&self) -> Vec<f64> {
        self.breakpoints_s.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn default_route(seed: u64) -> StreetTrajectory {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        StreetTrajectory::new(GpsTime::from_week_tow(2000, 0.0), &RouteConfig::default(), &mut rng).unwrap()
    }

    /// The evaluation as it was before the per-section trigonometry, the held-state cache,
    /// the half-angle quaternion and the small-angle series (verbatim), to check that the
    /// first three are the same bits and the series the same to rounding.
    fn reference_state_at_offset(r: &StreetTrajectory, tau_s: f64) -> TruthState {
        let longitudinal = |tau_s: f64| {
            let tau = tau_s.clamp(0.0, r.duration_s);
            let i = r.prims.partition_point(|p| p.t0_s <= tau).saturating_sub(1);
            let p = &r.prims[i];
            let local = (tau - p.t0_s).clamp(0.0, p.dur_s);
            let mut e = p.eval(local);
            if let Some(f) = &r.fluctuations[i] {
                let d = f.eval(local);
                (0..4).for_each(|k| e[k] += d[k]);
            }
            if tau_s < 0.0 || tau_s > r.duration_s {
                e[1] = 0.0;
                e[2] = 0.0;
                e[3] = 0.0;
            }
            e
        };
        let path_at = |s_m: f64| {
            let s_max = r.sections.last().map(|s| s.s0_m + s.len_m).unwrap_or(0.0);
            let s = s_m.clamp(0.0, s_max);
            let i = r.sections.partition_point(|sec| sec.s0_m <= s).saturating_sub(1);
            let sec = &r.sections[i];
            let sig = s - sec.s0_m;
            let (c, sn) = (sec.psi0.cos(), sec.psi0.sin());
            let fwd = Vector2::new(c, sn);
            let right = Vector2::new(-sn, c);
            if sec.u_turn {
                let local = r.u_turn.pos(sig);
                let (kappa, dk) = r.u_turn.curvature(sig);
                (sec.p0 + fwd * local.x + right * local.y, sec.psi0 + r.u_turn.dpsi(sig), kappa, dk)
            } else {
                (sec.p0 + fwd * sig, sec.psi0, 0.0, 0.0)
            }
        };
        let road_down = |ne: &Vector2<f64>| {
            let c = &r.cfg;
            let u = r.street_u;
            let x = u.dot(ne);
            let k = TAU / c.undulation_wavelength_m;
            let (sk, ck) = (k * x).sin_cos();
            let h = c.grade * x + c.undulation_m * sk;
            let dh = c.grade + c.undulation_m * k * ck;
            let d2h = -c.undulation_m * k * k * sk;
            let d = -h + ne.x * ne.x / (2.0 * r.r_m) + ne.y * ne.y / (2.0 * r.r_n);
            let grad = -dh * u + Vector2::new(ne.x / r.r_m, ne.y / r.r_n);
            let hess = -d2h * u * u.transpose() + Matrix2::new(1.0 / r.r_m, 0.0, 0.0, 1.0 / r.r_n);
            (d, grad, hess)
        };
        let [s, sd, sdd, sddd] = longitudinal(tau_s);
        let (ne, psi, kappa, dkappa_ds) = path_at(s);
        let (sp, cp) = psi.sin_cos();
        let t_hat = Vector2::new(cp, sp);
        let n_hat = Vector2::new(-sp, cp);
        let (d, grad, hess) = road_down(&ne);
        let v_h = t_hat * sd;
        let a_h = t_hat * sdd + n_hat * (sd * sd * kappa);
        let tht = (hess * t_hat).dot(&t_hat);
        let d_dot = grad.dot(&v_h);
        let d_ddot = sd * sd * tht + grad.dot(&a_h);
        let pos_n0 = Vector3::new(ne.x, ne.y, d);
        let vel_n0 = Vector3::new(v_h.x, v_h.y, d_dot);
        let acc_n0 = Vector3::new(a_h.x, a_h.y, d_ddot);
        let ds = grad.dot(&t_hat);
        let dds_dt = sd * (tht + grad.dot(&n_hat) * kappa);
        let kp = r.cfg.pitch_gain_rad_per_m_s2;
        let kr = r.cfg.roll_gain_rad_per_m_s2;
        let theta = (-ds).atan() + kp * sdd;
        let theta_dot = -dds_dt / (1.0 + ds * ds) + kp * sddd;
        let phi = -kr * sd * sd * kappa;
        let phi_dot = -kr * (2.0 * sd * sdd * kappa + sd * sd * sd * dkappa_ds);
        let psi_dot = kappa * sd;
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let omega_eb_b = Body::new(
            phi_dot - psi_dot * st,
            theta_dot * cf + psi_dot * sf * ct,
            -theta_dot * sf + psi_dot * cf * ct,
        );
        let q_n0_b = UnitQuaternion::from_euler_angles(phi, theta, psi);
        TruthState {
            t: r.start.add_seconds(tau_s),
            pos_m: Ecef(r.origin_ecef.0 + r.c_e_n0 * pos_n0),
            vel_m_s: Ecef(r.c_e_n0 * vel_n0),
            acc_m_s2: Ecef(r.c_e_n0 * acc_n0),
            att_ecef_from_body: r.q_e_n0 * q_n0_b,
            omega_eb_b_rad_s: omega_eb_b,
        }
    }

    /// Every number of a truth state as bits (so −0 ≠ +0 and NaN = NaN).
    fn bits(s: &TruthState) -> (i64, Vec<u64>) {
        let q = s.att_ecef_from_body.quaternion().coords;
        let v = [s.pos_m.0, s.vel_m_s.0, s.acc_m_s2.0, s.omega_eb_b_rad_s.0];
        (s.t.nanos(), v.iter().flat_map(|x| x.iter()).chain(q.iter()).map(|x| x.to_bits()).collect())
    }

    /// The largest differences of the evaluation from the reference, whose pitch, roll and
    /// road undulation take the library's `sin_cos` where the evaluation takes
    /// `sin_cos_small` and the undulation's anchors: the time bit for bit, the rest within a
    /// few roundings.
    #[derive(Default)]
    struct Rounding {
        differ: usize,
        pos: f64,
        vel: f64,
        acc: f64,
        q: f64,
        omega_eb: f64,
        omega_ib: f64,
        f_ib: f64,
    }

    impl Rounding {
        fn check(&mut self, new: &TruthState, old: &TruthState, what: &str) {
            assert_eq!(new.t, old.t, "{what}");
            if bits(new) == bits(old) {
                return;
            }
            self.differ += 1;
            let dp = (new.pos_m.0 - old.pos_m.0).amax();
            let dv = (new.vel_m_s.0 - old.vel_m_s.0).amax();
            let da = (new.acc_m_s2.0 - old.acc_m_s2.0).amax();
            // One rounding of an ECEF coordinate (≈ 6.4e6 m) is 9.3e-10 m.
            assert!(dp <= 1e-9 && dv <= 1e-12 && da <= 1e-12, "{what}: {dp:e} m {dv:e} m/s {da:e} m/s²");
            self.pos = self.pos.max(dp);
            self.vel = self.vel.max(dv);
            self.acc = self.acc.max(da);
            let dq = (new.att_ecef_from_body.quaternion().coords
                - old.att_ecef_from_body.quaternion().coords)
                .amax();
            let dw = (new.omega_eb_b_rad_s.0 - old.omega_eb_b_rad_s.0).amax();
            let dwi = (new.omega_ib_b_rad_s().0 - old.omega_ib_b_rad_s().0).amax();
            let df = (new.f_ib_b_m_s2().0 - old.f_ib_b_m_s2().0).amax();
            // A double's rounding of a unit quaternion's component and of rates below
            // 2 rad/s is ≤ 1.1e-16 and 2.2e-16; the specific force (≈ 10 m/s²) rotated by
            // a quaternion a rounding off moves by ≈ 4 · 2.2e-16 · 10 m/s² ≈ 1e-14.
            assert!(
                dq <= 1e-15 && dw <= 1e-15 && dwi <= 1e-15 && df <= 5e-14,
                "{what}: {dq:e} {dw:e} {dwi:e} {df:e}"
            );
            self.q = self.q.max(dq);
            self.omega_eb = self.omega_eb.max(dw);
            self.omega_ib = self.omega_ib.max(dwi);
            self.f_ib = self.f_ib.max(df);
        }
    }

    #[test]
    fn cached_evaluation_equals_the_plain_one_to_rounding() {
        for seed in [3, 11] {
            let r = default_route(seed);
            assert!(r.hold_states.iter().any(Option::is_some) && r.hold_states.iter().any(Option::is_none));
            // The IMU record's own evaluations (the midpoint of every 5 ms sample, 4-point
            // Gauss-Legendre nodes on every 7th) over the whole route, every breakpoint and its
            // neighbours, and times outside the route.
            let mut taus = Vec::new();
            let gl4 = [
                -0.861_136_311_594_052_6,
                -0.339_981_043_584_856_3,
                0.339_981_043_584_856_3,
                0.861_136_311_594_052_6,
            ];
            let n = (r.duration_s / 0.005) as i64;
            for k in 1..=n {
                let (a, b) = (((k - 1) * 5_000_000) as f64 * 1e-9, (k * 5_000_000) as f64 * 1e-9);
                // The IMU record's midpoint of every sample, and its fallback's nodes.
                taus.push(0.5 * (a + b));
                if k % 7 == 0 {
                    taus.extend(gl4.iter().map(|x| 0.5 * (a + b) + 0.5 * (b - a) * x));
                }
            }
            for &b in &r.breakpoints_s {
                taus.extend([b, b.next_down(), b.next_up(), b - 1e-6, b + 1e-6]);
            }
            taus.extend([-5.0, -0.0, 0.0, r.duration_s, r.duration_s + 3.0, f64::NAN]);
            let mut turning = 0;
            // The hinted evaluation carries its hint through the list as it comes (forward
            // along the route, then back to each breakpoint, then outside), and through
            // the list reversed and strided (jumps forward and back).
            let mut hint = EvalHint::default();
            let mut worst = Rounding::default();
            for &tau in &taus {
                let (new, old) = (r.state_at_offset(tau), reference_state_at_offset(&r, tau));
                worst.check(&new, &old, &format!("seed {seed}, tau {tau}"));
                let hinted = r.state_at_offset_hinted(tau, &mut hint);
                assert_eq!(bits(&hinted), bits(&new), "hinted, seed {seed}, tau {tau}");
                turning += usize::from(new.omega_eb_b_rad_s.z.abs() > 0.1);
            }
            assert!(turning > 100, "the U-turns are covered ({turning} nodes)");
            for &tau in taus.iter().rev().step_by(3).chain(taus.iter().step_by(101)) {
                let hinted = r.state_at_offset_hinted(tau, &mut hint);
                assert_eq!(bits(&hinted), bits(&r.state_at_offset(tau)), "tau {tau}");
            }
            println!(
                "seed {seed}: {} of {} states differ from the library's trigonometry; largest \
                 |d pos| {:.1e} m, |d vel| {:.1e} m/s, |d acc| {:.1e} m/s^2, |dq| {:.1e}, \
                 |d omega_eb| {:.1e} rad/s, |d omega_ib| {:.1e} rad/s, |d f_ib| {:.1e} m/s^2",
                worst.differ,
                taus.len(),
                worst.pos,
                worst.vel,
                worst.acc,
                worst.q,
                worst.omega_eb,
                worst.omega_ib,
                worst.f_ib
            );
        }
    }

    #[test]
    fn ecef_derivatives_are_consistent() {
        let r = default_route(3);
        let h = 1e-4;
        for i in 0..400 {
            let t = 130.0 + i as f64 * 4.1;
            let (a, b, c) = (r.state_at_offset(t - h), r.state_at_offset(t + h), r.state_at_offset(t));
            let v_fd = (b.pos_m.0 - a.pos_m.0) / (2.0 * h);
            let a_fd = (b.vel_m_s.0 - a.vel_m_s.0) / (2.0 * h);
            assert!((v_fd - c.vel_m_s.0).norm() < 2e-5, "t {t}: v {}", (v_fd - c.vel_m_s.0).norm());
            assert!((a_fd - c.acc_m_s2.0).norm() < 1e-5, "t {t}: a {}", (a_fd - c.acc_m_s2.0).norm());
            // Angular rate vs attitude history: C(t+h) ≈ C(t−h) exp(2h ω).
            let dq = a.att_ecef_from_body.inverse() * b.att_ecef_from_body;
            let w_fd = dq.scaled_axis() / (2.0 * h);
            assert!(
                (w_fd - c.omega_eb_b_rad_s.0).norm() < 1e-6,
                "t {t}: w {}",
                (w_fd - c.omega_eb_b_rad_s.0).norm()
            );
        }
    }

    fn route_with_noise(seed: u64, accel_noise_m_s2: f64) -> StreetTrajectory {
        let raw = RouteConfigRaw { accel_noise_m_s2, ..RouteConfigRaw::default() };
        let cfg = RouteConfig::try_from(raw).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        StreetTrajectory::new(GpsTime::from_week_tow(2000, 0.0), &cfg, &mut rng).unwrap()
    }

    /// The plan's length is the built route's, bit for bit, with and without the driver's
    /// fluctuation.
    #[test]
    fn planned_duration_is_the_routes() {
        let start = GpsTime::from_week_tow(2000, 0.0);
        for seed in [1, 3, 11, 20190613] {
            for accel_noise_m_s2 in [0.0, 0.3] {
                let raw = RouteConfigRaw { accel_noise_m_s2, ..RouteConfigRaw::default() };
                let cfg = RouteConfig::try_from(raw).unwrap();
                let built = StreetTrajectory::new(start, &cfg, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
                let planned =
                    StreetTrajectory::planned_duration_s(start, &cfg, &mut ChaCha8Rng::seed_from_u64(seed))
                        .unwrap();
                assert_eq!(
                    planned.to_bits(),
                    built.duration_s().to_bits(),
                    "seed {seed}, noise {accel_noise_m_s2}"
                );
            }
        }
    }

    #[test]
    fn zero_accel_noise_is_the_plain_route_and_the_noise_keeps_the_traffic_draws() {
        for seed in [3, 11] {
            let (off, on) = (route_with_noise(seed, 0.0), default_route(seed));
            assert!(off.fluctuations.iter().all(Option::is_none));
            assert!(on.fluctuations.iter().filter(|f| f.is_some()).count() >= 8, "seed {seed}");
            // The same plan: primitives, lights, stops and breakpoints.
            assert_eq!(off.prims, on.prims);
            assert_eq!(off.encounters, on.encounters);
            assert_eq!(off.stops, on.stops);
            assert_eq!(off.breakpoints_s, on.breakpoints_s);
            // Off the fluctuating cruises the same bits; on them, a different motion.
            let (mut same, mut moved) = (0, 0);
            for k in 0..(on.duration_s / 0.37) as usize {
                let tau = k as f64 * 0.37;
                let i = on.prim_index(tau);
                let (a, b) = (bits(&off.state_at_offset(tau)), bits(&on.state_at_offset(tau)));
                if on.fluctuations[i].is_none() {
                    assert_eq!(a, b, "seed {seed}, τ {tau}");
                    same += 1;
                } else {
                    moved += usize::from(a != b);
                }
            }
            assert!(same > 1000 && moved > 1000, "seed {seed}: {same} same, {moved} moved");
        }
    }

    #[test]
    fn driver_fluctuation_keeps_the_motion_continuous_and_each_cruise_distance() {
        for seed in [3, 4, 5] {
            let r = default_route(seed);
            // At each primitive boundary the left and right limits of (s, ṡ, s̈, s⃛) agree, and
            // the arc length is the planner's (so stops and lights are where it put them).
            for i in 0..r.prims.len() - 1 {
                let (p, q) = (&r.prims[i], &r.prims[i + 1]);
                let (left, right) = (r.prim_eval(i, p.dur_s), r.prim_eval(i + 1, 0.0));
                assert!(
                    (left[0] - p.end().1).abs() < 1e-8,
                    "seed {seed}, prim {i}: s {}",
                    left[0] - p.end().1
                );
                assert!((left[0] - right[0]).abs() < 1e-8 && (left[0] - q.s0_m).abs() < 1e-8);
                for d in 1..4 {
                    assert!(
                        (left[d] - right[d]).abs() < 1e-9,
                        "seed {seed}, prim {i}, d {d}: {left:?} {right:?}"
                    );
                }
            }
            for st in r.stops() {
                assert!(r.state_at_offset(0.5 * (st.from_s + st.to_s)).vel_m_s.0.norm() < 1e-12);
            }
            // Inside the fluctuating cruises the ECEF truth is consistent: velocity,
            // acceleration and angular rate are the derivatives of position, velocity and
            // attitude (the pitch follows s̈, its rate s⃛).
            let h = 1e-4;
            let mut checked = 0;
            for (i, p) in r.prims.iter().enumerate().filter(|(i, _)| r.fluctuations[*i].is_some()) {
                for k in 1..8 {
                    let t = p.t0_s + p.dur_s * k as f64 / 8.0;
                    let (a, b, c) =
                        (r.state_at_offset(t - h), r.state_at_offset(t + h), r.state_at_offset(t));
                    let v_fd = (b.pos_m.0 - a.pos_m.0) / (2.0 * h);
                    let a_fd = (b.vel_m_s.0 - a.vel_m_s.0) / (2.0 * h);
                    assert!((v_fd - c.vel_m_s.0).norm() < 2e-5, "prim {i}, t {t}");
                    assert!((a_fd - c.acc_m_s2.0).norm() < 1e-5, "prim {i}, t {t}");
                    let dq = a.att_ecef_from_body.inverse() * b.att_ecef_from_body;
                    let w_fd = dq.scaled_axis() / (2.0 * h);
                    assert!((w_fd - c.omega_eb_b_rad_s.0).norm() < 1e-6, "prim {i}, t {t}");
                    let (la, lb, lc) =
                        (r.longitudinal(i, t - h), r.longitudinal(i, t + h), r.longitudinal(i, t));
                    assert!(((lb[2] - la[2]) / (2.0 * h) - lc[3]).abs() < 1e-6, "jerk, prim {i}, t {t}");
                    checked += 1;
                }
            }
            assert!(checked > 50, "seed {seed}: {checked}");
        }
    }

    #[test]
    fn cruise_acceleration_rms_is_the_configured_noise_within_the_speed_bounds() {
        // Over the fluctuating cruises of 12 routes (about 28 segments each), the RMS of s̈
        // is the configured 0.1 m/s²: each segment's expected mean square is 0.1²; the
        // segments' mean squares spread by 53 % (1σ, measured on these routes), so the
        // pooled mean square of ~330 segments has a relative standard error of 3 % and the
        // RMS of 1.5 %: 5 % is > 3σ. The speed stays in [v/2, 1.01 × limit].
        let limit = RouteConfigRaw::default().speed_limit_m_s;
        let (mut sum_sq, mut time, mut cruise_time) = (0.0, 0.0, 0.0);
        for seed in 0..12 {
            let r = default_route(100 + seed);
            for (i, p) in r.prims.iter().enumerate() {
                if p.dv_m_s == 0.0 && p.v0_m_s > 0.0 && !r.in_u_turn(p.s0_m + 0.5 * p.v0_m_s * p.dur_s) {
                    cruise_time += p.dur_s;
                }
                if r.fluctuations[i].is_none() {
                    continue;
                }
                let n = (p.dur_s / 0.05).ceil() as usize;
                for k in 0..n {
                    let e = r.prim_eval(i, p.dur_s * (k as f64 + 0.5) / n as f64);
                    assert!(
                        e[1] >= 0.5 * p.v0_m_s && e[1] <= 1.01 * limit,
                        "seed {seed}, prim {i}: {}",
                        e[1]
                    );
                    sum_sq += e[2] * e[2] * p.dur_s / n as f64;
                }
                time += p.dur_s;
            }
        }
        let rms = (sum_sq / time).sqrt();
        assert!((rms / 0.1 - 1.0).abs() < 0.05, "cruise RMS acceleration {rms} m/s²");
        assert!(time > 0.8 * cruise_time, "most cruise time fluctuates: {time} of {cruise_time} s");
    }
}
