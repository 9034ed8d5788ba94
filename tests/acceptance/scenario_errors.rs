//! Scenario files: the default parses; bad files give the specific error (field, line), no panic.

use dgnss::scenario::ScenarioFile;
use estimator::types::frames::Geodetic;
use sim::constellation::ConstellationSource;
use sim::scenario::ScenarioError;
use std::path::{Path, PathBuf};

fn default_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/columbia-ave.toml")
}

fn default_text() -> String {
    std::fs::read_to_string(default_path()).unwrap()
}

/// Parse `text` as if it were the file `bad.toml`, world and estimator sections (as every
/// command reads it).
fn load(text: &str) -> Result<ScenarioFile, ScenarioError> {
    ScenarioFile::from_toml_str(text, Path::new("bad.toml"))
}

/// Replace the first line starting with `key =` after the header `table`.
fn edit(text: &str, table: &str, key: &str, new_line: &str) -> (String, usize) {
    let mut in_table = table.is_empty();
    let mut out = Vec::new();
    let mut at = 0;
    for (i, l) in text.lines().enumerate() {
        if l.trim_start().starts_with('[') {
            in_table = l.trim() == format!("[{table}]");
        }
        if in_table && at == 0 && l.trim_start().starts_with(&format!("{key} ")) {
            out.push(new_line.to_string());
            at = i + 1;
        } else {
            out.push(l.to_string());
        }
    }
    assert!(at > 0, "{table}.{key} not in the default scenario");
    (out.join("\n") + "\n", at)
}

#[test]
fn default_scenario_parses_with_the_documented_values() {
    let sc = ScenarioFile::from_file(&default_path()).unwrap();
    assert_eq!(sc.name, "columbia-ave");
    assert_eq!(sc.time.duration_s, 1800.0);
    assert_eq!(sc.time.gnss_rate_hz, 1.0);
    assert_eq!(sc.time.imu_rate_hz, 200.0);
    assert_eq!(sc.constellation.source, ConstellationSource::Nominal);
    let rover = sc.rover.start_position();
    assert!((rover.lat_rad.to_degrees() - 33.97).abs() < 0.01);
    assert!((rover.lon_rad.to_degrees() + 117.33).abs() < 0.01);
    let baseline_m = (sc.base.position.to_ecef().0 - rover.to_ecef().0).norm();
    assert!((baseline_m - 2600.0).abs() < 50.0, "baseline {baseline_m} m");
    let _: Geodetic = sc.base.position;
}

#[test]
fn unknown_field_names_field_and_line() {
    let (text, line) = edit(&default_text(), "time", "imu_rate_hz", "imu_rate_hzz = 200.0");
    let e = load(&text).unwrap_err();
    assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line), "{e}");
    assert_eq!(e.field(), "time.imu_rate_hzz", "{e}");
    assert!(e.to_string().contains("unknown field"), "{e}");
    assert!(e.to_string().starts_with(&format!("bad.toml:{line}: time.imu_rate_hzz: ")), "{e}");
    // The same in the estimator's sections, which the world lets through unread.
    for (table, key, new_line, field) in [
        ("corrections", "window_s", "window = 500.0", "corrections.window"),
        ("filter", "gamma", "gama = 3.0", "filter.gama"),
    ] {
        let (text, line) = edit(&default_text(), table, key, new_line);
        let e = load(&text).unwrap_err();
        assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
        assert_eq!((e.line(), e.field()), (Some(line), field), "{e}");
        assert!(e.to_string().contains("unknown field"), "{e}");
    }
}

#[test]
fn wrong_type_names_field_and_line() {
    let (text, line) = edit(&default_text(), "time", "duration_s", "duration_s = \"half an hour\"");
    let e = load(&text).unwrap_err();
    assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
    assert_eq!((e.line(), e.field()), (Some(line), "time.duration_s"), "{e}");
    assert!(e.to_string().contains("invalid type"), "{e}");
}

