//! Initial alignment without truth: accelerometer levelling at rest, heading from the GNSS
//! velocity once the car moves, and an IMU-only stationarity detector.
//!
//! **Levelling** (Groves §5.6.2, eq. 5.101; Farrell §10.3): at rest the accelerometers sense
//! f^b = C_bn [0, 0, −g]ᵀ, so with body axes forward-right-down and C_nb = R_z(ψ) R_y(θ) R_x(φ)
//! roll φ = atan2(−f_y, −f_z) and pitch θ = atan2(f_x, √(f_y² + f_z²)) from the mean specific
//! force f̄ over the stationary window. Error budget per tilt axis: the accelerometer bias
//! b/g (the dominant term; it is exactly the tilt/bias ambiguity that stays unobservable
//! until the car manoeuvres) plus the white noise N/(g√T_window). The initial tilt σ is set
//! from these, and the tilt–bias correlation is *not* invented: the bias keeps its own prior.
//!
//! **Heading.** A consumer gyro cannot gyrocompass (ADIS16360 bias ≈ 2e-4 rad/s against an
//! Earth-rate horizontal component of 6e-5 rad/s at Riverside). The heading is therefore
//! taken from the GNSS (least-squares Doppler) velocity once the car moves:
//! ψ = atan2(v_E, v_N), assuming a car moves along its body x axis (no side slip; the
//! slip of a car at moderate lateral acceleration is ≲ 1°, included in the σ). The σ is
//! σ_ψ² = (σ_v/|v_h|)² + σ_slip² with σ_v the velocity σ of the fix.
//!
//! **Stationarity** ([`StationarityDetector`]) is decided from the IMU alone, as a real
//! system would: over a sliding window of `window_s`, the gyro magnitude stays below a
//! threshold and the specific-force magnitude's sample standard deviation stays within a
//! multiple of the accelerometer white-noise level (a generalized-likelihood-ratio style
//! test in the spirit of Skog et al., "Zero-velocity detection — an algorithm evaluation",
//! IEEE TBME 57(11), 2010). In this simulator a parked car has no engine vibration, which
//! makes the test easier than on a real car; the thresholds are scaled by the configured
//! noise, not by truth.
//!
//! **Levelling in motion** ([`MotionLeveller`]; the fallback when the car has not stopped
//! since the filter began to align): Groves §5.6.2 levels with the specific force of a
//! stationary IMU; on the move the same equation holds once the kinematic acceleration is
//! removed from the sensed specific force (the "coarse alignment in motion" of Groves §5.6.2
//! and §14.2.1: velocity-matching, here with the GNSS velocity). For a car that does not
//! slip, the IMU point's velocity is v^b = [v, 0, 0] (v the speed) and
//!
//! ```text
//! f^b = v̇^b + ω_nb^b × v^b + (2ω_ie^b + ω_en^b) × v^b − g^b = [v̇, v (ω_z + ω_ie,z), −v ω_y] − g^b
//! ```
//!
//! (ω = ω_ib^b the gyro rate; ω_en cancels because ω_nb = ω_ib − ω_ie − ω_en; the Coriolis
//! term is kept through ω_ie,z ≈ −Ω sin L, its horizontal component only enters the
//! vertical axis, i.e. second order in the tilt). v̇ is the GNSS speed difference over each
//! GNSS interval divided by its length (exact for the interval mean, which is all the mean
//! specific force needs), v(t) is interpolated linearly between epochs for the v·ω terms,
//! and each IMU sample's f^b − a^b is rotated by the integrated gyro into the body frame at
//! the end of the window before averaging, so pitch/roll changes on the road (crests,
//! camber) and the yaw of a gentle curve do not smear the result. The GNSS speed is
//! corrected to the IMU point with the lever arm, v_a^b = v^b + ω × l.
//! **Error budget** per tilt axis ([`motion_levelling_sigma_rad`]) besides the accelerometer
//! bias (tied to the bias as at rest): white noise N/√T; the GNSS speed errors at the two
//! ends of the window, √(σ_v0² + σ_v1²)/T (the interior epochs' errors telescope away), and
//! σ_v·|ω_z| laterally; the gyro bias and white noise in v·ω_z (v̄ √(σ_bg² + N_g²/T)) and in
//! the rotation compensation with the uncompensated horizontal Earth rate ((σ_bg + Ω) T/2
//! and N_g √(T/3), rad); the side slip σ_β
//! turning the longitudinal and lateral accelerations into each other (σ_β |ā|); and an
//! allowance for unmodelled acceleration of the IMU (suspension heave and pitch, road
//! roughness; a configured σ, not derived from the simulator). The window must be free of
//! hard turns (slip grows with lateral acceleration), and two self-consistency checks
//! screen the GNSS velocities: the window's heading change must agree with the integrated
//! gyro yaw, and the tilt of each GNSS interval alone must agree with the window's within
//! the single-interval budget (a speed error δ at one epoch tilts its two intervals by
//! ±δ/(g T_i), while the window average only sees the end epochs' errors).
//!
//! Limitations: the in-motion tilt is ~10× less accurate than the stationary one
//! (velocity-difference noise and slip dominate), so the filter prefers a stationary
//! levelling whenever its propagated σ is smaller.

use crate::types::frames::{earth_rate_ecef_rad_s, Geodetic, Ned};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use std::collections::VecDeque;

/// Roll and pitch (rad) from the mean specific force at rest, body FRD (Groves eq. 5.101).
pub fn level_from_specific_force(f_mean_b_m_s2: &Vector3<f64>) -> (f64, f64) {
    let f = f_mean_b_m_s2;
    let roll = (-f.y).atan2(-f.z);
    let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
    (roll, pitch)
}

