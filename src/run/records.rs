//! What a run keeps: each filter's solutions ([`Fix`]) and their comparison with the truth
//! ([`EpochRecord`], seed eq. 39), per filter ([`RunRecords`]).

use estimator::analysis::consistency::nees_fixed;
use estimator::navigation::filter::MeasurementCounts;
use estimator::types::frames::{Ecef, Geodetic};
use estimator::types::time::GpsTime;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// One filter's result at one epoch, compared with truth (seed eq. 39: NED at the truth).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Seconds since the first epoch.
    pub t_s: f64,
    /// Position error truth − estimate, north/east/down, m.
    pub err_ned_m: [f64; 3],
    /// Filter's 1σ position uncertainty, north/east/down, m.
    pub sigma_ned_m: [f64; 3],
    /// True east/north position relative to the first truth point, m (for maps).
    pub truth_en_m: [f64; 2],
    /// Estimated east/north position relative to the first truth point, m.
    pub est_en_m: [f64; 2],
    /// Measurement rows formed.
    pub available: usize,
    /// Rows used.
    pub used: usize,
    /// Rows rejected by the NP test.
    pub rejected: usize,
    /// Position NEES (3 dof), if the covariance was usable.
    pub nees_pos: Option<f64>,
    /// Position+velocity NEES (6 dof).
    pub nees_pos_vel: Option<f64>,
    /// NIS of the rows used and their count.
    pub nis: Option<(f64, usize)>,
    /// Whether the filter re-initialized at this epoch.
    pub reinit: bool,
}

impl EpochRecord {
    /// Horizontal error ‖[e_N, e_E]‖, m.
    pub fn horizontal_m(&self) -> f64 {
        self.err_ned_m[0].hypot(self.err_ned_m[1])
    }
    /// Vertical error |e_D|, m.
    pub fn vertical_m(&self) -> f64 {
        self.err_ned_m[2].abs()
    }
}

/// Per-filter records of one run, plus what the rover's corrector dropped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecords {
    /// Filter names, in the order given.
    pub filters: Vec<String>,
    /// `records[f]` holds filter f's epochs (epochs where it produced no solution are absent).
    pub records: Vec<Vec<EpochRecord>>,
    /// Corrections dropped by the rover (stale, unknown IODE, none), total.
    pub corrections_dropped: u64,
    /// Corrections applied, total.
    pub corrections_used: u64,
    /// Epochs at which each filter had no solution (could not initialize or recover).
    pub skipped_epochs: Vec<usize>,
    /// The scenario's fault spans, s from the start (`sim::faults::fault_spans_s`; empty for
    /// recorded data); `epochs.csv` marks the epochs inside one.
    #[serde(default)]
    pub fault_spans_s: Vec<(f64, f64)>,
}

impl RunRecords {
    /// Whether `t_s` lies in a fault span (closed interval: a clock step's span is its epoch).
    pub fn in_fault(&self, t_s: f64) -> bool {
        self.fault_spans_s.iter().any(|&(a, b)| t_s >= a - 1e-9 && t_s <= b + 1e-9)
    }
}

/// A solution compared with the truth (seed eq. 39: NED at the truth); east/north relative
/// to `origin` for maps; `t_s` the record's time axis.
pub fn score(sol: &Fix, truth_state: &AntennaTruth, origin: &Geodetic, t_s: f64) -> EpochRecord {
    Scorer::new(origin).at(truth_state).score(sol, t_s)
}

/// [`score`] against one `origin`: its ECEF position and NED rotation made once, not at
/// every solution scored (the same values, so the same records).
#[derive(Debug, Clone, Copy)]
pub struct Scorer {
    origin_m: Vector3<f64>,
    c_ned_from_ecef_origin: Matrix3<f64>,
}

/// [`score`] at one epoch: the truth's side (its geodetic position, NED rotation and map
/// position), the same for every filter scored at that epoch, made once.
#[derive(Debug, Clone, Copy)]
pub struct ScoredTruth<'a> {
    scorer: &'a Scorer,
    truth: AntennaTruth,
    c_ned_from_ecef: Matrix3<f64>,
    truth_ned_m: Vector3<f64>,
}

