//! Files of a simulated run (`dgnss simulate`): the observations both receivers made, the
//! truth ledger behind every one of them, the rover's true trajectory, the receiver clocks and
//! the broadcast navigation data — CSV a user can read (and JSON for the navigation sets),
//! each written atomically (temporary file + rename, [`crate::output::write_atomic`]).
//!
//! Files and columns (units in the names; `t_s` = seconds since the scenario start, the
//! receivers' common nominal time tag; `receiver` = `base`/`rover`; `prn` = `G07`):
//! - `observations.csv`: `t_s, receiver, prn, el_deg, az_deg, pseudorange_m, doppler_hz,
//!   carrier_cycles, cn0_dbhz, lli` (Doppler positive approaching, carrier growing with range:
//!   RINEX conventions; `lli` the carrier's loss-of-lock indicator as in the RINEX files
//!   below, 0–3: bit 0 (1) a new track, a slip or a half-cycle removal, bit 1 (2) the half
//!   cycle unresolved);
//! - `errors.csv`: `t_s, receiver, prn, iode, range_m, orbit_m, sat_clock_m, iono_m, tropo_m,
//!   multipath_m, noise_m, rx_clock_m, iono_klobuchar_m, sisre_m, carrier_multipath_m,
//!   carrier_noise_m, doppler_noise_hz, ambiguity_cycles, half_cycle, slip_half_cycles` —
//!   the carrier's offset N + ½·half_cycle and its change since the previous epoch of the
//!   track (a cycle slip or a half-cycle removal, `sim::errors::slips`), and contributions to the pseudorange
//!   as documented in `sim::world` (pseudorange = broadcast-modelled range − c·d̂t^s + the
//!   error columns);
//! - `truth.csv`: rover at the GNSS rate at its signal-reception instant: `t_s, lat_deg,
//!   lon_deg, h_m, x_m, y_m, z_m, vn_m_s, ve_m_s, vd_m_s, roll_deg, pitch_deg, yaw_deg` of the
//!   trajectory's reference point (the IMU; ZYX Euler angles of body → local NED), then the
//!   GNSS antenna (IMU point + lever arm), the point a receiver's fix — and a RINEX file's
//!   `.pos` from other software — estimates: `ant_x_m, ant_y_m, ant_z_m` (ECEF),
//!   `ant_lat_deg, ant_lon_deg, ant_h_m`, `ant_vn_m_s, ant_ve_m_s, ant_vd_m_s`;
//! - `clocks.csv`: `t_s, base_bias_s, base_drift_s_s, rover_bias_s, rover_drift_s_s`;
//! - `nav.json`: the broadcast Klobuchar coefficients and every broadcast set with the epoch
//!   it became available (`available_t_s`);
//! - `base.obs`, `rover.obs`, `brdc.nav`: the same observations and broadcast sets as RINEX
//!   2.11 files (C1 L1 D1 S1; [`estimator::formats::rinex::write`]) for other GNSS software;
//! - `base.rnx`, `rover.rnx`, `brdc.rnx`: the same as RINEX 3.04 files (GPS C1C L1C D1C S1C;
//!   marker types `GEODETIC` and `GROUND_CRAFT`). In all observation files LLI bit 0 marks the
//!   first epoch of each track (a new carrier ambiguity) and every slip, bit 1 an unresolved
//!   half-cycle ambiguity. The base header's
//!   `APPROX POSITION XYZ` is the surveyed base position (what a base operator writes); the
//!   rover's is the rover's own standalone single-point fix from its first epochs
//!   ([`estimator::navigation::corrections::RoverReceiver::standalone_epoch`]: broadcast orbits, clocks,
//!   Klobuchar and troposphere models; metres off), never the true position;
//! - `imu.csv` / `imu_truth.csv` ([`write_imu`]): the rover IMU's output and its error-free
//!   increments at the IMU rate, columns `sim::imu::IMU_CSV_HEADER` (interval-end time,
//!   interval-average specific force and angular rate, body axes).