/// Heading (rad, clockwise from north) of a horizontal velocity in NED, if its horizontal
/// speed exceeds `min_speed_m_s`.
pub fn heading_from_velocity(vel_ned_m_s: &Ned, min_speed_m_s: f64) -> Option<f64> {
    let vh = (vel_ned_m_s.x * vel_ned_m_s.x + vel_ned_m_s.y * vel_ned_m_s.y).sqrt();
    (vh >= min_speed_m_s).then(|| vel_ned_m_s.y.atan2(vel_ned_m_s.x))
}

/// Rotation body → ECEF from Euler angles (roll φ, pitch θ, yaw ψ of C_nb = R_z R_y R_x) at
/// the geodetic point `site`.
pub fn attitude_ecef_from_body(
    site: &Geodetic,
    roll_rad: f64,
    pitch_rad: f64,
    yaw_rad: f64,
) -> UnitQuaternion<f64> {
    let c_en = site.rot_ned_from_ecef().transpose();
    let c_nb = Rotation3::from_euler_angles(roll_rad, pitch_rad, yaw_rad);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_en * c_nb.matrix()))
}

/// Euler angles (roll, pitch, yaw; rad) of a body → ECEF rotation relative to the NED frame
/// at `site`.
pub fn euler_ned(site: &Geodetic, att_ecef_from_body: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    let c_ne = site.rot_ned_from_ecef();
    let c_nb = c_ne * att_ecef_from_body.to_rotation_matrix().into_inner();
    Rotation3::from_matrix_unchecked(c_nb).euler_angles()
}

/// Gyrocompassing (Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
/// Navigation Systems*, 2nd ed., §5.6.3, eq. 5.105; Titterton & Weston §10.2.2): at rest the
/// gyros sense only the Earth rate, whose horizontal part Ω_e cos L points north. With the
/// mean angular rate `omega_mean_b_rad_s` resolved into the levelled frame
/// (ω_l = R_y(θ) R_x(φ) ω_b = R_z(ψ)ᵀ ω_ie^n), ψ = atan2(−ω_l,y, ω_l,x). Returns the yaw, rad.
pub fn gyrocompass_yaw_rad(omega_mean_b_rad_s: &Vector3<f64>, roll_rad: f64, pitch_rad: f64) -> f64 {
    let w_l = Rotation3::from_euler_angles(roll_rad, pitch_rad, 0.0) * omega_mean_b_rad_s;
    (-w_l.y).atan2(w_l.x)
}

/// Yaw σ of gyrocompassing over `window_s` at latitude `lat_rad`: the horizontal gyro error
/// (bias σ and white noise N/√T) over the horizontal Earth rate Ω_e cos L, plus the vertical
/// Earth rate Ω_e sin L leaking through the tilt error `tilt_sigma_rad`. Useful only where the
/// result is well below a radian: a consumer MEMS gyro (bias ~0.007°/s, 30× the Earth rate)
/// cannot gyrocompass.
pub fn gyrocompass_sigma_rad(
    gyro_bias_sigma_rad_s: f64,
    gyro_white_n: f64,
    window_s: f64,
    lat_rad: f64,
    tilt_sigma_rad: f64,
) -> f64 {
    let omega = crate::types::frames::wgs84::OMEGA_E_RAD_S;
    let noise = gyro_white_n / window_s.max(1e-3).sqrt();
    let leak = omega * lat_rad.sin().abs() * tilt_sigma_rad;
    let h = omega * lat_rad.cos().abs();
    ((gyro_bias_sigma_rad_s.powi(2) + noise * noise + leak * leak).sqrt() / h.max(1e-12))
        .min(std::f64::consts::PI)
}

/// Tilt σ (rad) of accelerometer levelling: bias σ_b/g and white noise N/(g√T) combined.
pub fn levelling_sigma_rad(
    accel_bias_sigma_m_s2: f64,
    accel_white_n: f64,
    window_s: f64,
    g_m_s2: f64,
) -> f64 {
    let noise = accel_white_n / window_s.max(1e-3).sqrt();
    (accel_bias_sigma_m_s2.powi(2) + noise * noise).sqrt() / g_m_s2
}

/// Inputs of the in-motion levelling error budget ([`motion_levelling_sigma_rad`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBudget {
    /// Length of the averaging window, s.
    pub window_s: f64,
    /// Accelerometer white noise N, m/s/√s.
    pub accel_white_n: f64,
    /// Gyro bias σ, rad/s.
    pub gyro_bias_sigma_rad_s: f64,
    /// Gyro white noise (angle random walk), rad/√s.
    pub gyro_white_n: f64,
    /// σ of the GNSS speed at the window's first and last epoch, m/s.
    pub speed_sigma_ends_m_s: (f64, f64),
    /// Mean speed over the window, m/s.
    pub mean_speed_m_s: f64,
    /// Largest |yaw rate| in the window, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Mean longitudinal and lateral kinematic acceleration over the window, m/s².
    pub mean_accel_m_s2: (f64, f64),
    /// Side-slip σ of the car, rad.
    pub slip_sigma_rad: f64,
    /// σ of the unmodelled acceleration of the IMU averaged over the window, m/s².
    pub unmodelled_accel_sigma_m_s2: f64,
    /// Gravity, m/s².
    pub g_m_s2: f64,
}

