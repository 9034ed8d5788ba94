//! The tightly coupled GNSS/INS error-state EKF (seed §V-A2, §V-B2: eq. 24–31, 37–38).
//!
//! **Nominal state** (eq. 24): the strapdown navigation state of the IMU reference point
//! ([`mechanization::NavState`]: ECEF position, velocity, attitude quaternion), the
//! accelerometer and gyro bias estimates b̂_a, b̂_g (body axes) and one undifferenced
//! multipath estimate M̂^s per tracked satellite; with the aged-correction error model on
//! ([`crate::navigation::double_difference::CorrectionErrorModel::is_active`]; not in the seed; the model and its
//! parameters are the same as the PVA filter's) each is followed by the estimate Ê^s of the
//! error of that satellite's aged differential correction.
//! **Error state** (eq. 37): δx ∈ ℝ^{15+m} (δM^s at `MP + i`), or with the model on
//! δx ∈ ℝ^{15+2m} (the pair δM^s, δE^s at `MP + 2i`); with the model off the E^s states would
//! only sit at a floor variance and are not allocated (stride
//! [`crate::navigation::double_difference::CorrectionErrorModel::states_per_satellite`]). See [`model`] for the
//! inertial part's definition, dynamics and discretization.
//!
//! **Time propagation** (eq. 27–31): every IMU sample (200 Hz) advances the nominal state
//! with the two-sample strapdown algorithm of [`mechanization::Strapdown`] using the
//! bias-compensated increments, and adds its linearization point to a
//! [`model::TransitionAccumulator`], which discretizes the inertial error dynamics once per
//! block of samples (0.1 s while F changes, up to the whole GNSS interval while it does not);
//! at the GNSS epoch the full covariance is propagated once with the
//! accumulated Φ_k, Q_k (equivalent to propagating the inertial block at every block; see
//! [`model`] for the reasons). The bias estimates follow the expected
//! value of their first-order Markov model (b̂ ← e^{−Δt/τ} b̂).
//!
//! **Measurements** (eq. 14, 18, 38) are the double differences of [`crate::navigation::double_difference`],
//! formed at the predicted *antenna* position p_a = p + Ĉ l^b (lever arm l^b from the IMU to
//! the antenna, body axes) with antenna velocity v_a = v + Ĉ (ω_eb^b × l^b) — the
//! rotation-induced velocity a U-turn gives the antenna ([`mechanization::NavState`]'s
//! lever-arm helpers). With g = 1^s − 1^{s_p} the Jacobian rows are
//!
//! ```text
//! pseudorange DD:  [ gᵀ, 0, −gᵀ[(Ĉl)×], 0, 0, e_s − e_{s_p} ]   (e_s: the bias states of s)
//! Doppler DD:      [ 0, gᵀ, −gᵀ[(Ĉ(ω̂_eb×l))×], 0, gᵀ Ĉ [l×], 0 ]
//! ```
//!
//! i.e. eq. 38 plus the lever-arm columns (δp_a = δp − [(Ĉl)×]ε; δv_a = δv −
//! [(Ĉ(ω̂×l))×]ε + Ĉ[l×]δb_g since δω_eb = −δb_g). The DD noise covariance is the full
//! D Σ Dᵀ by default; the update (Cholesky factor of S, the whitened-gain covariance step
//! equal to the Joseph form to rounding, Neyman–Pearson screening of every component on its
//! marginal S_ii) is [`super::kalman::update`], the same code the PVA filter runs.
//!
//! **Closed loop** (Farrell §7.2.5, "feedback" form): after each update the estimated error
//! is injected into the nominal state — p += δp, v += δv, Ĉ ← exp([ε×]) Ĉ, b̂ += δb,
//! M̂ += δM — and the error state is reset to zero. The first-order reset Jacobian of the
//! attitude (I − ½[ε×]) is omitted (ε ≲ 1e-3 rad after convergence, a 1e-3 relative effect
//! on the attitude covariance).
//!
//! **Multipath states** exactly as the PVA filter ([`super::pva`]): one undifferenced
//! Gauss–Markov state per tracked satellite, stationary σ_M²(el), added at 0 with that
//! variance, removed after `drop_after_s` without a measurement; pivot changes re-map nothing.
//!
//! **Initialization without truth** ([`align`]): (1) while the IMU detector says the
//! vehicle is stationary (and the least-squares GNSS speed is below `level_max_speed_m_s`)
//! roll and pitch come from the mean specific force of the window; a provisional attitude
//! (yaw 0) is then carried forward by the strapdown mechanization; (2) at the first epoch at
//! which the least-squares velocity exceeds `heading_min_speed_m_s` the yaw is set from the
//! velocity's direction (no-slip assumption) — provided the fix is self-consistent
//! (residual RMS ≤ `init_max_rms_m`) and `init_consensus_epochs` of the last
//! `init_consensus_window` fixes agree within `init_consensus_m` (the shared
//! [`StartConsensus`](super::gnss_step::StartConsensus), as the PVA filter's start: §IX-A
//! outliers at every epoch scatter
//! spoiled fixes by metres, and a start metres off with a tight covariance afterwards makes
//! the residual test reject the good data) — and the filter starts with position/velocity
//! from the least-squares fix (vague σ, as the PVA filter), tilt σ from the levelling budget,
//! yaw σ from σ_v/|v| and the slip allowance, biases at their switch-on σ; then the epoch's
//! measurement update. Until then the filter returns [`FilterError::Aligning`]: no solution,
//! rather than another estimator's (the least-squares fix). (2′) At rest, where the IMU
//! model's gyro can sense the Earth rate well enough ([`align::gyrocompass_sigma_rad`] ≤
//! `gyrocompass_max_sigma_rad`: navigation grade, not the ADIS16360), the yaw comes from
//! gyrocompassing the same stationary window, and the filter starts without waiting for
//! motion (same clean-fix and consensus gates). (3) If the car has not stopped since
//! the filter began to align (`motion_level`), roll and pitch come from levelling in motion
//! ([`align::MotionLeveller`]: the mean specific force of the last `motion_level_window_s`
//! of GNSS intervals without hard turns, minus the kinematic acceleration of a
//! non-slipping car from the least-squares speeds and the gyro) and the yaw from the
//! lever-arm corrected GNSS velocity, with the same clean-fix and consensus gates, the
//! window's GNSS heading change checked against the integrated gyro yaw, and the tilt σ
//! of its error budget; the stationary levelling is used instead whenever its
//! gyro-propagated σ is smaller (it is ~10× better when recent).
//!
//! **Stops** (traffic lights): no zero-velocity pseudo-measurement is used. At rest the DD
//! Doppler already measures the velocity to ~cm/s and the DD pseudoranges the position,
//! so position, velocity and tilt stay observed; only the yaw (and the horizontal gyro
//! biases' effect on it) is unobservable without acceleration, and its variance grows
//! at the gyro-bias rate (≈ 0.01°/s) — bounded over a traffic-light cycle and recovered at
//! the next acceleration. The tests run the default route, whose stops exercise this.
//!
//! **Divergence guard**: a non-finite nominal state or a covariance that is not positive
//! definite (or a failed update, a too-long data gap, persistent rejection) is reported in
//! [`Solution::reinit`] and the filter re-initializes in motion from the least-squares fix
//! of the same epoch, keeping the last finite roll/pitch (σ 2°) and taking yaw from the GNSS
//! velocity if the car moves (else from the old attitude with σ 20°); if the fix is not
//! clean and consensual it keeps the attitude as a provisional one and returns to the
//! alignment path; if no fix is possible it returns [`FilterError::Diverged`] and starts
//! over. It never panics and
//! never outputs NaN.
//!
//! **Land-vehicle constraints** (`vehicle_constraints`): the non-holonomic constraint while
//! moving and, optionally, zero-velocity updates at rest, as pseudo-measurements after the
//! GNSS update of each epoch.
//!
//! **Lock release** (`lock_monitor`): a start metres off under persistent §IX-A outliers
//! locks the filter onto an outlier-biased state in which the residual test rejects good
//! rows as often as bad ones, for ~10³ s; the shared
//! [`LockMonitor`](super::gnss_step::LockMonitor) moves the position to the median of the
//! recent least-squares fixes and resets the bias states when the two disagree by metres
//! and the filter rejects many code rows.
//!
//! Limitations: a lock under the monitor's 3 m floor stays; no carrier phase;
//! constraints at the GNSS epoch only (1 Hz), not at the IMU rate; no
//! scale-factor/misalignment states; IMU samples must end at the GNSS epoch (the simulator
//! aligns them), a residual offset up to `max_imu_lag_s` is bridged by extrapolating the
//! antenna position with its velocity.

