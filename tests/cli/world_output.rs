//! `dgnss simulate` files: written atomically with the documented columns, one row per
//! observation / ledger entry / epoch, consistent with each other.

use dgnss::world_output::{write_run, CLOCKS_HEADER, ERRORS_HEADER, OBSERVATIONS_HEADER, TRUTH_HEADER};
use estimator::types::time::GpsTime;
use sim::constellation::nominal_ephemerides;
use sim::trajectory::Static;
use sim::world::{default_rover_site, World, WorldConfig};

/// Bound on the standalone fix in the rover header vs the true antenna, m: broadcast orbit and
/// clock (SISRE ~1 m), the Klobuchar residual of the world's ionosphere (a few m), multipath
/// and noise, times a PDOP of ~2: ~10 m; 30 m leaves margin yet catches a wrong frame or a
/// missing clock (km).
const MAX_STANDALONE_FIX_ERROR_M: f64 = 30.0;

#[test]
fn simulate_files_have_documented_columns_and_consistent_rows() {
    let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
    let store = nominal_ephemerides(start, 60.0).unwrap();
    let cfg = WorldConfig::with_defaults(3, start, 60.0);
    let traj = Box::new(Static::new(start.add_seconds(-1.0), 62.0, default_rover_site(), 1.0));
    let world = World::new(cfg, store, traj).unwrap();
    let dir = std::env::temp_dir().join(format!("dgnss-world-output-{}", std::process::id()));
    let summary = write_run(world, &dir).unwrap();
    assert_eq!(summary.epochs, 61);
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let (obs, err, truth, clocks) =
        (read("observations.csv"), read("errors.csv"), read("truth.csv"), read("clocks.csv"));
    for (text, header) in
        [(&obs, OBSERVATIONS_HEADER), (&err, ERRORS_HEADER), (&truth, TRUTH_HEADER), (&clocks, CLOCKS_HEADER)]
    {
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(header));
        let ncol = header.split(',').count();
        assert!(lines.all(|l| l.split(',').count() == ncol), "ragged rows under {header}");
    }
    assert_eq!(obs.lines().count(), err.lines().count(), "one ledger row per observation");
    assert_eq!(truth.lines().count(), 62);
    let expected_rows = 61.0 * (summary.base_tracked.0 + summary.rover_tracked.0);
    assert!(((obs.lines().count() - 1) as f64 - expected_rows).abs() < 0.5);
    // No partial files left behind, nav.json parses.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with('.')));
    let nav: serde_json::Value = serde_json::from_str(&read("nav.json")).unwrap();
    assert!(nav["ephemerides"].as_array().unwrap().len() >= 31);
    assert!(summary.sisre_rms_m > 0.0 && summary.sisre_rms_m < 3.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The RINEX 2.11 files of a run read back through the estimator's own readers (validated on
/// real IGS files in rinex_obs_real.rs / rinex_nav_real.rs) give the simulated observations to
/// the files' resolution (F14.3: 0.5 mm, 0.5 mcycle, 0.5 mHz) and broadcast sets whose
/// satellite positions agree to < 1 mm (D19.12 keeps 12 significant digits: 5e-12 relative
/// on √A ≈ 5154 √m is 0.3 mm on the radius). The RINEX 3.04 files read back identically to
/// the 2.11 ones; the rover header holds its own fix, not the truth; `truth.csv` holds the
/// antenna.
#[test]
fn rinex_files_round_trip_through_the_readers() {
    use estimator::formats::rinex::nav::NavFile;
    use estimator::formats::rinex::obs::ObsFile;
    use estimator::types::observation::ReceiverRole;
    let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
    let make = || {
        let store = nominal_ephemerides(start, 30.0).unwrap();
        let cfg = WorldConfig::with_defaults(5, start, 30.0);
        let traj = Box::new(Static::new(start.add_seconds(-1.0), 32.0, default_rover_site(), 1.0));
        World::new(cfg, store, traj).unwrap()
    };
    let dir = std::env::temp_dir().join(format!("dgnss-rinex-{}", std::process::id()));
    write_run(make(), &dir).unwrap();
    let base = ObsFile::read(&dir.join("base.obs"), ReceiverRole::Base).unwrap();
    let rover = ObsFile::read(&dir.join("rover.obs"), ReceiverRole::Rover).unwrap();
    assert_eq!(base.marker_name.as_deref(), Some("BASE"));
    assert_eq!(base.obs_types, ["C1", "L1", "D1", "S1"]);
    for (name, v2, role) in
        [("base.rnx", &base, ReceiverRole::Base), ("rover.rnx", &rover, ReceiverRole::Rover)]
    {
        let v3 = ObsFile::read(&dir.join(name), role).unwrap();
        assert_eq!(v3.version, 3.04);
        assert_eq!(v3.obs_types, ["C1C", "L1C", "D1C", "S1C"]);
        assert_eq!(v3.epochs, v2.epochs, "{name} and its RINEX 2.11 twin");
        assert_eq!(v3.approx_position_m, v2.approx_position_m);
    }
    // First epoch of every track: LLI set (5 epochs of a static rover: the first only).
    assert!(rover.epochs[0].obs.iter().all(|o| o.loss_of_lock));
    assert!(rover.epochs[1..].iter().all(|e| e.obs.iter().all(|o| !o.loss_of_lock)));
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let truth_rows: Vec<Vec<f64>> =
        truth.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let col = |name: &str| TRUTH_HEADER.split(',').position(|c| c == name).unwrap();
    let (cx, cy, cz) = (col("ant_x_m"), col("ant_y_m"), col("ant_z_m"));
    let (mut n, mut worst) = (0usize, [0.0f64; 4]);
    let mut nav_sets = Vec::new();
    for (k, e) in make().enumerate() {
        nav_sets.extend(e.nav.iter().cloned());
        let a = e.rover_antenna_pos_m;
        let row = &truth_rows[k];
        assert!(
            (row[cx] - a.x).abs() + (row[cy] - a.y).abs() + (row[cz] - a.z).abs() < 2e-4,
            "truth.csv antenna"
        );
        if k == 0 {
            // The rover header: its own standalone fix (metres off), not the truth.
            let p = rover.approx_position_m.expect("rover APPROX POSITION XYZ");
            let off_m = (p.0 - a.0).norm();
            println!("rover header position {off_m:.2} m from the true antenna");
            assert!(off_m > 1e-2 && off_m < MAX_STANDALONE_FIX_ERROR_M, "{off_m}");
        }
        for (sim_ep, file) in [(&e.base, &base), (&e.rover, &rover)] {
            let got = &file.epochs[k];
            assert_eq!(got.t, sim_ep.t);
            assert_eq!(got.obs.len(), sim_ep.obs.len(), "satellites at epoch {k}");
            for (a, b) in sim_ep.obs.iter().zip(&got.obs) {
                assert_eq!(a.sat, b.sat);
                let d = |x: Option<f64>, y: Option<f64>| (x.unwrap() - y.unwrap()).abs();
                let diffs = [
                    (a.pseudorange_m - b.pseudorange_m).abs(),
                    d(a.carrier_cycles, b.carrier_cycles),
                    d(a.doppler_hz, b.doppler_hz),
                    d(a.cn0_dbhz, b.cn0_dbhz),
                ];
                for (w, x) in worst.iter_mut().zip(diffs) {
                    *w = w.max(x);
                }
                n += 1;
            }
        }
    }
    println!(
        "{n} observations; worst |Δ| C1 {:.1e} m, L1 {:.1e} cyc, D1 {:.1e} Hz, S1 {:.1e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(n > 500);
    assert!(worst.iter().all(|w| *w <= 5.0e-4 + 1e-9), "round-trip differences {worst:?}");

    let nav = NavFile::read(&dir.join("brdc.nav")).unwrap();
    let nav3 = NavFile::read(&dir.join("brdc.rnx")).unwrap();
    assert_eq!(nav3.version, 3.04);
    assert_eq!((&nav3.ephemerides, &nav3.iono), (&nav.ephemerides, &nav.iono), "brdc.rnx vs brdc.nav");
    assert!(
        nav.rejected.is_empty(),
        "screening rejected {:?}",
        nav.rejected.iter().map(|r| &r.reason).collect::<Vec<_>>()
    );
    assert_eq!(nav.ephemerides.len(), nav_sets.len());
    let k = nav.iono.expect("ION ALPHA/BETA");
    let k0 = World::new(
        WorldConfig::with_defaults(5, start, 30.0),
        nominal_ephemerides(start, 30.0).unwrap(),
        Box::new(Static::new(start, 30.0, default_rover_site(), 1.0)),
    )
    .unwrap()
    .klobuchar();
    for i in 0..4 {
        assert!((k.alpha[i] - k0.alpha[i]).abs() <= 5e-5 * k0.alpha[i].abs() + 1e-30, "alpha{i}");
        assert!((k.beta[i] - k0.beta[i]).abs() <= 5e-5 * k0.beta[i].abs() + 1e-30, "beta{i}");
    }
    let mut worst_m = 0.0f64;
    for (a, b) in nav_sets.iter().zip(&nav.ephemerides) {
        assert_eq!(
            (a.sat, a.iode, a.iodc, a.toe, a.toc, a.health),
            (b.sat, b.iode, b.iodc, b.toe, b.toc, b.health)
        );
        for dt in [-3600.0, 0.0, 3600.0] {
            let (sa, sb) = (a.state_at(a.toe.add_seconds(dt)), b.state_at(a.toe.add_seconds(dt)));
            worst_m = worst_m
                .max((*sa.pos_m - *sb.pos_m).norm())
                .max(299_792_458.0 * (sa.clock_s - sb.clock_s).abs());
        }
    }
    println!("{} broadcast sets; worst position/clock difference {worst_m:.1e} m", nav_sets.len());
    assert!(worst_m < 1e-3, "broadcast sets differ by {worst_m} m after the round trip");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Environment variable naming a Python interpreter that has georinex (an independent RINEX
/// reader); `.ci/run` installs one (`scripts/rinex_independent_check.requirements.txt`).
const CHECK_PYTHON_VAR: &str = "DGNSS_RINEX_CHECK_PYTHON";

/// Every RINEX file `dgnss simulate` writes (observations 2.11 and 3.04, navigation 2.11 and
/// 3.04) read by an independent reader (georinex, via `scripts/rinex_independent_check.py`)
/// gives what the project's readers give: epochs, first/last epoch, the satellites and
/// observables of the first epoch, each satellite's IODEs and √A.
#[test]
fn independent_reader_agrees_with_ours() {
    use estimator::formats::rinex::{nav::NavFile, obs::ObsFile};
    use estimator::types::observation::ReceiverRole;
    let Some(python) = std::env::var_os(CHECK_PYTHON_VAR) else {
        println!("SKIPPED: {CHECK_PYTHON_VAR} not set (no independent RINEX reader installed)");
        return;
    };
    let start = GpsTime::from_calendar(2026, 3, 20, 18, 0, 0.0);
    let store = nominal_ephemerides(start, 60.0).unwrap();
    let cfg = WorldConfig::with_defaults(3, start, 60.0);
    let traj = Box::new(Static::new(start.add_seconds(-1.0), 62.0, default_rover_site(), 1.0));
    let world = World::new(cfg, store, traj).unwrap();
    let dir = std::env::temp_dir().join(format!("dgnss-independent-{}", std::process::id()));
    write_run(world, &dir).unwrap();
    let obs_files = ["base.obs", "rover.obs", "base.rnx", "rover.rnx"];
    let nav_files = ["brdc.nav", "brdc.rnx"];
    let paths: Vec<String> =
        obs_files.iter().chain(&nav_files).map(|f| dir.join(f).to_str().unwrap().to_string()).collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/rinex_independent_check.py");
    let out = std::process::Command::new(python).arg(script).args(&paths).output().unwrap();
    assert!(out.status.success(), "independent reader failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (f, p) in obs_files.iter().zip(&paths) {
        let theirs = &v[p];
        let ours = ObsFile::read(std::path::Path::new(p), ReceiverRole::Rover).unwrap();
        assert_eq!(theirs["epochs"].as_u64().unwrap() as usize, ours.epochs.len(), "{f}: epochs");
        let iso = |t: GpsTime| {
            let (y, mo, d, h, mi, s) = t.to_calendar();
            format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{:02}", s.floor() as u32)
        };
        assert_eq!(theirs["first"], iso(ours.epochs[0].t), "{f}: first epoch");
        assert_eq!(theirs["last"], iso(ours.epochs[ours.epochs.len() - 1].t), "{f}: last epoch");
        let first = &ours.epochs[0];
        let sats: Vec<String> = first.obs.iter().map(|o| o.sat.to_string()).collect();
        let their_sats: Vec<String> =
            theirs["sats"].as_array().unwrap().iter().map(|s| s.as_str().unwrap().to_string()).collect();
        assert_eq!(their_sats, sats, "{f}: satellites of the first epoch");
        for o in &first.obs {
            let t = &theirs["values"][o.sat.to_string()];
            let close = |a: f64, key: &str| {
                let b = t[key].as_f64().unwrap_or(f64::NAN);
                assert!((a - b).abs() < 1e-6, "{f} {} {key}: ours {a}, theirs {b}", o.sat);
            };
            close(o.pseudorange_m, "C1");
            close(o.carrier_cycles.unwrap(), "L1");
            close(o.doppler_hz.unwrap(), "D1");
            close(o.cn0_dbhz.unwrap(), "S1");
        }
    }
    for (f, p) in nav_files.iter().zip(&paths[obs_files.len()..]) {
        let ours = NavFile::read(std::path::Path::new(p)).unwrap();
        let theirs = v[p]["sats"].as_object().unwrap();
        let mut by_sat: std::collections::BTreeMap<String, Vec<(u16, f64)>> = Default::default();
        for e in &ours.ephemerides {
            by_sat.entry(e.sat.to_string()).or_default().push((e.iode, e.sqrt_a_sqrt_m));
        }
        assert_eq!(theirs.len(), by_sat.len(), "{f}: satellites");
        for (sat, sets) in &by_sat {
            let t = &theirs[sat];
            let mut iode: Vec<u64> = sets.iter().map(|s| s.0 as u64).collect();
            iode.sort_unstable();
            let their_iode: Vec<u64> =
                t["iode"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
            assert_eq!(their_iode, iode, "{f} {sat}: IODEs");
            for (_, a) in sets {
                let hit =
                    t["sqrtA"].as_array().unwrap().iter().any(|b| (b.as_f64().unwrap() - a).abs() < 1e-9 * a);
                assert!(hit, "{f} {sat}: sqrt(A) {a} not in the independent reading");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `observations.csv`'s `lli` against the truth ledger of the same run (`errors.csv`, row by
/// row): bit 0 exactly where a track starts (the first epoch's too) or its carrier's offset
/// changed (`slip_half_cycles` ≠ 0), bit 1 wherever the carrier still carries a half cycle
/// (a receiver cannot have resolved a half cycle that is there); and the same digit as the
/// RINEX files. Weak signals (slips every minute or two) and a 4 s sky blockage.
#[test]
fn observations_csv_lli_follows_the_truth_ledger() {
    use estimator::formats::rinex::obs::ObsFile;
    use estimator::types::observation::ReceiverRole;
    let text = r#"
seed = 18
[time]
duration_s = 300.0
[noise.rover]
cn0_zenith_dbhz = 26.0
cn0_horizon_dbhz = 24.0
cn0_min_dbhz = 15.0
[noise.base]
cn0_zenith_dbhz = 23.0
cn0_horizon_dbhz = 21.0
cn0_min_dbhz = 15.0
[faults]
sky_blockage = { start_s = 100.0, end_s = 104.0, max_satellites = 3 }
"#;
    let sc = sim::scenario::Scenario::from_toml_str(text, std::path::Path::new("lli.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("dgnss-lli-{}", std::process::id()));
    write_run(World::from_scenario(&sc).unwrap(), &dir).unwrap();
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let (obs, err) = (read("observations.csv"), read("errors.csv"));
    let col = |header: &str, name: &str| header.split(',').position(|c| c == name).unwrap();
    let lli_c = col(OBSERVATIONS_HEADER, "lli");
    let (slip_c, half_c) = (col(ERRORS_HEADER, "slip_half_cycles"), col(ERRORS_HEADER, "half_cycle"));
    let mut seen: std::collections::BTreeMap<(String, String), String> = Default::default();
    let mut prev_t = String::new();
    let mut last_t = String::new();
    let (mut counts, mut rows) = ([0usize; 4], Vec::new());
    for (o, e) in obs.lines().skip(1).zip(err.lines().skip(1)) {
        let (o, e): (Vec<&str>, Vec<&str>) = (o.split(',').collect(), e.split(',').collect());
        assert_eq!(o[..3], e[..3], "observations.csv and errors.csv rows in the same order");
        if o[0] != last_t {
            prev_t = std::mem::replace(&mut last_t, o[0].to_string());
        }
        let lli: u8 = o[lli_c].parse().unwrap();
        let key = (o[1].to_string(), o[2].to_string());
        let new_track = seen.get(&key) != Some(&prev_t);
        let slip: i64 = e[slip_c].parse().unwrap();
        assert_eq!(lli & 1 == 1, new_track || slip != 0, "bit 0 of {o:?} against {e:?}");
        if e[half_c] == "1" {
            assert_eq!(lli & 2, 2, "a half cycle in the carrier unflagged: {o:?}");
        }
        seen.insert(key, o[0].to_string());
        counts[usize::from(lli)] += 1;
        rows.push((o[1].to_string(), lli));
    }
    assert_eq!(obs.lines().count(), err.lines().count());
    assert!(counts.iter().all(|&n| n > 5), "every LLI value occurs: {counts:?}");
    // The RINEX files carry the same digit, observation by observation.
    let mut from_rinex = Vec::new();
    let files = [
        ObsFile::read(&dir.join("base.obs"), ReceiverRole::Base).unwrap(),
        ObsFile::read(&dir.join("rover.obs"), ReceiverRole::Rover).unwrap(),
    ];
    for k in 0..files[0].epochs.len() {
        for (f, r) in files.iter().zip(["base", "rover"]) {
            for o in &f.epochs[k].obs {
                from_rinex
                    .push((r.to_string(), u8::from(o.loss_of_lock) | u8::from(o.half_cycle_ambiguous) << 1));
            }
        }
    }
    assert_eq!(rows, from_rinex);
    let _ = std::fs::remove_dir_all(&dir);
}
