//! Issue 18 (scenario, time and navigation side): inputs `check` used to call valid and that
//! then panicked, hung, allocated without bound or failed without naming the field. Each is
//! refused by `check` and by the command that would have used it, in one line naming the
//! field, within a second.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn dgnss(args: &[&str]) -> (Output, Duration) {
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (o, t0.elapsed())
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dgnss-bad-input-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// A one-line error with exit code 2 that contains every `needle`, in under `limit`.
fn refused(args: &[&str], needles: &[&str], limit: Duration) {
    let (o, dt) = dgnss(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {n:?} missing from {err}");
    }
    assert!(dt < limit, "{args:?}: {dt:?}");
    assert!(!err.contains("internal error") && !err.contains("panicked"), "{err}");
}

/// Items 1–3 and 8: work-sizing inputs and nonsense values are refused by `check` (which
/// hung, aborted or printed `min 18446744073709551615`) and by `run`, fast.
#[test]
fn check_and_run_refuse_unbounded_or_nonsense_inputs() {
    let dir = scratch("bounds");
    let second = Duration::from_secs(1);
    let cases: [(&str, &[&str]); 12] = [
        ("[errors.orbit]\ngrid_step_s = 1e-300\n", &["errors.orbit.grid_step_s", "[1, 600]"]),
        ("[errors.orbit]\ngrid_step_s = 1e-3\n", &["errors.orbit.grid_step_s"]),
        ("[time]\nimu_rate_hz = 1e7\n", &["time.imu_rate_hz", "2000"]),
        ("[time]\nimu_rate_hz = 100.5\n", &["time.imu_rate_hz", "whole number of ns"]),
        ("[time]\nimu_rate_hz = 0.001\n", &["time.imu_rate_hz", "[50, 2000]"]),
        ("[time]\nduration_s = 1e9\n", &["time.duration_s", "86400"]),
        ("[time]\nduration_s = 1e300\n", &["time.duration_s", "86400"]),
        ("[time]\ngnss_rate_hz = 1e5\n", &["time.gnss_rate_hz", "20"]),
        ("[time]\nduration_s = 86400.0\nimu_rate_hz = 400.0\n", &["time.duration_s", "IMU samples", "MiB"]),
        ("[rover]\nheading_deg = 1e300\n", &["rover.heading_deg"]),
        ("[noise.rover]\ncn0_horizon_dbhz = 50.0\ncn0_zenith_dbhz = 45.0\n", &["cn0_horizon_dbhz"]),
        ("[ionosphere]\nklobuchar_alpha = [0.0, 0.0, 0.0, 0.0, 0.0]\n", &["klobuchar_alpha", "exactly 4"]),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let f = write(&dir, &format!("c{i}.toml"), &format!("seed = 1\n{body}"));
        refused(&["check", &f], needles, second);
        let out = dir.join(format!("out{i}"));
        refused(&["run", &f, "--quiet", "--out", out.to_str().unwrap()], needles, second);
        assert!(!out.exists(), "{body}: nothing written");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 4: weeks the time type cannot hold, and a UTC start converted, not taken as GPS.
#[test]
fn unrepresentable_times_fail_and_utc_is_converted() {
    let dir = scratch("time");
    let second = Duration::from_secs(1);
    refused(
        &["sky", "--site", "33.97,-117.33,250", "--at", "15251:0"],
        &["--at", "15251", "supported"],
        second,
    );
    let f = write(&dir, "w.toml", "seed = 1\n[time]\nstart = \"4294967296:0\"\n");
    refused(&["check", &f], &["time.start", "supported"], second);
    let f = write(&dir, "z.toml", "seed = 1\n[time]\nstart = \"2019-06-13T18:00:00Z\"\nduration_s = 60.0\n");
    let (o, _) = dgnss(&["check", &f]);
    let s = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(s.contains("2019-06-13 18:00:18 GPS"), "18 leap seconds in 2019: {s}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 7: the name becomes `out/<name>/`; anything but one safe component is refused.
#[test]
fn scenario_names_cannot_leave_the_output_directory() {
    let dir = scratch("name");
    for (i, name) in ["../../escape", "/tmp/abs", "a\\nb", ".."].iter().enumerate() {
        let f = write(&dir, &format!("n{i}.toml"), &format!("seed = 1\nname = \"{name}\"\n"));
        refused(&["check", &f], &["name"], Duration::from_secs(1));
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 9: what `run` refused only after simulating (or ended in "no epochs to summarize")
/// is refused up front by `check` and `run`, naming the field; a route is not "parked".
#[test]
fn check_catches_what_run_would_refuse() {
    let dir = scratch("run");
    let five = Duration::from_secs(5);
    let cases: [(&str, &[&str]); 4] = [
        ("[time]\nduration_s = 1801.0\n[route]\n", &["time.duration_s", "route.min_duration_s"]),
        ("[constellation]\nelevation_mask_deg = 89.9\n", &["constellation.elevation_mask_deg", "4"]),
        ("[filter]\nelevation_mask_deg = 89.9\n", &["filter.elevation_mask_deg"]),
        (
            "[time]\nduration_s = 60.0\n[channel.latency]\nmodel = \"fixed\"\nlatency_s = 30.0\n",
            &["channel.latency.latency_s", "analysed span"],
        ),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let f = write(&dir, &format!("r{i}.toml"), &format!("seed = 1\n{body}"));
        refused(&["check", &f], needles, five);
        let out = dir.join(format!("out{i}"));
        refused(&["run", &f, "--quiet", "--out", out.to_str().unwrap()], needles, five);
    }
    let f = write(&dir, "d60.toml", "seed = 1\n[time]\nduration_s = 60.0\n");
    let out = dir.join("lat");
    refused(
        &["run", &f, "--latency", "30", "--quiet", "--out", out.to_str().unwrap()],
        &["--latency 30", "analysed span", "time.duration_s = 60"],
        Duration::from_secs(1),
    );
    assert!(!out.exists());
    let (o, _) = dgnss(&["check", "scenarios/columbia-ave.toml"]);
    let s = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(s.contains("drives the route"), "{s}");
    assert!(!s.contains("parked"), "{s}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 18: `[corrections]` and channel values mistyped by 1000× (milliseconds for seconds)
/// are refused by `check` and `run` with the file, the line, the field and the limit.
#[test]
fn corrections_and_channel_values_have_upper_bounds() {
    let dir = scratch("upper-bounds");
    let second = Duration::from_secs(1);
    let cases: [(&str, &str, &[&str]); 6] = [
        ("[corrections]\nwindow_s = 500000.0\n", ":3:", &["corrections.window_s", "<= 21600"]),
        ("[corrections]\nsmoothing_tau_s = 100000.0\n", ":3:", &["corrections.smoothing_tau_s", "<= 3600"]),
        (
            "[channel.latency]\nmodel = \"fixed\"\nlatency_s = 120000.0\n",
            ":4:",
            &["channel.latency.latency_s", "<= 3600 s"],
        ),
        (
            "[channel.latency]\nmodel = \"exponential\"\nmin_s = 1.0\nmean_extra_s = 5000.0\n",
            ":5:",
            &["channel.latency.mean_extra_s", "<= 3600 s"],
        ),
        (
            // The line of the value inside the array, not the `[channel]` header's.
            "[channel]\noutages = [{ start_s = 180000.0, end_s = 480000.0 }]\n",
            ":3:",
            &["channel.outages[0].end_s", "<= 86400 s"],
        ),
        (
            "[channel]\noutages = [\n  { start_s = 10.0, end_s = 20.0 },\n  { start_s = 30.0,\n    end_s = 480000.0 },\n]\n",
            ":6:",
            &["channel.outages[1].end_s", "<= 86400 s"],
        ),
    ];
    for (i, (body, line, needles)) in cases.iter().enumerate() {
        let f = write(&dir, &format!("u{i}.toml"), &format!("seed = 1\n{body}"));
        let file_line = format!("u{i}.toml{line}");
        let mut all = needles.to_vec();
        all.push(&file_line);
        refused(&["check", &f], &all, second);
        let out = dir.join(format!("out{i}"));
        refused(&["run", &f, "--quiet", "--out", out.to_str().unwrap()], &all, second);
        assert!(!out.exists(), "{body}: nothing written");
    }
}

/// Issue 18: `[corrections] min_samples` is bounded by what the window can hold — at the
/// scenario's GNSS rate (`check` and `run` know it), and at 20 Hz, the highest rate accepted,
/// for the configuration alone — with the file, the line, the field, the limit and why.
#[test]
fn min_samples_is_bounded_by_what_the_window_holds() {
    use estimator::navigation::corrections::config::limits::MAX_SAMPLE_RATE_HZ;
    assert_eq!(
        sim::scenario::GNSS_RATE_RANGE_HZ.1,
        MAX_SAMPLE_RATE_HZ,
        "the estimator's rate bound is the scenario's"
    );
    let dir = scratch("min-samples");
    let second = Duration::from_secs(1);
    let cases: [(&str, &[&str]); 3] = [
        (
            "[corrections]\nwindow_s = 500.0\nmin_samples = 20000\n",
            &[
                "min-samples0.toml:4:",
                "corrections.min_samples",
                "<= 10001",
                "20 Hz",
                "would ever be published",
            ],
        ),
        (
            "[corrections]\nwindow_s = 60.0\nmin_samples = 100\n",
            &[
                "min-samples1.toml:4:",
                "corrections.min_samples",
                "<= 61",
                "60 s window",
                "1 Hz (time.gnss_rate_hz)",
            ],
        ),
        (
            "[time]\ngnss_rate_hz = 0.1\n[corrections]\nwindow_s = 500.0\n",
            // The default of 10 samples against 51 at 0.1 Hz is fine; 60 is not.
            &[],
        ),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let f = write(&dir, &format!("min-samples{i}.toml"), &format!("seed = 1\n{body}"));
        if needles.is_empty() {
            let (o, _) = dgnss(&["check", &f]);
            assert!(o.status.success(), "{body}: {}", String::from_utf8_lossy(&o.stderr));
            let f = write(&dir, "min-samples-slow.toml", &format!("seed = 1\n{body}min_samples = 60\n"));
            refused(&["check", &f], &["min-samples-slow.toml:6:", "<= 51", "0.1 Hz"], second);
            continue;
        }
        refused(&["check", &f], needles, second);
        let out = dir.join(format!("out{i}"));
        refused(&["run", &f, "--quiet", "--out", out.to_str().unwrap()], needles, second);
        assert!(!out.exists(), "{body}: nothing written");
    }
    std::fs::remove_dir_all(&dir).ok();
}
