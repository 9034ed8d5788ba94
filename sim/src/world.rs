//! The GNSS world: base and rover observables with known truth, epoch by epoch.
//!
//! [`World`] is an iterator of [`WorldEpoch`]s at the GNSS rate. Each epoch carries the base's
//! and the rover's [`ObservationEpoch`] (the estimator's own types), the broadcast navigation
//! sets that became available since the previous epoch, a [`LedgerEntry`] per receiver and
//! tracked satellite giving every error term separately, and the rover's true state.
//!
//! # Geometry
//! The receiver's clock reads t_rx at each epoch (the time tag); the signal arrives at GPS time
//! t = t_rx − b. The transmit time is found by light-time iteration on the TRUE orbit
//! (broadcast set in use + `errors::orbit` error), τ = |p_r(t) − R₃(ω_e τ) p^s(t − τ)|/c, the
//! satellite position rotated into the reception-time ECEF frame (Sagnac) — the same
//! semantics as `estimator::models::ephemeris::transmit_state`, which the acceptance tests compare
//! against with every error switched off. The range rate is the exact time derivative of that
//! range, including the Earth-rotation and light-time-rate terms:
//! Ṙ = u·(v_r − R₃v^s) / (1 − (u·R₃v^s − ω_e u·R₃′p^s)/c), u the satellite-to-receiver unit
//! vector. Azimuth/elevation from the receiver's geodetic position; a satellite is tracked when
//! above the elevation mask, above the rover's street-canyon obstruction and with C/N0 above
//! the tracking threshold — so satellites rise, set and drop out in canyons.
//!
//! # Truth ledger (contributions to the pseudorange, m)
//! ρ = R̂ + `orbit_m` + c b − c d̂t^s + `sat_clock_m` + `iono_m` + `tropo_m` + `multipath_m` +
//! `noise_m`, with R̂ and d̂t^s what the estimator computes from the broadcast set, `orbit_m`
//! = R(p_r, p^s) − R(p_r, p̂^s) (seed eq. (6) E^s), `sat_clock_m` = −c δt^s and
//! `rx_clock_m` = c b.
//!
//! # Randomness
//! Every source has its own stream (`crate::rng::stream`): `clock/base`, `multipath/rover/G07`,
//! `noise/rover/G07`, `ambiguity/base/G12`, `orbit/G07/toe<ns>`, `iono`, `tropo`. Noise and
//! multipath advance every epoch for every satellite of the store, tracked or not, so
//! visibility, obstruction or an added satellite changes nobody else's noise.
//!
//! The rover's antenna is at `rover_antenna_lever_arm_b_m` (body axes) from the trajectory's
//! reference point (the IMU); its velocity includes ω × lever arm.
//!
//! # Carrier tracking
//! A re-acquired satellite has a new ambiguity and its first observation sets `loss_of_lock`.
//! Within a track the PLL slips (`errors::slips`: Viterbi's slip rate at Kaplan & Hegarty's
//! equivalent phase error, from the thermal jitter at the mean C/N0 and, on the rover, the
//! dynamic stress of the antenna's line-of-sight acceleration or jerk, by finite differences
//! of the trajectory over the loop's time constant 1/ω0, the time scale it responds on), and
//! a track acquired after the first epoch, or one that slipped, is half-cycle ambiguous until
//! the next telemetry preamble. Every change of the carrier's offset is flagged
//! (`loss_of_lock`) and recorded in the ledger (`slip_half_cycles`; the offset itself is
//! `ambiguity_cycles` + ½ `half_cycle`). Switched by `cycle_slips` of [`ErrorSwitches`]; the
//! tracks present at the first epoch were acquired before it (their half cycle resolved).
//!
//! Limitations: GPS L1 C/A only; the truth orbit carries the IODE-switchover jump (see
//! `errors::orbit`).

use crate::constellation::{load_ephemerides, ConstellationError};
use crate::errors::iono::{IonoSite, IonoTruth, IonoTruthConfig};
use crate::errors::orbit::{upload_time, OrbitClockOffset, OrbitClockTruth, OrbitErrorConfig};
use crate::errors::slips::{equivalent_sigma_rad, slip_probability, SlipConfig};
use crate::errors::tropo::{TropoTruth, TropoTruthConfig, TropoZenith};
use crate::errors::{positive, ParamError};
use crate::receiver::{ObstructionConfig, Receiver, ReceiverConfig};
use crate::rng::stream;
use crate::scenario::Scenario;
use crate::trajectory::{Trajectory, TruthState};
use estimator::models::atmosphere::KlobucharParams;
use estimator::models::ephemeris::{earth_rotation, BroadcastEphemeris, EphemerisStore, SatState};
use estimator::types::frames::{
    azimuth_elevation_in, wgs84, Body, Ecef, Geodetic, GPS_L1_WAVELENGTH_M, SPEED_OF_LIGHT_M_S,
};
use estimator::types::observation::{Observation, ObservationEpoch, ReceiverRole};
use estimator::types::sat::SatId;
use estimator::types::time::GpsTime;
use nalgebra::{Matrix3, Vector3};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::f64::consts::TAU;

pub use crate::errors::ErrorSwitches;

/// Everything the world needs besides the broadcast sets and the rover trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Scenario seed.
    pub seed: u64,
    /// First epoch (receiver time tags start here).
    pub start: GpsTime,
    /// Scenario length, s.
    pub duration_s: f64,
    /// GNSS epoch interval, s.
    pub epoch_interval_s: f64,
    /// Surveyed base antenna position.
    pub base_site: Geodetic,
    /// Broadcast Klobuchar coefficients (the navigation message's; the truth perturbs them).
    pub klobuchar: KlobucharParams,
    /// Base receiver.
    pub base: ReceiverConfig,
    /// Rover receiver.
    pub rover: ReceiverConfig,
    /// Broadcast orbit/clock error.
    pub orbit: OrbitErrorConfig,
    /// Ionosphere truth.
    pub iono: IonoTruthConfig,
    /// Troposphere truth.
    pub tropo: TropoTruthConfig,
    /// Rover sky obstruction.
    pub obstruction: ObstructionConfig,
    /// Carrier-tracking losses of both receivers.
    pub slips: SlipConfig,
    /// Injected rover faults (clock step, sky blockage).
    pub faults: crate::faults::Faults,
    /// Rover GNSS antenna position relative to the trajectory's reference point (the IMU),
    /// body axes, m.
    pub rover_antenna_lever_arm_b_m: Body,
    /// Which error terms are on.
    pub switches: ErrorSwitches,
}

/// The default base site ([`crate::scenario::DEFAULT_BASE_LLH`]): 2.6 km from
/// [`default_rover_site`], as the seed's UCR base station was from the Columbia Ave. test route
/// (seed §VI-A).
pub fn default_base_site() -> Geodetic {
    let (lat, lon, h) = crate::scenario::DEFAULT_BASE_LLH;
    Geodetic::from_deg(lat, lon, h)
}

/// Default rover site ([`crate::scenario::DEFAULT_ROVER_LLH`]): Columbia Ave. near Iowa Ave.,
/// Riverside, CA (seed §VI-A).
pub fn default_rover_site() -> Geodetic {
    let (lat, lon, h) = crate::scenario::DEFAULT_ROVER_LLH;
    Geodetic::from_deg(lat, lon, h)
}

impl WorldConfig {
    /// Realistic defaults (every sub-model's documented default) for a scenario.
    pub fn with_defaults(seed: u64, start: GpsTime, duration_s: f64) -> Self {
        Self {
            seed,
            start,
            duration_s,
            epoch_interval_s: 1.0,
            base_site: default_base_site(),
            klobuchar: KlobucharParams::RTKLIB_DEFAULT,
            base: ReceiverConfig::base(),
            rover: ReceiverConfig::rover(),
            orbit: OrbitErrorConfig::default(),
            iono: IonoTruthConfig::default(),
            tropo: TropoTruthConfig::default(),
            obstruction: ObstructionConfig::default(),
            slips: SlipConfig::default(),
            faults: crate::faults::Faults::default(),
            rover_antenna_lever_arm_b_m: Body::zeros(),
            switches: ErrorSwitches::default(),
        }
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("duration_s", self.duration_s)?;
        positive("epoch_interval_s", self.epoch_interval_s)?;
        self.base.validate()?;
        self.rover.validate()?;
        self.orbit.validate()?;
        self.iono.validate()?;
        self.tropo.validate()?;
        self.obstruction.validate()?;
        self.slips.validate()?;
        for v in self.klobuchar.alpha.iter().chain(&self.klobuchar.beta) {
            crate::errors::finite("klobuchar", *v)?;
        }
        Ok(())
    }