use crate::output::{ensure_dir, write_atomic, OutputError};
use estimator::formats::rinex::write::carrier_lli;
use estimator::models::atmosphere::KlobucharParams;
use estimator::models::ephemeris::{BroadcastEphemeris, EphemerisStore};
use estimator::navigation::corrections::RoverReceiver;
use estimator::navigation::double_difference::NoiseModel;
use estimator::types::frames::Ecef;
use estimator::types::observation::{ObservationEpoch, ReceiverRole};
use estimator::types::sat::SatId;
use estimator::types::time::GpsTime;
use sim::receiver::role_name;
use sim::trajectory::TruthState;
use sim::world::{World, WorldEpoch};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Column header of `observations.csv`.
pub const OBSERVATIONS_HEADER: &str =
    "t_s,receiver,prn,el_deg,az_deg,pseudorange_m,doppler_hz,carrier_cycles,cn0_dbhz,lli";
/// Column header of `errors.csv`.
pub const ERRORS_HEADER: &str = "t_s,receiver,prn,iode,range_m,orbit_m,sat_clock_m,iono_m,tropo_m,\
multipath_m,noise_m,rx_clock_m,iono_klobuchar_m,sisre_m,carrier_multipath_m,carrier_noise_m,\
doppler_noise_hz,ambiguity_cycles,half_cycle,slip_half_cycles";
/// Column header of `truth.csv`.
pub const TRUTH_HEADER: &str =
    "t_s,lat_deg,lon_deg,h_m,x_m,y_m,z_m,vn_m_s,ve_m_s,vd_m_s,roll_deg,pitch_deg,yaw_deg,\
ant_x_m,ant_y_m,ant_z_m,ant_lat_deg,ant_lon_deg,ant_h_m,ant_vn_m_s,ant_ve_m_s,ant_vd_m_s";
/// Rover epochs the header's standalone fix may use (the first that give a fix).
const APPROX_FIX_EPOCHS: usize = 10;
/// Column header of `clocks.csv`.
pub const CLOCKS_HEADER: &str = "t_s,base_bias_s,base_drift_s_s,rover_bias_s,rover_drift_s_s";

/// Summary of a written run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Epochs simulated.
    pub epochs: usize,
    /// Mean / min / max satellites tracked by the base.
    pub base_tracked: (f64, usize, usize),
    /// Mean / min / max satellites tracked by the rover.
    pub rover_tracked: (f64, usize, usize),
    /// Distinct satellites tracked by the rover over the run.
    pub rover_satellites: usize,
    /// RMS signal-in-space range error (orbit + clock) over the base's observations, m.
    pub sisre_rms_m: f64,
    /// RMS of the ionospheric delay not predicted by Klobuchar / RMS of the delay (base).
    pub iono_unmodelled_fraction: f64,
    /// RMS rover code multipath, m.
    pub rover_multipath_rms_m: f64,
    /// Rover clock bias at the end, s.
    pub rover_final_bias_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Roll, pitch, yaw (rad) of the body frame w.r.t. local NED (ZYX convention).
pub fn euler_ned_rad(s: &TruthState) -> (f64, f64, f64) {
    let g = s.pos_m.to_geodetic();
    let c_nb = g.rot_ned_from_ecef() * s.att_ecef_from_body.to_rotation_matrix().matrix();
    let roll = c_nb[(2, 1)].atan2(c_nb[(2, 2)]);
    let pitch = (-c_nb[(2, 0)]).clamp(-1.0, 1.0).asin();
    let yaw = c_nb[(1, 0)].atan2(c_nb[(0, 0)]);
    (roll, pitch, yaw)
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.decimals$}"))
}

#[derive(serde::Serialize)]
struct NavSet<'a> {
    available_t_s: f64,
    #[serde(flatten)]
    eph: &'a BroadcastEphemeris,
}

#[derive(serde::Serialize)]
struct NavFileOut<'a> {
    klobuchar: KlobucharParams,
    ephemerides: Vec<NavSet<'a>>,
}

