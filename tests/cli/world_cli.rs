//! `dgnss simulate` end to end: a short scenario writes its files and a summary; an invalid
//! scenario is one error line naming the field, exit code 2.

use std::process::Command;

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("dgnss-world-cli-{}-{name}", std::process::id()))
}

#[test]
fn simulate_writes_files_and_summary() {
    let dir = tmp("ok");
    std::fs::create_dir_all(&dir).unwrap();
    let sc = dir.join("short.toml");
    std::fs::write(&sc, "seed = 4\n[time]\nstart = \"2026-03-20T18:00:00\"\nduration_s = 30.0\n").unwrap();
    let out = dir.join("out");
    let r = Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(["simulate", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&r.stderr));
    assert!(stdout.contains("31 epochs"), "{stdout}");
    assert!(stdout.contains("6000 samples at 200 Hz"), "{stdout}");
    for f in [
        "observations.csv",
        "errors.csv",
        "truth.csv",
        "clocks.csv",
        "nav.json",
        "imu.csv",
        "imu_truth.csv",
        "base.obs",
        "rover.obs",
        "brdc.nav",
        "base.rnx",
        "rover.rnx",
        "brdc.rnx",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_rejects_an_invalid_scenario_with_one_line() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let sc = dir.join("bad.toml");
    std::fs::write(&sc, "seed = 4\n[errors.orbit]\ntau_s = 0.0\n").unwrap();
    let r = Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(["simulate", sc.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("errors.orbit.tau_s") && stderr.contains(":3:"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