    /// The world configuration of a validated scenario: its seed and time span, base site,
    /// receivers (`[clocks]`, `[multipath]`, `[noise]`, the constellation's elevation mask),
    /// `[ionosphere]` broadcast coefficients, `[errors]` and `[obstruction]`.
    pub fn from_scenario(sc: &Scenario) -> Self {
        let mask_deg = sc.constellation.elevation_mask_rad.to_degrees();
        Self {
            seed: sc.seed,
            start: sc.time.start,
            duration_s: sc.time.duration_s,
            epoch_interval_s: 1.0 / sc.time.gnss_rate_hz,
            base_site: sc.base.position,
            klobuchar: sc.ionosphere.klobuchar,
            base: ReceiverConfig {
                clock: sc.clocks.base,
                multipath: sc.multipath.base,
                tracking: sc.noise.base,
                elevation_mask_deg: mask_deg,
            },
            rover: ReceiverConfig {
                clock: sc.clocks.rover,
                multipath: sc.multipath.rover,
                tracking: sc.noise.rover,
                elevation_mask_deg: mask_deg,
            },
            orbit: sc.errors.orbit,
            iono: sc.errors.iono,
            tropo: sc.errors.tropo,
            obstruction: sc.obstruction,
            slips: sc.errors.slips,
            faults: sc.faults,
            rover_antenna_lever_arm_b_m: sc.imu.antenna_lever_arm_b_m,
            switches: sc.errors.enabled,
        }
    }
}

/// Why a world could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// The broadcast sets could not be generated or read.
    #[error(transparent)]
    Constellation(#[from] ConstellationError),
    /// A model parameter is invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The rover trajectory could not be built.
    #[error("rover trajectory: {message}")]
    Trajectory {
        /// Why.
        message: String,
    },
    /// The ephemeris store is empty.
    #[error("no broadcast ephemerides: the world has no satellites")]
    NoSatellites,
    /// The trajectory does not cover the scenario.
    #[error("rover trajectory covers {covered_s} s from its start, scenario needs {needed_s} s")]
    TrajectoryTooShort {
        /// Covered span after the scenario start, s.
        covered_s: f64,
        /// Needed span, s.
        needed_s: f64,
    },
}

/// Every error term of one observation (module docs: contributions to the pseudorange, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LedgerEntry {
    /// Receiver.
    pub receiver: ReceiverRole,
    /// Satellite.
    pub sat: SatId,
    /// IODE of the broadcast set the truth refers to.
    pub iode: u16,
    /// Elevation, rad.
    pub el_rad: f64,
    /// Azimuth, rad.
    pub az_rad: f64,
    /// True geometric range (light time, Sagnac, true orbit), m.
    pub range_m: f64,
    /// Ephemeris error projected on the line of sight, R(p_r, p^s) − R(p_r, p̂^s), m.
    pub orbit_m: f64,
    /// Satellite clock error contribution −c δt^s, m.
    pub sat_clock_m: f64,
    /// Signal-in-space range error of the set in use (orbit + clock), m.
    pub sisre_m: f64,
    /// True ionospheric delay, m.
    pub iono_m: f64,
    /// The broadcast Klobuchar prediction for this line of sight, m (not an error term).
    pub iono_klobuchar_m: f64,
    /// True tropospheric delay, m.
    pub tropo_m: f64,
    /// Code multipath, m.
    pub multipath_m: f64,
    /// Code thermal noise, m.
    pub noise_m: f64,
    /// Receiver clock c·b, m.
    pub rx_clock_m: f64,
    /// Carrier multipath, m.
    pub carrier_multipath_m: f64,
    /// Carrier thermal noise, m.
    pub carrier_noise_m: f64,
    /// Doppler thermal noise, Hz.
    pub doppler_noise_hz: f64,
    /// Carrier integer ambiguity, cycles.
    pub ambiguity_cycles: i64,
    /// The carrier carries an extra half cycle (Φ = … + N + ½).
    pub half_cycle: bool,
    /// Change of the carrier's offset N + ½·half since the previous observation of this
    /// track, half cycles: a cycle slip or the removal of a half cycle (0 on a new track).
    pub slip_half_cycles: i64,
}

/// True clock state of one receiver at the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockTruth {
    /// Bias (receiver time − GPS time), s.
    pub bias_s: f64,
    /// Drift, s/s.
    pub drift_s_s: f64,
}

/// Everything the world produced at one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldEpoch {
    /// Nominal epoch (both receivers' time tag).
    pub t: GpsTime,
    /// Base observations.
    pub base: ObservationEpoch,
    /// Rover observations.
    pub rover: ObservationEpoch,
    /// Broadcast sets first available at this epoch (all sets already uploaded at the first
    /// epoch).
    pub nav: Vec<BroadcastEphemeris>,
    /// Truth of every observation of both receivers.
    pub ledger: Vec<LedgerEntry>,
    /// Rover truth (trajectory reference point, the IMU) at its signal reception instant
    /// (t − b_rover).
    pub rover_truth: TruthState,
    /// Rover antenna position at the reception instant (reference point + lever arm), ECEF, m.
    pub rover_antenna_pos_m: Ecef,
    /// Rover antenna velocity at the reception instant, ECEF, m/s.
    pub rover_antenna_vel_m_s: Ecef,
    /// Base clock truth.
    pub base_clock: ClockTruth,
    /// Rover clock truth.
    pub rover_clock: ClockTruth,
}

/// Geometry of a signal on the TRUE orbit (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueGeometry {
    /// Transmission time (GPS time).
    pub transmit_time: GpsTime,
    /// True geometric range, m.
    pub range_m: f64,
    /// Exact range rate, m/s.
    pub range_rate_m_s: f64,
    /// True satellite position in the reception-time ECEF frame, m.
    pub sat_pos_m: Ecef,
    /// True satellite clock offset at transmission (incl. relativistic term, −T_GD), s.
    pub sat_clock_s: f64,
    /// True satellite clock drift, s/s.
    pub sat_clock_drift_s_s: f64,
    /// Range from the receiver to the broadcast position at the same transmit time, m.
    pub broadcast_range_m: f64,
    /// Broadcast satellite clock offset at transmission, s.
    pub broadcast_clock_s: f64,
    /// Broadcast error at transmission.
    pub offset: OrbitClockOffset,
    /// The broadcast state at transmission (ECEF of the transmit time, not rotated).
    pub broadcast_state: SatState,
}

/// The broadcast position `dt_s` after the broadcast state `s` (ECEF of each instant), by
/// the second-order Taylor step with the two-body acceleration in the rotating frame,
/// a = −μr/|r|³ − 2ω×v − ω×(ω×r) (Montenbruck & Gill, *Satellite Orbits*, §2.1 and eq.
/// 5.6). For the ≤ 0.6 s of the atmosphere rates the neglected terms, J₂ and the broadcast
/// harmonics in the acceleration (≲ 10⁻⁴ m/s²) and the jerk (≲ 10⁻⁴ m/s³), move the position by
/// ≲ 2·10⁻⁵ m (test `taylor_step_is_the_broadcast_position_within_a_tenth_of_a_millimetre`),
/// a direction change of 10⁻¹² rad, where two more broadcast evaluations per observation
/// were a tenth of the world's time.
fn broadcast_position_after(s: &SatState, dt_s: f64) -> Ecef {
    let w = Vector3::new(0.0, 0.0, wgs84::OMEGA_E_RAD_S);
    let (r, v) = (s.pos_m.0, s.vel_m_s.0);
    let a = -wgs84::GM_M3_S2 / r.norm().powi(3) * r - 2.0 * w.cross(&v) - w.cross(&w.cross(&r));
    Ecef(r + v * dt_s + a * (0.5 * dt_s * dt_s))
}

/// dR₃(θ)/dθ for the Earth-rotation matrix of [`earth_rotation`].
#[cfg(test)]
fn earth_rotation_derivative(dt_s: f64) -> Matrix3<f64> {
    let (s, c) = (wgs84::OMEGA_E_RAD_S * dt_s).sin_cos();
    Matrix3::new(-s, c, 0.0, -c, -s, 0.0, 0.0, 0.0, 0.0)
}

/// dR₃(θ)/dθ from R₃(θ) itself ([`earth_rotation`]: rows (c, s, 0), (−s, c, 0)), the same
/// sine and cosine without computing them again.
fn rotation_derivative(rot: &Matrix3<f64>) -> Matrix3<f64> {
    let (s, c) = (rot[(0, 1)], rot[(0, 0)]);
    Matrix3::new(-s, c, 0.0, -c, -s, 0.0, 0.0, 0.0, 0.0)
}

/// The light time the iteration of [`true_geometry`] starts from without a prediction, s.
pub const LIGHT_TIME_START_S: f64 = 0.075;