/// Tilt σ (rad) of levelling in motion, (pitch, roll): every term of the budget in the
/// module docs except the accelerometer bias (which the filter ties to the tilt as at rest).
/// Groves §5.6.2 (levelling; tilt error = horizontal specific-force error / g) with the
/// kinematic acceleration removed as in the module docs.
pub fn motion_levelling_sigma_rad(b: &MotionBudget) -> (f64, f64) {
    let t = b.window_s.max(1e-3);
    let noise = b.accel_white_n / t.sqrt();
    let (s0, s1) = b.speed_sigma_ends_m_s;
    let vdot = (s0 * s0 + s1 * s1).sqrt() / t;
    let lateral_speed = s0.max(s1) * b.max_yaw_rate_rad_s;
    let lateral_gyro =
        (b.gyro_bias_sigma_rad_s.powi(2) + b.gyro_white_n.powi(2) / t).sqrt() * b.mean_speed_m_s;
    let slip = b.slip_sigma_rad * b.mean_accel_m_s2.0.hypot(b.mean_accel_m_s2.1);
    let u = b.unmodelled_accel_sigma_m_s2;
    // Rotation compensation: bias and Earth rate act over T/2 on average (added linearly: a
    // bound); the angle random walk's mean over the window is N√(T/3).
    let rot_bias = (b.gyro_bias_sigma_rad_s + earth_rate_ecef_rad_s().z) * t / 2.0;
    let rot_arw = b.gyro_white_n * (t / 3.0).sqrt();
    let rot = rot_bias.hypot(rot_arw);
    let common = noise * noise + slip * slip + u * u;
    let pitch = ((common + vdot * vdot) / b.g_m_s2.powi(2) + rot * rot).sqrt();
    let roll =
        ((common + lateral_speed.powi(2) + lateral_gyro.powi(2)) / b.g_m_s2.powi(2) + rot * rot).sqrt();
    (pitch, roll)
}

/// IMU sums of one GNSS interval, in the body frame at the interval's start.
#[derive(Debug, Clone, Copy)]
struct Interval {
    /// Length, s.
    dt_s: f64,
    /// ∫ C f dt (C: body at t → body at the interval's start).
    f: Vector3<f64>,
    /// ∫ C x̂ dt.
    x: Vector3<f64>,
    /// ∫ C m dt, m = [0, ω_z + ω_ie,z, −ω_y].
    m: Vector3<f64>,
    /// ∫ C m τ dt, τ the time since the interval's start.
    m_tau: Vector3<f64>,
    /// Body at the interval's end → body at its start.
    rot: UnitQuaternion<f64>,
    /// Largest |ω_z| of the interval, rad/s.
    max_yaw_rate_rad_s: f64,
    /// Integrated yaw rate (about body z), rad.
    yaw_change_rad: f64,
}

impl Default for Interval {
    fn default() -> Self {
        Self {
            dt_s: 0.0,
            f: Vector3::zeros(),
            x: Vector3::zeros(),
            m: Vector3::zeros(),
            m_tau: Vector3::zeros(),
            rot: UnitQuaternion::identity(),
            max_yaw_rate_rad_s: 0.0,
            yaw_change_rad: 0.0,
        }
    }
}

/// GNSS speed and heading of the IMU point at an epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionFix {
    /// Speed along body x, m/s.
    pub speed_m_s: f64,
    /// Its σ, m/s.
    pub speed_sigma_m_s: f64,
    /// Heading of the body x axis, rad.
    pub yaw_rad: f64,
    /// σ of the heading from the velocity's noise (slip excluded), rad.
    pub yaw_sigma_rad: f64,
}

/// A closed interval with the GNSS speed at both ends.
#[derive(Debug, Clone, Copy)]
struct Segment {
    imu: Interval,
    start: MotionFix,
    end: MotionFix,
}

/// Result of levelling in motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLevel {
    /// Roll and pitch at the window's end, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Window length, s.
    pub window_s: f64,
    /// Budget inputs (everything but the sensor and configured σ filled in).
    pub budget: MotionBudget,
    /// GNSS heading change minus the integrated gyro yaw over the window, rad.
    pub yaw_mismatch_rad: f64,
    /// σ of that mismatch from the velocity headings alone, rad.
    pub yaw_mismatch_sigma_rad: f64,
    /// Largest deviation of a single interval's (pitch, roll) from the window's, rad.
    pub interval_spread_rad: (f64, f64),
    /// Length of the window's shortest interval, s.
    pub shortest_interval_s: f64,
}

/// Levelling in motion from the IMU samples and the GNSS speeds of the last few GNSS
/// intervals (module docs): feed every IMU sample with [`MotionLeveller::push`], close each
/// GNSS interval with [`MotionLeveller::close`] (or [`MotionLeveller::clear`] after a bad
/// fix), then ask [`MotionLeveller::level`].
#[derive(Debug, Clone, Default)]
pub struct MotionLeveller {
    open: Interval,
    /// The fix at the open interval's start (None: the interval has no usable start).
    open_start: Option<MotionFix>,
    segments: VecDeque<Segment>,
    /// Vertical (down) Earth-rate component, −Ω sin L, rad/s.
    earth_rate_down_rad_s: f64,
    /// Longest history kept, s.
    keep_s: f64,
}

impl MotionLeveller {
    /// A leveller keeping up to `keep_s` of closed intervals.
    pub fn new(keep_s: f64) -> Self {
        Self { keep_s, ..Self::default() }
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        self.open = Interval::default();
        self.open_start = None;
        self.segments.clear();
    }

    /// Set the latitude used for the vertical Earth rate.
    pub fn set_site(&mut self, site: &Geodetic) {
        self.earth_rate_down_rad_s = -earth_rate_ecef_rad_s().z * site.lat_rad.sin();
    }

