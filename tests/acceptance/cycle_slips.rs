//! Carrier cycle slips of the simulated receivers (`sim::errors::slips`): every jump of the
//! carrier is flagged (LLI bit 0) and in the truth ledger, the flags survive the RINEX files,
//! the base's Hatch filter restarts on each, and error-free scenarios have none.

use estimator::formats::rinex::obs::ObsFile;
use estimator::formats::rinex::write::{write_obs, write_obs_v3, ObsHeader};
use estimator::models::ephemeris::EphemerisStore;
use estimator::navigation::corrections::smoothing::{HatchBank, HatchConfig, RestartReason};
use estimator::navigation::corrections::{BaseStation, CorrectionConfig, NoTroposphere};
use estimator::types::frames::GPS_L1_WAVELENGTH_M;
use estimator::types::observation::ReceiverRole;
use estimator::types::sat::SatId;
use sim::scenario::Scenario;
use sim::world::{World, WorldEpoch};
use std::collections::BTreeMap;
use std::path::Path;

/// A parked rover and a base whose signals are weak (rover 26–24 dB-Hz, base 23–21 dB-Hz):
/// both PLLs sit at Kaplan & Hegarty's threshold and slip every minute or two per satellite.
const WEAK: &str = r#"
seed = 18
[time]
duration_s = 400.0
[noise.rover]
cn0_zenith_dbhz = 26.0
cn0_horizon_dbhz = 24.0
cn0_min_dbhz = 15.0
[noise.base]
cn0_zenith_dbhz = 23.0
cn0_horizon_dbhz = 21.0
cn0_min_dbhz = 15.0
"#;

fn world_epochs(text: &str) -> Vec<WorldEpoch> {
    World::from_scenario(&scenario(text)).unwrap().collect()
}

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml_str(text, Path::new("slips.toml")).unwrap()
}

/// λΦ minus every modelled term except the satellite clock: −c·dt^s + λ(N + ½h), whose second
/// difference over 1 s is below a millimetre (a clock polynomial plus the relativistic term)
/// when N + ½h does not change. `with_offset` keeps N + ½h in (so a slip shows), else removes it.
fn carrier_residual_m(e: &WorldEpoch, role: ReceiverRole, sat: SatId, with_offset: bool) -> Option<f64> {
    let obs = if role == ReceiverRole::Base { &e.base } else { &e.rover };
    let o = obs.get(sat)?;
    let l = e.ledger.iter().find(|l| l.receiver == role && l.sat == sat)?;
    let offset = l.ambiguity_cycles as f64 + if l.half_cycle { 0.5 } else { 0.0 };
    let phi = o.carrier_cycles? - if with_offset { 0.0 } else { offset };
    Some(
        phi * GPS_L1_WAVELENGTH_M - l.range_m - l.rx_clock_m + l.iono_m
            - l.tropo_m
            - l.carrier_multipath_m
            - l.carrier_noise_m,
    )
}