pub mod align;
pub mod mechanization;
pub mod model;

mod config;
mod start;
mod step;

pub use config::InsConfig;

use super::gnss_step::{self, BiasStates, LockMonitor, RejectionGuard, StartConsensus};
use super::kalman::{CovarianceForm, Workspace};
use super::{Divergence, FilterError};
use crate::types::frames::{Body, Ecef};
use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use align::{MotionLeveller, StationarityDetector};
use mechanization::{NavState, Strapdown};
use model::{Mat15, TransitionAccumulator, ATT, BA, BG, MP, N_INS};
use nalgebra::{DMatrix, Matrix3, UnitQuaternion, Vector3};
use start::{detector_for, Provisional};

/// Attitude and sensor-bias estimates with their σ, at one GNSS epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsEstimate {
    /// Epoch.
    pub t: GpsTime,
    /// Nominal navigation state of the IMU reference point.
    pub nav: NavState,
    /// Roll, pitch, yaw w.r.t. the local NED frame, rad.
    pub euler_rad: Vector3<f64>,
    /// σ of the attitude error about north, east, down, rad.
    pub att_sigma_ned_rad: Vector3<f64>,
    /// Accelerometer bias estimate, body axes, m/s².
    pub accel_bias_m_s2: Body,
    /// Its σ.
    pub accel_bias_sigma_m_s2: Vector3<f64>,
    /// Gyro bias estimate, body axes, rad/s.
    pub gyro_bias_rad_s: Body,
    /// Its σ.
    pub gyro_bias_sigma_rad_s: Vector3<f64>,
}

