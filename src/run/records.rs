//! What a run keeps: each filter's solutions ([`Fix`]) and their comparison with the truth
//! ([`EpochRecord`], seed eq. 39), per filter ([`RunRecords`]).

use estimator::navigation::filter::MeasurementCounts;
use estimator::types::frames::{Ecef, Geodetic};
use estimator::types::time::GpsTime;
use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};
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
        let nees_pos = nees_fixed(&err_ecef, &p_pos);
        let nees_pos_vel = self.truth.vel_m_s.and_then(|v| {
            let vel_err = v.0 - sol.vel_m_s.0;
            let pv_err = Vector6::new(err_ecef.x, err_ecef.y, err_ecef.z, vel_err.x, vel_err.y, vel_err.z);
            nees_fixed(&pv_err, &sol.cov_pos_vel)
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

/// [`estimator::analysis::consistency::nees`] on fixed sizes: the same nalgebra Cholesky
/// factor and triangular solve on the same numbers, so the same bits (test
/// `fixed_size_nees_is_the_dynamic_one_bit_for_bit`), without the dynamic version's five
/// heap allocations per call (scoring was ≈ 28 M instructions of a default `dgnss run`, and
/// it runs at every epoch of every sweep job). `None` where the covariance is not positive
/// definite, as the dynamic version's error.
fn nees_fixed<const N: usize>(err: &SVector<f64, N>, p: &SMatrix<f64, N, N>) -> Option<f64> {
    let chol = p.cholesky()?;
    let y = chol.l().solve_lower_triangular(err)?;
    Some(y.norm_squared())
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Random symmetric matrices, positive definite or not, and random errors: the fixed-size
    /// NEES is the dynamic one of `estimator::analysis::consistency`, bit for bit, and `None`
    /// exactly where that one fails.
    #[test]
    fn fixed_size_nees_is_the_dynamic_one_bit_for_bit() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let dynamic = |e: &[f64], p: &[f64]| {
            let n = e.len();
            let (e, p) =
                (nalgebra::DVector::from_column_slice(e), nalgebra::DMatrix::from_column_slice(n, n, p));
            estimator::analysis::consistency::nees(&e, &p).ok().map(f64::to_bits)
        };
        let mut failures = 0;
        for k in 0..20_000i32 {
            let a = Matrix6::from_fn(|_, _| next());
            // Mostly positive definite (A Aᵀ + δI, scaled over decades), some indefinite.
            let scale = 10f64.powi(k % 9 - 4);
            let p6 = if k % 5 == 4 {
                (a + a.transpose()) * scale
            } else {
                (a * a.transpose()) * scale + Matrix6::identity() * 1e-9
            };
            let e6 = Vector6::from_fn(|_, _| next() * 10f64.powi(k % 7 - 3));
            let got6 = nees_fixed(&e6, &p6).map(f64::to_bits);
            assert_eq!(got6, dynamic(e6.as_slice(), p6.as_slice()), "6 dof, case {k}");
            let p3 = p6.fixed_view::<3, 3>(0, 0).into_owned();
            let e3 = e6.fixed_rows::<3>(0).into_owned();
            let got3 = nees_fixed(&e3, &p3).map(f64::to_bits);
            assert_eq!(got3, dynamic(e3.as_slice(), p3.as_slice()), "3 dof, case {k}");
            failures += usize::from(got6.is_none()) + usize::from(got3.is_none());
        }
        assert!(failures > 1000, "the indefinite cases must be refused: {failures}");
    }
}