#[test]
fn every_carrier_jump_is_flagged_and_recorded_in_the_ledger() {
    let epochs = world_epochs(WEAK);
    let (mut slips, mut half_cycle_flags, mut checked) = (0usize, 0usize, 0usize);
    for role in [ReceiverRole::Base, ReceiverRole::Rover] {
        for w in epochs.windows(3) {
            let obs =
                |e: &WorldEpoch| if role == ReceiverRole::Base { e.base.clone() } else { e.rover.clone() };
            for o in &obs(&w[2]).obs {
                let l = w[2].ledger.iter().find(|l| l.receiver == role && l.sat == o.sat).unwrap();
                if l.slip_half_cycles != 0 {
                    slips += 1;
                    assert!(o.loss_of_lock, "{role:?} {} slip at {} not flagged", o.sat, w[2].t);
                }
                half_cycle_flags += usize::from(o.half_cycle_ambiguous);
                let r: Option<Vec<f64>> =
                    w.iter().map(|e| carrier_residual_m(e, role, o.sat, true)).collect();
                let Some(r) = r else { continue };
                let tracked_on = w.iter().all(|e| obs(e).get(o.sat).is_some());
                let flagged =
                    [&w[1], &w[2]].iter().any(|e| obs(e).get(o.sat).is_some_and(|x| x.loss_of_lock));
                if !tracked_on || flagged {
                    continue;
                }
                // Unflagged: the carrier is continuous (a half cycle is 95 mm).
                let d2 = r[2] - 2.0 * r[1] + r[0];
                assert!(d2.abs() < 0.01, "{role:?} {} unflagged jump {d2} m at {}", o.sat, w[2].t);
                checked += 1;
            }
        }
    }
    assert!(slips > 20, "the weak-signal world slips: {slips}");
    assert!(half_cycle_flags > slips, "every slip leaves a half-cycle ambiguity: {half_cycle_flags}");
    assert!(checked > 1000, "{checked}");
    // The ledger's offset explains every jump: without it the residual is smooth everywhere.
    for role in [ReceiverRole::Base, ReceiverRole::Rover] {
        for w in epochs.windows(3) {
            for sat in (1..=32).filter_map(SatId::gps) {
                let r: Option<Vec<f64>> = w.iter().map(|e| carrier_residual_m(e, role, sat, false)).collect();
                let Some(r) = r else { continue };
                let d2 = r[2] - 2.0 * r[1] + r[0];
                assert!(d2.abs() < 0.01, "{role:?} {sat}: {d2} m not in the ledger at {}", w[2].t);
            }
        }
    }
}

#[test]
fn rinex_files_carry_loss_of_lock_and_half_cycle_bits() {
    let epochs = world_epochs(WEAK);
    let rover: Vec<_> = epochs.iter().map(|e| e.rover.clone()).collect();
    let header = ObsHeader {
        marker_name: "ROVER".into(),
        marker_type: "GROUND_CRAFT".into(),
        approx_position_m: epochs[0].rover_antenna_pos_m,
        interval_s: 1.0,
        program: "dgnss".into(),
        comments: vec![],
    };
    for text in [write_obs(&header, &rover).unwrap(), write_obs_v3(&header, &rover).unwrap()] {
        let f = ObsFile::parse(text.as_bytes(), ReceiverRole::Rover).unwrap();
        let flags = |eps: &[estimator::types::observation::ObservationEpoch]| -> Vec<(bool, bool)> {
            eps.iter().flat_map(|e| e.obs.iter().map(|o| (o.loss_of_lock, o.half_cycle_ambiguous))).collect()
        };
        assert_eq!(flags(&f.epochs), flags(&rover));
        assert!(flags(&rover).iter().any(|&(l, h)| l && h) && flags(&rover).iter().any(|&(l, h)| !l && h));
    }
}

/// The base's carrier smoothing restarts on every flagged slip of a continuing track, and
/// could not see them without the flag: a half-cycle slip (95 mm) is far below its 10 m
/// code–carrier jump threshold.
#[test]
fn base_hatch_filter_restarts_on_every_flagged_slip() {
    let epochs = world_epochs(WEAK);
    let run = |clear_flags: bool| {
        let cfg = CorrectionConfig::default().with_smoothing_iono_aided(false);
        let mut base = BaseStation::new(scenario(WEAK).base.position.to_ecef(), cfg).unwrap();
        let mut ephs = EphemerisStore::new();
        let iono = |_t: estimator::types::time::GpsTime,
                    _g: &estimator::types::frames::Geodetic,
                    _az: f64,
                    _el: f64| 0.0;
        for e in &epochs {
            for n in &e.nav {
                ephs.insert(n.clone());
            }
            let mut obs = e.base.clone();
            if clear_flags {
                obs.obs.iter_mut().for_each(|o| o.loss_of_lock = false);
            }
            base.process_epoch(&obs, &ephs, &iono, &NoTroposphere).unwrap();
        }
        base.counters().smoothing
    };
    let mut expected = 0u64;
    let mut seen: BTreeMap<SatId, estimator::types::time::GpsTime> = BTreeMap::new();
    for (k, e) in epochs.iter().enumerate() {
        for o in &e.base.obs {
            let continuing = k > 0 && seen.get(&o.sat) == Some(&epochs[k - 1].t);
            expected += u64::from(continuing && o.loss_of_lock);
            seen.insert(o.sat, e.t);
        }
    }
    assert!(expected > 10, "{expected} flagged slips on continuing base tracks");
    let flagged = run(false);
    assert_eq!(flagged.loss_of_lock, expected);
    let blind = run(true);
    assert_eq!(blind.loss_of_lock, 0);
    assert_eq!(blind.slips, 0, "the code-carrier threshold cannot see a half-cycle slip");
}

