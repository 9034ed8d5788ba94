//! `dgnss run` on the built-in default scenario (the README's main command) prints the
//! Table I rows of both filters over the seed's N_d = 1300 epochs; invalid options are
//! one-line errors with exit code 2.

use crate::bin::dgnss;

#[test]
fn run_prints_horizontal_and_vertical_statistics() {
    let tmp = std::env::temp_dir().join(format!("dgnss-pva-cli-{}", std::process::id()));
    let out = dgnss(&["run", "--quiet", "--out", tmp.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("1300 epochs after 500 s (warm-up L + latency)"), "{stdout}");
    for filter in ["PVA", "INS"] {
        let rows: Vec<&str> = stdout.lines().filter(|l| l.trim_start().starts_with(filter)).collect();
        // Horizontal row, vertical row, verdict line.
        assert_eq!(rows.len(), 3, "{stdout}");
        let mean: f64 = rows[0].split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(mean.is_finite() && mean > 0.0);
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn run_rejects_invalid_gamma_with_one_line() {
    let out = dgnss(&["run", "--gamma", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("gamma"), "{err}");
}
