//! Issue 18 reproducers at the command line: flags that size work or memory fail at once
//! with the flag, the limit and the estimate; ranges and duplicates are named; `merge`
//! rejects absurd or corrupt run files by path; output sets are published whole.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn dgnss(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dgnss-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run `args`; it must fail within a second with one error line holding every `needles`.
fn fails_fast(args: &[&str], needles: &[&str]) {
    let t0 = Instant::now();
    let o = dgnss(args);
    let took = t0.elapsed();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.lines().count(), 1, "{args:?}: one line: {e}");
    assert!(!e.contains("internal error") && !e.contains("overflow"), "{args:?}: {e}");
    for n in needles {
        assert!(e.contains(n), "{args:?}: {n:?} missing from {e}");
    }
    assert!(took < Duration::from_secs(1), "{args:?} took {took:?}");
}

#[test]
fn sweep_sizes_are_bounded_up_front() {
    let out = tmp("sizes");
    let o = out.to_str().unwrap();
    let grid = ["over the limit of 10000 points", "grid points"];
    fails_fast(
        &["sweep-latency", "--to", "1e300", "--step", "1", "--out", o],
        &["--to 1e300", grid[0], grid[1]],
    );
    fails_fast(&["sweep-latency", "--step", "1e-300", "--out", o], &["--step 1e-300", grid[0]]);
    fails_fast(&["sweep-latency", "--step", "1e-9", "--out", o], &["--step 1e-9", "8.000e11", grid[0]]);
    fails_fast(&["outliers", "--mu", "0:1e300:1", "--out", o], &["--mu", grid[0]]);
    fails_fast(&["outliers", "--mu", "0:1:1e-300", "--out", o], &["--mu", grid[0]]);
    fails_fast(&["outliers", "--mu", "0:1:1e-12", "--out", o], &["--mu", "1.000e12", grid[0]]);
    fails_fast(
        &["outliers", "--trials", "1000000000", "--out", o],
        &["--trials 1000000000", "1.400e10 jobs", "200000 jobs per sweep", "filter-epochs"],
    );
    // Few jobs, but each simulating 1e9 s.
    fails_fast(
        &["outliers", "--trials", "1", "--mu", "1", "--gamma", "3", "--duration", "1e9", "--out", o],
        &["epochs per run", "864000"],
    );
    // Many jobs of modest size: the work bound.
    fails_fast(
        &["outliers", "--trials", "20000", "--mu", "0:9:1", "--duration", "7000", "--out", o],
        &["filter-epochs per sweep", "--trials 20000"],
    );
    // A step below the values' resolution repeats grid points.
    fails_fast(
        &["sweep-latency", "--from", "1e20", "--to", "100000000000000016384", "--step", "2", "--out", o],
        &["resolution"],
    );
    assert!(!out.exists(), "nothing is written for a refused sweep");
}

#[test]
fn ranges_duplicates_and_negative_numbers_are_named() {
    let out = tmp("ranges");
    let o = out.to_str().unwrap();
    let at = ["--at", "2057:410400"];
    fails_fast(&["sky", "--site", "33.97,720,250", at[0], at[1]], &["longitude 720", "[-180, 360]"]);
    fails_fast(
        &["sky", "--site", "33.97,-117.33,1e300", at[0], at[1]],
        &["height 1e300 m", "[-1000, 100000]"],
    );
    fails_fast(&["sky", "--site", "33.97,-117.33,-6378137", at[0], at[1]], &["height -6378137 m"]);
    fails_fast(&["sky", "--site", "91,0,0", at[0], at[1]], &["latitude 91"]);
    fails_fast(&["sky", "--site", "NaN,0,0", at[0], at[1]], &["latitude NaN"]);
    fails_fast(&["outliers", "--mu", "1,1", "--out", o], &["--mu \"1,1\"", "1 is given twice"]);
    fails_fast(&["outliers", "--gamma", "3,3", "--out", o], &["--gamma \"3,3\"", "3 is given twice"]);
    fails_fast(&["sweep-latency", "--kinds", "rtcm,rtcm", "--out", o], &["rtcm is given twice"]);
    // A negative number after a space is a value, checked by the command, not a flag.
    fails_fast(&["run", "--latency", "-1", "--out", o], &["--latency -1", ">= 0"]);
    fails_fast(&["run", "--gamma", "-2", "--out", o], &["--gamma -2"]);
    fails_fast(&["sweep-latency", "--from", "-5", "--out", o], &["--from -5", "FROM"]);
    fails_fast(&["outliers", "--mu", "-1,2", "--out", o], &["--mu"]);
    fails_fast(&["outliers", "--duration", "-300", "--out", o], &["--duration -300"]);
    assert!(!out.exists());
    // Still usable: a southern, western site with a negative height.
    let ok = dgnss(&["sky", "--site", "-33.9,-70.6,-50", at[0], at[1]]);
    assert!(ok.status.success(), "{}", stderr(&ok));
}
