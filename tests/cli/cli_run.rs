//! `dgnss run` end to end on a shortened copy of the default scenario: the table, the files,
//! and `summary.json` with the documented keys (issue 8 interface); and `dgnss process` on
//! recorded files: the round trip through `dgnss simulate`'s RINEX, the GEONET pair against
//! its reference coordinate, the Spirent drive against its truth (PVA and, with an IMU record
//! synthesised by `dgnss imu-from-motion`, the INS), and one-line errors on bad input.

use crate::common;

use crate::bin::dgnss;
use dgnss::solution_files::read_pos;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dgnss-cli-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default scenario shortened to 700 s: the keys and
/// files do not depend on the length.
fn short_scenario(dir: &std::path::Path) -> PathBuf {
    let text = dgnss::run::DEFAULT_SCENARIO_TOML.replace("duration_s = 1800.0", "duration_s = 700.0");
    assert!(text.contains("duration_s = 700.0"), "default scenario no longer has duration_s = 1800.0");
    let p = dir.join("short.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn run_writes_summary_with_documented_keys_and_figures() {
    let dir = tmp("ok");
    let sc = short_scenario(&dir);
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("Horizontal error") && stdout.contains("SAE J2945/1"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["scenario", "seed", "latency_s", "gamma", "epochs", "filters"] {
        assert!(v.get(k).is_some(), "summary.json lacks {k}");
    }
    for f in ["pva", "ins"] {
        let fs = &v["filters"][f];
        for axis in ["horizontal", "vertical"] {
            for k in [
                "mean_m",
                "std_m",
                "max_m",
                "p68_m",
                "p95_m",
                "within_1m_pct",
                "within_1_5m_pct",
                "within_2m_pct",
                "within_3m_pct",
            ] {
                assert!(fs[axis][k].is_number(), "filters.{f}.{axis}.{k} missing");
            }
        }
        for k in ["sae_j2945_pass", "nees_mean", "used_pct"] {
            assert!(fs.get(k).is_some(), "filters.{f}.{k} missing");
        }
    }
    // Warm-up = min(L = 500 s, half the run) = 350 s, so epochs 351..=700 are analysed.
    assert_eq!(v["epochs"], 350);
    for f in ["epochs.csv", "histogram_horizontal.png", "trajectory.png", "error_time.png"] {
        assert!(out.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} missing");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_bad_flags_are_one_line_exit_2() {
    for args in
        [vec!["run", "--latency", "-5"], vec!["run", "--gamma", "0"], vec!["run", "/no/such/scenario.toml"]]
    {
        let o = Command::new(env!("CARGO_BIN_EXE_dgnss")).args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

/// One chain, no second implementation: `dgnss simulate` then `dgnss process` on its RINEX
/// and IMU log gives, epoch by epoch, the solutions of `dgnss run` on the same scenario, PVA
/// and INS, within 1 mm (the files carry the world's observables at their own resolution;
/// the `.pos` format's 0.1 mm is what remains).
#[test]
fn process_on_simulated_rinex_reproduces_run() {
    let dir = tmp("roundtrip");
    let sc = short_scenario(&dir);
    let (run_out, sim_out, proc_out) = (dir.join("run"), dir.join("sim"), dir.join("proc"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let o = dgnss(&["run", &s(&sc), "--out", &s(&run_out), "--quiet"]);
    assert!(o.status.success(), "run: {}", String::from_utf8_lossy(&o.stderr));
    let o = dgnss(&["simulate", &s(&sc), "--out", &s(&sim_out)]);
    assert!(o.status.success(), "simulate: {}", String::from_utf8_lossy(&o.stderr));
    let lever = "--lever-arm=0.4,0,-1.1";
    assert!(dgnss::run::DEFAULT_SCENARIO_TOML.contains("antenna_lever_arm_m = [0.4, 0.0, -1.1]"));
    let o = dgnss(&[
        "process",
        "--rover",
        &s(&sim_out.join("rover.obs")),
        "--base",
        &s(&sim_out.join("base.obs")),
        "--nav",
        &s(&sim_out.join("brdc.nav")),
        "--filter",
        "pva,ins",
        "--imu",
        &s(&sim_out.join("imu.csv")),
        lever,
        "--out",
        &s(&proc_out),
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "process: {}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("from the base header's APPROX POSITION XYZ"), "{stdout}");
    for f in ["pva", "ins"] {
        let a = read_pos(&std::fs::read_to_string(run_out.join(format!("{f}.pos"))).unwrap()).unwrap();
        let b = read_pos(&std::fs::read_to_string(proc_out.join(format!("{f}.pos"))).unwrap()).unwrap();
        assert!(a.len() > 600, "{f}: only {} solutions", a.len());
        assert_eq!(a.len(), b.len(), "{f}: run and process solved different epochs");
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| {
                assert_eq!(x.t, y.t);
                (x.pos_m.0 - y.pos_m.0).norm()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{f}: run and process differ by {worst} m");
        let nmea = std::fs::read_to_string(proc_out.join(format!("{f}.nmea"))).unwrap();
        assert_eq!(nmea.lines().count(), b.len());
        assert!(nmea.starts_with("$GPGGA,") && nmea.contains(",2,"), "{}", &nmea[..80.min(nmea.len())]);
    }
}

/// GEONET 0759 (rover) / 3040 (base): real, static, 30 s, no Doppler, 3.3 km. Scored against
/// the ambiguity-fixed reference of data/README.md; code-only DGNSS on a geodetic receiver is
/// good to a few decimetres (RTKLIB DGPS on the same files: 0.35 m H mean, docs/findings.md).
#[test]
fn process_geonet_pair_against_reference_coordinate() {
    let test = "process_geonet_pair_against_reference_coordinate";
    let (Some(rover), Some(base), Some(nav)) = (
        common::data_file(test, "rinex/07590920.05o"),
        common::data_file(test, "rinex/30400920.05o"),
        common::data_file(test, "rinex/07590920.05n"),
    ) else {
        return;
    };
    let out = tmp("geonet");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let o = dgnss(&[
        "process",
        "--rover",
        &s(&rover),
        "--base",
        &s(&base),
        "--nav",
        &s(&nav),
        "--base-pos=-3978241.958,3382840.234,3649900.853",
        "--truth=-3976219.1872,3382371.6049,3652511.1422",
        "--out",
        &s(&out),
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let pva = &v["filters"]["pva"];
    assert_eq!(pva["epochs_solved"], pva["epochs_expected"], "{pva}");
    let h = pva["statistics"]["horizontal"]["mean_m"].as_f64().unwrap();
    let vmax = pva["statistics"]["vertical"]["max_m"].as_f64().unwrap();
    // Measured 0.28 m H mean, 1.56 m V max; 0.5 m and 2.5 m fail on any metre-level defect.
    assert!(h < 0.5, "H mean {h} m");
    assert!(vmax < 2.5, "V max {vmax} m");
    // Recorded data has no fault ledger: no `fault` column (a simulated run has one).
    let csv = std::fs::read_to_string(out.join("epochs.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.ends_with(",reinit") && !header.contains("fault"), "{header}");
    assert!(csv.lines().nth(1).is_some_and(|l| l.split(',').count() == header.split(',').count()));
}

/// Spirent SimGEN (UniStuttgart-INS/INSTINCT): dynamic rover and static base, no noise, no
/// multipath. The PVA, and the INS fed an error-free IMU record synthesised from the
/// simulator's motion log (`dgnss imu-from-motion`), must be within 2 cm H and V of the
/// truth (issue 15 item 4), mean and max over the analysed epochs.
#[test]
fn process_spirent_pva_and_ins_within_2cm() {
    let test = "process_spirent_pva_and_ins_within_2cm";
    let (Some(rover), Some(base), Some(nav), Some(truth), Some(motion)) = (
        common::data_file(test, "spirent/Rover-dynamic_MO_Spirent.obs.gz"),
        common::data_file(test, "spirent/Base-static_MO_Spirent.obs.gz"),
        common::data_file(test, "spirent/RINEX_GN_Spirent.23N"),
        common::data_file(test, "spirent/Rover-dynamic_PVA_Spirent.csv.gz"),
        common::data_file(test, "spirent/Rover-dynamic_motion_Spirent.csv.gz"),
    ) else {
        return;
    };
    let dir = tmp("spirent");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let imu = dir.join("imu.csv");
    let o = dgnss(&["imu-from-motion", "--motion", &s(&motion), "--start", "2244:36000", "--out", &s(&imu)]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "imu-from-motion: {}", String::from_utf8_lossy(&o.stderr));
    println!("{stdout}");
    // Ant1 is the body point on every row of the motion log: lever arm 0.
    assert!(stdout.contains("antenna within 0.0000 m of the body point"), "{stdout}");
    let settings = Path::new(env!("CARGO_MANIFEST_DIR")).join("settings/spirent-noise-free.toml");
    let out = dir.join("out");
    let o = dgnss(&[
        "process",
        "--settings",
        &s(&settings),
        "--rover",
        &s(&rover),
        "--base",
        &s(&base),
        "--nav",
        &s(&nav),
        "--base-pos=4157177.06580187,671230.476590636,4774767.03105544",
        "--truth",
        &s(&truth),
        "--filter",
        "pva,ins",
        "--imu",
        &s(&imu),
        "--lever-arm=0,0,0",
        "--out",
        &s(&out),
        "--quiet",
    ]);
    assert!(o.status.success(), "process: {}", String::from_utf8_lossy(&o.stderr));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for f in ["pva", "ins"] {
        let fs = &v["filters"][f];
        assert_eq!(fs["epochs_solved"], fs["epochs_expected"], "{f}: {fs}");
        for axis in ["horizontal", "vertical"] {
            let st = &fs["statistics"][axis];
            let (mean, max) = (st["mean_m"].as_f64().unwrap(), st["max_m"].as_f64().unwrap());
            println!("{f} {axis}: mean {mean:.4} m, max {max:.4} m");
            // Measured: PVA H 0.002/0.002, V 0.012/0.014; INS H 0.014/0.015, V 0.006/0.008 (mean/max).
            // The INS's 14 mm is a constant NED offset pulled in by the Doppler, not the IMU record
            // (free-inertial from the true start it stays within 40 µm of the truth over 600 s):
            // with doppler_sigma_m_s = 0.1 instead of 0.02 both filters reach ≤ 1 mm H, ≤ 3 mm V.
            assert!(mean < 0.02 && max < 0.02, "{f} {axis}: mean {mean} m, max {max} m");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad input: one line on stderr naming the file (and line where there is one), exit code 2,
/// no panic.
#[test]
fn process_bad_input_is_one_line_error() {
    let dir = tmp("bad");
    let sc = short_scenario(&dir);
    let sim = dir.join("sim");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    assert!(dgnss(&["simulate", &s(&sc), "--out", &s(&sim)]).status.success());
    let rover = std::fs::read_to_string(sim.join("rover.obs")).unwrap();
    let base = std::fs::read_to_string(sim.join("base.obs")).unwrap();
    // Cut two observation lines into the 100th epoch (every epoch has more than two satellites).
    let lines: Vec<&str> = rover.lines().collect();
    let epoch_100 = lines.iter().enumerate().filter(|(_, l)| l.starts_with(" 19  6 13")).nth(99).unwrap().0;
    let truncated = dir.join("truncated.obs");
    std::fs::write(&truncated, lines[..epoch_100 + 3].join("\n") + "\n").unwrap();
    let no_header_end = dir.join("noend.obs");
    std::fs::write(&no_header_end, base.replace("END OF HEADER", "COMMENT")).unwrap();
    // The base a year earlier: epoch lines " 19  6 13" become " 18  6 13".
    let year_early = dir.join("early.obs");
    std::fs::write(
        &year_early,
        base.replace(" 19  6 13", " 18  6 13").replace("  2019     6    13", "  2018     6    13"),
    )
    .unwrap();
    let nav = s(&sim.join("brdc.nav"));
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec![s(&truncated), s(&sim.join("base.obs")), nav.clone()], "truncated"),
        (vec![s(&sim.join("rover.obs")), s(&no_header_end), nav.clone()], "END OF HEADER"),
        (vec![s(&sim.join("rover.obs")), s(&year_early), nav.clone()], "do not overlap"),
        (
            vec![s(&sim.join("rover.obs")), s(&sim.join("base.obs")), s(&sim.join("missing.nav"))],
            "missing.nav",
        ),
    ];
    for (files, needle) in cases {
        let o = dgnss(&[
            "process",
            "--rover",
            &files[0],
            "--base",
            &files[1],
            "--nav",
            &files[2],
            "--out",
            &s(&dir.join("o")),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{needle}: {err}");
        assert!(err.contains(needle), "expected {needle:?} in {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    if let Some(other_day) = common::data_file("process_bad_input_is_one_line_error", "rinex/brdc1820.10n") {
        let o = dgnss(&[
            "process",
            "--rover",
            &s(&sim.join("rover.obs")),
            "--base",
            &s(&sim.join("base.obs")),
            "--nav",
            &s(&other_day),
            "--out",
            &s(&dir.join("o")),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("no ephemeris valid"), "{err}");
    }
}

/// A 30 s base with a 1 s rover, the case the seed's line fit is made for: the base file of
/// a simulated run thinned to every 30th epoch still corrects every rover epoch, about as
/// well as the 1 s base (H mean against the antenna truth: see the bound below).
#[test]
fn process_thirty_second_base_with_one_second_rover() {
    let dir = tmp("sparse-base");
    let sc = short_scenario(&dir);
    let sim = dir.join("sim");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    assert!(dgnss(&["simulate", &s(&sc), "--out", &s(&sim)]).status.success());
    // Thin the RINEX 2.11 base: keep the header and the epochs whose second of the minute
    // is 0 or 30 (epoch line: " yy mm dd hh mm ss.sssssss  flag n sats").
    let base = std::fs::read_to_string(sim.join("base.obs")).unwrap();
    let (header, body) = base.split_at(base.find("END OF HEADER").unwrap());
    let body = &body[body.find('\n').unwrap() + 1..];
    let mut thinned = String::from(header);
    thinned.push_str("END OF HEADER\n");
    let mut keep = false;
    for l in body.lines() {
        if l.len() > 26 && l.as_bytes()[0] == b' ' && l[1..3].trim().parse::<u32>().is_ok() && &l[3..4] == " "
        {
            let sec: f64 = l[15..26].trim().parse().unwrap();
            keep = (sec.round() as u32) % 30 == 0;
        }
        if keep {
            thinned.push_str(l);
            thinned.push('\n');
        }
    }
    let sparse = dir.join("base30.obs");
    std::fs::write(
        &sparse,
        thinned.replace(
            "     1.000                                                  INTERVAL",
            "    30.000                                                  INTERVAL",
        ),
    )
    .unwrap();
    // The antenna truth of truth.csv as GPS week / time of week (the scenario starts at
    // 2019-06-13 18:00:00 GPS = week 2057, 410400 s).
    let truth_csv = std::fs::read_to_string(sim.join("truth.csv")).unwrap();
    let mut lines = truth_csv.lines();
    let cols: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| cols.iter().position(|c| *c == n).unwrap();
    let (ct, cx, cy, cz) = (col("t_s"), col("ant_x_m"), col("ant_y_m"), col("ant_z_m"));
    let mut truth = String::from("gps_week,tow_s,x_m,y_m,z_m\n");
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let t: f64 = f[ct].parse().unwrap();
        truth.push_str(&format!("2057,{},{},{},{}\n", 410_400.0 + t, f[cx], f[cy], f[cz]));
    }
    let truth_path = dir.join("truth_week_tow.csv");
    std::fs::write(&truth_path, truth).unwrap();
    let run = |base: &Path, out: &str| {
        let o = dgnss(&[
            "process",
            "--rover",
            &s(&sim.join("rover.obs")),
            "--base",
            &s(base),
            "--nav",
            &s(&sim.join("brdc.nav")),
            "--truth",
            &s(&truth_path),
            "--out",
            &s(&dir.join(out)),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout).to_string();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(out).join("summary.json")).unwrap())
                .unwrap();
        (stdout, v)
    };
    // A min_samples the 30 s base cannot fill in its 500 s window (17 samples): refused up
    // front, naming the base file, the field and the limit.
    let settings = dir.join("min-samples.toml");
    std::fs::write(&settings, "[corrections]\nmin_samples = 20\n").unwrap();
    let o = dgnss(&[
        "process",
        "--rover",
        &s(&sim.join("rover.obs")),
        "--base",
        &s(&sparse),
        "--nav",
        &s(&sim.join("brdc.nav")),
        "--settings",
        &s(&settings),
        "--out",
        &s(&dir.join("refused")),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for needle in ["base30.obs", "corrections.min_samples = 20", "<= 17", "every 30 s"] {
        assert!(err.contains(needle), "{needle:?} missing from {err}");
    }
    assert!(!dir.join("refused").exists());
    let (stdout, sparse_v) = run(&sparse, "sparse");
    assert!(stdout.contains("the base samples every 30 s"), "{stdout}");
    assert_eq!(sparse_v["base_interval_s"].as_f64(), Some(30.0));
    let (_, dense_v) = run(&sim.join("base.obs"), "dense");
    let pva = |v: &serde_json::Value| v["filters"]["pva"].clone();
    let (a, b) = (pva(&sparse_v), pva(&dense_v));
    assert_eq!(
        a["epochs_solved"], a["epochs_expected"],
        "every analysed rover epoch solved with a 30 s base: {a}"
    );
    let h = |p: &serde_json::Value| p["statistics"]["horizontal"]["mean_m"].as_f64().unwrap();
    println!("PVA H mean: 30 s base {:.3} m, 1 s base {:.3} m", h(&a), h(&b));
    // Measured 0.35 vs 0.25 m on this 700 s run: ~17 samples per 500 s window average the base's
    // multipath and noise less than 500 do, and each line is extrapolated up to 30 s. Sub-metre
    // with margin, and within 2x of the 1 s base, fails on a base that restarts its fits.
    assert!(h(&a) < 1.0 && h(&a) < 2.0 * h(&b), "30 s base {:.3} m vs 1 s base {:.3} m", h(&a), h(&b));
}

/// `scenarios/mis-modelled.toml` against the default scenario (the same world and seed; the
/// README's "filters assume" table): halving the assumed rover noise leaves the PVA as
/// accurate and makes it optimistic, and an INS that assumes a navigation-grade IMU on the
/// ADIS16360 world diverges. The bounds are far from the measured values (PVA mean H 0.239 vs
/// 0.263 m, NEES 3.07 vs 2.11; INS mean H 6.5 vs 0.30 m, NEES 462 vs 2.59) and from what a
/// correct filter would give, so the test fails if the `[filter]` section stops reaching the
/// filters (or starts reaching the world).
#[test]
fn mis_modelled_filters_degrade_as_the_readme_says() {
    let dir = tmp("mis-modelled");
    let summary = |scenario: &Path, name: &str| -> serde_json::Value {
        let out = dir.join(name);
        let o = Command::new(env!("CARGO_BIN_EXE_dgnss"))
            .args(["run", scenario.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
    };
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let good = summary(&scenarios.join("columbia-ave.toml"), "default");
    let bad = summary(&scenarios.join("mis-modelled.toml"), "mis-modelled");
    let get = |v: &serde_json::Value, f: &str, path: &[&str]| -> f64 {
        path.iter().fold(&v["filters"][f], |v, k| &v[*k]).as_f64().unwrap()
    };
    let (h, nees) = (["horizontal", "mean_m"], ["nees_mean"]);
    let (pva_h, pva_h0) = (get(&bad, "pva", &h), get(&good, "pva", &h));
    let (pva_nees, pva_nees0) = (get(&bad, "pva", &nees), get(&good, "pva", &nees));
    let (ins_h, ins_h0) = (get(&bad, "ins", &h), get(&good, "ins", &h));
    let (ins_nees, ins_nees0) = (get(&bad, "ins", &nees), get(&good, "ins", &nees));
    eprintln!(
        "PVA mean H {pva_h:.3} (default {pva_h0:.3}) m, NEES {pva_nees:.2} ({pva_nees0:.2}); \
         INS mean H {ins_h:.3} ({ins_h0:.3}) m, NEES {ins_nees:.1} ({ins_nees0:.2})"
    );
    assert!((pva_h - pva_h0).abs() < 0.05, "PVA mean H {pva_h} vs {pva_h0} m");
    assert!(pva_nees > 1.2 * pva_nees0, "PVA NEES {pva_nees} vs {pva_nees0}: not optimistic");
    assert!(ins_h > 2.0 && ins_h > 5.0 * ins_h0, "INS mean H {ins_h} vs {ins_h0} m: did not diverge");
    assert!(ins_nees > 20.0 * ins_nees0, "INS NEES {ins_nees} vs {ins_nees0}");
}