struct Writers {
    start: GpsTime,
    obs: String,
    err: String,
    truth: String,
    clocks: String,
}

impl Writers {
    fn add(&mut self, e: &WorldEpoch) {
        let t_s = e.t.seconds_since(self.start);
        let ledger: BTreeMap<(ReceiverRole, SatId), &sim::world::LedgerEntry> =
            e.ledger.iter().map(|l| ((l.receiver, l.sat), l)).collect();
        for oe in [&e.base, &e.rover] {
            let r = role_name(oe.receiver);
            for o in &oe.obs {
                let (el, az) =
                    ledger.get(&(oe.receiver, o.sat)).map_or((f64::NAN, f64::NAN), |l| (l.el_rad, l.az_rad));
                let _ = writeln!(
                    self.obs,
                    "{t_s:.3},{r},{},{:.4},{:.4},{:.4},{},{},{},{}",
                    o.sat,
                    el.to_degrees(),
                    az.to_degrees(),
                    o.pseudorange_m,
                    opt(o.doppler_hz, 4),
                    opt(o.carrier_cycles, 4),
                    opt(o.cn0_dbhz, 2),
                    carrier_lli(o)
                );
            }
        }
        for l in &e.ledger {
            let _ = writeln!(
                self.err,
                "{t_s:.3},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.4},{},{},{}",
                role_name(l.receiver),
                l.sat,
                l.iode,
                l.range_m,
                l.orbit_m,
                l.sat_clock_m,
                l.iono_m,
                l.tropo_m,
                l.multipath_m,
                l.noise_m,
                l.rx_clock_m,
                l.iono_klobuchar_m,
                l.sisre_m,
                l.carrier_multipath_m,
                l.carrier_noise_m,
                l.doppler_noise_hz,
                l.ambiguity_cycles,
                u8::from(l.half_cycle),
                l.slip_half_cycles
            );
        }
        let s = &e.rover_truth;
        let g = s.pos_m.to_geodetic();
        let v = g.ned_from_ecef_vector(&s.vel_m_s);
        let (roll, pitch, yaw) = euler_ned_rad(s);
        let (ap, ag) = (e.rover_antenna_pos_m, e.rover_antenna_pos_m.to_geodetic());
        let av = ag.ned_from_ecef_vector(&e.rover_antenna_vel_m_s);
        let _ = writeln!(
            self.truth,
            "{t_s:.3},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},\
             {:.4},{:.4},{:.4},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4}",
            g.lat_rad.to_degrees(),
            g.lon_rad.to_degrees(),
            g.h_m,
            s.pos_m.x,
            s.pos_m.y,
            s.pos_m.z,
            v.x,
            v.y,
            v.z,
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees(),
            ap.x,
            ap.y,
            ap.z,
            ag.lat_rad.to_degrees(),
            ag.lon_rad.to_degrees(),
            ag.h_m,
            av.x,
            av.y,
            av.z
        );
        let _ = writeln!(
            self.clocks,
            "{t_s:.3},{:.12e},{:.12e},{:.12e},{:.12e}",
            e.base_clock.bias_s, e.base_clock.drift_s_s, e.rover_clock.bias_s, e.rover_clock.drift_s_s
        );
    }
}

fn tracked_stats(counts: &[usize]) -> (f64, usize, usize) {
    let n = counts.len().max(1) as f64;
    (
        counts.iter().sum::<usize>() as f64 / n,
        counts.iter().copied().min().unwrap_or(0),
        counts.iter().copied().max().unwrap_or(0),
    )
}