#[test]
fn error_free_scenarios_have_no_slips_and_the_switch_follows_noise() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for name in ["error-free-drive.toml", "error-free-parked.toml"] {
        let sc = Scenario::from_file(&dir.join(name)).unwrap();
        assert!(!sc.errors.enabled.cycle_slips, "{name}");
    }
    let sc = Scenario::from_file(&dir.join("columbia-ave.toml")).unwrap();
    assert!(sc.errors.enabled.cycle_slips);
    let off = WEAK.to_string() + "[errors.enabled]\ncycle_slips = false\n";
    for e in world_epochs(&off) {
        assert!(e.ledger.iter().all(|l| l.slip_half_cycles == 0 && !l.half_cycle));
        assert!(e.base.obs.iter().chain(&e.rover.obs).all(|o| !o.half_cycle_ambiguous));
    }
    let bad = "seed = 1\n[errors.slips]\npll_order = 5\n";
    let e = Scenario::from_toml_str(bad, Path::new("x.toml")).unwrap_err();
    assert_eq!(e.field(), "errors.slips.pll_order");
}

/// Dynamic stress alone: a second-order 3 Hz loop (θ_e = a_LOS/ω0², ω0 = 5.7 rad/s: a
/// line-of-sight acceleration of 0.2 m/s² is already 2.5°) on the street drive, strong
/// signals. It slips while the car brakes, accelerates and turns, never while it cruises or
/// stands (the thermal jitter of a 3 Hz loop at ≥ 39 dB-Hz is ≈ 1°).
#[test]
fn a_narrow_second_order_loop_slips_under_vehicle_dynamics_only() {
    let text = r#"
seed = 5
[time]
duration_s = 400.0
[route]
round_trips = 1
min_duration_s = 400.0
[noise.rover]
pll_bandwidth_hz = 3.0
[errors.slips]
pll_order = 2
"#;
    let epochs = world_epochs(text);
    let (mut slipped, mut dynamic) = (0usize, 0usize);
    for e in &epochs {
        let acc = e.rover_truth.acc_m_s2.0.norm();
        let slips =
            e.ledger.iter().filter(|l| l.receiver == ReceiverRole::Rover && l.slip_half_cycles.abs() >= 1);
        // A half-cycle removal (−1 to an even offset) follows the slip by up to a subframe.
        for l in slips.filter(|l| l.slip_half_cycles != -1 || l.half_cycle) {
            slipped += 1;
            dynamic += usize::from(acc > 0.2);
            assert!(acc > 0.05, "{} slipped at {} with |a| = {acc} m/s²", l.sat, e.t);
        }
    }
    assert!(slipped > 5 && dynamic * 10 >= slipped * 9, "{slipped} slips, {dynamic} under dynamics");
}

