//! Starting the GNSS/INS filter without truth: levelling, heading and gyrocompassing at the
//! first clean, consensual least-squares fix, and the restart after a divergence (the
//! procedure is described in the [`super`] module docs).

use super::align::StationarityDetector;
use super::mechanization::NavState;
use super::model::{ATT, BA, BG, N_INS, POS, VEL};
use super::{align, InsConfig, InsFilter};
use crate::navigation::double_difference::GnssEpoch;
use crate::navigation::filter::{Divergence, FilterError, RoverFilter, Solution, SolutionStatus};
use crate::navigation::lsq::{single_epoch_fix, PointFix};
use crate::types::frames::{earth_rate_ecef_rad_s, normal_gravity_m_s2, Ecef, Geodetic, Ned};
use crate::types::time::GpsTime;
use nalgebra::{DMatrix, Matrix3, UnitQuaternion, Vector3};

/// Alignment progress before the filter runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Provisional {
    /// Mechanized state with the levelled attitude (yaw arbitrary until the heading fix).
    pub(super) nav: NavState,
    /// Tilt σ of the levelling, rad.
    pub(super) tilt_sigma_rad: f64,
    /// When that σ held: the levelling's epoch. `nav.t` moves on with every IMU sample of the
    /// propagation, so it cannot tell how long the gyro biases have acted on the tilt since.
    pub(super) levelled_at: GpsTime,
    /// Whether the tilt comes from accelerometer levelling (bias-correlated).
    pub(super) levelled: bool,
}

/// Initial attitude and its σ (tilt about north/east, yaw about down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct AttitudeStart {
    pub(super) att: UnitQuaternion<f64>,
    /// Tilt σ not explained by the accelerometer bias (noise, gyro drift), rad.
    pub(super) tilt_sigma_rad: f64,
    pub(super) yaw_sigma_rad: f64,
    /// Tilt from accelerometer levelling: its error is tied to the accelerometer bias.
    pub(super) levelled: bool,
    /// Start with the heading free ([`HeadingFree`]); `yaw_sigma_rad` is then ignored.
    pub(super) heading_free: bool,
}

/// Variance of the yaw error state while the heading is free, rad²: a nominal (1 mrad)²
/// that stands for no estimate at all. It is kept uncorrelated with every other state, so the
/// linear update never estimates a yaw that may be anything; the yaw error's effects are
/// carried instead as described on [`HeadingFree`].
const FREE_YAW_VAR_RAD2: f64 = 1e-6;

/// A filter started at rest without a heading (Groves, *Principles of GNSS, Inertial, and
/// Multisensor Integrated Navigation Systems*, 2nd ed., §14.4.3 (alignment with GNSS aiding:
/// a land vehicle's heading from its course over ground, §16.2.2; Farrell, *Aided
/// Navigation*, §10.3): position, velocity and tilt are observed at rest (the DD code,
/// Doppler and gravity) whatever the yaw; the yaw error ψ̃ ∈ (−π, π] is not small, so it is
/// not a state of the linearized filter while free (its variance is pinned to
/// [`FREE_YAW_VAR_RAD2`] and decoupled every epoch). Its effects, none small enough to drop:
///
/// - **Earth rate.** The mechanization removes Ĉᵀω_ie from the gyro; with the yaw off by ψ̃ it
///   leaves (C − Ĉ)ᵀω_ie, a body-fixed rate of up to 2 Ω cos L horizontally at rest (Groves
///   eq. 5.105's signal, the one a MEMS gyro cannot measure). At rest the filter sees it as
///   gyro bias: the bias state stands for b_g + (C − Ĉ)ᵀω_ie while free, with (Ω cos L)² more
///   prior variance per horizontal axis (the mean of |R(ψ̃) − I|² Ω² cos² L / 2 over a
///   uniform ψ̃), and the heading fix removes (Ĉ_new − Ĉ_old)ᵀω_ie from the estimate.
/// - **Lever arm.** The antenna is predicted at p + Ĉl: the position state stands for the
///   point p + (Ĉ − C)l while free, and the heading fix moves the IMU point by
///   −(Ĉ_new − Ĉ_old)l so that the antenna does not jump (likewise its lever-arm velocity).
/// - **Pulling away.** The sensed horizontal velocity increment Δv_h is resolved about the
///   wrong vertical angle: the velocity error grows by (R(ψ̃) − I)Δv_h, of mean square 2|Δv_h|²
///   for a uniform ψ̃. It enters as velocity process noise |Δv_h|² per horizontal axis over
///   each GNSS interval (with the position terms of a white acceleration over it).
/// - **Non-holonomic constraint**: off (the body axes' heading is unknown).
///
/// The heading is fixed when the filter's horizontal speed exceeds `heading_min_speed_m_s`:
/// ψ from the velocity's direction (no slip), σ² = σ_⊥²/v² + σ_slip² (σ_⊥ the filter's
/// cross-track velocity σ); the attitude is rotated about the local vertical by the change,
/// the tilt error's covariance rotated with it (the levelling fixes roll and pitch in body
/// axes, so their error turns with the heading), and the yaw error gets that σ.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct HeadingFree {
    /// ∫ Ĉ (f̃ − b̂_a) dt since the last GNSS epoch, ECEF, m/s (its horizontal part is Δv_h).
    pub(super) dv_m_s: Vector3<f64>,
}

