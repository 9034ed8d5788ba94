//! The built-in default GPS constellation: nominal slots turned into broadcast ephemerides.
//!
//! # Slots
//! The 24 baseline slots are transcribed from the GPS SPS Performance Standard, 4th ed.
//! (Sept 2008), Table 3.2-1 ([`BASELINE_24_SLOTS`]): right ascension of the ascending node
//! (RAAN) and argument of latitude `u` at the table's reference epoch, 1993-07-01 00:00:00 UTC
//! (= 00:00:09 GPS, GPS − UTC = 9 s from that date), a = 26,559.7 km, i = 55°, e = 0.
//! Today's constellation flies ~31 satellites, so [`default_slots`] adds seven:
//! - the three *expandable* slots of SPS PS 2008 §3.2.1 (B1, D2, F2) are expanded into a fore
//!   and an aft position each, placed ±[`EXPANDED_HALF_SPACING_DEG`] in argument of latitude
//!   around the baseline slot (the PS 2008 Table 3.2-2 geometry, constructed here rather than
//!   transcribed: the exact Table 3.2-2 values are not in `../shared/data`), 24 → 27;
//! - four auxiliary (spare) satellites in planes A, C, E and B, each at the middle of the
//!   largest gap in argument of latitude of its plane, 27 → 31.
//!
//! PRNs are assigned 1–31 in the order of [`default_slots`]: the 24 baseline slots A1…F4
//! (an expanded slot keeps its baseline PRN for its fore position), then B1A, D2A, F2A, then
//! the spares A, C, E, B. The assignment is the project's, not the real one.
//!
//! # Orbits
//! The slot's mean elements are propagated from the table epoch to the start of the
//! scenario day (GPS-day anchor) with J2 secular rates (Vallado, *Fundamentals of
//! Astrodynamics*, 4th ed., eq. 9-41): Ω̇ = −3/2·n·J2·(R/p)²·cos i,
//! ω̇ = 3/4·n·J2·(R/p)²·(5cos²i − 1), Ṁ − n = 3/4·n·J2·(R/p)²·√(1−e²)·(3cos²i − 1), with the
//! mean motion chosen for the GPS repeat ground track (two orbits per (ω_e − Ω̇) revolution).
//! RAAN is turned into an Earth-fixed node longitude with the Greenwich mean sidereal angle
//! of the table epoch (IAU 1982 linear form, Meeus *Astronomical Algorithms* eq. 12.4).
//! Each satellite gets a deterministic eccentricity in [0.002, 0.02] and argument of perigee.
//! From the anchor the orbit is integrated numerically (RK4, 30 s) in a non-rotating frame
//! under central gravity + J2 (Montenbruck & Gill, *Satellite Orbits*, eq. 3.30–3.33, zonal
//! n = 2 term). That integrated orbit is the "control segment's" orbit.
//!
//! # Broadcast sets
//! Every 2 h (toe on even GPS hours) a new IS-GPS-200 LNAV set is *fitted* by Gauss–Newton
//! least squares to the integrated orbit over its 4 h fit interval, as the Control Segment
//! does (all 15 orbit parameters, including Ω̇, Δn, IDOT and the six harmonic terms, which
//! therefore absorb the J2 short-period motion and the perigee drift the LNAV model lacks),
//! then quantised to the IS-GPS-200 Table 20-III scale factors. IODE increments by one per
//! issue (a deterministic function of toe, so the same toe always has the same IODE), IODC =
//! IODE (8 LSBs equal, IS-GPS-200 §20.3.4.4), transmission time toe − 2 h (uploaded ahead),
//! fit interval 4 h, URA index 0 (2.4 m), healthy. The clock is a per-satellite linear
//! polynomial (|a_f0| ≤ 4e-4 s, |a_f1| ≤ 1e-11) evaluated at toc = toe; T_GD within ±8 ns.
//!
//! Frames/units: ECEF metres; times are [`GpsTime`].
//!
//! Limitations: J2 only (no luni-solar, solar radiation pressure or higher zonals), mean
//! equals osculating at the anchor (so the mean semi-major axis differs from the repeat value
//! by the J2 short-period term, ≲ 2 km: the ground track drifts ~0.1°/day), no precession,
//! nutation or polar motion, Earth-fixed frame = ITRF ≈ WGS-84. The broadcast sets are exact
//! fits of this orbit; the difference between broadcast and "true" orbits is the orbit-error
//! model's job (`errors/orbit`).

use estimator::models::ephemeris::{kepler_sin_cos, BroadcastEphemeris, EphemerisStore};
use estimator::types::frames::wgs84;
use estimator::types::sat::SatId;
use estimator::types::time::GpsTime;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

/// One row of the SPS PS 2008 Table 3.2-1 transcription: (slot, RAAN deg, u deg).
pub type SlotRow = (&'static str, f64, f64);

/// GPS SPS Performance Standard, 4th edition (September 2008), Table 3.2-1, "Baseline 24-Slot
/// Constellation Slot Assignments as of the Defined Epoch": slot, RAAN (deg), argument of
/// latitude (deg) at 1993-07-01 00:00:00 UTC. Checked against
/// `../shared/data/gps_nominal_24slot_SPS_PS_2008.csv` by a test.
pub const BASELINE_24_SLOTS: [SlotRow; 24] = [
    ("A1", 272.847, 268.126),
    ("A2", 272.847, 161.786),
    ("A3", 272.847, 11.676),
    ("A4", 272.847, 41.806),
    ("B1", 332.847, 80.956),
    ("B2", 332.847, 173.336),
    ("B3", 332.847, 309.976),
    ("B4", 332.847, 204.376),
    ("C1", 32.847, 111.876),
    ("C2", 32.847, 11.796),
    ("C3", 32.847, 339.666),
    ("C4", 32.847, 241.556),
    ("D1", 92.847, 135.226),
    ("D2", 92.847, 265.446),
    ("D3", 92.847, 35.156),
    ("D4", 92.847, 167.356),
    ("E1", 152.847, 197.046),
    ("E2", 152.847, 302.596),
    ("E3", 152.847, 66.066),
    ("E4", 152.847, 333.686),
    ("F1", 212.847, 238.886),
    ("F2", 212.847, 345.226),
    ("F3", 212.847, 105.206),
    ("F4", 212.847, 135.346),
];

/// Nominal semi-major axis of the table, m (SPS PS 2008 §3.2.1).
pub const NOMINAL_A_M: f64 = 26_559_700.0;
/// Nominal inclination, deg (SPS PS 2008 §3.2.1).
pub const NOMINAL_INCLINATION_DEG: f64 = 55.0;
/// Half the along-track spacing of an expanded slot's fore/aft pair, deg of argument of
/// latitude (constructed; see the module docs).
pub const EXPANDED_HALF_SPACING_DEG: f64 = 14.0;
/// Slots expanded into fore/aft pairs (SPS PS 2008 §3.2.1).
pub const EXPANDABLE_SLOTS: [&str; 3] = ["B1", "D2", "F2"];
/// Planes that receive one auxiliary (spare) satellite, in PRN order.
pub const SPARE_PLANES: [char; 4] = ['A', 'C', 'E', 'B'];

/// Time between broadcast issues, s (toe on even hours).
pub const ISSUE_INTERVAL_S: f64 = 7200.0;
/// Curve-fit interval of every set, s.
pub const FIT_INTERVAL_S: f64 = 14_400.0;
/// How far ahead of toe a set is uploaded and first transmitted, s.
pub const UPLOAD_LEAD_S: f64 = 7200.0;
/// URA for URA index 0, m (IS-GPS-200 §20.3.3.3.1.3).
pub const URA_INDEX0_M: f64 = 2.4;

const INTEGRATION_STEP_S: f64 = 30.0;
const FIT_SAMPLE_S: f64 = 600.0;
const SECONDS_PER_DAY: i64 = 86_400;

/// A satellite of the built-in constellation and its nominal slot.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotAssignment {
    /// Satellite (PRN assigned as documented in the module docs).
    pub sat: SatId,
    /// Slot name: baseline `A1`…`F4`, expanded `B1F`/`B1A`, spare `A-spare`.
    pub slot: String,
    /// RAAN at the table epoch, deg.
    pub raan_deg: f64,
    /// Argument of latitude at the table epoch, deg.
    pub u_deg: f64,
}