/// Light-time iteration on the true orbit (module docs), mirroring
/// `estimator::models::ephemeris::transmit_state`; `t_rx` is the GPS reception time.
pub fn true_geometry(
    orbit: &OrbitClockTruth,
    switches: &ErrorSwitches,
    eph: &BroadcastEphemeris,
    t_rx: GpsTime,
    rx_pos_m: &Ecef,
    rx_vel_m_s: &Ecef,
) -> TrueGeometry {
    true_geometry_from(orbit, switches, eph, t_rx, rx_pos_m, rx_vel_m_s, LIGHT_TIME_START_S)
}

/// [`true_geometry`] with the iteration started from `tau_start_s`. Each step shrinks the
/// error by |Ṙ|/c ≲ 3·10⁻⁶: from [`LIGHT_TIME_START_S`] (up to 8 ms off) the third
/// evaluation is the first whose step is below the 10⁻¹² s tolerance, from the last epoch's
/// light time and rate ([`LightTimeGuess`], ≲ 10⁻⁸ s off) the second. Both end within
/// ≈ 10⁻¹³ s of the fixed point, where the transmit time (whole nanoseconds) is the same but
/// where a fraction within 10⁻⁴ ns of a half rounds to a neighbour: the range then moves by
/// |Ṙ|·1 ns ≲ 1 µm (test `light_time_from_the_last_epochs_is_the_fixed_starts_geometry`: 2 of
/// 55 800 lines of sight, 0.63 µm).
#[allow(clippy::too_many_arguments)]
pub fn true_geometry_from(
    orbit: &OrbitClockTruth,
    switches: &ErrorSwitches,
    eph: &BroadcastEphemeris,
    t_rx: GpsTime,
    rx_pos_m: &Ecef,
    rx_vel_m_s: &Ecef,
    tau_start_s: f64,
) -> TrueGeometry {
    let mut tau = tau_start_s;
    let mut iterations = 0;
    // The loop hands out the state at its last transmit time: the geometry below refers to
    // that same time, and evaluating it again would give the same bits.
    // So does the Earth rotation of that last iterate; after the tenth iterate τ has moved on
    // and the rotation is made again.
    let (t_tx, (s, offset, bc), last_rot) = loop {
        let t_tx = t_rx.add_seconds(-tau);
        let state = true_state_full(orbit, switches, eph, t_tx);
        let rot = earth_rotation(tau);
        let pos = rot * state.0.pos_m.0;
        let new_tau = (rx_pos_m.0 - pos).norm() / SPEED_OF_LIGHT_M_S;
        iterations += 1;
        if (new_tau - tau).abs() < 1e-12 {
            break (t_tx, state, Some(rot));
        }
        tau = new_tau;
        if iterations == 10 {
            break (t_tx, state, None);
        }
    };
    let rot = last_rot.unwrap_or_else(|| earth_rotation(tau));
    let pos = rot * s.pos_m.0;
    let d = rx_pos_m.0 - pos;
    let range_m = d.norm();
    let u = d / range_m;
    let rv = rot * s.vel_m_s.0;
    let dp = rotation_derivative(&rot) * s.pos_m.0;
    let range_rate_m_s = u.dot(&(rx_vel_m_s.0 - rv))
        / (1.0 - (u.dot(&rv) - wgs84::OMEGA_E_RAD_S * u.dot(&dp)) / SPEED_OF_LIGHT_M_S);
    let broadcast_range_m = (rx_pos_m.0 - rot * bc.pos_m.0).norm();
    TrueGeometry {
        transmit_time: t_tx,
        range_m,
        range_rate_m_s,
        sat_pos_m: Ecef(pos),
        sat_clock_s: s.clock_s,
        sat_clock_drift_s_s: s.clock_drift_s_s,
        broadcast_range_m,
        broadcast_clock_s: bc.clock_s,
        offset,
        broadcast_state: bc,
    }
}

fn true_state_full(
    orbit: &OrbitClockTruth,
    switches: &ErrorSwitches,
    eph: &BroadcastEphemeris,
    t: GpsTime,
) -> (SatState, OrbitClockOffset, SatState) {
    let bc = eph.state_at(t);
    let mut off = orbit.offset(eph, t, &bc);
    if !switches.orbit {
        off.rac_m = Vector3::zeros();
        off.pos_ecef_m = Ecef::zeros();
        off.vel_ecef_m_s = Ecef::zeros();
    }
    if !switches.sat_clock {
        off.clock_m = 0.0;
        off.clock_rate_m_s = 0.0;
    }
    (off.apply(&bc), off, bc)
}

/// The simulated world; iterate it for epochs.
pub struct World {
    cfg: WorldConfig,
    store: EphemerisStore,
    /// Shared: the rover's IMU record may be made along it while the world runs.
    trajectory: std::sync::Arc<dyn Trajectory>,
    orbit: OrbitClockTruth,
    iono: IonoTruth,
    tropo: TropoTruth,
    tropo_rng: ChaCha8Rng,
    base: Receiver,
    rover: Receiver,
    base_ecef: Ecef,
    sats: Vec<SatId>,
    /// The last horizon pre-check of each satellite ([`Ctx::observe`]), base and rover.
    horizon: [Vec<Option<HorizonCheck>>; 2],
    /// The last light time of each satellite ([`Ctx::observe`]), base and rover.
    light_time: [Vec<Option<LightTimeGuess>>; 2],
    nav_sent: BTreeSet<(SatId, i64)>,
    /// The set each satellite is broadcasting ([`InUse`]).
    in_use: InUse,
    /// The earliest upload time of a set not yet sent, as of the last scan of the store
    /// (`None`: every set was sent; the first epoch scans).
    next_upload: Option<GpsTime>,
    k: u64,
    n_epochs: u64,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World").field("cfg", &self.cfg).field("epoch", &self.k).finish_non_exhaustive()
    }
}

/// Rover heading (clockwise from north) from its attitude, rad.
fn heading_rad(s: &TruthState) -> f64 {
    let x_ecef = s.att_ecef_from_body * Vector3::x();
    let g = s.pos_m.to_geodetic();
    let x_ned = g.rot_ned_from_ecef() * x_ecef;
    x_ned.y.atan2(x_ned.x)
}

impl World {
    /// Build the world from its configuration, the broadcast sets (e.g.
    /// `crate::constellation::nominal_ephemerides`) and the rover trajectory.
    pub fn new(
        cfg: WorldConfig,
        store: EphemerisStore,
        trajectory: Box<dyn Trajectory>,
    ) -> Result<Self, WorldError> {
        cfg.validate()?;
        if store.is_empty() {
            return Err(WorldError::NoSatellites);
        }
        let covered_s = trajectory.duration_s() - cfg.start.seconds_since(trajectory.start());
        if covered_s + 1e-9 < cfg.duration_s || cfg.start < trajectory.start() {
            return Err(WorldError::TrajectoryTooShort { covered_s, needed_s: cfg.duration_s });
        }
        let seed = cfg.seed;
        let orbit = OrbitClockTruth::new(&store, cfg.orbit, seed)?;
        let iono = IonoTruth::new(
            cfg.iono,
            cfg.klobuchar,
            cfg.base_site,
            cfg.start,
            &mut stream(seed, "iono/init"),
        )?;
        let tropo = TropoTruth::new(cfg.tropo, cfg.base_site, &mut stream(seed, "tropo/init"))?;
        let mut base = Receiver::new(ReceiverRole::Base, cfg.base, seed)?;
        let mut rover = Receiver::new(ReceiverRole::Rover, cfg.rover, seed)?;
        let sats: Vec<SatId> = store.satellites().collect();
        for &s in &sats {
            base.ensure_pair(s)?;
            rover.ensure_pair(s)?;
        }
        let n_epochs = (cfg.duration_s / cfg.epoch_interval_s + 1e-9).floor() as u64 + 1;
        Ok(Self {
            base_ecef: cfg.base_site.to_ecef(),
            tropo_rng: stream(seed, "tropo"),
            cfg,
            store,
            trajectory: trajectory.into(),
            orbit,
            iono,
            tropo,
            base,
            rover,
            horizon: [vec![None; sats.len()], vec![None; sats.len()]],
            light_time: [vec![None; sats.len()], vec![None; sats.len()]],
            sats,
            nav_sent: BTreeSet::new(),
            in_use: InUse::default(),
            next_upload: None,
            k: 0,
            n_epochs,
        })
    }

    /// Configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// The broadcast sets.
    pub fn ephemerides(&self) -> &EphemerisStore {
        &self.store
    }

    /// The rover's IMU-point truth trajectory (the antenna is at the configured lever arm
    /// from it): what an IMU on the car senses, so its record matches the world's motion.
    pub fn rover_trajectory(&self) -> &dyn Trajectory {
        &*self.trajectory
    }

    /// [`World::rover_trajectory`] as a shared handle, for a consumer that outlives this
    /// borrow of the world (the IMU record made on another thread while the world runs).
    pub fn shared_rover_trajectory(&self) -> std::sync::Arc<dyn Trajectory> {
        std::sync::Arc::clone(&self.trajectory)
    }

