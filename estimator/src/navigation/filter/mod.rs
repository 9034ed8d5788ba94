//! Rover filters behind one interface.
//!
//! Every rover estimator (the PVA Kalman filter [`pva::PvaFilter`] now, the GNSS/INS EKF
//! later) implements [`RoverFilter`]: experiments feed each the same stream of
//! [`GnssEpoch`]s of DGNSS-compensated measurements (and, for the INS, IMU samples through
//! [`RoverFilter::process_imu`], which filters without an IMU ignore) and receive one
//! [`Solution`] per GNSS epoch. The shared covariance machinery (prediction, Cholesky gain,
//! Joseph update with Neyman–Pearson screening) is in [`kalman`].
//!
//! Divergence guard: after every update a filter checks that its state is finite and its
//! covariance positive definite. If not, it reports a [`Divergence`] in the solution's
//! `reinit` field and re-initializes from a single-epoch least-squares fix of the same
//! epoch; if even that is impossible it returns [`FilterError::Diverged`] and starts over
//! at the next epoch. It never panics and never outputs NaN.
//!
//! Frames: ECEF for the state; NED views are computed at the solution's own position.

#[macro_use]
mod dispatch;
pub mod discretization;
pub mod gnss_step;
pub mod ins;
pub mod kalman;
pub mod pva;
pub mod replay;
pub mod settings;

use crate::navigation::double_difference::{DdError, GnssEpoch};
use crate::navigation::lsq::LsqError;
use crate::types::frames::{Body, Ecef, Geodetic, Ned};
use crate::types::sat::SatId;
use crate::types::time::GpsTime;
use kalman::{KalmanError, RowLabel};
use nalgebra::{DMatrix, DVector, Matrix6};

/// How a solution was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolutionStatus {
    /// First epoch (or re-initialization): least-squares fix used as a vague prior, then a
    /// measurement update with the same epoch.
    Initialized,
    /// Normal predict + update.
    Updated,
    /// Prediction only: no measurement could be used (too few satellites or all rejected).
    Predicted,
}

/// What went wrong when a filter had to re-initialize.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Divergence {
    /// A state component is NaN or infinite.
    #[error("non-finite state component {index}")]
    NonFiniteState {
        /// Index into the state vector.
        index: usize,
    },
    /// The covariance is not symmetric positive definite (or not finite).
    #[error("covariance not positive definite")]
    CovarianceNotPositiveDefinite,
    /// The update itself failed (innovation covariance not PD).
    #[error(transparent)]
    Kalman(#[from] KalmanError),
    /// The residual test rejected most pseudorange rows for this many consecutive epochs.
    #[error("most pseudorange residuals rejected for {epochs} consecutive epochs")]
    PersistentRejection {
        /// Consecutive epochs.
        epochs: usize,
    },
    /// The position was locked metres off the recent least-squares fixes and was released
    /// ([`gnss_step::LockMonitor`]); the filter goes on running.
    #[error(
        "position locked {offset_m:.1} m off the recent fixes (test statistic {statistic:.0}): released"
    )]
    PositionLock {
        /// Size of the robust offset, m.
        offset_m: f64,
        /// The monitor's χ²₃ statistic.
        statistic: f64,
    },
    /// The time since the previous epoch exceeds the configured maximum gap.
    #[error("gap of {gap_s} s since the previous epoch")]
    Gap {
        /// The gap, s.
        gap_s: f64,
    },
}

/// Errors of the rover filters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// An epoch is not later than the previous one.
    #[error("epoch {t} is not after the previous epoch {previous}")]
    TimeNotIncreasing {
        /// Previous epoch.
        previous: GpsTime,
        /// Offending epoch.
        t: GpsTime,
    },
    /// Initialization impossible (no least-squares fix).
    #[error("cannot initialize at {t}: {source}")]
    Initialization {
        /// Epoch.
        t: GpsTime,
        /// Why.
        source: LsqError,
    },
    /// The filter diverged and could not re-initialize at this epoch.
    #[error("filter diverged at {t} ({divergence}) and could not re-initialize: {source}")]
    Diverged {
        /// Epoch.
        t: GpsTime,
        /// What diverged.
        divergence: Divergence,
        /// Why re-initialization failed.
        source: LsqError,
    },
    /// Waiting for consecutive least-squares fixes to agree before (re-)initializing.
    #[error("initialization pending at {t}: {agreeing} of {needed} consecutive fixes agree")]
    InitializationPending {
        /// Epoch.
        t: GpsTime,
        /// Fixes that agree with this epoch's.
        agreeing: usize,
        /// Fixes needed.
        needed: usize,
        /// The divergence that caused the re-initialization, if any.
        after: Option<Divergence>,
    },
    /// The GNSS/INS filter is still aligning (levelling, or waiting for a heading from motion
    /// or the gyrocompass): it has no inertial solution, and reports none rather than the
    /// least-squares fix of another estimator.
    #[error("aligning at {t}: no inertial solution yet")]
    Aligning {
        /// Epoch.
        t: GpsTime,
        /// The divergence that sent the filter back to alignment, if any.
        after: Option<Divergence>,
    },
    /// Re-initialization produced an unhealthy filter (state or covariance).
    #[error("re-initialization at {t} left the filter unhealthy: {divergence}")]
    InitializationDiverged {
        /// Epoch.
        t: GpsTime,
        /// What was wrong.
        divergence: Divergence,
    },
    /// Invalid configuration value.
    #[error("invalid filter configuration: {field} = {value} ({reason})")]
    Config {
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// The rule.
        reason: &'static str,
    },
    /// Double differences could not be formed for a reason other than too few satellites.
    #[error(transparent)]
    DoubleDifference(#[from] DdError),
    /// Internal dimension error of the covariance machinery.
    #[error(transparent)]
    Kalman(#[from] KalmanError),
}

/// Counts of measurement components at one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MeasurementCounts {
    /// Satellites in the epoch's input.
    pub sats_input: usize,
    /// Satellites passing mask and validity checks (pivot included).
    pub sats_usable: usize,
    /// Pseudorange DD rows formed.
    pub pr_available: usize,
    /// Pseudorange DD rows used.
    pub pr_used: usize,
    /// Pseudorange DD rows rejected by the residual test.
    pub pr_rejected: usize,
    /// Doppler DD rows formed.
    pub rr_available: usize,
    /// Doppler DD rows used.
    pub rr_used: usize,
    /// Doppler DD rows rejected.
    pub rr_rejected: usize,
}