/// Why the constellation could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConstellationError {
    /// The requested span is not a positive finite duration.
    #[error("constellation duration must be positive and finite, got {duration_s} s")]
    InvalidDuration {
        /// The offending duration, s.
        duration_s: f64,
    },
    /// The RINEX navigation file of the scenario could not be read.
    #[error("{}: {message}", path.display())]
    Rinex {
        /// The file.
        path: std::path::PathBuf,
        /// The reader's message.
        message: String,
    },
    /// The least-squares fit of a broadcast set did not reach the required accuracy.
    #[error("broadcast fit for {sat} at toe {toe} did not converge (rms {rms_m:.3} m)")]
    FitFailed {
        /// Satellite.
        sat: SatId,
        /// Reference time of the failed set.
        toe: GpsTime,
        /// Final fit RMS, m.
        rms_m: f64,
    },
}

/// The 31 satellites of the default constellation, PRN 1–31 in the documented order.
pub fn default_slots() -> Vec<SlotAssignment> {
    let mut out: Vec<SlotAssignment> = Vec::with_capacity(31);
    let mut aft = Vec::new();
    for &(name, raan, u) in BASELINE_24_SLOTS.iter() {
        if EXPANDABLE_SLOTS.contains(&name) {
            out.push(slot(0, &format!("{name}F"), raan, u + EXPANDED_HALF_SPACING_DEG));
            aft.push((format!("{name}A"), raan, u - EXPANDED_HALF_SPACING_DEG));
        } else {
            out.push(slot(0, name, raan, u));
        }
    }
    for (name, raan, u) in aft {
        out.push(slot(0, &name, raan, u));
    }
    for plane in SPARE_PLANES {
        let in_plane: Vec<&SlotAssignment> = out.iter().filter(|s| s.slot.starts_with(plane)).collect();
        let raan = in_plane.first().map_or(0.0, |s| s.raan_deg);
        let mut us: Vec<f64> = in_plane.iter().map(|s| s.u_deg.rem_euclid(360.0)).collect();
        us.sort_by(f64::total_cmp);
        // Largest gap (including the wrap-around one) and its middle.
        let mut best = (0.0, 0.0);
        for (k, &u0) in us.iter().enumerate() {
            let u1 = if k + 1 < us.len() { us[k + 1] } else { us[0] + 360.0 };
            if u1 - u0 > best.0 {
                best = (u1 - u0, u0 + 0.5 * (u1 - u0));
            }
        }
        out.push(slot(0, &format!("{plane}-spare"), raan, best.1.rem_euclid(360.0)));
    }
    for (k, s) in out.iter_mut().enumerate() {
        // k < 31, always a valid GPS PRN.
        s.sat = SatId::gps(k as u8 + 1).unwrap_or_else(|| unreachable!());
    }
    out
}

fn slot(prn: u8, name: &str, raan_deg: f64, u_deg: f64) -> SlotAssignment {
    SlotAssignment {
        sat: SatId::gps(prn.max(1)).unwrap_or_else(|| unreachable!()),
        slot: name.to_string(),
        raan_deg,
        u_deg: u_deg.rem_euclid(360.0),
    }
}

/// Reference epoch of SPS PS 2008 Table 3.2-1 in GPS time (1993-07-01 00:00:00 UTC + 9 s).
pub fn table_epoch() -> GpsTime {
    GpsTime::from_calendar(1993, 7, 1, 0, 0, 9.0)
}

/// Broadcast ephemerides of the default constellation covering `[start, start + duration_s]`:
/// every set with toe (even GPS hours) within 2 h of the span, so a receiver finds a set
/// already transmitted and inside its fit interval at every instant of the span.
///
/// The satellites' fits are independent (each its own orbit and sets, ≈ 3 M instructions a
/// set, 7 % of a default `dgnss run`): they are made on up to two threads, half the
/// satellites each, and stored in the satellites' order, the same store as one by one.
pub fn nominal_ephemerides(start: GpsTime, duration_s: f64) -> Result<EphemerisStore, ConstellationError> {
    let slots = default_slots();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 2);
    let fit_all = |chunk: &[SlotAssignment]| -> Vec<Result<Vec<BroadcastEphemeris>, ConstellationError>> {
        chunk.iter().map(|s| satellite_ephemerides(s, start, duration_s)).collect()
    };
    let fitted = if threads > 1 {
        let (first, second) = slots.split_at(slots.len().div_ceil(2));
        std::thread::scope(|scope| {
            let other = scope.spawn(move || fit_all(second));
            let mut fitted = fit_all(first);
            fitted.extend(other.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)));
            fitted
        })
    } else {
        fit_all(&slots)
    };
    let mut store = EphemerisStore::new();
    for sets in fitted {
        for eph in sets? {
            store.insert(eph);
        }
    }
    Ok(store)
}