    /// The broadcast Klobuchar parameters receivers decode.
    pub fn klobuchar(&self) -> KlobucharParams {
        self.cfg.klobuchar
    }

    /// The world of a validated scenario: its broadcast sets
    /// ([`crate::constellation::load_ephemerides`]; a RINEX file's own Klobuchar coefficients
    /// replace `[ionosphere]`'s), its rover trajectory ([`Scenario::rover_trajectory`]: the
    /// street route when `[route]` is present) and [`WorldConfig::from_scenario`].
    pub fn from_scenario(sc: &Scenario) -> Result<Self, WorldError> {
        let (store, file_klobuchar) = load_ephemerides(&sc.constellation, sc.time.start, sc.time.duration_s)?;
        let mut cfg = WorldConfig::from_scenario(sc);
        if let Some(k) = file_klobuchar {
            cfg.klobuchar = k;
        }
        let traj = sc.rover_trajectory().map_err(|e| WorldError::Trajectory { message: e.to_string() })?;
        Self::new(cfg, store, traj)
    }

    /// The drawn ionospheric scale error of this scenario.
    pub fn iono_scale_error(&self) -> f64 {
        self.iono.scale_error()
    }

    /// The rover antenna's n-th derivative of position (n the PLL order: acceleration or
    /// jerk), ECEF, m/sⁿ, by central differences of the antenna velocity over the rover loop's
    /// time constant h = 1/ω0 around the reception instant (sample times kept inside the
    /// trajectory's span).
    fn antenna_loop_dynamics(&self, t: GpsTime, bias_s: f64) -> Ecef {
        let h = 1.0 / self.cfg.slips.natural_frequency_rad_s(self.cfg.rover.tracking.pll_bandwidth_hz);
        let tau0 = t.add_seconds(-bias_s).seconds_since(self.trajectory.start());
        let span = self.trajectory.duration_s();
        let vel = |d: f64| {
            let tau = (tau0 + d).clamp(0.0, span);
            self.trajectory.state_at_offset_s(tau).at_lever_arm(&self.cfg.rover_antenna_lever_arm_b_m).1 .0
        };
        let (vm, v0, vp) = (vel(-h), vel(0.0), vel(h));
        Ecef(match self.cfg.slips.pll_order {
            2 => (vp - vm) / (2.0 * h),
            _ => (vp - 2.0 * v0 + vm) / (h * h),
        })
    }

    /// A sky blockage (`crate::faults`): the rover keeps its `keep` highest satellites; the
    /// others lose lock (their next observation is a new track).
    fn block_rover_sky(&mut self, rover: &mut ObservationEpoch, ledger: &mut Vec<LedgerEntry>, keep: usize) {
        let mut by_el: Vec<(f64, SatId)> =
            ledger.iter().filter(|l| l.receiver == ReceiverRole::Rover).map(|l| (l.el_rad, l.sat)).collect();
        by_el.sort_by(|a, b| b.0.total_cmp(&a.0));
        let cut: BTreeSet<SatId> = by_el.iter().skip(keep).map(|&(_, s)| s).collect();
        rover.obs.retain(|o| !cut.contains(&o.sat));
        ledger.retain(|l| l.receiver != ReceiverRole::Rover || !cut.contains(&l.sat));
        for &sat in &cut {
            self.rover.ambiguity(sat, false);
        }
    }

    /// Number of epochs the iterator yields in total.
    pub fn epoch_count(&self) -> u64 {
        self.n_epochs
    }

    fn epoch(&mut self) -> WorldEpoch {
        let dt = self.cfg.epoch_interval_s;
        let t = self.cfg.start.add_seconds(self.k as f64 * dt);
        if self.k > 0 {
            self.base.step(dt);
            self.rover.step(dt);
            self.tropo.step(dt, &mut self.tropo_rng);
        }
        // The clock step lands on the first epoch at or after its time.
        if let Some(j) = self.cfg.faults.clock_jump {
            let now_s = self.k as f64 * dt;
            if now_s >= j.at_s && now_s - dt < j.at_s {
                self.rover.jump_clock(j.jump_s);
            }
        }
        let mut nav = Vec::new();
        // Between uploads nothing is new: the store's scan (a set look-up per set, every
        // epoch) waits for the next upload time it found.
        let scan = self.k == 0 || self.next_upload.is_some_and(|u| u <= t);
        if scan {
            self.next_upload = None;
        }
        for &sat in self.sats.iter().filter(|_| scan) {
            for eph in self.store.sets_of(sat) {
                let upload = upload_time(eph);
                if upload > t {
                    self.next_upload = Some(self.next_upload.map_or(upload, |u| u.min(upload)));
                }
                if upload <= t && self.nav_sent.insert((sat, eph.toe.nanos())) {
                    // A bad broadcast orbit (`crate::faults`): what the receivers decode
                    // differs from the set the satellite flies.
                    match self.cfg.faults.bad_orbit.filter(|b| SatId::gps(b.prn) == Some(sat)) {
                        Some(b) => nav.push(b.corrupt(eph)),
                        None => nav.push(eph.clone()),
                    }
                }
            }
        }
        // The set each satellite is broadcasting now: the truth refers to it.
        self.in_use.refresh(&self.store, &self.sats, t);
        let in_use: Vec<Option<&BroadcastEphemeris>> = self.in_use.sets.iter().map(Option::as_ref).collect();

        let base_clock =
            ClockTruth { bias_s: self.base.clock().bias_s(), drift_s_s: self.base.clock().drift_s_s() };
        let rover_clock =
            ClockTruth { bias_s: self.rover.clock().bias_s(), drift_s_s: self.rover.clock().drift_s_s() };
        let rover_truth = self.trajectory.state_at(t.add_seconds(-rover_clock.bias_s));
        let mut ledger = Vec::with_capacity(2 * self.sats.len());
        let ctx = Ctx {
            first_epoch: self.k == 0,
            cfg: &self.cfg,
            orbit: &self.orbit,
            iono: &self.iono,
            tropo: &self.tropo,
            sats: &self.sats,
            in_use: &in_use,
        };
        let base_site = self.cfg.base_site;
        let rover_stress =
            self.cfg.switches.cycle_slips.then(|| self.antenna_loop_dynamics(t, rover_clock.bias_s));
        let [base_horizon, rover_horizon] = &mut self.horizon;
        let [base_light_time, rover_light_time] = &mut self.light_time;
        let base = ctx.observe(
            &mut self.base,
            t,
            &self.base_ecef,
            &Ecef::zeros(),
            &base_site,
            None,
            None,
            base_horizon,
            base_light_time,
            &mut ledger,
        );
        let (rover_antenna_pos_m, rover_antenna_vel_m_s) =
            rover_truth.at_lever_arm(&self.cfg.rover_antenna_lever_arm_b_m);
        let rover_geod = rover_antenna_pos_m.to_geodetic();
        let mut rover = ctx.observe(
            &mut self.rover,
            t,
            &rover_antenna_pos_m,
            &rover_antenna_vel_m_s,
            &rover_geod,
            Some(heading_rad(&rover_truth)),
            rover_stress,
            rover_horizon,
            rover_light_time,
            &mut ledger,
        );
        if let Some(b) = self.cfg.faults.sky_blockage.filter(|b| b.contains_s(self.k as f64 * dt)) {
            self.block_rover_sky(&mut rover, &mut ledger, b.max_satellites);
        }
        // Reserved for every satellite of the store, about a third of them observed: the
        // epochs are kept for the whole run, and the unused tails given back are where the
        // next epoch's vectors go.
        ledger.shrink_to_fit();
        WorldEpoch {
            t,
            base,
            rover,
            nav,
            ledger,
            rover_truth,
            rover_antenna_pos_m,
            rover_antenna_vel_m_s,
            base_clock,
            rover_clock,
        }
    }
}

impl Iterator for World {
    type Item = WorldEpoch;
    fn next(&mut self) -> Option<WorldEpoch> {
        if self.k >= self.n_epochs {
            return None;
        }
        let e = self.epoch();
        self.k += 1;
        Some(e)
    }
}

/// The set [`EphemerisStore::select`] picks for each satellite, kept while it provably stays
/// the same: the choice (healthy, inside the fit interval, transmitted, nearest t_oe) changes
/// only at a set's fit-interval ends and transmit time and at the midpoint between two sets'
/// t_oe. Selected again from [`IN_USE_MARGIN_S`] before the next of those instants, and at
/// every epoch within the margin after one (the comparisons there are on exact nanoseconds,
/// the margin covers the seconds' rounding of a fractional epoch). With sets every 2 h this
/// selects at about one epoch in 3 600 where every epoch re-selected for every satellite.
#[derive(Debug, Clone, Default)]
struct InUse {
    /// Per satellite of [`World::sats`], the selected set (`None`: none valid).
    sets: Vec<Option<BroadcastEphemeris>>,
    /// The last reception time at which `sets` is still the selection (`None`: select now).
    until: Option<GpsTime>,
}