/// The local down direction in ECEF at `g`.
fn down_ecef(g: &Geodetic) -> Vector3<f64> {
    g.rot_ned_from_ecef().row(2).transpose()
}

/// The stationarity detector of the configured levelling window.
pub(super) fn detector_for(cfg: &InsConfig) -> StationarityDetector {
    let n = (cfg.level_window_s / cfg.imu_dt_s).round().max(2.0) as usize;
    StationarityDetector::new(n, cfg.stationary_gyro_rad_s, cfg.stationary_accel_std_m_s2)
}

impl InsFilter {
    /// Start the EKF at `epoch` from the LS `fix` with the attitude of `start`.
    fn start_running(
        &mut self,
        epoch: &GnssEpoch,
        fix: &PointFix,
        vel: Ecef,
        start: AttitudeStart,
        reinit: Option<Divergence>,
    ) -> Result<Solution, FilterError> {
        let AttitudeStart { att, tilt_sigma_rad, yaw_sigma_rad, levelled, heading_free } = start;
        let yaw_sigma_rad = if heading_free { FREE_YAW_VAR_RAD2.sqrt() } else { yaw_sigma_rad };
        let l = self.cfg.lever_arm_b_m.0;
        let w_eb = self.last_omega_ib_b - att.inverse() * earth_rate_ecef_rad_s().0;
        self.nav = NavState {
            t: epoch.t,
            pos_m: Ecef(fix.pos_m.0 - att * l),
            vel_m_s: Ecef(vel.0 - att * w_eb.cross(&l)),
            att_ecef_from_body: att,
        };
        self.biases.clear();
        self.p = DMatrix::zeros(N_INS, N_INS);
        let g = fix.pos_m.to_geodetic();
        let c_en = g.rot_ned_from_ecef().transpose();
        let att_ned = Matrix3::from_diagonal(&Vector3::new(
            tilt_sigma_rad.powi(2),
            tilt_sigma_rad.powi(2),
            yaw_sigma_rad.powi(2),
        ));
        let mut att_cov = c_en * att_ned * c_en.transpose();
        let var_ba = self.cfg.imu.accel.bias_sigma.powi(2).max(1e-12);
        // Levelling makes the sensed horizontal specific force vanish, so the tilt error
        // absorbs the horizontal accelerometer bias: −[(Ĉf̂)×]ε = Ĉ δb_a horizontally, i.e.
        // ε_N = (C_nb δb_a)_E / g, ε_E = −(C_nb δb_a)_N / g (NED). Encoding this correlation
        // (instead of independent tilt and bias priors) is what keeps the start consistent.
        let mut att_ba = Matrix3::zeros();
        if levelled {
            let gm = normal_gravity_m_s2(&g);
            let c_nb = g.rot_ned_from_ecef() * att.to_rotation_matrix().into_inner();
            let mut t_ned = Matrix3::zeros();
            t_ned.set_row(0, &(c_nb.row(1) / gm));
            t_ned.set_row(1, &(-c_nb.row(0) / gm));
            let t_e = c_en * t_ned;
            att_cov += t_e * t_e.transpose() * var_ba;
            att_ba = t_e * var_ba;
        }
        let vel_var = if fix.vel_m_s.is_some() { self.cfg.init_vel_sigma_m_s.powi(2) } else { 40f64.powi(2) };
        for k in 0..3 {
            self.p[(POS + k, POS + k)] = self.cfg.init_pos_sigma_m.powi(2);
            self.p[(VEL + k, VEL + k)] = vel_var;
            self.p[(BA + k, BA + k)] = var_ba;
            self.p[(BG + k, BG + k)] = self.cfg.imu.gyro.bias_sigma.powi(2).max(1e-16);
        }
        if heading_free {
            // The Earth rate's residual (C − Ĉ)ᵀω_ie acts as gyro bias while the heading is
            // free ([`HeadingFree`]): (Ω cos L)² more per horizontal body axis.
            let omega_h = crate::types::frames::wgs84::OMEGA_E_RAD_S * g.lat_rad.cos();
            let d_b = att.inverse() * down_ecef(&g);
            let extra = (Matrix3::identity() - d_b * d_b.transpose()) * omega_h.powi(2);
            for a in 0..3 {
                for b in 0..3 {
                    self.p[(BG + a, BG + b)] += extra[(a, b)];
                }
            }
        }
        for a in 0..3 {
            for b in 0..3 {
                self.p[(ATT + a, ATT + b)] = 0.5 * (att_cov[(a, b)] + att_cov[(b, a)]);
                self.p[(ATT + a, BA + b)] = att_ba[(a, b)];
                self.p[(BA + b, ATT + a)] = att_ba[(a, b)];
            }
        }
        self.ba = Vector3::zeros();
        self.bg = Vector3::zeros();
        self.acc.reset();
        self.running = true;
        self.heading_free = heading_free.then(HeadingFree::default);
        self.provisional = None;
        self.leveller.clear();
        self.guard.reset();
        self.imu_fault = None;
        self.consensus.clear();
        if let Some(lock) = self.lock.as_mut() {
            lock.clear();
        }
        self.last_gnss_t = Some(epoch.t);
        // Leave out the satellites the LS fault exclusion flagged (the vague prior cannot
        // screen outliers), as the PVA filter does.
        let clean;
        let used = if fix.excluded.is_empty() {
            epoch
        } else {
            clean = GnssEpoch {
                t: epoch.t,
                meas: epoch.meas.iter().filter(|m| !fix.excluded.contains(&m.sat)).copied().collect(),
            };
            &clean
        };
        let lag = self.imu_lag_s(epoch.t);
        let upd = self.update(used, lag, false);
        let health = self.check_health();
        match (upd, health) {
            (Ok(upd), Ok(())) => Ok(self.solution(epoch.t, SolutionStatus::Initialized, reinit, upd)),
            (Err(e), _) => {
                self.reset();
                Err(e)
            }
            (_, Err(d)) => {
                self.reset();
                Err(FilterError::InitializationDiverged { t: epoch.t, divergence: d })
            }
        }
    }