/// The broadcast sets of one satellite over a span (see [`nominal_ephemerides`]).
pub fn satellite_ephemerides(
    slot: &SlotAssignment,
    start: GpsTime,
    duration_s: f64,
) -> Result<Vec<BroadcastEphemeris>, ConstellationError> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(ConstellationError::InvalidDuration { duration_s });
    }
    let issue_ns = (ISSUE_INTERVAL_S * 1e9) as i64;
    let half_fit_ns = (0.5 * FIT_INTERVAL_S * 1e9) as i64;
    let first_k = (start.nanos() - half_fit_ns).div_euclid(issue_ns)
        + i64::from((start.nanos() - half_fit_ns).rem_euclid(issue_ns) != 0);
    let end = start.add_seconds(duration_s);
    let last_k = (end.nanos() + half_fit_ns).div_euclid(issue_ns);
    let toe_first = GpsTime::from_nanos(first_k * issue_ns);
    let toe_last = GpsTime::from_nanos(last_k * issue_ns);
    let day_ns = SECONDS_PER_DAY * 1_000_000_000;
    let anchor = GpsTime::from_nanos((toe_first.nanos() - half_fit_ns).div_euclid(day_ns) * day_ns);
    let orbit = IntegratedOrbit::new(slot, anchor, toe_last.add_seconds(0.5 * FIT_INTERVAL_S));
    let clock = SatClock::for_sat(slot.sat);
    (first_k..=last_k)
        .map(|k| {
            let toe = GpsTime::from_nanos(k * issue_ns);
            fit_broadcast(slot.sat, &orbit, &clock, toe, k)
        })
        .collect()
}