/// See [`InUse`], s.
const IN_USE_MARGIN_S: f64 = 1.0;

impl InUse {
    /// `sets` as `store.select` would give them at `t`.
    fn refresh(&mut self, store: &EphemerisStore, sats: &[SatId], t: GpsTime) {
        if self.until.is_some_and(|u| t <= u) && self.sets.len() == sats.len() {
            return;
        }
        self.sets = sats.iter().map(|&s| store.select(s, t).ok().cloned()).collect();
        let margin_ns = (IN_USE_MARGIN_S * 1e9) as i64;
        let (mut next, mut recent) = (None::<i64>, false);
        let mut event = |at_ns: i64| {
            let dt = at_ns - t.nanos();
            if dt > -margin_ns && dt <= 0 {
                recent = true;
            } else if dt > 0 {
                next = Some(next.map_or(at_ns, |n| n.min(at_ns)));
            }
        };
        for &sat in sats {
            for a in store.sets_of(sat) {
                let half_fit_ns = (0.5 * a.fit_interval_s * 1e9).round() as i64;
                event(a.toe.nanos() - half_fit_ns);
                event(a.toe.nanos() + half_fit_ns);
                if let Some(tt) = a.transmit_time {
                    event(tt.nanos());
                }
                for b in store.sets_of(sat).filter(|b| b.toe != a.toe) {
                    event(((i128::from(a.toe.nanos()) + i128::from(b.toe.nanos())) / 2) as i64);
                }
            }
        }
        // Valid through `next − margin`; right after an event (or with none ahead and one just
        // passed) selected again at the next epoch.
        self.until = match (recent, next) {
            (true, _) => None,
            (false, Some(n)) if n - margin_ns > t.nanos() => Some(GpsTime::from_nanos(n - margin_ns)),
            (false, Some(_)) => None,
            (false, None) => Some(GpsTime::from_nanos(i64::MAX)),
        };
    }
}

/// Upper bound on the ECEF speed of the broadcast position, m/s, of a set with GPS-like
/// elements ([`HorizonCheck::new`]). From the Table 20-IV equations,
/// |v| ≤ ṙ + r·u̇ + r·|Ω̇ − ω_e| + r·|i̇|, with √a ∈ [5100, 5200] √m, e ≤ 0.03, the harmonic
/// amplitudes and rates within their IS-GPS-200 Table 20-III ranges: ν̇ ≤ n(1 + e)/(1 − e)²
/// ≤ 1.65·10⁻⁴ rad/s, r ≤ a(1 + e) + 2·1 024 m ≤ 2.79·10⁷ m, so r·u̇ ≤ 4.6 km/s, ṙ ≤ 0.13 km/s,
/// r·|Ω̇ − ω_e| ≤ 2.1 km/s, the inclination term < 1 m/s: 6.8 km/s (GPS satellites move at
/// about 3–4 km/s in ECEF).
const LNAV_SPEED_BOUND_M_S: f64 = 8_000.0;

/// A satellite's light time at one reception and its rate, to start the next epoch's
/// iteration from ([`true_geometry_from`]): τ(t) ≈ τ₀ + (Ṙ/c)(t − t₀), off by the line of
/// sight's acceleration, ≲ 10 m/s² · (1 s)²/(2c) ≈ 2·10⁻⁸ s over one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LightTimeGuess {
    t_rx: GpsTime,
    tau_s: f64,
    rate: f64,
}

/// The longest gap over which [`LightTimeGuess`] predicts, s (beyond it the iteration starts
/// from [`LIGHT_TIME_START_S`]).
const LIGHT_TIME_GUESS_MAX_S: f64 = 10.0;

impl LightTimeGuess {
    fn start_at(guess: Option<&Self>, t_rx: GpsTime) -> f64 {
        match guess {
            Some(g) if t_rx.seconds_since(g.t_rx).abs() <= LIGHT_TIME_GUESS_MAX_S => {
                let tau = g.tau_s + g.rate * t_rx.seconds_since(g.t_rx);
                if tau.is_finite() && tau > 0.0 {
                    tau
                } else {
                    LIGHT_TIME_START_S
                }
            }
            _ => LIGHT_TIME_START_S,
        }
    }
}

/// The outcome of one horizon pre-check of [`Ctx::observe`] and what bounds how fast it can
/// change: while the elevation provably stays on the same side of the threshold, the
/// pre-check is not repeated (its result, not its value, is all the world uses, so the
/// observations are the same bits).
///
/// Over a time step δt and a receiver displacement d (chord), the broadcast position moves
/// by s ≤ [`LNAV_SPEED_BOUND_M_S`]·|δt|, the line of sight of length ρ₀ turns by at most
/// asin((s + d)/ρ₀) ≤ 1.01 (s + d)/ρ₀ for (s + d)/ρ₀ ≤ 0.1, and the local vertical by at
/// most d/(M + h) ≤ d/6.0·10⁶ m (M ≥ a(1 − e²) = 6.335·10⁶ m the smallest WGS-84 radius
/// of curvature, h ≥ −10 km): the elevation changes by at most their sum. 10⁻⁹ rad more
/// covers the rounding of the computed elevation (≈ 10⁻¹⁵ rad).
#[derive(Debug, Clone, Copy, PartialEq)]
struct HorizonCheck {
    /// The set the check evaluated (satellite, t_oe, IODE).
    set: (SatId, GpsTime, u16),
    /// Reception time of the check.
    t: GpsTime,
    /// Receiver position of the check, ECEF, m.
    rx_pos_m: Ecef,
    /// Receiver-to-satellite distance at the check, m.
    range_m: f64,
    /// Elevation minus the threshold at the check, rad.
    margin_rad: f64,
}

impl HorizonCheck {
    /// The check just made, or `None` when its outcome cannot be carried forward: a set whose
    /// elements are outside the GPS-like ranges that [`LNAV_SPEED_BOUND_M_S`] assumes, a
    /// receiver below −10 km, or a non-finite elevation.
    fn new(
        eph: &BroadcastEphemeris,
        t: GpsTime,
        rx_pos_m: &Ecef,
        geod: &Geodetic,
        sat_pos_m: &Ecef,
        margin_rad: f64,
    ) -> Option<Self> {
        let within = |x: f64, lim: f64| x.abs() <= lim;
        let gps_like = (5100.0..=5200.0).contains(&eph.sqrt_a_sqrt_m)
            && (0.0..=0.03).contains(&eph.e)
            && within(eph.delta_n_rad_s, 1.2e-8)
            && within(eph.omega_dot_rad_s, 3.0e-6)
            && within(eph.idot_rad_s, 3.0e-9)
            && [eph.cuc_rad, eph.cus_rad, eph.cic_rad, eph.cis_rad].iter().all(|&c| within(c, 6.2e-5))
            && within(eph.crc_m, 1024.0)
            && within(eph.crs_m, 1024.0);
        let range_m = (sat_pos_m.0 - rx_pos_m.0).norm();
        (gps_like && geod.h_m >= -1e4 && margin_rad.is_finite() && range_m.is_finite()).then_some(Self {
            set: (eph.sat, eph.toe, eph.iode),
            t,
            rx_pos_m: *rx_pos_m,
            range_m,
            margin_rad,
        })
    }

    /// Whether the pre-check of `eph` at `t` from `rx_pos_m` would find the satellite below
    /// the threshold, when the bound settles it; `None` when it has to be evaluated.
    fn below(&self, eph: &BroadcastEphemeris, t: GpsTime, rx_pos_m: &Ecef) -> Option<bool> {
        if self.set != (eph.sat, eph.toe, eph.iode) {
            return None;
        }
        let s_m = LNAV_SPEED_BOUND_M_S * t.seconds_since(self.t).abs();
        let d_m = (rx_pos_m.0 - self.rx_pos_m.0).norm();
        let x = (s_m + d_m) / self.range_m;
        if !(x <= 0.1 && d_m <= 1e4) {
            return None;
        }
        let change_bound_rad = 1.01 * x + d_m / 6.0e6 + 1e-9;
        (self.margin_rad.abs() > change_bound_rad).then_some(self.margin_rad < 0.0)
    }
}

/// Half the span of the central difference of the atmosphere rates of [`Ctx::observe`], s.
const RATE_HALF_SPAN_S: f64 = 0.5;

/// A receiver position of the atmosphere rates' central difference ([`Ctx::observe`]) and
/// what every satellite's delays there share.
struct RateSite {
    ned_from_ecef: Matrix3<f64>,
    iono: IonoSite,
    zenith: TropoZenith,
}