#[test]
fn invalid_values_name_field_and_line() {
    let cases = [
        ("multipath.rover", "tau_s", "tau_s = 0.0", "multipath.rover.tau_s"),
        ("multipath.base", "code_sigma0_m", "code_sigma0_m = -0.5", "multipath.base.code_sigma0_m"),
        (
            "constellation",
            "elevation_mask_deg",
            "elevation_mask_deg = 95.0",
            "constellation.elevation_mask_deg",
        ),
        (
            "constellation",
            "elevation_mask_deg",
            "elevation_mask_deg = -1.0",
            "constellation.elevation_mask_deg",
        ),
        ("time", "duration_s", "duration_s = -10.0", "time.duration_s"),
        ("time", "duration_s", "end = \"2019-06-13T17:00:00\"", "time.end"),
        ("time", "gnss_rate_hz", "gnss_rate_hz = 0.0", "time.gnss_rate_hz"),
        ("time", "imu_rate_hz", "imu_rate_hz = -200.0", "time.imu_rate_hz"),
        ("time", "start", "start = \"2019-13-01T00:00:00\"", "time.start"),
        ("base", "lat_deg", "lat_deg = 91.0", "base.lat_deg"),
        // The estimator's sections, read by the application, name file, line and field alike.
        ("corrections", "window_s", "window_s = -1.0", "corrections.window_s"),
        ("filter", "gamma", "gamma = 0.0", "filter.gamma"),
    ];
    for (table, key, new_line, field) in cases {
        let (text, line) = edit(&default_text(), table, key, new_line);
        let e = load(&text).unwrap_err();
        assert!(matches!(e, ScenarioError::Invalid { .. }), "{new_line}: {e}");
        assert_eq!((e.line(), e.field()), (Some(line), field), "{new_line}: {e}");
        assert!(e.to_string().starts_with(&format!("bad.toml:{line}: {field}: ")), "{e}");
        assert!(!e.to_string().contains('\n'), "one line: {e}");
    }
}

#[test]
fn end_before_start_is_rejected() {
    let text = "seed = 1\n[time]\nstart = \"2019-06-13T18:00:00\"\nend = \"2019-06-13T17:59:59\"\n";
    let e = load(text).unwrap_err();
    assert_eq!((e.line(), e.field()), (Some(4), "time.end"), "{e}");
    assert!(e.to_string().contains("not after start"), "{e}");
}

#[test]
fn missing_seed_is_reported() {
    let e = load("name = \"x\"\n[time]\nduration_s = 60.0\n").unwrap_err();
    assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
    assert_eq!(e.field(), "seed", "{e}");
    assert!(e.to_string().contains("missing field"), "{e}");
}

#[test]
fn missing_file_is_a_read_error() {
    let e = ScenarioFile::from_file(Path::new("scenarios/does-not-exist.toml")).unwrap_err();
    assert!(matches!(e, ScenarioError::Read { .. }), "{e}");
    assert!(e.to_string().starts_with("scenarios/does-not-exist.toml: cannot read scenario"), "{e}");
}

#[test]
fn omitted_sections_take_defaults_and_rinex_paths_resolve_next_to_the_file() {
    let sc = ScenarioFile::from_toml_str(
        "seed = 3\n[constellation]\nrinex = \"nav/brdc1820.10n\"\n",
        Path::new("/data/runs/a.toml"),
    )
    .unwrap();
    assert_eq!(sc.time.duration_s, 1800.0);
    assert_eq!(
        sc.constellation.source,
        ConstellationSource::Rinex(PathBuf::from("/data/runs/nav/brdc1820.10n"))
    );
}

#[test]
fn syntax_error_has_a_line() {
    let e = load("seed = 1\n[time\nduration_s = 1.0\n").unwrap_err();
    assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(2), "{e}");
}

/// A documented interval `in [lo, hi]` (either end may be open) in a comment.
#[derive(Debug)]
struct Interval {
    lo: f64,
    lo_closed: bool,
    hi: f64,
    hi_closed: bool,
}