/// Per-satellite deterministic pseudo-random number in [0, 1) (SplitMix64 of the PRN and a
/// tag): the constellation does not depend on the scenario seed.
fn unit_hash(sat: SatId, tag: u64) -> f64 {
    let mut z = (u64::from(sat.prn) << 32 ^ tag).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Satellite clock truth: linear polynomial, deterministic per satellite.
#[derive(Debug, Clone, Copy)]
struct SatClock {
    af0_s: f64,
    af1_s_s: f64,
    tgd_s: f64,
}

impl SatClock {
    fn for_sat(sat: SatId) -> Self {
        Self {
            af0_s: (2.0 * unit_hash(sat, 11) - 1.0) * 4.0e-4,
            af1_s_s: (2.0 * unit_hash(sat, 12) - 1.0) * 1.0e-11,
            tgd_s: (2.0 * unit_hash(sat, 13) - 1.0) * 8.0e-9,
        }
    }

    /// a_f0 at `toc` for a polynomial whose epoch is `anchor` (continuous across issues).
    fn af0_at(&self, toc: GpsTime, anchor: GpsTime) -> f64 {
        self.af0_s + self.af1_s_s * toc.seconds_since(anchor)
    }
}

/// J2 secular rates (rad/s) for mean elements (Vallado eq. 9-41): (Ω̇, ω̇, Ṁ − n).
fn j2_rates(a_m: f64, e: f64, i_rad: f64) -> (f64, f64, f64) {
    let n = (wgs84::GM_M3_S2 / a_m.powi(3)).sqrt();
    let p = a_m * (1.0 - e * e);
    let k = n * wgs84::J2 * (wgs84::A_M / p).powi(2);
    let c2 = i_rad.cos().powi(2);
    (-1.5 * k * i_rad.cos(), 0.75 * k * (5.0 * c2 - 1.0), 0.75 * k * (1.0 - e * e).sqrt() * (3.0 * c2 - 1.0))
}

/// Greenwich mean sidereal angle, rad (IAU 1982 linear form, Meeus eq. 12.4), with UT1 taken
/// as the GPS calendar time (the ≤ 1 min difference is irrelevant for a nominal geometry).
fn gmst_rad(t: GpsTime) -> f64 {
    // JD of the GPS epoch 1980-01-06 00:00 is 2444244.5.
    let jd = 2_444_244.5 + t.seconds() / 86_400.0;
    (280.460_618_37 + 360.985_647_366_29 * (jd - 2_451_545.0)).to_radians().rem_euclid(TAU)
}

/// Position and velocity from Keplerian elements in the frame the angles refer to.
fn elements_to_state(a: f64, e: f64, i: f64, raan: f64, argp: f64, m: f64) -> (Vector3<f64>, Vector3<f64>) {
    let mut ea = m;
    for _ in 0..30 {
        ea -= (ea - e * ea.sin() - m) / (1.0 - e * ea.cos());
    }
    let nu = ((1.0 - e * e).sqrt() * ea.sin()).atan2(ea.cos() - e);
    let p = a * (1.0 - e * e);
    let r = a * (1.0 - e * ea.cos());
    let h = (wgs84::GM_M3_S2 / p).sqrt();
    let pos_pf = Vector3::new(r * nu.cos(), r * nu.sin(), 0.0);
    let vel_pf = Vector3::new(-h * nu.sin(), h * (e + nu.cos()), 0.0);
    let rot = rot3(raan) * rot1(i) * rot3(argp);
    (rot * pos_pf, rot * vel_pf)
}

fn rot3(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn rot1(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Osculating elements (a, e, i, Ω, ω, M) from a state (Vallado algorithm 9, RV2COE).
fn state_to_elements(r: &Vector3<f64>, v: &Vector3<f64>) -> [f64; 6] {
    let mu = wgs84::GM_M3_S2;
    let h = r.cross(v);
    let node = Vector3::z().cross(&h);
    let rn = r.norm();
    let ev = ((v.norm_squared() - mu / rn) * r - r.dot(v) * v) / mu;
    let e = ev.norm();
    let a = 1.0 / (2.0 / rn - v.norm_squared() / mu);
    let i = (h.z / h.norm()).acos();
    let raan = node.y.atan2(node.x);
    // Argument of perigee and true anomaly measured in the orbit plane.
    let p_hat = node / node.norm();
    let q_hat = h.cross(&p_hat) / h.norm();
    let argp = ev.dot(&q_hat).atan2(ev.dot(&p_hat));
    let u = r.dot(&q_hat).atan2(r.dot(&p_hat));
    let nu = u - argp;
    let ea = 2.0 * (((1.0 - e) / (1.0 + e)).sqrt() * (0.5 * nu).tan()).atan();
    let m = ea - e * ea.sin();
    [a, e, i, raan, argp, m]
}

/// The control segment's orbit of one satellite: J2 numerical integration from the anchor,
/// sampled every [`FIT_SAMPLE_S`] in a non-rotating frame equal to ECEF at the anchor.
#[derive(Debug, Clone)]
struct IntegratedOrbit {
    anchor: GpsTime,
    /// (position, velocity) in the anchor-frozen inertial frame, every FIT_SAMPLE_S.
    samples: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl IntegratedOrbit {
    fn new(slot: &SlotAssignment, anchor: GpsTime, end: GpsTime) -> Self {
        let sat = slot.sat;
        let i = NOMINAL_INCLINATION_DEG.to_radians();
        let e = 0.002 + 0.018 * unit_hash(sat, 1);
        let argp0 = TAU * unit_hash(sat, 2);
        // Repeat-ground-track mean motion: Ṁ + ω̇ = 2(ω_e − Ω̇), solved by fixed point.
        let mut a = NOMINAL_A_M;
        for _ in 0..20 {
            let (od, wd, md) = j2_rates(a, e, i);
            let n_req = 2.0 * (wgs84::OMEGA_E_RAD_S - od) - wd - md;
            a = (wgs84::GM_M3_S2 / (n_req * n_req)).cbrt();
        }
        let (od, wd, md) = j2_rates(a, e, i);
        let n = (wgs84::GM_M3_S2 / a.powi(3)).sqrt();
        let epoch = table_epoch();
        let dt = anchor.seconds_since(epoch);
        // Earth-fixed node longitude at the table epoch, then its secular motion.
        let node_lon0 = slot.raan_deg.to_radians() - gmst_rad(epoch);
        let node_lon = (node_lon0 + (od - wgs84::OMEGA_E_RAD_S) * dt).rem_euclid(TAU);
        // The table's argument of latitude is taken as the mean argument of latitude
        // ω + M at the epoch (ν ≈ M to O(e), irrelevant for a nominal geometry).
        let u0 = slot.u_deg.to_radians();
        let argp = (argp0 + wd * dt).rem_euclid(TAU);
        let m = (u0 - argp0 + (n + md) * dt).rem_euclid(TAU);
        let (mut r, mut v) = elements_to_state(a, e, i, node_lon, argp, m);
        let steps_per_sample = (FIT_SAMPLE_S / INTEGRATION_STEP_S).round() as usize;
        let n_samples = (end.seconds_since(anchor) / FIT_SAMPLE_S).ceil() as usize + 1;
        let mut samples = Vec::with_capacity(n_samples);
        samples.push((r, v));
        for _ in 1..n_samples {
            for _ in 0..steps_per_sample {
                (r, v) = rk4_step(&r, &v, INTEGRATION_STEP_S);
            }
            samples.push((r, v));
        }
        Self { anchor, samples }
    }

    /// ECEF position at a sample time (must be on the sample grid and covered).
    fn ecef_at(&self, t: GpsTime) -> Option<Vector3<f64>> {
        let dt = t.seconds_since(self.anchor);
        let k = (dt / FIT_SAMPLE_S).round();
        if k < 0.0 || (dt - k * FIT_SAMPLE_S).abs() > 1e-6 {
            return None;
        }
        let (r, _) = self.samples.get(k as usize)?;
        Some(rot3(-wgs84::OMEGA_E_RAD_S * dt) * r)
    }

    /// Inertial state at a sample time, and the frame rotation angle ω_e·(t − anchor).
    fn inertial_at(&self, t: GpsTime) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
        let dt = t.seconds_since(self.anchor);
        let k = (dt / FIT_SAMPLE_S).round();
        if k < 0.0 {
            return None;
        }
        let (r, v) = self.samples.get(k as usize)?;
        Some((*r, *v, wgs84::OMEGA_E_RAD_S * dt))
    }
}

/// Central gravity + J2 acceleration, m/s² (Montenbruck & Gill eq. 3.30–3.33, n = 2).
fn accel_j2(r: &Vector3<f64>) -> Vector3<f64> {
    let rn2 = r.norm_squared();
    let rn = rn2.sqrt();
    let mu_r3 = wgs84::GM_M3_S2 / (rn2 * rn);
    let k = 1.5 * wgs84::J2 * wgs84::A_M * wgs84::A_M / rn2;
    let z2 = r.z * r.z / rn2;
    Vector3::new(
        -mu_r3 * r.x * (1.0 + k * (1.0 - 5.0 * z2)),
        -mu_r3 * r.y * (1.0 + k * (1.0 - 5.0 * z2)),
        -mu_r3 * r.z * (1.0 + k * (3.0 - 5.0 * z2)),
    )
}

fn rk4_step(r: &Vector3<f64>, v: &Vector3<f64>, h: f64) -> (Vector3<f64>, Vector3<f64>) {
    let a1 = accel_j2(r);
    let (r2, v2) = (r + 0.5 * h * v, v + 0.5 * h * a1);
    let a2 = accel_j2(&r2);
    let (r3, v3) = (r + 0.5 * h * v2, v + 0.5 * h * a2);
    let a3 = accel_j2(&r3);
    let (r4, v4) = (r + h * v3, v + h * a3);
    let a4 = accel_j2(&r4);
    (r + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4), v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))
}

const N_PAR: usize = 15;
/// Fit RMS above which a set is rejected, m. The LNAV model lacks the eccentricity-coupled
/// J2 short-period terms (amplitude ∝ e·J2·R²/a), which leave ≈ 30·e m RMS (≤ 0.55 m for
/// e ≤ 0.02); a real Control Segment fit is at the same sub-metre level. 2 m is well above
/// that and far below the km-level misfit of a failed iteration.
const MAX_FIT_RMS_M: f64 = 2.0;

fn params_of(e: &BroadcastEphemeris) -> [f64; N_PAR] {
    [
        e.sqrt_a_sqrt_m,
        e.e,
        e.i0_rad,
        e.omega0_rad,
        e.omega_rad,
        e.m0_rad,
        e.delta_n_rad_s,
        e.omega_dot_rad_s,
        e.idot_rad_s,
        e.cuc_rad,
        e.cus_rad,
        e.crc_m,
        e.crs_m,
        e.cic_rad,
        e.cis_rad,
    ]
}

fn set_params(e: &mut BroadcastEphemeris, p: &[f64; N_PAR]) {
    e.sqrt_a_sqrt_m = p[0];
    e.e = p[1];
    e.i0_rad = p[2];
    e.omega0_rad = p[3];
    e.omega_rad = p[4];
    e.m0_rad = p[5];
    e.delta_n_rad_s = p[6];
    e.omega_dot_rad_s = p[7];
    e.idot_rad_s = p[8];
    e.cuc_rad = p[9];
    e.cus_rad = p[10];
    e.crc_m = p[11];
    e.crs_m = p[12];
    e.cic_rad = p[13];
    e.cis_rad = p[14];
}

/// Parameter scale used for finite differences and column scaling (≈ cm of position each).
const PAR_STEP: [f64; N_PAR] =
    [1e-6, 1e-10, 1e-10, 1e-10, 1e-10, 1e-10, 1e-14, 1e-14, 1e-14, 1e-10, 1e-10, 1e-3, 1e-3, 1e-10, 1e-10];

/// IS-GPS-200 Table 20-III LSBs in SI units (semicircles converted to rad).
const PAR_LSB: [f64; N_PAR] = {
    const SC: f64 = PI;
    [
        1.0 / (1u64 << 19) as f64,
        1.0 / (1u64 << 33) as f64,
        SC / (1u64 << 31) as f64,
        SC / (1u64 << 31) as f64,
        SC / (1u64 << 31) as f64,
        SC / (1u64 << 31) as f64,
        SC / (1u64 << 43) as f64,
        SC / (1u64 << 43) as f64,
        SC / (1u64 << 43) as f64,
        1.0 / (1u64 << 29) as f64,
        1.0 / (1u64 << 29) as f64,
        1.0 / (1u64 << 5) as f64,
        1.0 / (1u64 << 5) as f64,
        1.0 / (1u64 << 29) as f64,
        1.0 / (1u64 << 29) as f64,
    ]
};

fn quantise(x: f64, lsb: f64) -> f64 {
    (x / lsb).round() * lsb
}

fn wrap_pi(x: f64) -> f64 {
    (x + PI).rem_euclid(TAU) - PI
}

/// Fit one broadcast set to the integrated orbit over toe ± 2 h.
fn fit_broadcast(
    sat: SatId,
    orbit: &IntegratedOrbit,
    clock: &SatClock,
    toe: GpsTime,
    issue_k: i64,
) -> Result<BroadcastEphemeris, ConstellationError> {
    let fail = |rms_m: f64| ConstellationError::FitFailed { sat, toe, rms_m };
    let times: Vec<GpsTime> = (0..)
        .map(|j| toe.add_seconds(-0.5 * FIT_INTERVAL_S + j as f64 * FIT_SAMPLE_S))
        .take_while(|t| t.seconds_since(toe) <= 0.5 * FIT_INTERVAL_S + 1e-6)
        .collect();
    let truth: Vec<Vector3<f64>> =
        times.iter().map(|t| orbit.ecef_at(*t)).collect::<Option<_>>().ok_or(fail(f64::NAN))?;

    // Initial guess: osculating elements at toe and J2 mean rates.
    let (r, v, theta) = orbit.inertial_at(toe).ok_or(fail(f64::NAN))?;
    let [a, e, i, raan_in, argp, m] = state_to_elements(&r, &v);
    let (od, wd, md) = j2_rates(a, e, i);
    // Node longitude in ECEF at toe is raan_in − θ; Ω0 = that + ω_e·toe_tow.
    let omega0 = wrap_pi(raan_in - theta + wgs84::OMEGA_E_RAD_S * toe.tow_s());
    let iode = ((issue_k + 11 * i64::from(sat.prn)).rem_euclid(256)) as u16;
    let mut eph = BroadcastEphemeris {
        sat,
        iode,
        iodc: iode,
        toc: toe,
        af0_s: quantise(clock.af0_at(toe, orbit.anchor), 1.0 / (1u64 << 31) as f64),
        af1_s_s: quantise(clock.af1_s_s, 1.0 / (1u64 << 43) as f64),
        af2_s_s2: 0.0,
        toe,
        sqrt_a_sqrt_m: a.sqrt(),
        e,
        i0_rad: i,
        omega0_rad: omega0,
        omega_rad: argp,
        m0_rad: m,
        delta_n_rad_s: wd + md,
        omega_dot_rad_s: od,
        idot_rad_s: 0.0,
        cuc_rad: 0.0,
        cus_rad: 0.0,
        crc_m: 0.0,
        crs_m: 0.0,
        cic_rad: 0.0,
        cis_rad: 0.0,
        tgd_s: quantise(clock.tgd_s, 1.0 / (1u64 << 31) as f64),
        health: 0,
        ura_m: URA_INDEX0_M,
        fit_interval_s: FIT_INTERVAL_S,
        transmit_time: Some(toe.add_seconds(-UPLOAD_LEAD_S)),
    };
    // Residuals truth − model at every time, each evaluation reusing the transcendental
    // results of `memos` (the last unperturbed set's) where its arguments are unchanged.
    let resid = |e: &BroadcastEphemeris, memos: &[PositionMemo]| -> (DVector<f64>, Vec<PositionMemo>) {
        let mut out = DVector::zeros(3 * times.len());
        let mut evaluated = Vec::with_capacity(times.len());
        for (j, (t, p)) in times.iter().zip(&truth).enumerate() {
            let (pos, memo) = fit_position(e, *t, &memos[j]);
            let d = p - pos;
            out.fixed_rows_mut::<3>(3 * j).copy_from(&d);
            evaluated.push(memo);
        }
        (out, evaluated)
    };
    let rms = |r: &DVector<f64>| (r.norm_squared() / times.len() as f64).sqrt();
    let (mut res, mut memos) = resid(&eph, &vec![PositionMemo::default(); times.len()]);
    for _ in 0..12 {
        let p0 = params_of(&eph);
        let mut jac = DMatrix::zeros(3 * times.len(), N_PAR);
        for k in 0..N_PAR {
            let mut pp = p0;
            let mut pm = p0;
            pp[k] += PAR_STEP[k];
            pm[k] -= PAR_STEP[k];
            let mut ep = eph.clone();
            set_params(&mut ep, &pp);
            let (rp, _) = resid(&ep, &memos);
            set_params(&mut ep, &pm);
            let (rm, _) = resid(&ep, &memos);
            // d(model)/d(x_k) with x_k = p_k / step_k: residual = truth − model.
            jac.set_column(k, &((&rm - &rp) * 0.5));
        }
        let svd = jac.svd(true, true);
        let dx = svd.solve(&res, 1e-12).map_err(|_| fail(rms(&res)))?;
        let mut p1 = p0;
        for k in 0..N_PAR {
            p1[k] += dx[k] * PAR_STEP[k];
        }
        set_params(&mut eph, &p1);
        let (new_res, new_memos) = resid(&eph, &memos);
        let improvement = rms(&res) - rms(&new_res);
        res = new_res;
        memos = new_memos;
        if improvement.abs() < 1e-5 {
            break;
        }
    }
    // Keep e ≥ 0 and the angles in their broadcast ranges, then quantise.
    let mut p = params_of(&eph);
    if p[1] < 0.0 {
        p[1] = -p[1];
        p[4] += PI;
        p[5] -= PI;
    }
    for k in [3, 4, 5] {
        p[k] = wrap_pi(p[k]);
    }
    for k in 0..N_PAR {
        p[k] = quantise(p[k], PAR_LSB[k]);
    }
    set_params(&mut eph, &p);
    let final_rms = rms(&resid(&eph, &memos).0);
    if final_rms.is_nan() || final_rms >= MAX_FIT_RMS_M {
        return Err(fail(final_rms));
    }
    Ok(eph)
}

/// One memoized pure function value: the result for the argument whose exact bits are `key`.
#[derive(Debug, Clone, Copy, Default)]
struct Memo<const N: usize, V: Copy + Default> {
    key: Option<[u64; N]>,
    value: V,
}

impl<const N: usize, V: Copy + Default> Memo<N, V> {
    /// `f(args)`, from `self` when it holds the result for the same bits (`−0 ≠ +0`, and a NaN
    /// argument matches only its own bit pattern, for which `f` is deterministic too).
    fn get(&self, args: [f64; N], f: impl FnOnce() -> V) -> (V, Self) {
        let key = args.map(f64::to_bits);
        if self.key == Some(key) {
            return (self.value, *self);
        }
        let value = f();
        (value, Self { key: Some(key), value })
    }
}

/// The transcendental results of one broadcast position evaluation at one time
/// ([`fit_position`]), keyed by their arguments.
#[derive(Debug, Clone, Copy, Default)]
struct PositionMemo {
    /// a → n₀ = √(μ/a³).
    mean_motion: Memo<1, f64>,
    /// (M_k, e) → (cos E_k, ν_k).
    kepler: Memo<2, (f64, f64)>,
    /// 2Φ_k → (sin 2Φ_k, cos 2Φ_k).
    harmonics: Memo<1, (f64, f64)>,
    /// u_k → (sin u_k, cos u_k).
    latitude: Memo<1, (f64, f64)>,
    /// i_k → (sin i_k, cos i_k).
    inclination: Memo<1, (f64, f64)>,
    /// Ω_k → (sin Ω_k, cos Ω_k).
    node: Memo<1, (f64, f64)>,
}

/// The ECEF position of [`BroadcastEphemeris::state_at`] (IS-GPS-200 Table 20-IV), the same
/// floating-point operations on the same operands, with each transcendental function taken
/// from `memo` when its argument has the same bits as there. A Jacobian column of
/// [`fit_broadcast`] perturbs one parameter, which changes only some of the arguments (a
/// harmonic amplitude or the node rate leaves the Kepler solve alone; C_rc and C_rs leave
/// every argument alone), so the columns reuse the unperturbed set's solves. Returns the
/// memo of this evaluation. `kepler_sin_cos` is the estimator's Newton iteration.
fn fit_position(e: &BroadcastEphemeris, t: GpsTime, memo: &PositionMemo) -> (Vector3<f64>, PositionMemo) {
    let a = e.sqrt_a_sqrt_m * e.sqrt_a_sqrt_m;
    let (n0, mean_motion) = memo.mean_motion.get([a], || (wgs84::GM_M3_S2 / (a * a * a)).sqrt());
    let n = n0 + e.delta_n_rad_s;
    let tk = t.seconds_since(e.toe);
    let mk = e.m0_rad + n * tk;
    let ((cek, nu), kepler) = memo.kepler.get([mk, e.e], || {
        let (_, sek, cek) = kepler_sin_cos(e.e, mk);
        let sq = (1.0 - e.e * e.e).sqrt();
        (cek, (sq * sek).atan2(cek - e.e))
    });
    let one_m_ecos = 1.0 - e.e * cek;
    let phi = nu + e.omega_rad;
    let two_phi = 2.0 * phi;
    let ((s2p, c2p), harmonics) = memo.harmonics.get([two_phi], || two_phi.sin_cos());
    let du = e.cus_rad * s2p + e.cuc_rad * c2p;
    let dr = e.crs_m * s2p + e.crc_m * c2p;
    let di = e.cis_rad * s2p + e.cic_rad * c2p;
    let u = phi + du;
    let r = a * one_m_ecos + dr;
    let i = e.i0_rad + di + e.idot_rad_s * tk;
    let ((su, cu), latitude) = memo.latitude.get([u], || u.sin_cos());
    let xp = r * cu;
    let yp = r * su;
    let toe_tow = e.toe.tow_s();
    let omega =
        e.omega0_rad + (e.omega_dot_rad_s - wgs84::OMEGA_E_RAD_S) * tk - wgs84::OMEGA_E_RAD_S * toe_tow;
    let ((so, co), node) = memo.node.get([omega], || omega.sin_cos());
    let ((si, ci), inclination) = memo.inclination.get([i], || i.sin_cos());
    let x = xp * co - yp * ci * so;
    let y = xp * so + yp * ci * co;
    let z = yp * si;
    (Vector3::new(x, y, z), PositionMemo { mean_motion, kepler, harmonics, latitude, inclination, node })
}

/// Default elevation mask, deg.
pub const DEFAULT_ELEVATION_MASK_DEG: f64 = 10.0;

/// `[constellation]` section as written in a scenario file (all keys optional).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstellationSectionRaw {
    /// `"nominal"` (default) or `"rinex"`.
    pub source: Option<String>,
    /// RINEX navigation file (relative to the scenario file); implies `source = "rinex"`.
    pub rinex: Option<std::path::PathBuf>,
    /// Elevation mask, deg, in [0, 90).
    pub elevation_mask_deg: Option<f64>,
}