/// The GNSS/INS error-state EKF.
#[derive(Debug, Clone)]
pub struct InsFilter {
    cfg: InsConfig,
    /// Nominal navigation state (valid when running or when `provisional` is set).
    nav: NavState,
    ba: Vector3<f64>,
    bg: Vector3<f64>,
    /// The per-satellite bias block (multipath, correction error) and its estimates.
    biases: BiasStates,
    p: DMatrix<f64>,
    running: bool,
    provisional: Option<Provisional>,
    detector: StationarityDetector,
    leveller: MotionLeveller,
    mech: Strapdown,
    acc: TransitionAccumulator,
    bias_decay: model::BiasDecay,
    w: Mat15,
    last_imu_t: Option<GpsTime>,
    last_omega_ib_b: Vector3<f64>,
    /// The angular-rate low-pass factor of the last IMU interval (its bits, the factor).
    omega_alpha: Option<(u64, f64)>,
    last_gnss_t: Option<GpsTime>,
    imu_fault: Option<Divergence>,
    ws: Workspace,
    /// Probability of the manoeuvring motion mode, used only when the configuration enables
    /// a second mode ([`gnss_step`] module docs).
    mode: gnss_step::ManoeuvreMode,
    phi: DMatrix<f64>,
    q: DMatrix<f64>,
    guard: RejectionGuard,
    consensus: StartConsensus,
    lock: Option<LockMonitor>,
    /// Set while the filter runs with its heading free (a start at rest, [`start`]).
    heading_free: Option<start::HeadingFree>,
}