/// The first numeric interval after "in " in `comment`, if there is one.
fn documented_interval(comment: &str) -> Option<Interval> {
    for (at, _) in comment.match_indices("in ") {
        let rest = &comment[at + 3..];
        let lo_closed = match rest.chars().next() {
            Some('[') => true,
            Some('(') => false,
            _ => continue,
        };
        let Some(end) = rest.find([']', ')']) else { continue };
        let hi_closed = rest.as_bytes()[end] == b']';
        let mut ends = rest[1..end].split(',').map(|v| v.trim().parse::<f64>());
        if let (Some(Ok(lo)), Some(Ok(hi)), None) = (ends.next(), ends.next(), ends.next()) {
            return Some(Interval { lo, lo_closed, hi, hi_closed });
        }
    }
    None
}

/// Bounds that cannot be reached alone because another field's rule applies first, each with
/// that rule; the value just outside is still checked.
const CROSS_FIELD: &[(&str, &str, &str)] = &[
    ("time", "duration_s", "86400 s at 200 Hz is more IMU samples than the limit"),
    ("filter", "acc_sigma_horizontal_m_s2", "the manoeuvring level must not be below the quiet one"),
    ("filter", "manoeuvre_acc_sigma_m_s2", "the manoeuvring level must not be below the quiet one"),
    ("errors.iono", "tid_wavelength_min_km", "the minimum must not exceed the maximum"),
    ("errors.iono", "tid_period_min_s", "the minimum must not exceed the maximum"),
    ("corrections", "window_s", "a shorter window than min_samples at 20 Hz, or a longer one than the run"),
    ("channel.latency", "latency_s", "the warm-up plus the latency must leave epochs to analyse"),
];

/// The default scenario is also the schema's documentation: every range its comments state is
/// the one `check`/`run` enforce. At each closed end the value is accepted, at each open end
/// and just outside it is refused with an error naming the field; a stale "(> 0)" is refused.
#[test]
fn the_ranges_in_the_default_scenario_comments_are_the_enforced_ones() {
    let text = default_text();
    let mut table = String::new();
    let mut checked = 0;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            table = t.trim_matches(['[', ']']).to_string();
            continue;
        }
        let Some((assign, comment)) = t.split_once('#') else { continue };
        let Some((key, value)) = assign.split_once('=') else { continue };
        let (key, value) = (key.trim(), value.trim());
        assert!(
            !comment.contains("(> 0") && !comment.contains("(>= 0"),
            "[{table}] {key}: state the range as an interval, not '{comment}'"
        );
        if value.parse::<f64>().is_err() {
            continue;
        }
        let Some(iv) = documented_interval(comment) else { continue };
        let at = |v: f64| {
            let (edited, _) = edit(&text, &table, key, &format!("{key} = {v:e}"));
            load(&edited)
        };
        let beyond = |b: f64, sign: f64| b + sign * if b == 0.0 { 1e-9 } else { b.abs() * 1e-3 };
        let cross = CROSS_FIELD.iter().any(|(tb, k, _)| *tb == table && *k == key);
        for (bound, closed, sign) in [(iv.lo, iv.lo_closed, -1.0), (iv.hi, iv.hi_closed, 1.0)] {
            let Err(e) = at(beyond(bound, sign)) else {
                panic!("[{table}] {key} = {} is outside its documented range, accepted", beyond(bound, sign))
            };
            assert!(
                e.to_string().contains(key),
                "[{table}] {key} outside its range: error '{e}' does not name it"
            );
            match (closed, at(bound)) {
                (true, Err(e)) if !cross => {
                    panic!("[{table}] {key} = {bound} documented valid, refused: {e}")
                }
                (false, Ok(_)) => panic!("[{table}] {key} = {bound} documented as an open end, accepted"),
                _ => {}
            }
        }
        checked += 1;
    }
    assert!(checked >= 60, "only {checked} documented ranges found");
}