/// Shared read-only state of one epoch.
struct Ctx<'a> {
    /// The scenario's first epoch (its tracks were acquired before it).
    first_epoch: bool,
    cfg: &'a WorldConfig,
    orbit: &'a OrbitClockTruth,
    iono: &'a IonoTruth,
    tropo: &'a TropoTruth,
    sats: &'a [SatId],
    in_use: &'a [Option<&'a BroadcastEphemeris>],
}

impl Ctx<'_> {
    /// Observations of one receiver at time tag `t`.
    #[allow(clippy::too_many_arguments)]
    fn observe(
        &self,
        rx: &mut Receiver,
        t: GpsTime,
        pos_m: &Ecef,
        vel_m_s: &Ecef,
        geod: &Geodetic,
        heading: Option<f64>,
        loop_dynamics_m: Option<Ecef>,
        horizon: &mut [Option<HorizonCheck>],
        light_time: &mut [Option<LightTimeGuess>],
        ledger: &mut Vec<LedgerEntry>,
    ) -> ObservationEpoch {
        let sw = self.cfg.switches;
        let c = SPEED_OF_LIGHT_M_S;
        let lambda = GPS_L1_WAVELENGTH_M;
        let bias_s = rx.clock().bias_s();
        let drift_s_s = rx.clock().drift_s_s();
        let t_true = t.add_seconds(-bias_s);
        let mask_rad = rx.config().elevation_mask_deg.to_radians();
        let cn0_min = rx.config().tracking.cn0_min_dbhz;
        let role = rx.role();
        // Where the receiver is half a span before and after the reception instant (for the
        // atmosphere rates below): the same for every satellite, so converted once.
        // Their NED rotations and latitudes' sines and cosines, like the instant's own below,
        // serve every satellite's azimuth, elevation and ionospheric pierce point.
        let rate_sites = [-RATE_HALF_SPAN_S, RATE_HALF_SPAN_S].map(|dt| {
            let here = Ecef(pos_m.0 + vel_m_s.0 * dt);
            let g_here = here.to_geodetic();
            let site = RateSite {
                ned_from_ecef: g_here.rot_ned_from_ecef(),
                iono: IonoSite::new(&g_here),
                zenith: self.tropo.zenith(&g_here),
            };
            (here, site)
        });
        let ned_from_ecef = geod.rot_ned_from_ecef();
        let iono_site = IonoSite::new(geod);
        // The troposphere's zenith part is the same for every satellite of the instant.
        let zenith = self.tropo.zenith(geod);
        let mut obs = Vec::with_capacity(self.sats.len());
        for (((&sat, eph), last_check), last_light_time) in
            self.sats.iter().zip(self.in_use).zip(horizon).zip(light_time)
        {
            let Some(eph) = eph else {
                rx.skip_noise(sat);
                rx.ambiguity(sat, false);
                continue;
            };
            // Cheap horizon pre-check with the broadcast position at the epoch, or its outcome
            // from the last check where that provably still holds.
            let threshold_rad = mask_rad - 2f64.to_radians();
            let below = match last_check.as_ref().and_then(|c| c.below(eph, t_true, pos_m)) {
                Some(below) => below,
                None => {
                    let sat_pos = eph.state_at(t_true).pos_m;
                    let (_, el_approx) = azimuth_elevation_in(&ned_from_ecef, pos_m, &sat_pos);
                    *last_check =
                        HorizonCheck::new(eph, t_true, pos_m, geod, &sat_pos, el_approx - threshold_rad);
                    el_approx < threshold_rad
                }
            };
            if below {
                rx.skip_noise(sat);
                rx.ambiguity(sat, false);
                continue;
            }
            let tau_start_s = LightTimeGuess::start_at(last_light_time.as_ref(), t_true);
            let g = true_geometry_from(self.orbit, &sw, eph, t_true, pos_m, vel_m_s, tau_start_s);
            *last_light_time = Some(LightTimeGuess {
                t_rx: t_true,
                tau_s: g.range_m / SPEED_OF_LIGHT_M_S,
                rate: g.range_rate_m_s / SPEED_OF_LIGHT_M_S,
            });
            let (az, el) = azimuth_elevation_in(&ned_from_ecef, pos_m, &g.sat_pos_m);
            let Some(noise) = rx.draw_noise(sat, el, sw.noise) else { continue };
            let obstructed = heading.is_some_and(|h| el < self.cfg.obstruction.min_elevation_rad(az, h));
            let tracked = el >= mask_rad && !obstructed && noise.cn0_dbhz >= cn0_min;
            let (_, new_track) = rx.ambiguity(sat, tracked);
            if !tracked {
                continue;
            }
            let p_slip = sw.cycle_slips.then(|| {
                let tracking = rx.config().tracking;
                let thermal_rad = tracking.carrier_sigma_m(tracking.cn0_mean_dbhz(el)) / lambda * TAU;
                let u = (g.sat_pos_m.0 - pos_m.0).normalize();
                let stress_rad = loop_dynamics_m
                    .map_or(0.0, |d| self.cfg.slips.stress_error_rad(tracking.pll_bandwidth_hz, u.dot(&d.0)));
                slip_probability(
                    equivalent_sigma_rad(thermal_rad, stress_rad),
                    tracking.pll_bandwidth_hz,
                    self.cfg.epoch_interval_s,
                )
            });
            let ev =
                rx.carrier_events(sat, t, new_track, !self.first_epoch, p_slip, self.cfg.slips.subframe_s);
            let (iono, phases) = self.iono.delay_and_phases(t_true, &iono_site, az, el);
            let iono_m = if sw.iono { iono.slant_m } else { 0.0 };
            let tropo_m = if sw.tropo { zenith.slant(el).slant_m } else { 0.0 };
            let (mp_m, mp_carrier_m) = match rx.pair_mut(sat) {
                Some(p) if sw.multipath => (p.multipath.code_m(el), p.multipath.carrier_m(el)),
                _ => (0.0, 0.0),
            };
            let clocks_m = c * (bias_s - g.sat_clock_s);
            let pseudorange_m = g.range_m + clocks_m + iono_m + tropo_m + mp_m + noise.code_m;
            let carrier_cycles = (g.range_m + clocks_m - iono_m + tropo_m + mp_carrier_m + noise.carrier_m)
                / lambda
                + ev.ambiguity_cycles as f64
                + if ev.half_cycle { 0.5 } else { 0.0 };
            // The carrier's rate carries the atmosphere's: dT/dt − dI/dt (phase advance of the
            // ionosphere), from the true models along the satellite's and the receiver's
            // tracks over ±0.5 s (Misra & Enge §5.3–5.4). Up to ~1 cm/s below 10° elevation.
            let atmosphere_rate_m_s = if sw.iono || sw.tropo {
                let h = RATE_HALF_SPAN_S;
                let slant = |dt: f64, (here, site): &(Ecef, RateSite)| {
                    let at = t_true.add_seconds(dt);
                    let sat = broadcast_position_after(&g.broadcast_state, at.seconds_since(g.transmit_time));
                    let (az_h, el_h) = azimuth_elevation_in(&site.ned_from_ecef, here, &sat);
                    let i = if sw.iono {
                        self.iono.delay_near(&phases, at, &site.iono, az_h, el_h).slant_m
                    } else {
                        0.0
                    };
                    let tr = if sw.tropo { site.zenith.slant(el_h).slant_m } else { 0.0 };
                    tr - i
                };
                (slant(h, &rate_sites[1]) - slant(-h, &rate_sites[0])) / (2.0 * h)
            } else {
                0.0
            };
            let doppler_hz =
                -(g.range_rate_m_s + atmosphere_rate_m_s + c * (drift_s_s - g.sat_clock_drift_s_s)) / lambda
                    + noise.doppler_hz;
            obs.push(Observation {
                sat,
                pseudorange_m,
                doppler_hz: Some(doppler_hz),
                carrier_cycles: Some(carrier_cycles),
                cn0_dbhz: Some(noise.cn0_dbhz),
                // A new track has a new ambiguity, a slip or a half-cycle removal moves the
                // phase: a receiver flags each with LLI bit 0, an unresolved half cycle with
                // bit 1 (RINEX 3.05 Table A3).
                loss_of_lock: ev.loss_of_lock,
                half_cycle_ambiguous: ev.half_cycle_ambiguous,
            });
            ledger.push(LedgerEntry {
                receiver: role,
                sat,
                iode: eph.iode,
                el_rad: el,
                az_rad: az,
                range_m: g.range_m,
                orbit_m: g.range_m - g.broadcast_range_m,
                sat_clock_m: -c * (g.sat_clock_s - g.broadcast_clock_s),
                sisre_m: g.offset.sisre_m(),
                iono_m,
                iono_klobuchar_m: iono.klobuchar_m,
                tropo_m,
                multipath_m: mp_m,
                noise_m: noise.code_m,
                rx_clock_m: c * bias_s,
                carrier_multipath_m: mp_carrier_m,
                carrier_noise_m: noise.carrier_m,
                doppler_noise_hz: noise.doppler_hz,
                ambiguity_cycles: ev.ambiguity_cycles,
                half_cycle: ev.half_cycle,
                slip_half_cycles: ev.slip_half_cycles,
            });
        }
        for o in &mut obs {
            quantize_observables(o);
        }
        obs.shrink_to_fit();
        ObservationEpoch { receiver: role, t, obs }
    }
}