    /// Add one IMU sample: mean specific force and angular rate over `dt_s` (body axes).
    pub fn push(&mut self, dt_s: f64, f_b_m_s2: &Vector3<f64>, omega_b_rad_s: &Vector3<f64>) {
        let iv = &mut self.open;
        let w = omega_b_rad_s;
        // Body rotation relative to the local level frame: the gyro minus the vertical
        // Earth rate (the horizontal part is in the budget).
        let w_nb = Vector3::new(w.x, w.y, w.z - self.earth_rate_down_rad_s);
        let c_mid = iv.rot * UnitQuaternion::from_scaled_axis(w_nb * (0.5 * dt_s));
        let m = Vector3::new(0.0, w.z + self.earth_rate_down_rad_s, -w.y);
        let tau = iv.dt_s + 0.5 * dt_s;
        iv.f += c_mid * f_b_m_s2 * dt_s;
        iv.x += c_mid * Vector3::x() * dt_s;
        let cm = c_mid * m * dt_s;
        iv.m += cm;
        iv.m_tau += cm * tau;
        iv.rot *= UnitQuaternion::from_scaled_axis(w_nb * dt_s);
        iv.dt_s += dt_s;
        iv.max_yaw_rate_rad_s = iv.max_yaw_rate_rad_s.max(w_nb.z.abs());
        iv.yaw_change_rad += w_nb.z * dt_s;
    }

    /// Close the open GNSS interval at an epoch whose fix gave `fix`; the next interval
    /// starts here.
    pub fn close(&mut self, fix: MotionFix) {
        if let Some(start) = self.open_start {
            if self.open.dt_s > 0.0 {
                self.segments.push_back(Segment { imu: self.open, start, end: fix });
            }
        }
        let mut total: f64 = self.segments.iter().map(|s| s.imu.dt_s).sum();
        while let Some(s) = self.segments.front() {
            if total - s.imu.dt_s < self.keep_s {
                break;
            }
            total -= s.imu.dt_s;
            self.segments.pop_front();
        }
        self.open = Interval::default();
        self.open_start = Some(fix);
    }

    /// Level over the newest closed intervals spanning at least `window_s` (None if the
    /// history is shorter, or if any of them turns faster than `max_yaw_rate_rad_s`).
    pub fn level(&self, window_s: f64, max_yaw_rate_rad_s: f64) -> Option<MotionLevel> {
        let mut n = 0;
        let mut total = 0.0;
        for s in self.segments.iter().rev() {
            n += 1;
            total += s.imu.dt_s;
            if total >= window_s - 1e-3 {
                break;
            }
        }
        if n == 0 || total < window_s - 1e-3 {
            return None;
        }
        let segs: Vec<&Segment> = self.segments.iter().skip(self.segments.len() - n).collect();
        let mut c_first = UnitQuaternion::identity(); // body at a segment's start → first's
        let mut sum = Vector3::zeros();
        // Each interval's mean of f − a (first interval's start frame) and its length.
        let mut per: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(n);
        let (mut max_rate, mut yaw_gyro, mut speed_int, mut a_lon, mut a_lat) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
        for s in &segs {
            let iv = &s.imu;
            let (v0, v1) = (s.start.speed_m_s, s.end.speed_m_s);
            let m1 = iv.m_tau / iv.dt_s;
            let m0 = iv.m - m1;
            let vdot = (v1 - v0) / iv.dt_s;
            let kin = iv.x * vdot + m0 * v0 + m1 * v1;
            let r = c_first * (iv.f - kin);
            sum += r;
            per.push((r / iv.dt_s, iv.dt_s));
            c_first *= iv.rot;
            max_rate = max_rate.max(iv.max_yaw_rate_rad_s);
            yaw_gyro += iv.yaw_change_rad;
            speed_int += 0.5 * (v0 + v1) * iv.dt_s;
            a_lon += v1 - v0;
            a_lat += m0.y * v0 + m1.y * v1;
        }
        if max_rate > max_yaw_rate_rad_s {
            return None;
        }
        let r_end = c_first.inverse() * (sum / total);
        let (roll, pitch) = level_from_specific_force(&r_end);
        // Tilt of each interval alone (same end frame): a spoiled GNSS speed at one epoch
        // shows as opposite tilt errors in its two intervals.
        let mut spread = (0.0f64, 0.0f64);
        let mut shortest_s = f64::INFINITY;
        for (r, dt) in &per {
            let (ri, pi) = level_from_specific_force(&(c_first.inverse() * r));
            spread.0 = spread.0.max((pi - pitch).abs());
            spread.1 = spread.1.max(wrap_pi(ri - roll).abs());
            shortest_s = shortest_s.min(*dt);
        }
        let (first, last) = (segs[0].start, segs[n - 1].end);
        let d_yaw = wrap_pi(last.yaw_rad - first.yaw_rad);
        let yaw_mismatch_sigma_rad = first.yaw_sigma_rad.hypot(last.yaw_sigma_rad);
        Some(MotionLevel {
            roll_rad: roll,
            pitch_rad: pitch,
            window_s: total,
            budget: MotionBudget {
                window_s: total,
                accel_white_n: 0.0,
                gyro_bias_sigma_rad_s: 0.0,
                gyro_white_n: 0.0,
                speed_sigma_ends_m_s: (first.speed_sigma_m_s, last.speed_sigma_m_s),
                mean_speed_m_s: speed_int / total,
                max_yaw_rate_rad_s: max_rate,
                mean_accel_m_s2: (a_lon / total, a_lat / total),
                slip_sigma_rad: 0.0,
                unmodelled_accel_sigma_m_s2: 0.0,
                g_m_s2: r_end.norm(),
            },
            yaw_mismatch_rad: wrap_pi(d_yaw - yaw_gyro),
            yaw_mismatch_sigma_rad,
            interval_spread_rad: spread,
            shortest_interval_s: shortest_s,
        })
    }
}

/// Angle wrapped to (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a.rem_euclid(t);
    if r > std::f64::consts::PI {
        r - t
    } else {
        r
    }
}