    /// Alignment step at a GNSS epoch (filter not running).
    pub(super) fn align_epoch(
        &mut self,
        epoch: &GnssEpoch,
        reinit: Option<Divergence>,
    ) -> Result<Solution, FilterError> {
        let fix = single_epoch_fix(epoch, &self.cfg.lsq).map_err(|source| match reinit.clone() {
            Some(divergence) => FilterError::Diverged { t: epoch.t, divergence, source },
            None => FilterError::Initialization { t: epoch.t, source },
        })?;
        self.last_gnss_t = Some(epoch.t);
        let vel = fix.vel_m_s.unwrap_or(Ecef::zeros());
        let g = fix.pos_m.to_geodetic();
        let vel_ned = g.ned_from_ecef_vector(&vel);
        let speed_h = (vel_ned.x * vel_ned.x + vel_ned.y * vel_ned.y).sqrt();
        // (1) Levelling while stationary: refresh the provisional attitude.
        if self.detector.is_stationary() && fix.vel_m_s.is_some() && vel.norm() < self.cfg.level_max_speed_m_s
        {
            let (roll, pitch) = align::level_from_specific_force(&self.detector.mean_f());
            let gm = normal_gravity_m_s2(&g);
            // Noise part only: the bias part enters as a tilt–bias correlation at start.
            let tilt =
                align::levelling_sigma_rad(0.0, self.cfg.imu.accel.white_n, self.cfg.level_window_s, gm);
            let att = align::attitude_ecef_from_body(&g, roll, pitch, 0.0);
            self.provisional = Some(Provisional {
                nav: NavState {
                    t: epoch.t,
                    pos_m: fix.pos_m,
                    vel_m_s: Ecef::zeros(),
                    att_ecef_from_body: att,
                },
                tilt_sigma_rad: tilt,
                levelled_at: epoch.t,
                levelled: true,
            });
            self.mech.reset();
            // (2′) Gyrocompass where the gyro can sense the Earth rate.
            let gyro = &self.cfg.imu.gyro;
            let yaw_sigma = align::gyrocompass_sigma_rad(
                gyro.bias_sigma,
                gyro.white_n,
                self.cfg.level_window_s,
                g.lat_rad,
                tilt,
            );
            if yaw_sigma <= self.cfg.gyrocompass_max_sigma_rad
                && fix.rms_residual_m <= self.cfg.init_max_rms_m
                && self.consensus.agrees(&fix)
            {
                let yaw = align::gyrocompass_yaw_rad(&self.detector.mean_omega(), roll, pitch);
                let att = align::attitude_ecef_from_body(&g, roll, pitch, yaw);
                let start = AttitudeStart {
                    att,
                    tilt_sigma_rad: tilt,
                    yaw_sigma_rad: yaw_sigma,
                    levelled: true,
                    heading_free: false,
                };
                return self.start_running(epoch, &fix, vel, start, reinit);
            }
            // (1′) The heading-free start at rest ([`HeadingFree`]): the same gates.
            if self.cfg.stationary_start
                && yaw_sigma > self.cfg.gyrocompass_max_sigma_rad
                && fix.rms_residual_m <= self.cfg.init_max_rms_m
                && self.consensus.agrees(&fix)
            {
                let start = AttitudeStart {
                    att,
                    tilt_sigma_rad: tilt,
                    yaw_sigma_rad: 0.0,
                    levelled: true,
                    heading_free: true,
                };
                return self.start_running(epoch, &fix, Ecef::zeros(), start, reinit);
            }
        }
        // The in-motion levelling's GNSS interval ends here.
        if self.cfg.motion_level {
            self.close_motion_interval(&fix, &g, &vel_ned);
        }
        // (2) Heading from the GNSS velocity once moving — from a self-consistent fix only:
        // the vague prior cannot screen outliers, and a start metres off with a tight
        // covariance afterwards never recovers (the residual test then rejects good data).
        let fix_clean = fix.rms_residual_m <= self.cfg.init_max_rms_m && self.consensus.agrees(&fix);
        let Some(yaw) = align::heading_from_velocity(&vel_ned, self.cfg.heading_min_speed_m_s) else {
            return Err(FilterError::Aligning { t: epoch.t, after: reinit });
        };
        if !fix_clean {
            return Err(FilterError::Aligning { t: epoch.t, after: reinit });
        }
        // The stationary levelling carried forward by the gyros, if any.
        let stationary = self.provisional.map(|pv| {
            let (roll, pitch, _) = align::euler_ned(&g, &pv.nav.att_ecef_from_body);
            let att = align::attitude_ecef_from_body(&g, roll, pitch, yaw);
            let sigma_v = fix
                .cov_vel_m2_s2
                .map_or(self.cfg.init_vel_sigma_m_s, |c| (0.5 * (c[(0, 0)] + c[(1, 1)])).sqrt());
            let yaw_sigma = ((sigma_v / speed_h).powi(2) + self.cfg.heading_slip_sigma_rad.powi(2)).sqrt();
            // The provisional attitude has been gyro-propagated, uncompensated, since
            // levelling; allow for the gyro errors acting over that time on the tilt: the
            // bias b t, its random walk K t^{3/2}/√3 and the angle random walk N √t (the
            // angle-error growth of the Allan terms, IEEE Std 952-1997 App. C). After a
            // couple of minutes the random walk dominates for a consumer gyro.
            let dt_level = epoch.t.seconds_since(pv.levelled_at).max(0.0);
            let gyro = &self.cfg.imu.gyro;
            let tilt = (pv.tilt_sigma_rad.powi(2)
                + (gyro.bias_sigma * dt_level).powi(2)
                + gyro.bias_random_walk_k.powi(2) * dt_level.powi(3) / 3.0
                + gyro.white_n.powi(2) * dt_level)
                .sqrt();
            AttitudeStart {
                att,
                tilt_sigma_rad: tilt,
                yaw_sigma_rad: yaw_sigma,
                levelled: pv.levelled,
                heading_free: false,
            }
        });
        let motion = if self.cfg.motion_level { self.motion_start(&g, &vel_ned, &fix) } else { None };
        // Prefer the stationary levelling unless the in-motion one is better (a stop long
        // ago, or an attitude kept from a restart).
        let start = match (stationary, motion) {
            (Some(s), Some(m)) if !s.levelled || m.tilt_sigma_rad < s.tilt_sigma_rad => Some(m),
            (Some(s), _) => Some(s),
            (None, m) => m,
        };
        if let Some(start) = start {
            self.mech.reset();
            return self.start_running(epoch, &fix, vel, start, reinit);
        }
        Err(FilterError::Aligning { t: epoch.t, after: reinit })
    }