/// A receiver reports its observables at a finite resolution; this one at RINEX's (RINEX
/// 2.11 Table A1 and 3.05 §5.7: F14.3 — 1 mm, 0.001 cycle, 0.001 Hz, 0.001 dB-Hz), so that
/// the in-memory run and the RINEX files `dgnss simulate` writes carry the same numbers and
/// `dgnss process` on those files reproduces `dgnss run` (the round trip).
fn quantize_observables(o: &mut Observation) {
    fn q(v: f64) -> f64 {
        (v * 1e3).round() / 1e3
    }
    o.pseudorange_m = q(o.pseudorange_m);
    o.doppler_hz = o.doppler_hz.map(q);
    o.carrier_cycles = o.carrier_cycles.map(q);
    o.cn0_dbhz = o.cn0_dbhz.map(q);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constellation::nominal_ephemerides;
    use estimator::types::frames::azimuth_elevation;

    /// The light-time iteration as it was before it kept its last state (verbatim): the
    /// state at the final transmit time evaluated once more after the loop.
    fn reference_true_geometry(
        orbit: &OrbitClockTruth,
        switches: &ErrorSwitches,
        eph: &BroadcastEphemeris,
        t_rx: GpsTime,
        rx_pos_m: &Ecef,
        rx_vel_m_s: &Ecef,
    ) -> TrueGeometry {
        let mut tau = 0.075;
        let mut t_tx = t_rx.add_seconds(-tau);
        for _ in 0..10 {
            t_tx = t_rx.add_seconds(-tau);
            let (s, _, _) = true_state_full(orbit, switches, eph, t_tx);
            let pos = earth_rotation(tau) * s.pos_m.0;
            let new_tau = (rx_pos_m.0 - pos).norm() / SPEED_OF_LIGHT_M_S;
            if (new_tau - tau).abs() < 1e-12 {
                break;
            }
            tau = new_tau;
        }
        let (s, offset, bc) = true_state_full(orbit, switches, eph, t_tx);
        let rot = earth_rotation(tau);
        let pos = rot * s.pos_m.0;
        let d = rx_pos_m.0 - pos;
        let range_m = d.norm();
        let u = d / range_m;
        let rv = rot * s.vel_m_s.0;
        let dp = earth_rotation_derivative(tau) * s.pos_m.0;
        let range_rate_m_s = u.dot(&(rx_vel_m_s.0 - rv))
            / (1.0 - (u.dot(&rv) - wgs84::OMEGA_E_RAD_S * u.dot(&dp)) / SPEED_OF_LIGHT_M_S);
        let broadcast_range_m = (rx_pos_m.0 - rot * bc.pos_m.0).norm();
        TrueGeometry {
            transmit_time: t_tx,
            range_m,
            range_rate_m_s,
            sat_pos_m: Ecef(pos),
            sat_clock_s: s.clock_s,
            sat_clock_drift_s_s: s.clock_drift_s_s,
            broadcast_range_m,
            broadcast_clock_s: bc.clock_s,
            offset,
            broadcast_state: bc,
        }
    }

    #[test]
    fn horizon_check_outcome_is_carried_only_where_the_bound_settles_it() {
        // Every satellite, every 1 s over 1 800 s, from the base and from a receiver flying
        // east at 250 m/s: each carried outcome against the pre-check evaluated there, with
        // checks 1, 10, 100 and 1 000 s old.
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let threshold_rad = 8f64.to_radians();
        let site = default_rover_site();
        let (mut settled, mut total) = (0, 0);
        for speed_m_s in [0.0, 250.0] {
            let rx_at = |k: i64| {
                let g = Geodetic { lon_rad: site.lon_rad + speed_m_s * k as f64 / 5.3e6, ..site };
                (g.to_ecef(), g)
            };
            for sat in store.satellites() {
                let mut checks: Vec<Option<HorizonCheck>> = Vec::new();
                for k in 0..=1800usize {
                    let t = start.add_seconds(k as f64 + 0.25);
                    let Ok(eph) = store.select(sat, t) else {
                        checks.push(None);
                        continue;
                    };
                    let (pos, geod) = rx_at(k as i64);
                    let sat_pos = eph.state_at(t).pos_m;
                    let (_, el) = azimuth_elevation(&geod, &pos, &sat_pos);
                    for lag in [1, 10, 100, 1000] {
                        let Some(Some(c)) = k.checked_sub(lag).map(|k0| checks[k0]) else { continue };
                        if let Some(below) = c.below(eph, t, &pos) {
                            assert_eq!(below, el < threshold_rad, "{sat:?} at {k} s, checked {lag} s before");
                            settled += 1;
                        }
                        total += 1;
                    }
                    checks.push(HorizonCheck::new(eph, t, &pos, &geod, &sat_pos, el - threshold_rad));
                }
            }
        }
        // Most outcomes carry over (GPS elevations change by < 0.01°/s).
        assert!(settled * 2 > total, "{settled} of {total}");
    }

    #[test]
    fn horizon_check_is_not_carried_for_a_set_it_cannot_bound() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let sat = store.satellites().next().unwrap();
        let eph = store.select(sat, start).unwrap();
        let geod = default_rover_site();
        let pos = geod.to_ecef();
        let sat_pos = eph.state_at(start).pos_m;
        let c = HorizonCheck::new(eph, start, &pos, &geod, &sat_pos, -1.0).unwrap();
        assert_eq!(c.below(eph, start.add_seconds(1.0), &pos), Some(true));
        // Another set of the same satellite, a far receiver, an old check: evaluate again.
        let mut other = eph.clone();
        other.iode += 1;
        assert_eq!(c.below(&other, start.add_seconds(1.0), &pos), None);
        assert_eq!(c.below(eph, start.add_seconds(1.0), &Ecef(pos.0 + Vector3::new(2e4, 0.0, 0.0))), None);
        assert_eq!(c.below(eph, start.add_seconds(1e4), &pos), None);
        // Elements outside the GPS-like ranges the speed bound assumes.
        let mut odd = eph.clone();
        odd.e = 0.2;
        assert_eq!(HorizonCheck::new(&odd, start, &pos, &geod, &sat_pos, -1.0), None);
        assert_eq!(HorizonCheck::new(eph, start, &pos, &geod, &sat_pos, f64::NAN), None);
    }

    /// The Taylor step against the broadcast evaluation it replaces, for every satellite
    /// every 30 s over 1 800 s and the steps the atmosphere rates take (transmit time to
    /// reception ± 0.5 s: −0.45 to 0.6 s). Without the acceleration the error is ≈ 0.1 m.
    #[test]
    fn taylor_step_is_the_broadcast_position_within_a_tenth_of_a_millimetre() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let mut worst = 0.0f64;
        for sat in store.satellites() {
            for k in 0..=60 {
                let t = start.add_seconds(30.0 * f64::from(k) + 0.071_234_567);
                let Ok(eph) = store.select(sat, t) else { continue };
                let s = eph.state_at(t);
                for dt in [-0.45, -0.2, 0.05, 0.3, 0.6] {
                    let later = t.add_seconds(dt);
                    let step = broadcast_position_after(&s, later.seconds_since(t));
                    worst = worst.max((step.0 - eph.state_at(later).pos_m.0).norm());
                }
            }
        }
        println!("max |Taylor step − broadcast position| = {worst:.2e} m");
        assert!(worst > 0.0 && worst < 1e-4, "{worst} m");
    }

    /// The atmosphere rate of the carrier (the world's central difference of troposphere
    /// minus ionosphere over ± 0.5 s) with the satellite positions from the Taylor step
    /// against the broadcast evaluations, from the base and a moving rover, for every
    /// satellite above 5° every 20 s: the difference must stay below 10⁻⁸ m/s, 5·10⁻⁵ of
    /// the Doppler's 0.001 Hz resolution (0.19 mm/s), where it would change an observation.
    #[test]
    fn atmosphere_rate_from_the_taylor_step_equals_the_evaluated_one_far_below_the_doppler_resolution() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let base = default_base_site();
        let iono = IonoTruth::new(
            IonoTruthConfig::default(),
            KlobucharParams::RTKLIB_DEFAULT,
            base,
            start,
            &mut stream(3, "iono/init"),
        )
        .unwrap();
        let tropo = TropoTruth::new(TropoTruthConfig::default(), base, &mut stream(3, "tropo/init")).unwrap();
        let h = RATE_HALF_SPAN_S;
        let (mut worst, mut compared) = (0.0f64, 0);
        for (site, vel) in [(base, Ecef::zeros()), (default_rover_site(), Ecef::new(8.0, -11.0, 0.3))] {
            let pos = site.to_ecef();
            let sites = [-h, h].map(|dt| {
                let here = Ecef(pos.0 + vel.0 * dt);
                (here, here.to_geodetic())
            });
            let slant = |t: GpsTime, (here, g_here): &(Ecef, Geodetic), sat: &Ecef| {
                let (az, el) = azimuth_elevation(g_here, here, sat);
                tropo.delay(g_here, el).slant_m - iono.delay(t, g_here, az, el).slant_m
            };
            for sat in store.satellites() {
                for k in 0..90 {
                    let t_true = start.add_seconds(20.0 * f64::from(k) + 0.000_123_4);
                    let Ok(eph) = store.select(sat, t_true) else { continue };
                    let (_, el) = azimuth_elevation(&site, &pos, &eph.state_at(t_true).pos_m);
                    if el < 5f64.to_radians() {
                        continue;
                    }
                    let t_tx = t_true.add_seconds(-0.072_345_678);
                    let bc = eph.state_at(t_tx);
                    let rate = |position: &dyn Fn(GpsTime) -> Ecef| {
                        let (tm, tp) = (t_true.add_seconds(-h), t_true.add_seconds(h));
                        (slant(tp, &sites[1], &position(tp)) - slant(tm, &sites[0], &position(tm)))
                            / (2.0 * h)
                    };
                    let evaluated = rate(&|t| eph.state_at(t).pos_m);
                    let stepped = rate(&|t| broadcast_position_after(&bc, t.seconds_since(t_tx)));
                    worst = worst.max((evaluated - stepped).abs());
                    compared += 1;
                }
            }
        }
        println!("max |Δ atmosphere rate| = {worst:.2e} m/s over {compared} lines of sight");
        assert!(compared > 1000, "{compared}");
        assert!(worst < 1e-8, "{worst} m/s");
    }

    #[test]
    fn light_time_keeping_its_last_state_equals_the_reevaluation_bit_for_bit() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let orbit = OrbitClockTruth::new(&store, OrbitErrorConfig::default(), 7).unwrap();
        let rx = default_rover_site().to_ecef();
        let vel = Ecef::new(3.0, -12.5, 0.4);
        let all_off = ErrorSwitches::all_off();
        let mut compared = 0;
        for sat in store.satellites() {
            for k in 0..7 {
                let t_rx = start.add_seconds(300.0 * k as f64 + 0.123_456_789);
                let Ok(eph) = store.select(sat, t_rx) else { continue };
                for sw in [ErrorSwitches::default(), all_off] {
                    let new = true_geometry(&orbit, &sw, eph, t_rx, &rx, &vel);
                    let old = reference_true_geometry(&orbit, &sw, eph, t_rx, &rx, &vel);
                    // Debug prints every f64 in full (shortest round trip, signed zeros).
                    assert_eq!(format!("{new:?}"), format!("{old:?}"), "{sat:?} at {t_rx:?}");
                    compared += 1;
                }
            }
        }
        assert!(compared > 100, "{compared}");
    }

    /// The light time started from the last epoch's converges to the geometry of the fixed
    /// start: every satellite over 30 min at 1 s from a moving receiver, the guess chained as
    /// `Ctx::observe` chains it, with gaps of more than [`LIGHT_TIME_GUESS_MAX_S`].
    #[test]
    fn light_time_from_the_last_epochs_is_the_fixed_starts_geometry() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let orbit = OrbitClockTruth::new(&store, OrbitErrorConfig::default(), 7).unwrap();
        let rx0 = default_rover_site().to_ecef();
        let vel = Ecef::new(8.0, -12.5, 0.4);
        let sw = ErrorSwitches::default();
        let (mut compared, mut same_tx, mut worst_m, mut worst_m_s) = (0, 0, 0.0f64, 0.0f64);
        for sat in store.satellites() {
            let mut guess = None;
            for k in 0..1800 {
                if k % 600 == 300 {
                    guess = guess
                        .map(|g: LightTimeGuess| LightTimeGuess { t_rx: g.t_rx.add_seconds(-11.0), ..g });
                }
                let t_rx = start.add_seconds(k as f64 + 0.123_456_789);
                let rx = Ecef(rx0.0 + vel.0 * k as f64);
                let Ok(eph) = store.select(sat, t_rx) else { continue };
                let tau0 = LightTimeGuess::start_at(guess.as_ref(), t_rx);
                let new = true_geometry_from(&orbit, &sw, eph, t_rx, &rx, &vel, tau0);
                let old = true_geometry(&orbit, &sw, eph, t_rx, &rx, &vel);
                guess = Some(LightTimeGuess {
                    t_rx,
                    tau_s: new.range_m / SPEED_OF_LIGHT_M_S,
                    rate: new.range_rate_m_s / SPEED_OF_LIGHT_M_S,
                });
                let dt_ns = new.transmit_time.nanos() - old.transmit_time.nanos();
                assert!(dt_ns.abs() <= 1, "{sat:?} at {t_rx:?}: {dt_ns} ns");
                same_tx += usize::from(dt_ns == 0);
                worst_m = worst_m.max((new.range_m - old.range_m).abs());
                worst_m_s = worst_m_s.max((new.range_rate_m_s - old.range_rate_m_s).abs());
                compared += 1;
            }
        }
        println!("{same_tx} of {compared} transmit times the same; max |Δ range| {worst_m:.1e} m, |Δ rate| {worst_m_s:.1e} m/s");
        assert!(compared > 10_000, "{compared}");
        assert!(same_tx as f64 >= 0.999 * compared as f64, "{same_tx} of {compared}");
        // A neighbouring nanosecond moves the range by |Ṙ|·1 ns ≲ 1 µm.
        assert!(worst_m < 1e-6 && worst_m_s < 1e-9, "{worst_m} m, {worst_m_s} m/s");
    }

    #[test]
    fn in_use_sets_are_the_stores_selection_at_every_epoch() {
        // 9 h (four changes of set per satellite, transmit times and fit ends among them) at
        // 1 s and at a fractional 0.37 s step from an odd start, and a set that is unhealthy.
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let duration_s = 9.0 * 3600.0;
        let mut store = nominal_ephemerides(start, duration_s).unwrap();
        let sats: Vec<SatId> = store.satellites().collect();
        let mut sick = store.sets_of(sats[3]).nth(1).unwrap().clone();
        sick.health = 1;
        store.insert(sick);
        let mut refreshed = 0;
        for (t0, step_s, n) in [(start, 1.0, 32_400), (start.add_seconds(-0.21), 0.37, 87_600)] {
            let mut in_use = InUse::default();
            for k in 0..n {
                let t = t0.add_seconds(k as f64 * step_s);
                refreshed += usize::from(in_use.until.is_none_or(|u| t > u));
                in_use.refresh(&store, &sats, t);
                for (s, got) in sats.iter().zip(&in_use.sets) {
                    assert_eq!(got.as_ref(), store.select(*s, t).ok(), "{s:?} at {t:?}");
                }
            }
        }
        assert!(refreshed < 200, "selected again {refreshed} times");
    }

    /// The navigation sets each epoch hands out, with the store scanned only at upload times,
    /// are those of a scan at every epoch: over 8 h at 1 min epochs, every set in the order
    /// of the satellites and their sets, at the first epoch at or after its upload.
    #[test]
    fn nav_sets_come_at_their_upload_as_with_a_scan_every_epoch() {
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let duration_s = 8.0 * 3600.0;
        let store = nominal_ephemerides(start, duration_s).unwrap();
        let mut cfg = WorldConfig::with_defaults(5, start, duration_s);
        cfg.epoch_interval_s = 60.0;
        let traj = crate::trajectory::Static::new(start, duration_s, default_rover_site(), 0.3);
        let world = World::new(cfg, store.clone(), Box::new(traj)).unwrap();
        let sats: Vec<SatId> = store.satellites().collect();
        let mut sent = BTreeSet::new();
        let (mut later, mut epochs) = (0, 0);
        for ep in world {
            let mut expected = Vec::new();
            for &sat in &sats {
                for eph in store.sets_of(sat) {
                    if upload_time(eph) <= ep.t && sent.insert((sat, eph.toe.nanos())) {
                        expected.push((sat, eph.toe, eph.iode));
                    }
                }
            }
            let got: Vec<_> = ep.nav.iter().map(|n| (n.sat, n.toe, n.iode)).collect();
            assert_eq!(got, expected, "at {:?}", ep.t);
            later += if ep.t > start { got.len() } else { 0 };
            epochs += 1;
        }
        assert_eq!(epochs, 481);
        assert!(later > 50, "only {later} sets uploaded after the first epoch");
        assert_eq!(sent.len(), store.len(), "every set was sent");
    }
}