/// IMU-point speed and heading from the GNSS (antenna) velocity, the gyro rate and the lever
/// arm (body axes), assuming no side slip: v_a^b = [v, 0, 0] + ω × l, so
/// v = √(|v_a|² − (ω×l)_y² − (ω×l)_z²) − (ω×l)_x and the body heading is the velocity's
/// heading minus atan2((ω×l)_y, v + (ω×l)_x). `sigma_v_m_s` is the velocity σ per axis.
/// None below `min_speed_m_s` (horizontal).
pub fn motion_fix(
    vel_ned_m_s: &Ned,
    sigma_v_m_s: f64,
    omega_b_rad_s: &Vector3<f64>,
    lever_b_m: &Vector3<f64>,
    min_speed_m_s: f64,
) -> Option<MotionFix> {
    let heading = heading_from_velocity(vel_ned_m_s, min_speed_m_s)?;
    let wl = omega_b_rad_s.cross(lever_b_m);
    let va2 = vel_ned_m_s.norm_squared();
    let speed = (va2 - wl.y * wl.y - wl.z * wl.z).max(0.0).sqrt() - wl.x;
    let vh = vel_ned_m_s.x.hypot(vel_ned_m_s.y);
    Some(MotionFix {
        speed_m_s: speed,
        speed_sigma_m_s: sigma_v_m_s,
        yaw_rad: wrap_pi(heading - wl.y.atan2(speed + wl.x)),
        yaw_sigma_rad: (sigma_v_m_s / vh.max(1e-3)).min(std::f64::consts::PI),
    })
}

/// IMU-only stationarity detector over a sliding window of samples.
#[derive(Debug, Clone)]
pub struct StationarityDetector {
    /// The window as a ring buffer: in arrival order until it is full, then the oldest
    /// sample at `head`. Why not a `VecDeque`: its `pop_front` + `push_back` moved each
    /// 48-byte sample twice at every IMU sample (78 instructions a push, the ins_epoch
    /// bench); overwriting the oldest slot moves it once. The sums see the same values in the
    /// same order.
    window: Vec<(Vector3<f64>, Vector3<f64>)>,
    head: usize,
    capacity: usize,
    gyro_threshold_rad_s: f64,
    accel_std_threshold_m_s2: f64,
    /// Running sums over the window for the mean specific force and angular rate.
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
}

impl StationarityDetector {
    /// Window of `samples` IMU samples; stationary if |ω̄| < `gyro_threshold_rad_s` and the
    /// std of |f| < `accel_std_threshold_m_s2`.
    pub fn new(samples: usize, gyro_threshold_rad_s: f64, accel_std_threshold_m_s2: f64) -> Self {
        Self {
            window: Vec::with_capacity(samples.max(2)),
            head: 0,
            capacity: samples.max(2),
            gyro_threshold_rad_s,
            accel_std_threshold_m_s2,
            sum_f: Vector3::zeros(),
            sum_w: Vector3::zeros(),
        }
    }

    /// Add one sample (average rates of the interval, body axes).
    #[inline]
    pub fn push(&mut self, f_b_m_s2: Vector3<f64>, omega_b_rad_s: Vector3<f64>) {
        if self.window.len() == self.capacity {
            // The oldest sample leaves the sums before the new one enters, as before.
            let slot = &mut self.window[self.head];
            self.sum_f -= slot.0;
            self.sum_w -= slot.1;
            self.sum_f += f_b_m_s2;
            self.sum_w += omega_b_rad_s;
            *slot = (f_b_m_s2, omega_b_rad_s);
            self.head += 1;
            if self.head == self.capacity {
                self.head = 0;
            }
        } else {
            self.sum_f += f_b_m_s2;
            self.sum_w += omega_b_rad_s;
            self.window.push((f_b_m_s2, omega_b_rad_s));
        }
    }

    /// The window's samples, oldest first.
    fn samples(&self) -> impl Iterator<Item = &(Vector3<f64>, Vector3<f64>)> {
        self.window[self.head..].iter().chain(self.window[..self.head].iter())
    }

    /// Forget the window.
    pub fn clear(&mut self) {
        self.window.clear();
        self.head = 0;
        self.sum_f = Vector3::zeros();
        self.sum_w = Vector3::zeros();
    }

    /// Whether the window is full.
    pub fn is_full(&self) -> bool {
        self.window.len() == self.capacity
    }

    /// Mean specific force over the window.
    pub fn mean_f(&self) -> Vector3<f64> {
        self.sum_f / (self.window.len().max(1) as f64)
    }

    /// Mean angular rate over the window (body axes, w.r.t. inertial space).
    pub fn mean_omega(&self) -> Vector3<f64> {
        self.sum_w / (self.window.len().max(1) as f64)
    }