impl InsFilter {
    /// A filter with a validated configuration; it aligns on the data it is given.
    pub fn new(cfg: InsConfig) -> Result<Self, FilterError> {
        cfg.validate()?;
        Ok(Self {
            nav: NavState {
                t: GpsTime::EPOCH,
                pos_m: Ecef::zeros(),
                vel_m_s: Ecef::zeros(),
                att_ecef_from_body: UnitQuaternion::identity(),
            },
            ba: Vector3::zeros(),
            bg: Vector3::zeros(),
            biases: BiasStates::new(MP, cfg.multipath, cfg.correction_error),
            p: DMatrix::zeros(N_INS, N_INS),
            running: false,
            provisional: None,
            detector: detector_for(&cfg),
            leveller: MotionLeveller::new(cfg.motion_level_window_s + 1.0),
            mech: Strapdown::new(),
            acc: TransitionAccumulator::default(),
            bias_decay: model::BiasDecay::default(),
            w: model::gqgt(&cfg.imu),
            last_imu_t: None,
            last_omega_ib_b: Vector3::zeros(),
            omega_alpha: None,
            last_gnss_t: None,
            imu_fault: None,
            // The whitened gain, as the PVA's: a third of the expanded Joseph step's products,
            // equal to rounding (`kalman::CovarianceForm`; BENCHMARKS.md, session 16).
            ws: Workspace::with_form(CovarianceForm::WhitenedGain),
            mode: gnss_step::ManoeuvreMode::default(),
            phi: DMatrix::zeros(0, 0),
            q: DMatrix::zeros(0, 0),
            guard: RejectionGuard::new(cfg.max_rejection_epochs),
            consensus: StartConsensus::new(
                cfg.init_consensus_epochs,
                cfg.init_consensus_window,
                cfg.init_consensus_m,
                10.0,
            ),
            lock: cfg.lock_monitor.map(LockMonitor::new).transpose()?,
            heading_free: None,
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &InsConfig {
        &self.cfg
    }

    /// Whether the EKF is running (alignment complete).
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// Whether it runs with its heading still free (started at rest, not yet moving faster
    /// than `heading_min_speed_m_s`).
    pub fn heading_is_free(&self) -> bool {
        self.running && self.heading_free.is_some()
    }

    /// Nominal navigation state of the IMU reference point (meaningful when running).
    pub fn nav_state(&self) -> &NavState {
        &self.nav
    }

    /// Error-state covariance (15 + m), offsets in [`model`].
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Accelerometer and gyro bias estimates (body axes).
    pub fn biases(&self) -> (Body, Body) {
        (Body(self.ba), Body(self.bg))
    }

    /// Satellites with a multipath state, in state order.
    pub fn tracked(&self) -> Vec<SatId> {
        self.biases.sats().collect()
    }

    /// Attitude and bias estimates with σ (None before alignment completes).
    pub fn ins_estimate(&self) -> Option<InsEstimate> {
        if !self.running {
            return None;
        }
        let g = self.nav.pos_m.to_geodetic();
        let (r, p, y) = align::euler_ned(&g, &self.nav.att_ecef_from_body);
        let c_ne = g.rot_ned_from_ecef();
        let p_att = Matrix3::from_fn(|i, j| self.p[(ATT + i, ATT + j)]);
        let p_att_ned = c_ne * p_att * c_ne.transpose();
        let sd = |o: usize| Vector3::from_fn(|i, _| self.p[(o + i, o + i)].max(0.0).sqrt());
        Some(InsEstimate {
            t: self.nav.t,
            nav: self.nav,
            euler_rad: Vector3::new(r, p, y),
            att_sigma_ned_rad: Vector3::from_fn(|i, _| p_att_ned[(i, i)].max(0.0).sqrt()),
            accel_bias_m_s2: Body(self.ba),
            accel_bias_sigma_m_s2: sd(BA),
            gyro_bias_rad_s: Body(self.bg),
            gyro_bias_sigma_rad_s: sd(BG),
        })
    }

    /// Bias states per tracked satellite: 1 (multipath), 2 with the correction-error model on.
    pub fn states_per_satellite(&self) -> usize {
        self.biases.stride()
    }

    /// Number of error states, 15 + s·m.
    fn n(&self) -> usize {
        MP + self.biases.n_states()
    }
}

/// Attitude error ε (ECEF axes, rad) of an estimate w.r.t. the truth, as defined in
/// [`model`]: C_true = exp([ε×]) Ĉ.
pub fn attitude_error_ecef_rad(truth: &UnitQuaternion<f64>, estimate: &UnitQuaternion<f64>) -> Vector3<f64> {
    (truth * estimate.inverse()).scaled_axis()
}

#[cfg(test)]
mod tests;