/// Every rover track that starts after the first epoch (a satellite rising, leaving a canyon's
/// shadow or coming back after a blockage): its first observation sets LLI bit 0 and bit 1
/// (half-cycle ambiguous until the next preamble), the ledger records no slip (a new track,
/// not a jump of an old one), and its ambiguity is a new draw. Returns the returning tracks:
/// (epoch index, satellite, ambiguity before the break, ambiguity after).
fn check_new_tracks(epochs: &[WorldEpoch]) -> Vec<(usize, SatId, i64, i64)> {
    let ledger = |e: &WorldEpoch, sat: SatId| {
        *e.ledger.iter().find(|l| l.receiver == ReceiverRole::Rover && l.sat == sat).unwrap()
    };
    let mut last_amb: BTreeMap<SatId, i64> = BTreeMap::new();
    let mut returns = Vec::new();
    for (k, e) in epochs.iter().enumerate() {
        for o in &e.rover.obs {
            let l = ledger(e, o.sat);
            let continuing = k > 0 && epochs[k - 1].rover.get(o.sat).is_some();
            if k > 0 && !continuing {
                assert!(o.loss_of_lock, "{} new track at {} without LLI bit 0", o.sat, e.t);
                assert!(o.half_cycle_ambiguous, "{} reacquired at {} without LLI bit 1", o.sat, e.t);
                assert_eq!(l.slip_half_cycles, 0, "{} at {}", o.sat, e.t);
                if let Some(&before) = last_amb.get(&o.sat) {
                    returns.push((k, o.sat, before, l.ambiguity_cycles));
                }
            }
            last_amb.insert(o.sat, l.ambiguity_cycles);
        }
    }
    returns
}

fn fault_scenario(name: &str) -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/faults").join(name);
    Scenario::from_file(&p).unwrap()
}

/// The sky-blockage fault (`scenarios/faults/sky-blockage.toml`: 3 satellites from 240 to
/// 300 s): every satellite cut off ends its track; its first observation after the blockage
/// is a new track (new ambiguity, LLI bits 0 and 1), and the ledger's offset explains the
/// carrier across the break.
#[test]
fn a_sky_blockage_ends_tracks_and_each_return_is_a_new_flagged_track() {
    let sc = fault_scenario("sky-blockage.toml");
    let b = sc.faults.sky_blockage.unwrap();
    let dt = 1.0 / sc.time.gnss_rate_hz;
    let epochs: Vec<WorldEpoch> = World::from_scenario(&sc).unwrap().collect();
    let k_end = (b.end_s / dt).round() as usize;
    let before = &epochs[k_end - (b.end_s - b.start_s) as usize - 1];
    assert!(epochs[k_end - 1].rover.obs.len() <= b.max_satellites);
    let returns = check_new_tracks(&epochs);
    let at_end: Vec<_> = returns.iter().filter(|r| r.0 == k_end).collect();
    let cut = before.rover.obs.len() - b.max_satellites;
    assert!(cut >= 4 && at_end.len() == cut, "{cut} satellites cut, {} returned at the end", at_end.len());
    for &&(_, sat, old, new) in &at_end {
        assert_ne!(old, new, "{sat}: the ambiguity after the blockage is a new one");
    }
    // The ledger's ambiguity and half cycle account for the carrier on both sides.
    for &&(k, sat, _, _) in &at_end {
        let r: Vec<f64> = epochs[k..k + 3]
            .iter()
            .map(|e| carrier_residual_m(e, ReceiverRole::Rover, sat, false).unwrap())
            .collect();
        assert!((r[2] - 2.0 * r[1] + r[0]).abs() < 0.01, "{sat}: {r:?}");
    }
    // The blockage is the rover's: the base keeps its sky.
    assert!(epochs[k_end - 1].base.obs.len() >= before.base.obs.len() - 1);
}

/// A street canyon on the drive: turns swing the canyon's shadow across the sky, so rover
/// satellites drop out and come back; each return is a new, flagged track.
#[test]
fn a_canyon_drive_restarts_every_track_it_blocks() {
    let text = r#"
seed = 7
[time]
duration_s = 600.0
[route]
round_trips = 2
min_duration_s = 600.0
[obstruction]
canyon_elevation_deg = 50.0
"#;
    let epochs = world_epochs(text);
    let returns = check_new_tracks(&epochs);
    assert!(returns.len() >= 5, "{} returns from the canyon's shadow", returns.len());
    assert!(returns.iter().all(|r| r.2 != r.3));
}