/// Simulate the rover IMU along `traj` (errors of `spec`, random stream `"imu/rover"` of
/// `seed`) over `[start, start + duration_s]` and write `imu.csv` (measured) and
/// `imu_truth.csv` (error-free) into `dir`. Returns the number of samples and the files.
pub fn write_imu(
    traj: &dyn sim::trajectory::Trajectory,
    spec: &sim::imu::ImuSpec,
    rate_hz: f64,
    seed: u64,
    start: GpsTime,
    duration_s: f64,
    dir: &Path,
) -> Result<(usize, Vec<PathBuf>), WriteError> {
    use sim::imu::{imu_csv_row, ImuSimulator, IMU_CSV_HEADER};
    ensure_dir(dir)?;
    let imu = ImuSimulator::new(traj, spec, rate_hz, sim::rng::stream(seed, "imu/rover"))?;
    let end = start.add_seconds(duration_s);
    let mut meas = format!("{IMU_CSV_HEADER}\n");
    let mut truth = format!("{IMU_CSV_HEADER}\n");
    let mut n = 0;
    for pair in imu.take_while(|p| p.truth.t <= end) {
        meas.push_str(&imu_csv_row(&pair.measured, start));
        meas.push('\n');
        truth.push_str(&imu_csv_row(&pair.truth, start));
        truth.push('\n');
        n += 1;
    }
    let (pm, pt) = (dir.join("imu.csv"), dir.join("imu_truth.csv"));
    write_atomic(&pm, meas.as_bytes())?;
    write_atomic(&pt, truth.as_bytes())?;
    Ok((n, vec![pm, pt]))
}