    /// Close the in-motion levelling's GNSS interval at this epoch's fix (or forget the
    /// window if the fix has no velocity). The pseudorange residual RMS is not required to be
    /// clean here: the velocity is the Doppler solution, which pseudorange faults (§IX-A)
    /// leave unchanged (they move the line-of-sight by metres in 20 000 km); velocity
    /// faults are screened by the window's heading-change check, the start epoch itself
    /// by the clean-fix and consensus gates.
    fn close_motion_interval(&mut self, fix: &PointFix, g: &Geodetic, vel_ned: &Ned) {
        self.leveller.set_site(g);
        let (Some(v), Some(c)) = (fix.vel_m_s, fix.cov_vel_m2_s2) else {
            self.leveller.clear();
            return;
        };
        // σ along the velocity (the speed) and the mean horizontal σ (the heading).
        let u = v.0.try_normalize(1e-6).unwrap_or(Vector3::x());
        let sigma_along = (u.transpose() * c * u)[(0, 0)].max(0.0).sqrt();
        let c_ne = g.rot_ned_from_ecef();
        let c_ned = c_ne * c * c_ne.transpose();
        let sigma_h = (0.5 * (c_ned[(0, 0)] + c_ned[(1, 1)])).max(0.0).sqrt();
        let mf = align::motion_fix(vel_ned, sigma_h, &self.last_omega_ib_b, &self.cfg.lever_arm_b_m.0, 0.0);
        match mf {
            Some(mf) => self.leveller.close(align::MotionFix { speed_sigma_m_s: sigma_along, ..mf }),
            None => self.leveller.clear(),
        }
    }