    /// Whether the (full) window looks stationary.
    pub fn is_stationary(&self) -> bool {
        if !self.is_full() {
            return false;
        }
        let n = self.window.len() as f64;
        let w_mean: Vector3<f64> = self.samples().map(|(_, w)| *w).sum::<Vector3<f64>>() / n;
        if w_mean.norm() > self.gyro_threshold_rad_s {
            return false;
        }
        // No allocation per IMU sample; the same sums in the same order as before.
        let m = self.samples().map(|(f, _)| f.norm()).sum::<f64>() / n;
        let var = self.samples().map(|(f, _)| (f.norm() - m).powi(2)).sum::<f64>() / (n - 1.0);
        var.sqrt() < self.accel_std_threshold_m_s2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::frames::gravity_ecef_m_s2;

    /// The gyros of a level or tilted car at rest sense exactly the Earth rate: the compass
    /// returns its yaw; a navigation-grade gyro gives a σ well under a degree over 2 s, the
    /// ADIS16360 class none at all.
    #[test]
    fn gyrocompass_recovers_yaw_at_rest() {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        for &(r, p, y) in &[(0.02, -0.01, 1.3), (-0.1, 0.15, -2.0), (0.0, 0.0, 0.0), (0.03, 0.02, 3.0)] {
            let q = attitude_ecef_from_body(&site, r, p, y);
            let w_b = q.inverse() * earth_rate_ecef_rad_s().0;
            let yaw = gyrocompass_yaw_rad(&w_b, r, p);
            assert!(wrap_pi(yaw - y).abs() < 1e-9, "{yaw} vs {y}");
        }
        let deg = std::f64::consts::PI / 180.0;
        let nav = gyrocompass_sigma_rad(0.01 * deg / 3600.0, 0.002 * deg / 60.0, 2.0, site.lat_rad, 1e-4);
        assert!(nav < 0.5 * deg, "{}", nav / deg);
        let adis = gyrocompass_sigma_rad(0.007 * deg, 0.0367 * deg, 2.0, site.lat_rad, 1e-3);
        assert!(adis > 10.0 * deg, "{}", adis / deg);
    }

    #[test]
    fn levelling_recovers_roll_and_pitch() {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        for &(r, p, y) in &[(0.02, -0.01, 1.3), (-0.1, 0.15, -2.0), (0.0, 0.0, 0.0)] {
            let q = attitude_ecef_from_body(&site, r, p, y);
            let f_b = q.inverse() * (-gravity_ecef_m_s2(&site.to_ecef()).0);
            let (rr, pp) = level_from_specific_force(&f_b);
            // Gravity's deflection from the ellipsoid normal in the J2 model is ~1e-6 rad.
            assert!((rr - r).abs() < 1e-5 && (pp - p).abs() < 1e-5, "{rr} {pp} vs {r} {p}");
            let (r2, p2, y2) = euler_ned(&site, &q);
            assert!((r2 - r).abs() < 1e-12 && (p2 - p).abs() < 1e-12 && (y2 - y).abs() < 1e-12);
        }
    }

    #[test]
    fn heading_from_velocity_quadrants() {
        let h = heading_from_velocity(&Ned::new(0.0, 5.0, 0.3), 1.0).unwrap();
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let h = heading_from_velocity(&Ned::new(-3.0, -3.0, 0.0), 1.0).unwrap();
        assert!((h + 0.75 * std::f64::consts::PI).abs() < 1e-12);
        assert!(heading_from_velocity(&Ned::new(0.1, 0.1, 0.0), 1.0).is_none());
    }

    #[test]
    fn detector_separates_rest_from_turning() {
        let mut d = StationarityDetector::new(100, 0.02, 0.1);
        for _ in 0..100 {
            d.push(Vector3::new(0.0, 0.0, -9.8), Vector3::new(1e-4, 0.0, 0.0));
        }
        assert!(d.is_stationary());
        for _ in 0..100 {
            d.push(Vector3::new(0.0, 3.0, -9.8), Vector3::new(0.0, 0.0, 0.3));
        }
        assert!(!d.is_stationary());
    }

    use crate::navigation::filter::ins::mechanization::{ImuSample, NavState, Strapdown};
    use crate::types::frames::{earth_rate_ecef_rad_s, Body, Ecef};
    use crate::types::time::GpsTime;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    /// A non-slipping car mechanized exactly (as `ins/tests.rs`): speed u(t) with u̇, yaw
    /// rate r and pitch rate q in body axes, f = u̇ x̂ + ω_eb × v^b + C_be(2Ω×v − g). Feeds the
    /// leveller with `accel_n`/`gyro_bias`-corrupted samples and the truth speed/heading plus
    /// `sigma_v` GNSS noise at every second; returns (level result, truth roll, truth pitch).
    #[allow(clippy::too_many_arguments)] // a test driver: each argument is one knob of the scenario
    fn drive(
        udot: f64,
        r: f64,
        q: f64,
        accel_n: f64,
        gyro_bias: f64,
        sigma_v: f64,
        spoil: Option<(usize, f64)>,
        rng: &mut ChaCha8Rng,
    ) -> (MotionLevel, f64, f64) {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let dt = 0.005;
        let mut nav = NavState {
            t: GpsTime::from_seconds(1.0e6),
            pos_m: site.to_ecef(),
            vel_m_s: Ecef::zeros(),
            att_ecef_from_body: attitude_ecef_from_body(&site, 0.03, -0.04, 1.0),
        };
        let mut u = 8.0;
        nav.vel_m_s = Ecef(nav.att_ecef_from_body * Vector3::new(u, 0.0, 0.0));
        let mut mech = Strapdown::new();
        let mut lev = MotionLeveller::new(6.0);
        lev.set_site(&site);
        let bg = Vector3::new(gyro_bias, -gyro_bias, gyro_bias);
        let gnss = |u: f64, nav: &NavState, rng: &mut ChaCha8Rng| {
            let g = nav.pos_m.to_geodetic();
            let (_, _, yaw) = euler_ned(&g, &nav.att_ecef_from_body);
            let n: f64 = rng.sample(StandardNormal);
            let ny: f64 = rng.sample(StandardNormal);
            MotionFix {
                speed_m_s: u + sigma_v * n,
                speed_sigma_m_s: sigma_v,
                yaw_rad: yaw + sigma_v / u * ny,
                yaw_sigma_rad: sigma_v / u,
            }
        };
        lev.close(gnss(u, &nav, rng));
        for k in 1..=1000 {
            let c = nav.att_ecef_from_body.to_rotation_matrix().into_inner();
            let w_eb = Vector3::new(0.0, q, r);
            let w_ib = w_eb + c.transpose() * earth_rate_ecef_rad_s().0;
            let vb = Vector3::new(u, 0.0, 0.0);
            let om = earth_rate_ecef_rad_s().0;
            let f_b = Vector3::new(udot, 0.0, 0.0)
                + w_eb.cross(&vb)
                + c.transpose() * (-gravity_ecef_m_s2(&nav.pos_m).0 + 2.0 * om.cross(&nav.vel_m_s.0));
            let s = ImuSample::from_rates(nav.t.add_seconds(dt), dt, Body(w_ib), Body(f_b));
            nav = mech.step(&nav, &s, &Body::zeros(), &Body::zeros()).unwrap();
            u += udot * dt;
            let noise = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal)) * accel_n / dt.sqrt();
            lev.push(dt, &(f_b + noise), &(w_ib + bg));
            if k % 200 == 0 {
                let mut fix = gnss(u, &nav, rng);
                if let Some((e, dv)) = spoil.filter(|(e, _)| *e == k / 200) {
                    fix.speed_m_s += dv;
                    let _ = e;
                }
                lev.close(fix);
            }
        }
        let (roll, pitch, _) = euler_ned(&nav.pos_m.to_geodetic(), &nav.att_ecef_from_body);
        (lev.level(4.0, 0.2).expect("4 s of gentle driving"), roll, pitch)
    }

    #[test]
    fn levelling_in_motion_recovers_tilt_exactly_without_sensor_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Braking at 1 m/s² in a 0.08 rad/s curve (lateral ≈ 0.5 m/s²) over a crest.
        let (ml, roll, pitch) = drive(-1.0, 0.08, 0.01, 0.0, 0.0, 0.0, None, &mut rng);
        let (er, ep) = (ml.roll_rad - roll, ml.pitch_rad - pitch);
        // Uncompensated horizontal Earth rate over the window (~1e-4 rad) and the J2
        // gravity deflection (~1e-6) remain.
        assert!(er.abs() < 1.5e-4 && ep.abs() < 1.5e-4, "roll {er:e} pitch {ep:e}");
        // Without the kinematic correction the forward/lateral acceleration would tilt it by
        // ~0.1 rad: the comparison shows the correction is what does the work.
        assert!(ml.budget.mean_accel_m_s2.0 < -0.9 && ml.budget.mean_accel_m_s2.1 > 0.35, "{:?}", ml.budget);
        // Gyro yaw about the tilted body z vs the heading change: ω_y sin φ (0.01 · 0.03 rad/s
        // over 4 s) ≈ 1.2e-3 rad; the gate only screens gross errors (> 3σ ≈ 5e-2 rad).
        assert!(ml.yaw_mismatch_rad.abs() < 2e-3, "{}", ml.yaw_mismatch_rad);
        assert!(ml.window_s > 3.99 && ml.window_s < 4.01);
    }

    #[test]
    fn levelling_in_motion_error_is_within_its_sigma_budget() {
        // ADIS16360-class noise and bias σ, GNSS speed σ 5 cm/s: Monte Carlo RMS of the tilt
        // error against the budget (bias and unmodelled acceleration off: not simulated).
        let (accel_n, bg_sigma, sigma_v) = (0.0037, 1.7e-4, 0.05);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let trials = 120;
        let (mut se_r, mut se_p) = (0.0, 0.0);
        let mut budget = None;
        for _ in 0..trials {
            let bg = bg_sigma * rng.sample::<f64, _>(StandardNormal);
            let (ml, roll, pitch) = drive(1.5, 0.05, 0.0, accel_n, bg, sigma_v, None, &mut rng);
            se_r += (ml.roll_rad - roll).powi(2);
            se_p += (ml.pitch_rad - pitch).powi(2);
            budget = Some(ml.budget);
        }
        let (rms_r, rms_p) = ((se_r / trials as f64).sqrt(), (se_p / trials as f64).sqrt());
        let b = MotionBudget {
            accel_white_n: accel_n,
            gyro_bias_sigma_rad_s: bg_sigma,
            gyro_white_n: 0.0, // not simulated here
            slip_sigma_rad: 0.0,
            unmodelled_accel_sigma_m_s2: 0.0,
            g_m_s2: 9.79,
            ..budget.unwrap()
        };
        let (s_p, s_r) = motion_levelling_sigma_rad(&b);
        println!("RMS roll {rms_r:.2e} (σ {s_r:.2e}), pitch {rms_p:.2e} (σ {s_p:.2e})");
        // 120 trials: the RMS is within ±20 % of the true σ at 98 %; the budget's rotation
        // term is a bound (bias and Earth rate added linearly), so allow it to be up to 2×
        // pessimistic but never optimistic.
        for (rms, s) in [(rms_r, s_r), (rms_p, s_p)] {
            assert!(rms < 1.2 * s && rms > 0.4 * s, "RMS {rms:e} vs σ {s:e}");
        }
    }

    #[test]
    fn a_spoiled_speed_shows_in_the_interval_spread() {
        // Clean data: every single interval's tilt is within 4σ of one interval's budget
        // (the filter's gate, on the larger axis σ: in a curve the axes mix); a 0.5 m/s
        // speed error at the last epoch is outside.
        let (accel_n, bg_sigma, sigma_v) = (0.0037, 1.7e-4, 0.05);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let gate = |ml: &MotionLevel| {
            let b = MotionBudget {
                window_s: ml.shortest_interval_s,
                accel_white_n: accel_n,
                gyro_bias_sigma_rad_s: bg_sigma,
                gyro_white_n: 0.0,
                slip_sigma_rad: 0.0,
                unmodelled_accel_sigma_m_s2: 0.0,
                g_m_s2: 9.79,
                ..ml.budget
            };
            let (sp, sr) = motion_levelling_sigma_rad(&b);
            ml.interval_spread_rad.0.max(ml.interval_spread_rad.1) / sp.max(sr)
        };
        let mut worst_clean: f64 = 0.0;
        for _ in 0..50 {
            let (ml, _, _) = drive(1.5, 0.05, 0.0, accel_n, 0.0, sigma_v, None, &mut rng);
            worst_clean = worst_clean.max(gate(&ml));
        }
        let (ml, _, pitch) = drive(1.5, 0.05, 0.0, accel_n, 0.0, sigma_v, Some((5, 0.5)), &mut rng);
        let spoiled = gate(&ml);
        println!("interval spread / σ: clean worst {worst_clean:.2}, spoiled {spoiled:.2}; spoiled pitch error {:.2e}", ml.pitch_rad - pitch);
        assert!(worst_clean < 4.0, "{worst_clean}");
        assert!(spoiled > 4.0, "{spoiled}");
        // What the gate prevents: the end epoch's error tilts the window by ≈ δ/(g T).
        assert!((ml.pitch_rad - pitch).abs() > 0.5 * 0.5 / (9.8 * 4.0));
    }

    #[test]
    fn motion_levelling_budget_terms() {
        let b = MotionBudget {
            window_s: 4.0,
            accel_white_n: 0.0037,
            gyro_bias_sigma_rad_s: 1.7e-4,
            gyro_white_n: 5.8e-4,
            speed_sigma_ends_m_s: (0.05, 0.05),
            mean_speed_m_s: 15.0,
            max_yaw_rate_rad_s: 0.1,
            mean_accel_m_s2: (1.0, 0.5),
            slip_sigma_rad: 1f64.to_radians(),
            unmodelled_accel_sigma_m_s2: 0.05,
            g_m_s2: 9.8,
        };
        let (p, r) = motion_levelling_sigma_rad(&b);
        // By hand: noise 1.85e-3, v̇ 1.77e-2, slip 1.95e-2, unmodelled 5e-2 m/s²; lateral
        // 5e-3 (speed) and 15·√(1.7e-4² + 5.8e-4²/4) = 5.17e-3 (gyro) m/s²; rotation
        // (1.7e-4 + 7.29e-5)·2 and 5.8e-4·√(4/3) rad.
        let rot = ((1.7e-4 + 7.292e-5) * 2.0f64).hypot(5.8e-4 * (4.0f64 / 3.0).sqrt());
        let common = 1.85e-3f64.powi(2) + 1.951e-2f64.powi(2) + 0.05f64.powi(2);
        let p_hand = ((common + 1.768e-2f64.powi(2)) / 9.8f64.powi(2) + rot * rot).sqrt();
        let r_hand = ((common + 5e-3f64.powi(2) + 5.17e-3f64.powi(2)) / 9.8f64.powi(2) + rot * rot).sqrt();
        assert!((p - p_hand).abs() < 1e-3 * p_hand && (r - r_hand).abs() < 1e-3 * r_hand, "{p} {r}");
        // ~0.35°: an order of magnitude above the stationary levelling's noise term.
        assert!((p.to_degrees() - 0.35).abs() < 0.02, "{}", p.to_degrees());
    }

    #[test]
    fn motion_fix_removes_the_lever_arm_velocity() {
        // IMU point at 10 m/s heading 0.7 rad, yaw rate 0.1 rad/s, antenna 1 m ahead and
        // 0.5 m to the right: the antenna moves at [10 − 0.05, 0.1, 0] in body axes.
        let (v, yaw, w) = (10.0, 0.7, Vector3::new(0.0, 0.0, 0.1));
        let l = Vector3::new(1.0, 0.5, -1.1);
        let va_b = Vector3::new(v, 0.0, 0.0) + w.cross(&l);
        let c = Rotation3::from_euler_angles(0.0, 0.0, yaw);
        let va_n = c * va_b;
        let mf = motion_fix(&Ned::new(va_n.x, va_n.y, va_n.z), 0.05, &w, &l, 3.0).unwrap();
        assert!((mf.speed_m_s - v).abs() < 1e-9 && (mf.yaw_rad - yaw).abs() < 1e-9, "{mf:?}");
        // The uncorrected heading would be off by atan(0.1/9.95) ≈ 0.6°.
        let h = heading_from_velocity(&Ned::new(va_n.x, va_n.y, va_n.z), 3.0).unwrap();
        assert!((h - yaw).abs() > 0.009);
        assert!(motion_fix(&Ned::new(1.0, 1.0, 0.0), 0.05, &w, &l, 3.0).is_none());
    }

    #[test]
    fn motion_leveller_refuses_hard_turns_and_short_windows() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (ml, _, _) = drive(0.0, 0.15, 0.0, 0.0, 0.0, 0.0, None, &mut rng);
        assert!(ml.budget.max_yaw_rate_rad_s > 0.14);
        let mut lev = MotionLeveller::new(6.0);
        let fix = MotionFix { speed_m_s: 10.0, speed_sigma_m_s: 0.05, yaw_rad: 0.0, yaw_sigma_rad: 0.005 };
        lev.close(fix);
        for k in 1..=600 {
            lev.push(0.005, &Vector3::new(0.0, 1.5, -9.8), &Vector3::new(0.0, 0.0, 0.15));
            if k % 200 == 0 {
                lev.close(MotionFix { yaw_rad: 0.15 * k as f64 * 0.005, ..fix });
            }
        }
        assert!(lev.level(4.0, 0.2).is_none(), "3 s of history is not a 4 s window");
        assert!(lev.level(3.0, 0.1).is_none(), "0.15 rad/s is above the limit");
        let ml = lev.level(3.0, 0.2).unwrap();
        assert!(ml.roll_rad.abs() < 1e-9 && ml.yaw_mismatch_rad.abs() < 1e-6, "{ml:?}");
        lev.clear();
        assert!(lev.level(1.0, 0.2).is_none());
    }

    #[test]
    fn levelling_sigma_is_bias_dominated() {
        let s = levelling_sigma_rad(0.00324, 0.0037, 10.0, 9.8);
        assert!((s - 3.4e-4).abs() < 2e-5, "{s}");
    }
}