/// Why the run's files could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// Writing a file failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A RINEX file could not be formatted.
    #[error("RINEX: {0}")]
    Rinex(#[from] estimator::formats::rinex::write::WriteError),
    /// The IMU model could not be built.
    #[error(transparent)]
    Imu(#[from] sim::imu::ImuError),
}

/// The rover's own standalone single-point fix ([`RoverReceiver::standalone_epoch`], the
/// receiver code every run uses) from its first epochs, for the RINEX header: the position
/// after up to [`APPROX_FIX_EPOCHS`] epochs, once two of them gave a fix (the first fix
/// starts from the Earth's centre; the second starts from the first). `None` if fewer did.
fn rover_approx_position(
    epochs: &[ObservationEpoch],
    sets: &[BroadcastEphemeris],
    klobuchar: &KlobucharParams,
) -> Option<Ecef> {
    let mut store = EphemerisStore::new();
    for e in sets {
        store.insert(e.clone());
    }
    let mut rx = RoverReceiver::new();
    let mut fixes = 0;
    for ep in epochs.iter().take(APPROX_FIX_EPOCHS) {
        let before = rx.approx();
        rx.standalone_epoch(ep, &store, klobuchar, &NoiseModel::default());
        if rx.approx() != before {
            fixes += 1;
        }
        if fixes >= 2 {
            return Some(rx.approx().0);
        }
    }
    None
}

/// Run `world` to the end and write its files into `dir` (created if needed).
pub fn write_run(world: World, dir: &Path) -> Result<RunSummary, WriteError> {
    ensure_dir(dir)?;
    let start = world.config().start;
    let klobuchar = world.klobuchar();
    let (seed, interval_s) = (world.config().seed, world.config().epoch_interval_s);
    let base_pos = world.config().base_site.to_ecef();
    let (mut base_epochs, mut rover_epochs) = (Vec::new(), Vec::new());
    let mut w = Writers {
        start,
        obs: format!("{OBSERVATIONS_HEADER}\n"),
        err: format!("{ERRORS_HEADER}\n"),
        truth: format!("{TRUTH_HEADER}\n"),
        clocks: format!("{CLOCKS_HEADER}\n"),
    };
    let mut nav: Vec<(f64, BroadcastEphemeris)> = Vec::new();
    let (mut base_n, mut rover_n) = (Vec::new(), Vec::new());
    let mut rover_sats = std::collections::BTreeSet::new();
    let (mut sisre2, mut n_base) = (0.0, 0usize);
    let (mut iono_res2, mut iono2) = (0.0, 0.0);
    let (mut mp2, mut n_rover) = (0.0, 0usize);
    let mut last_bias = 0.0;
    for e in world {
        w.add(&e);
        base_epochs.push(e.base.clone());
        rover_epochs.push(e.rover.clone());
        nav.extend(e.nav.iter().map(|n| (e.t.seconds_since(start), n.clone())));
        base_n.push(e.base.obs.len());
        rover_n.push(e.rover.obs.len());
        rover_sats.extend(e.rover.obs.iter().map(|o| o.sat));
        for l in &e.ledger {
            match l.receiver {
                ReceiverRole::Base => {
                    sisre2 += l.sisre_m * l.sisre_m;
                    iono_res2 += (l.iono_m - l.iono_klobuchar_m).powi(2);
                    iono2 += l.iono_m * l.iono_m;
                    n_base += 1;
                }
                ReceiverRole::Rover => {
                    mp2 += l.multipath_m * l.multipath_m;
                    n_rover += 1;
                }
            }
        }
        last_bias = e.rover_clock.bias_s;
    }
    let nav_out = NavFileOut {
        klobuchar,
        ephemerides: nav.iter().map(|(t, eph)| NavSet { available_t_s: *t, eph }).collect(),
    };
    let nav_json =
        serde_json::to_string_pretty(&nav_out).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    use estimator::formats::rinex::write::{write_nav, write_nav_v3, write_obs, write_obs_v3, ObsHeader};
    let comments = vec![
        format!("simulated by dgnss {}, seed {seed}", env!("CARGO_PKG_VERSION")),
        "truth of every observation: errors.csv, truth.csv".to_string(),
    ];
    let header = |name: &str, marker_type: &str, pos| ObsHeader {
        marker_name: name.to_string(),
        marker_type: marker_type.to_string(),
        approx_position_m: pos,
        interval_s,
        program: "dgnss".to_string(),
        comments: comments.clone(),
    };
    let sets: Vec<BroadcastEphemeris> = nav.iter().map(|(_, e)| e.clone()).collect();
    // Unknown (zeros, RINEX's "not given") if no epoch gave a fix.
    let rover_pos = rover_approx_position(&rover_epochs, &sets, &klobuchar).unwrap_or_else(Ecef::zeros);
    let (base_header, rover_header) =
        (header("BASE", "GEODETIC", base_pos), header("ROVER", "GROUND_CRAFT", rover_pos));
    let base_obs = write_obs(&base_header, &base_epochs)?;
    let rover_obs = write_obs(&rover_header, &rover_epochs)?;
    let brdc = write_nav(Some(&klobuchar), &sets, "dgnss", &comments)?;
    let base_rnx = write_obs_v3(&base_header, &base_epochs)?;
    let rover_rnx = write_obs_v3(&rover_header, &rover_epochs)?;
    let brdc_rnx = write_nav_v3(Some(&klobuchar), &sets, "dgnss", &comments)?;
    let mut files = Vec::new();
    for (name, body) in [
        ("base.obs", base_obs.as_bytes()),
        ("rover.obs", rover_obs.as_bytes()),
        ("brdc.nav", brdc.as_bytes()),
        ("base.rnx", base_rnx.as_bytes()),
        ("rover.rnx", rover_rnx.as_bytes()),
        ("brdc.rnx", brdc_rnx.as_bytes()),
        ("observations.csv", w.obs.as_bytes()),
        ("errors.csv", w.err.as_bytes()),
        ("truth.csv", w.truth.as_bytes()),
        ("clocks.csv", w.clocks.as_bytes()),
        ("nav.json", nav_json.as_bytes()),
    ] {
        let p = dir.join(name);
        write_atomic(&p, body)?;
        files.push(p);
    }
    Ok(RunSummary {
        epochs: base_n.len(),
        base_tracked: tracked_stats(&base_n),
        rover_tracked: tracked_stats(&rover_n),
        rover_satellites: rover_sats.len(),
        sisre_rms_m: (sisre2 / n_base.max(1) as f64).sqrt(),
        iono_unmodelled_fraction: if iono2 > 0.0 { (iono_res2 / iono2).sqrt() } else { 0.0 },
        rover_multipath_rms_m: (mp2 / n_rover.max(1) as f64).sqrt(),
        rover_final_bias_s: last_bias,
        files,
    })
}