    /// Attitude start from levelling in motion ([`align::MotionLeveller`]): roll/pitch from
    /// the window's kinematically corrected specific force, yaw from the lever-arm corrected
    /// GNSS velocity; None if the window is not full, turns too hard, its GNSS heading
    /// change disagrees with the integrated gyro yaw (a spoiled velocity fix or slip), or a
    /// single interval's tilt disagrees with the window's (a spoiled speed).
    fn motion_start(&self, g: &Geodetic, vel_ned: &Ned, fix: &PointFix) -> Option<AttitudeStart> {
        let cfg = &self.cfg;
        let ml = self.leveller.level(cfg.motion_level_window_s, cfg.motion_level_max_yaw_rate_rad_s)?;
        let slip = cfg.heading_slip_sigma_rad;
        let gate = (ml.yaw_mismatch_sigma_rad.powi(2)
            + (cfg.imu.gyro.bias_sigma * ml.window_s).powi(2)
            + 2.0 * slip * slip)
            .sqrt();
        if ml.yaw_mismatch_rad.abs() > 3.0 * gate {
            return None;
        }
        let budget = align::MotionBudget {
            accel_white_n: cfg.imu.accel.white_n,
            gyro_bias_sigma_rad_s: cfg.imu.gyro.bias_sigma,
            gyro_white_n: cfg.imu.gyro.white_n,
            slip_sigma_rad: slip,
            unmodelled_accel_sigma_m_s2: cfg.motion_level_accel_sigma_m_s2,
            g_m_s2: normal_gravity_m_s2(g),
            ..ml.budget
        };
        let (s_pitch, s_roll) = align::motion_levelling_sigma_rad(&budget);
        // Each interval's own tilt against the window's: budget of one interval (its speed σ
        // at both ends; the deviation from the window mean is smaller than from the truth),
        // on the larger axis σ (in a curve the intervals' pitch and roll axes mix).
        let one = align::MotionBudget { window_s: ml.shortest_interval_s, ..budget };
        let (s1_pitch, s1_roll) = align::motion_levelling_sigma_rad(&one);
        // 4σ: an interior interval's deviation from the 4-interval mean has ≈ 1.03× the
        // single-interval σ (adjacent intervals share an epoch's speed error); with 8
        // deviations per window the false alarm rate is ~5e-4 per window.
        const SPREAD_GATE: f64 = 4.0;
        if ml.interval_spread_rad.0.max(ml.interval_spread_rad.1) > SPREAD_GATE * s1_pitch.max(s1_roll) {
            return None;
        }
        let sigma_v = fix.cov_vel_m2_s2.map_or(cfg.init_vel_sigma_m_s, |c| {
            let c_ne = g.rot_ned_from_ecef();
            let c = c_ne * c * c_ne.transpose();
            (0.5 * (c[(0, 0)] + c[(1, 1)])).max(0.0).sqrt()
        });
        let mf = align::motion_fix(
            vel_ned,
            sigma_v,
            &self.last_omega_ib_b,
            &cfg.lever_arm_b_m.0,
            cfg.heading_min_speed_m_s,
        )?;
        let att = align::attitude_ecef_from_body(g, ml.roll_rad, ml.pitch_rad, mf.yaw_rad);
        Some(AttitudeStart {
            att,
            tilt_sigma_rad: s_pitch.max(s_roll),
            yaw_sigma_rad: mf.yaw_sigma_rad.hypot(slip),
            levelled: true,
            heading_free: false,
        })
    }