/// Where the broadcast ephemerides come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ConstellationSource {
    /// The built-in constellation of this module.
    Nominal,
    /// A RINEX navigation file (path as written, resolved by the scenario loader).
    Rinex(std::path::PathBuf),
}

/// Validated `[constellation]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstellationSection {
    /// Ephemeris source.
    pub source: ConstellationSource,
    /// Elevation mask, rad.
    pub elevation_mask_rad: f64,
}

impl Default for ConstellationSection {
    fn default() -> Self {
        Self {
            source: ConstellationSource::Nominal,
            elevation_mask_rad: DEFAULT_ELEVATION_MASK_DEG.to_radians(),
        }
    }
}

impl TryFrom<ConstellationSectionRaw> for ConstellationSection {
    type Error = crate::validation::FieldError;
    fn try_from(raw: ConstellationSectionRaw) -> Result<Self, Self::Error> {
        use crate::validation::FieldError;
        let mask_deg = raw.elevation_mask_deg.unwrap_or(DEFAULT_ELEVATION_MASK_DEG);
        if !(mask_deg.is_finite() && (0.0..90.0).contains(&mask_deg)) {
            return Err(FieldError::new("elevation_mask_deg", format!("{mask_deg} deg is outside [0, 90)")));
        }
        let source = match (raw.source.as_deref(), raw.rinex) {
            (None | Some("nominal"), None) => ConstellationSource::Nominal,
            (None | Some("rinex"), Some(p)) => ConstellationSource::Rinex(p),
            (Some("rinex"), None) => {
                return Err(FieldError::new("rinex", "source = \"rinex\" needs rinex = \"PATH\"".to_string()))
            }
            (Some("nominal"), Some(_)) => {
                return Err(FieldError::new("rinex", "given together with source = \"nominal\"".to_string()))
            }
            (Some(other), _) => {
                return Err(FieldError::new(
                    "source",
                    format!("unknown source {other:?}: expected \"nominal\" or \"rinex\""),
                ))
            }
        };
        Ok(Self { source, elevation_mask_rad: mask_deg.to_radians() })
    }
}