impl MeasurementCounts {
    /// All rows formed.
    pub fn available(&self) -> usize {
        self.pr_available + self.rr_available
    }
    /// All rows used.
    pub fn used(&self) -> usize {
        self.pr_used + self.rr_used
    }
    /// All rows rejected.
    pub fn rejected(&self) -> usize {
        self.pr_rejected + self.rr_rejected
    }
}

/// A rover filter's output at one GNSS epoch (posterior).
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Epoch.
    pub t: GpsTime,
    /// Antenna position, ECEF, m.
    pub pos_m: Ecef,
    /// Antenna velocity w.r.t. the Earth, ECEF axes, m/s.
    pub vel_m_s: Ecef,
    /// Covariance of [position; velocity] in ECEF (m², m²/s, m²/s²).
    pub cov_pos_vel: Matrix6<f64>,
    /// How it was obtained.
    pub status: SolutionStatus,
    /// Set when the filter re-initialized at this epoch, with the reason.
    pub reinit: Option<Divergence>,
    /// Pseudorange pivot satellite, if double differences were formed.
    pub pivot: Option<SatId>,
    /// Measurement counts.
    pub counts: MeasurementCounts,
    /// Innovations (residuals before the update) of the rows used.
    pub innovations: DVector<f64>,
    /// Their covariance S = H P⁻ Hᵀ + R.
    pub innovation_cov: DMatrix<f64>,
    /// Labels of those rows.
    pub innovation_labels: Vec<RowLabel>,
    /// NIS = dzᵀ S⁻¹ dz of the rows used (None without an update).
    pub nis: Option<f64>,
}

impl Solution {
    /// Geodetic coordinates of the position.
    pub fn geodetic(&self) -> Geodetic {
        self.pos_m.to_geodetic()
    }

    /// Velocity in the NED frame at the solution's position.
    pub fn vel_ned(&self) -> Ned {
        self.geodetic().ned_from_ecef_vector(&self.vel_m_s)
    }

    /// Horizontal and vertical (down) error of this solution w.r.t. a true position, in the
    /// NED frame at the truth (seed eq. 39): (‖e_NE‖, |e_D|), m.
    pub fn horizontal_vertical_error_m(&self, truth_m: &Ecef) -> (f64, f64) {
        let g = truth_m.to_geodetic();
        let e = g.ned_from_ecef_vector(&Ecef(truth_m.0 - self.pos_m.0));
        ((e.x * e.x + e.y * e.y).sqrt(), e.z.abs())
    }
}

/// The interface every rover estimator implements.
pub trait RoverFilter {
    /// Short name for reports ("PVA", "INS").
    fn name(&self) -> &'static str;

    /// Process one GNSS epoch (later than the previous one): predict to `epoch.t`, update
    /// with its double differences, return the posterior solution.
    fn process_gnss(&mut self, epoch: &GnssEpoch) -> Result<Solution, FilterError>;

    /// Process one IMU sample: specific force and angular rate (body axes, w.r.t. inertial
    /// space) valid over the interval ending at `t`. The extension point for the GNSS/INS
    /// EKF; filters without an IMU ignore it (the default).
    fn process_imu(
        &mut self,
        t: GpsTime,
        specific_force_b_m_s2: &Body,
        angular_rate_b_rad_s: &Body,
    ) -> Result<(), FilterError> {
        let _ = (t, specific_force_b_m_s2, angular_rate_b_rad_s);
        Ok(())
    }

    /// Whether the filter has been initialized.
    fn is_initialized(&self) -> bool;

    /// Forget everything; the next epoch re-initializes.
    fn reset(&mut self);
}