    /// Re-initialize in motion after `reason`, keeping the last finite roll/pitch.
    pub(super) fn restart(&mut self, epoch: &GnssEpoch, reason: Divergence) -> Result<Solution, FilterError> {
        let att_ok = self.nav.att_ecef_from_body.coords.iter().all(|v| v.is_finite());
        let fix = match single_epoch_fix(epoch, &self.cfg.lsq) {
            Ok(f) => f,
            Err(source) => {
                self.reset();
                return Err(FilterError::Diverged { t: epoch.t, divergence: reason, source });
            }
        };
        if !att_ok {
            self.reset();
            return self.align_epoch(epoch, Some(reason));
        }
        if !(fix.rms_residual_m <= self.cfg.init_max_rms_m && self.consensus.agrees(&fix)) {
            // Not a fix to restart from: keep the attitude as a provisional one (tilt σ 2°)
            // and start at the first clean, consensual fix in motion (alignment path).
            self.running = false;
            self.acc.reset();
            self.imu_fault = None;
            self.guard.reset();
            self.provisional = Some(Provisional {
                nav: self.nav,
                tilt_sigma_rad: 2f64.to_radians(),
                levelled_at: epoch.t,
                levelled: false,
            });
            self.last_gnss_t = Some(epoch.t);
            return Err(FilterError::Aligning { t: epoch.t, after: Some(reason) });
        }
        let vel = fix.vel_m_s.unwrap_or(Ecef::zeros());
        let g = fix.pos_m.to_geodetic();
        let (roll, pitch, yaw_old) = align::euler_ned(&g, &self.nav.att_ecef_from_body);
        let vel_ned = g.ned_from_ecef_vector(&vel);
        let heading = align::heading_from_velocity(&vel_ned, self.cfg.heading_min_speed_m_s);
        // A filter whose heading was never fixed has no old yaw to keep.
        let heading_free = heading.is_none() && self.heading_free.is_some();
        let (yaw, yaw_sigma) = match heading {
            Some(y) => (y, 3f64.to_radians()),
            None => (yaw_old, 20f64.to_radians()),
        };
        let att = align::attitude_ecef_from_body(&g, roll, pitch, yaw);
        self.mech.reset();
        let start = AttitudeStart {
            att,
            tilt_sigma_rad: 2f64.to_radians(),
            yaw_sigma_rad: yaw_sigma,
            levelled: false,
            heading_free,
        };
        self.start_running(epoch, &fix, vel, start, Some(reason))
    }
    /// While the heading is free, at a GNSS epoch after the covariance propagation: the
    /// pull-away velocity noise of the interval and the yaw decoupled ([`HeadingFree`]).
    pub(super) fn heading_free_predict(&mut self, dt_s: f64) {
        let Some(hf) = self.heading_free.as_mut() else { return };
        let dv = std::mem::take(&mut hf.dv_m_s);
        let u = down_ecef(&self.nav.pos_m.to_geodetic());
        let horizontal = Matrix3::identity() - u * u.transpose();
        let q = (horizontal * dv).norm_squared();
        // White over the interval: the velocity, the position (dt²/3) and their cross term.
        for (a, b, k) in
            [(VEL, VEL, 1.0), (POS, POS, dt_s * dt_s / 3.0), (POS, VEL, dt_s / 2.0), (VEL, POS, dt_s / 2.0)]
        {
            for i in 0..3 {
                for j in 0..3 {
                    self.p[(a + i, b + j)] += q * k * horizontal[(i, j)];
                }
            }
        }
        self.set_yaw_variance(&u, FREE_YAW_VAR_RAD2);
    }