/// The broadcast ephemerides a scenario's `[constellation]` section names, covering
/// `[start, start + duration_s]`: the built-in constellation, or every accepted record of a
/// RINEX navigation file ([`estimator::formats::rinex::nav::NavFile`], corrupt records rejected there),
/// with the file's Klobuchar coefficients when it has them.
pub fn load_ephemerides(
    section: &ConstellationSection,
    start: GpsTime,
    duration_s: f64,
) -> Result<(EphemerisStore, Option<estimator::models::atmosphere::KlobucharParams>), ConstellationError> {
    match &section.source {
        ConstellationSource::Nominal => Ok((nominal_ephemerides(start, duration_s)?, None)),
        ConstellationSource::Rinex(path) => {
            let nav = estimator::formats::rinex::nav::NavFile::read(path)
                .map_err(|e| ConstellationError::Rinex { path: path.clone(), message: e.to_string() })?;
            Ok((nav.to_store(), nav.iono))
        }
    }
}

/// A satellite seen from a site: azimuth and elevation of its broadcast position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Visible {
    /// Satellite.
    pub sat: SatId,
    /// Azimuth, rad clockwise from north in [0, 2π).
    pub az_rad: f64,
    /// Elevation, rad.
    pub el_rad: f64,
}

/// Satellites whose selected broadcast set ([`EphemerisStore::select`]) places them at or
/// above `mask_rad` seen from `site` at `t` (geometric direction at `t`, no light time:
/// enough for visibility), in PRN order. Satellites without a valid set are not visible.
pub fn visible_satellites(
    store: &EphemerisStore,
    site: &estimator::types::frames::Geodetic,
    t: GpsTime,
    mask_rad: f64,
) -> Vec<Visible> {
    let site_ecef = site.to_ecef();
    store
        .satellites()
        .filter_map(|sat| {
            let eph = store.select(sat, t).ok()?;
            let (az_rad, el_rad) =
                estimator::types::frames::azimuth_elevation(site, &site_ecef, &eph.state_at(t).pos_m);
            (el_rad >= mask_rad).then_some(Visible { sat, az_rad, el_rad })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `fit_broadcast` as it was before [`fit_position`] (verbatim): every residual by
    /// `BroadcastEphemeris::state_at`.
    fn reference_fit_broadcast(
        sat: SatId,
        orbit: &IntegratedOrbit,
        clock: &SatClock,
        toe: GpsTime,
        issue_k: i64,
    ) -> Result<BroadcastEphemeris, ConstellationError> {
        let fail = |rms_m: f64| ConstellationError::FitFailed { sat, toe, rms_m };
        let times: Vec<GpsTime> = (0..)
            .map(|j| toe.add_seconds(-0.5 * FIT_INTERVAL_S + j as f64 * FIT_SAMPLE_S))
            .take_while(|t| t.seconds_since(toe) <= 0.5 * FIT_INTERVAL_S + 1e-6)
            .collect();
        let truth: Vec<Vector3<f64>> =
            times.iter().map(|t| orbit.ecef_at(*t)).collect::<Option<_>>().ok_or(fail(f64::NAN))?;

        // Initial guess: osculating elements at toe and J2 mean rates.
        let (r, v, theta) = orbit.inertial_at(toe).ok_or(fail(f64::NAN))?;
        let [a, e, i, raan_in, argp, m] = state_to_elements(&r, &v);
        let (od, wd, md) = j2_rates(a, e, i);
        // Node longitude in ECEF at toe is raan_in − θ; Ω0 = that + ω_e·toe_tow.
        let omega0 = wrap_pi(raan_in - theta + wgs84::OMEGA_E_RAD_S * toe.tow_s());
        let iode = ((issue_k + 11 * i64::from(sat.prn)).rem_euclid(256)) as u16;
        let mut eph = BroadcastEphemeris {
            sat,
            iode,
            iodc: iode,
            toc: toe,
            af0_s: quantise(clock.af0_at(toe, orbit.anchor), 1.0 / (1u64 << 31) as f64),
            af1_s_s: quantise(clock.af1_s_s, 1.0 / (1u64 << 43) as f64),
            af2_s_s2: 0.0,
            toe,
            sqrt_a_sqrt_m: a.sqrt(),
            e,
            i0_rad: i,
            omega0_rad: omega0,
            omega_rad: argp,
            m0_rad: m,
            delta_n_rad_s: wd + md,
            omega_dot_rad_s: od,
            idot_rad_s: 0.0,
            cuc_rad: 0.0,
            cus_rad: 0.0,
            crc_m: 0.0,
            crs_m: 0.0,
            cic_rad: 0.0,
            cis_rad: 0.0,
            tgd_s: quantise(clock.tgd_s, 1.0 / (1u64 << 31) as f64),
            health: 0,
            ura_m: URA_INDEX0_M,
            fit_interval_s: FIT_INTERVAL_S,
            transmit_time: Some(toe.add_seconds(-UPLOAD_LEAD_S)),
        };
        let resid = |e: &BroadcastEphemeris| -> DVector<f64> {
            let mut out = DVector::zeros(3 * times.len());
            for (j, (t, p)) in times.iter().zip(&truth).enumerate() {
                let d = p - e.state_at(*t).pos_m.0;
                out.fixed_rows_mut::<3>(3 * j).copy_from(&d);
            }
            out
        };
        let rms = |r: &DVector<f64>| (r.norm_squared() / times.len() as f64).sqrt();
        let mut res = resid(&eph);
        for _ in 0..12 {
            let p0 = params_of(&eph);
            let mut jac = DMatrix::zeros(3 * times.len(), N_PAR);
            for k in 0..N_PAR {
                let mut pp = p0;
                let mut pm = p0;
                pp[k] += PAR_STEP[k];
                pm[k] -= PAR_STEP[k];
                let mut ep = eph.clone();
                set_params(&mut ep, &pp);
                let rp = resid(&ep);
                set_params(&mut ep, &pm);
                let rm = resid(&ep);
                // d(model)/d(x_k) with x_k = p_k / step_k: residual = truth − model.
                jac.set_column(k, &((&rm - &rp) * 0.5));
            }
            let svd = jac.svd(true, true);
            let dx = svd.solve(&res, 1e-12).map_err(|_| fail(rms(&res)))?;
            let mut p1 = p0;
            for k in 0..N_PAR {
                p1[k] += dx[k] * PAR_STEP[k];
            }
            set_params(&mut eph, &p1);
            let new_res = resid(&eph);
            let improvement = rms(&res) - rms(&new_res);
            res = new_res;
            if improvement.abs() < 1e-5 {
                break;
            }
        }
        // Keep e ≥ 0 and the angles in their broadcast ranges, then quantise.
        let mut p = params_of(&eph);
        if p[1] < 0.0 {
            p[1] = -p[1];
            p[4] += PI;
            p[5] -= PI;
        }
        for k in [3, 4, 5] {
            p[k] = wrap_pi(p[k]);
        }
        for k in 0..N_PAR {
            p[k] = quantise(p[k], PAR_LSB[k]);
        }
        set_params(&mut eph, &p);
        let final_rms = rms(&resid(&eph));
        if final_rms.is_nan() || final_rms >= MAX_FIT_RMS_M {
            return Err(fail(final_rms));
        }
        Ok(eph)
    }

    #[test]
    fn memoized_fit_equals_the_state_at_fit_bit_for_bit() {
        // 6 h: four issues per satellite, 124 fits of 4–6 Gauss–Newton iterations, each
        // with 30 perturbed sets at 25 times.
        let start = GpsTime::from_calendar(2026, 3, 20, 15, 0, 0.0);
        let duration_s = 6.0 * 3600.0;
        let mut compared = 0;
        for slot in default_slots() {
            let new = satellite_ephemerides(&slot, start, duration_s).unwrap();
            // The reference computed on the same orbit and issues as `satellite_ephemerides`.
            let issue_ns = (ISSUE_INTERVAL_S * 1e9) as i64;
            let half_fit_ns = (0.5 * FIT_INTERVAL_S * 1e9) as i64;
            let first_k = (start.nanos() - half_fit_ns).div_euclid(issue_ns)
                + i64::from((start.nanos() - half_fit_ns).rem_euclid(issue_ns) != 0);
            let last_k = (start.add_seconds(duration_s).nanos() + half_fit_ns).div_euclid(issue_ns);
            let day_ns = SECONDS_PER_DAY * 1_000_000_000;
            let anchor = GpsTime::from_nanos((first_k * issue_ns - half_fit_ns).div_euclid(day_ns) * day_ns);
            let end = GpsTime::from_nanos(last_k * issue_ns).add_seconds(0.5 * FIT_INTERVAL_S);
            let orbit = IntegratedOrbit::new(&slot, anchor, end);
            let clock = SatClock::for_sat(slot.sat);
            let old: Vec<BroadcastEphemeris> = (first_k..=last_k)
                .map(|k| {
                    reference_fit_broadcast(slot.sat, &orbit, &clock, GpsTime::from_nanos(k * issue_ns), k)
                })
                .collect::<Result<_, _>>()
                .unwrap();
            // Debug prints every f64 in full (shortest round trip, signed zeros).
            assert_eq!(format!("{new:?}"), format!("{old:?}"), "{:?}", slot.sat);
            compared += new.len();
        }
        assert!(compared >= 31 * 4, "{compared}");
    }

    #[test]
    fn memoized_position_equals_state_at_for_any_memo() {
        // Every single-parameter perturbation the fit makes, at each fit time, evaluated with
        // the unperturbed set's memo, with an unrelated set's memo and with none.
        let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
        let store = nominal_ephemerides(start, 1800.0).unwrap();
        let sets: Vec<&BroadcastEphemeris> =
            store.satellites().filter_map(|s| store.select(s, start).ok()).collect();
        let mut compared = 0;
        for (n, eph) in sets.iter().enumerate() {
            let other = sets[(n + 1) % sets.len()];
            for j in 0..25 {
                let t = eph.toe.add_seconds(-7200.0 + 600.0 * j as f64 + 0.37);
                let (_, base_memo) = fit_position(eph, t, &PositionMemo::default());
                let (_, other_memo) = fit_position(other, t, &PositionMemo::default());
                let p0 = params_of(eph);
                for k in 0..N_PAR {
                    for sign in [-1.0, 0.0, 1.0] {
                        let mut p = p0;
                        p[k] += sign * PAR_STEP[k];
                        let mut e = (*eph).clone();
                        set_params(&mut e, &p);
                        let want = e.state_at(t).pos_m.0;
                        for memo in [&base_memo, &other_memo, &PositionMemo::default()] {
                            let (got, _) = fit_position(&e, t, memo);
                            assert_eq!(
                                got.map(f64::to_bits),
                                want.map(f64::to_bits),
                                "{:?} parameter {k} at {t:?}",
                                eph.sat
                            );
                            compared += 1;
                        }
                    }
                }
            }
        }
        assert!(compared > 100_000, "{compared}");
    }

    #[test]
    fn memo_keys_on_the_bits_of_the_argument() {
        let (s0, m) = Memo::<1, f64>::default().get([0.0], || 0.0f64.sin());
        // −0 equals +0 but has other bits (and sin −0 = −0): not a hit.
        let (s1, _) = m.get([-0.0], || (-0.0f64).sin());
        assert_eq!((s0.to_bits(), s1.to_bits()), (0.0f64.to_bits(), (-0.0f64).to_bits()));
        let (v, _) = m.get([0.0], || unreachable!("a hit must not recompute"));
        assert_eq!(v.to_bits(), s0.to_bits());
    }

    #[test]
    fn default_constellation_has_31_distinct_prns() {
        let slots = default_slots();
        assert_eq!(slots.len(), 31);
        let mut prns: Vec<u8> = slots.iter().map(|s| s.sat.prn).collect();
        prns.dedup();
        assert_eq!(prns, (1..=31).collect::<Vec<u8>>());
        // Every plane holds 5 or 6 satellites.
        for plane in ['A', 'B', 'C', 'D', 'E', 'F'] {
            let n = slots.iter().filter(|s| s.slot.starts_with(plane)).count();
            assert!((5..=6).contains(&n), "plane {plane}: {n}");
        }
    }

    #[test]
    fn j2_rates_are_gps_like() {
        let (od, wd, _) = j2_rates(NOMINAL_A_M, 0.01, NOMINAL_INCLINATION_DEG.to_radians());
        // Published GPS nodal regression ≈ −0.04187°/day = −8.46e-9 rad/s (Vallado Table 9-?);
        // broadcast Ω̇ is −7.5…−8.8e-9 rad/s.
        assert!((-8.8e-9..-7.5e-9).contains(&od), "{od}");
        assert!((3.5e-9..5.5e-9).contains(&wd), "{wd}");
    }

    #[test]
    fn rv_elements_round_trip() {
        let (r, v) = elements_to_state(26.56e6, 0.01, 0.96, 1.0, 2.0, 0.5);
        let el = state_to_elements(&r, &v);
        let want = [26.56e6, 0.01, 0.96, 1.0, 2.0, 0.5];
        assert!((el[0] - want[0]).abs() < 1e-3);
        for k in 1..6 {
            assert!((wrap_pi(el[k] - want[k])).abs() < 1e-9, "{k}: {} vs {}", el[k], want[k]);
        }
    }
}