/// The blocked satellites come back in RINEX 2 and 3 with LLI bits 0 and 1 set (`1` + `2` =
/// `3` in the LLI column) on their first epoch after the blockage.
#[test]
fn rinex_flags_the_return_after_a_sky_blockage() {
    let sc = fault_scenario("sky-blockage.toml");
    let epochs: Vec<WorldEpoch> = World::from_scenario(&sc).unwrap().collect();
    let returns = check_new_tracks(&epochs);
    let rover: Vec<_> = epochs.iter().map(|e| e.rover.clone()).collect();
    let header = ObsHeader {
        marker_name: "ROVER".into(),
        marker_type: "GROUND_CRAFT".into(),
        approx_position_m: epochs[0].rover_antenna_pos_m,
        interval_s: 1.0,
        program: "dgnss".into(),
        comments: vec![],
    };
    for text in [write_obs(&header, &rover).unwrap(), write_obs_v3(&header, &rover).unwrap()] {
        let f = ObsFile::parse(text.as_bytes(), ReceiverRole::Rover).unwrap();
        assert_eq!(f.epochs.len(), epochs.len());
        for &(k, sat, _, _) in &returns {
            let o = f.epochs[k].get(sat).unwrap();
            assert!(o.loss_of_lock && o.half_cycle_ambiguous, "{sat} at epoch {k}");
        }
        let flagged: Vec<bool> = f.epochs.iter().flat_map(|e| e.obs.iter().map(|o| o.loss_of_lock)).collect();
        let truth: Vec<bool> = rover.iter().flat_map(|e| e.obs.iter().map(|o| o.loss_of_lock)).collect();
        assert_eq!(flagged, truth);
    }
}

/// Carrier smoothing restarts on the return after a blockage shorter than its gap limit
/// (10 s), where only the LLI flag says that the carrier is not continuous: the rover's
/// observations through the estimator's Hatch filter (the product smooths only the base's
/// code; the base is never blocked in the simulator, so the rover's stream stands in for a
/// blocked station). With the flag cleared, the new ambiguity shows as a code–carrier jump
/// of kilometres and restarts it too, but as a slip.
#[test]
fn hatch_smoothing_restarts_on_the_return_after_a_short_blockage() {
    let text = r#"
seed = 18
[time]
duration_s = 200.0
[faults]
sky_blockage = { start_s = 100.0, end_s = 104.0, max_satellites = 3 }
"#;
    let epochs = world_epochs(text);
    let returns = check_new_tracks(&epochs);
    let at_end: Vec<SatId> = returns.iter().filter(|r| r.0 == 104).map(|r| r.1).collect();
    assert!(at_end.len() >= 4, "{at_end:?}");
    let run = |clear_flags: bool| {
        let mut bank = HatchBank::new(HatchConfig {
            tau_s: 100.0,
            max_gap_s: 10.0,
            slip_threshold_m: 10.0,
            iono_aided: false,
        });
        let mut at_return = BTreeMap::new();
        for (k, e) in epochs.iter().enumerate() {
            for o in &e.rover.obs {
                let lli = o.loss_of_lock && !clear_flags;
                let carrier_m = o.carrier_cycles.map(|c| c * GPS_L1_WAVELENGTH_M);
                let s = bank.update(o.sat, e.t, o.pseudorange_m, carrier_m, lli, 0.0);
                if k == 104 {
                    at_return.insert(o.sat, s.restart);
                }
            }
        }
        at_return
    };
    let flagged = run(false);
    for sat in &at_end {
        assert_eq!(flagged[sat], Some(RestartReason::LossOfLock), "{sat}");
    }
    assert_eq!(flagged.values().filter(|r| r.is_some()).count(), at_end.len(), "{flagged:?}");
    let blind = run(true);
    for sat in &at_end {
        assert_eq!(blind[sat], Some(RestartReason::Slip), "{sat}");
    }
}