    /// Replace the yaw (about the unit vertical `u`, ECEF) part of the attitude error by an
    /// independent one of variance `var`: ε ← Πε + u y, Π = I − uuᵀ, y ⟂ everything.
    fn set_yaw_variance(&mut self, u: &Vector3<f64>, var: f64) {
        let pi = Matrix3::identity() - u * u.transpose();
        self.rotate_attitude_error(&pi);
        let uu = u * u.transpose() * var;
        for a in 0..3 {
            for b in 0..3 {
                self.p[(ATT + a, ATT + b)] += uu[(a, b)];
            }
        }
    }

    /// P ← T P Tᵀ with T the identity but `m` in the attitude block.
    fn rotate_attitude_error(&mut self, m: &Matrix3<f64>) {
        let n = self.p.nrows();
        let rows = m * self.p.rows(ATT, 3);
        self.p.rows_mut(ATT, 3).copy_from(&rows);
        let cols = self.p.columns(ATT, 3) * m.transpose();
        self.p.columns_mut(ATT, 3).copy_from(&cols);
        debug_assert_eq!(self.p.ncols(), n);
    }

    /// Fix a free heading from the course over ground once the filter's horizontal speed
    /// exceeds `heading_min_speed_m_s` ([`HeadingFree`]). Returns whether it did.
    pub(super) fn fix_free_heading(&mut self) -> bool {
        if self.heading_free.is_none() {
            return false;
        }
        let g = self.nav.pos_m.to_geodetic();
        let v_ned = g.ned_from_ecef_vector(&self.nav.vel_m_s);
        let Some(yaw) = align::heading_from_velocity(&v_ned, self.cfg.heading_min_speed_m_s) else {
            return false;
        };
        let u = down_ecef(&g);
        let speed_h = v_ned.x.hypot(v_ned.y);
        // Cross-track unit vector (horizontal, ⟂ the velocity) in ECEF: u × v̂.
        let along = (Matrix3::identity() - u * u.transpose()) * self.nav.vel_m_s.0 / speed_h;
        let cross = u.cross(&along);
        let p_v = self.p.fixed_view::<3, 3>(VEL, VEL).into_owned();
        let var_cross = (cross.transpose() * p_v * cross)[(0, 0)].max(0.0);
        let yaw_var = var_cross / (speed_h * speed_h) + self.cfg.heading_slip_sigma_rad.powi(2);
        let (_, _, yaw_old) = align::euler_ned(&g, &self.nav.att_ecef_from_body);
        let turn = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(u), yaw - yaw_old);
        let c_old = self.nav.att_ecef_from_body.to_rotation_matrix().into_inner();
        let att = turn * self.nav.att_ecef_from_body;
        let c_new = att.to_rotation_matrix().into_inner();
        let w_ie = earth_rate_ecef_rad_s().0;
        let dc = c_new - c_old;
        // The bias state stood for b_g + (C − Ĉ_old)ᵀω_ie; the lever arm was resolved with
        // Ĉ_old: keep the antenna's position and velocity where the filter had them.
        let l = self.cfg.lever_arm_b_m.0;
        let w_eb_old = self.last_omega_ib_b - c_old.transpose() * w_ie;
        let w_eb_new = self.last_omega_ib_b + dc.transpose() * w_ie - c_new.transpose() * w_ie;
        self.bg -= dc.transpose() * w_ie;
        self.last_omega_ib_b += dc.transpose() * w_ie;
        self.nav.pos_m.0 -= dc * l;
        self.nav.vel_m_s.0 += c_old * w_eb_old.cross(&l) - c_new * w_eb_new.cross(&l);
        self.nav.att_ecef_from_body = att;
        self.rotate_attitude_error(&turn.to_rotation_matrix().into_inner());
        self.set_yaw_variance(&u, yaw_var);
        self.heading_free = None;
        true
    }
}