impl Scorer {
    /// East/north of the records relative to `origin`.
    pub fn new(origin: &Geodetic) -> Self {
        Self { origin_m: origin.to_ecef().0, c_ned_from_ecef_origin: origin.rot_ned_from_ecef() }
    }

    /// The truth's side of the scores at an epoch whose antenna truth is `truth`.
    pub fn at(&self, truth: &AntennaTruth) -> ScoredTruth<'_> {
        ScoredTruth {
            scorer: self,
            truth: *truth,
            c_ned_from_ecef: truth.pos_m.to_geodetic().rot_ned_from_ecef(),
            truth_ned_m: self.c_ned_from_ecef_origin * (truth.pos_m.0 - self.origin_m),
        }
    }
}

impl ScoredTruth<'_> {
    /// [`score`] of `sol` at this epoch.
    pub fn score(&self, sol: &Fix, t_s: f64) -> EpochRecord {
        let c = &self.c_ned_from_ecef;
        let err_ecef = self.truth.pos_m.0 - sol.pos_m.0;
        let e = c * err_ecef;
        let p_ned = c * sol.cov_pos_vel.fixed_view::<3, 3>(0, 0) * c.transpose();
        let p_pos = sol.cov_pos_vel.fixed_view::<3, 3>(0, 0).into_owned();
        let tr = &self.truth_ned_m;
        let es = self.scorer.c_ned_from_ecef_origin * (sol.pos_m.0 - self.scorer.origin_m);
        let nees_pos = nees_fixed(&err_ecef, &p_pos).ok();
        let nees_pos_vel = self.truth.vel_m_s.and_then(|v| {
            let vel_err = v.0 - sol.vel_m_s.0;
            let pv_err = Vector6::new(err_ecef.x, err_ecef.y, err_ecef.z, vel_err.x, vel_err.y, vel_err.z);
            nees_fixed(&pv_err, &sol.cov_pos_vel).ok()
        });
        EpochRecord {
            t_s,
            err_ned_m: [e.x, e.y, e.z],
            sigma_ned_m: [
                p_ned[(0, 0)].max(0.0).sqrt(),
                p_ned[(1, 1)].max(0.0).sqrt(),
                p_ned[(2, 2)].max(0.0).sqrt(),
            ],
            truth_en_m: [tr.y, tr.x],
            est_en_m: [es.y, es.x],
            available: sol.counts.available(),
            used: sol.counts.used(),
            rejected: sol.counts.rejected(),
            nees_pos,
            nees_pos_vel,
            nis: sol.nis,
            reinit: sol.reinit,
        }
    }
}

/// The rover antenna's true state at an epoch (ECEF, m and m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntennaTruth {
    /// Antenna position, ECEF, m.
    pub pos_m: Ecef,
    /// Antenna velocity w.r.t. the Earth, ECEF axes, m/s, where known.
    pub vel_m_s: Option<Ecef>,
}

/// One filter's solution at one epoch, kept for the solution files (`.pos`, NMEA).
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    /// Epoch (receiver time tag corrected by the rover's clock estimate: GPS time).
    pub t: GpsTime,
    /// Antenna position, ECEF, m.
    pub pos_m: Ecef,
    /// Antenna velocity, ECEF axes, m/s.
    pub vel_m_s: Ecef,
    /// Covariance of [position; velocity], ECEF.
    pub cov_pos_vel: Matrix6<f64>,
    /// Measurement counts of the update.
    pub counts: MeasurementCounts,
    /// Satellites of the epoch that passed the mask and validity checks (pivot included).
    pub sats_used: usize,
    /// Age of the oldest correction applied at this epoch, s (None without corrections).
    pub correction_age_s: Option<f64>,
    /// Horizontal dilution of precision of the epoch's satellites at the solution (kept
    /// fixes only).
    pub hdop: Option<f64>,
    /// NIS of the rows used and their count.
    pub nis: Option<(f64, usize)>,
    /// Whether the filter re-initialized at this epoch.
    pub reinit: bool,
}
