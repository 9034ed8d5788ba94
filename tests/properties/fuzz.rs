//! Fuzzing inside the project (issue 18): every parser fed mutated copies of valid inputs —
//! the scenario files, RINEX navigation and observation files (versions 2 and 3), SP3, the
//! sweep run files `merge` reads, the IMU log and truth formats of `dgnss process`.
//!
//! Property, for every mutant: the parser returns (no panic) within [`TIME_LIMIT`] (no hang),
//! and an error names where: the file, a line or a field. Mutations are a short list of
//! byte edits (replace, delete a span, insert a hostile token, duplicate or drop a line), so
//! proptest shrinks a failure to the few edits that cause it.
//!
//! CI runs a few hundred cases per parser. The long run (README, "Fuzzing"), 10⁶ cases of
//! each of the six file parsers, without `merge` (it renders two figures a case):
//! `PROPTEST_CASES=1000000 nice -n 19 cargo test --release --test properties fuzz:: -- --skip merge_job`.

use crate::common::data_file;
use dgnss::sweep::{fingerprint, Manifest};
use estimator::formats::rinex::nav::NavFile;
use estimator::formats::rinex::obs::ObsFile;
use estimator::formats::sp3::Sp3File;
use estimator::types::observation::ReceiverRole;
use estimator::types::time::GpsTime;
use proptest::prelude::*;
use proptest::sample::Index;
use std::path::{Path, PathBuf};
use std::sync::{mpsc, OnceLock};
use std::time::Duration;

/// Longest a parser may take on one small mutant before it counts as a hang.
const TIME_LIMIT: Duration = Duration::from_secs(20);

/// Cases per parser: `PROPTEST_CASES` if set, else `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

fn config(default: u32) -> ProptestConfig {
    ProptestConfig { cases: cases(default), failure_persistence: None, ..ProptestConfig::default() }
}

/// Values that break parsers: extremes, non-numbers, separators, quotes, control and
/// multi-byte characters, RINEX exponent letters.
const TOKENS: &[&str] = &[
    "1e300",
    "-1e300",
    "1e-300",
    "-1",
    "0",
    "-0",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "18446744073709551616",
    "4294967296",
    "99999999999",
    "-6378137",
    "\"",
    "'",
    "[",
    "]",
    "[[x]]",
    "=",
    ",",
    ".",
    ":",
    "\n",
    "\r\n",
    " ",
    "\t",
    "\0",
    "é",
    "∞",
    "D+99",
    "E-99",
    "G",
    "R",
    "E",
    ">",
    "*",
    "%",
    "#",
    "9",
    "-",
    "true",
    "{",
    "}",
    "null",
];

/// One edit of a text; positions are fractions of the current length ([`Index`]).
#[derive(Debug, Clone)]
enum Edit {
    Replace(Index, u8),
    Delete(Index, usize),
    Insert(Index, Index),
    DuplicateLine(Index),
    DeleteLine(Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Edit::Replace(i, b)),
        (any::<Index>(), 1usize..40).prop_map(|(i, n)| Edit::Delete(i, n)),
        (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Edit::Insert(i, t)),
        any::<Index>().prop_map(Edit::DuplicateLine),
        any::<Index>().prop_map(Edit::DeleteLine),
    ]
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..6)
}

fn line_bounds(b: &[u8], at: usize) -> (usize, usize) {
    let start = b[..at].iter().rposition(|&c| c == b'\n').map_or(0, |p| p + 1);
    let end = b[at..].iter().position(|&c| c == b'\n').map_or(b.len(), |p| at + p + 1);
    (start, end)
}

fn mutate(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        if b.is_empty() {
            b.push(b'x');
        }
        match e {
            Edit::Replace(i, c) => {
                let k = i.index(b.len());
                b[k] = *c;
            }
            Edit::Delete(i, n) => {
                let k = i.index(b.len());
                let end = (k + n).min(b.len());
                b.drain(k..end);
            }
            Edit::Insert(i, t) => {
                let k = i.index(b.len() + 1);
                let tok = TOKENS[t.index(TOKENS.len())].as_bytes();
                b.splice(k..k, tok.iter().copied());
            }
            Edit::DuplicateLine(i) => {
                let (s, e) = line_bounds(&b, i.index(b.len()));
                let line = b[s..e].to_vec();
                b.splice(e..e, line);
            }
            Edit::DeleteLine(i) => {
                let (s, e) = line_bounds(&b, i.index(b.len()));
                b.drain(s..e);
            }
        }
    }
    b
}

/// Run `f` on its own thread; a panic or a run past [`TIME_LIMIT`] fails the case.
fn bounded<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    let h = std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(TIME_LIMIT) {
        Ok(v) => {
            let _ = h.join();
            v
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("{what}: the parser panicked"),
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("{what}: no answer within {TIME_LIMIT:?} (hang)"),
    }
}

/// Header plus the first data lines of `text`, cut before the line where `starts_record`
/// holds once `min_lines` data lines are kept (so the excerpt ends on a whole record).
fn excerpt(text: &str, header_end: &str, min_lines: usize, starts_record: impl Fn(&str) -> bool) -> String {
    let mut out = String::new();
    let mut lines = text.lines();
    for l in lines.by_ref() {
        out.push_str(l);
        out.push('\n');
        if l.contains(header_end) {
            break;
        }
    }
    for (kept, l) in lines.enumerate() {
        if kept >= min_lines && starts_record(l) {
            break;
        }
        out.push_str(l);
        out.push('\n');
    }
    out
}

fn shared_text(test: &str, rel: &str) -> Option<String> {
    let p = data_file(test, rel)?;
    let bytes = estimator::formats::rinex::read_maybe_gzip(&p).unwrap();
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

/// Every error of a line-oriented reader names a line, except the few about the whole file.
fn names_where(msg: &str) -> bool {
    msg.contains("line ") || msg.contains("END OF HEADER") || msg.contains("gzip") || msg.contains("no ")
}

/// Seeds are read (and gunzipped) once per test binary: a million-case run would otherwise
/// spend nearly all its time re-reading the same reference files.
fn cached<T: Clone>(cell: &'static OnceLock<T>, make: impl FnOnce() -> T) -> T {
    cell.get_or_init(make).clone()
}

fn seeds_nav() -> Option<Vec<Vec<u8>>> {
    static SEEDS: OnceLock<Option<Vec<Vec<u8>>>> = OnceLock::new();
    cached(&SEEDS, read_seeds_nav)
}

fn read_seeds_nav() -> Option<Vec<Vec<u8>>> {
    let v2 = shared_text("fuzz nav", "rinex/brdc1820.10n")?;
    let v3 = shared_text("fuzz nav", "rinex/ESBC00DNK_R_20201770000_01D_MN.rnx.gz")?;
    let v2 = excerpt(&v2, "END OF HEADER", 40, |_| true);
    Some(vec![v2.into_bytes(), mixed_excerpt(&v3).into_bytes()])
}

/// Header, the first two records of any system and the first five GPS records of a mixed
/// RINEX 3 navigation file (records start with the system letter in column 1).
fn mixed_excerpt(text: &str) -> String {
    let (head, body) = text.split_once("END OF HEADER").unwrap();
    let mut out = format!("{head}END OF HEADER");
    let body = body.split_once('\n').map_or("", |x| x.1);
    out.push('\n');
    let mut records: Vec<String> = Vec::new();
    for l in body.lines() {
        if l.chars().next().is_some_and(|c| c.is_ascii_alphabetic()) || records.is_empty() {
            records.push(String::new());
        }
        let r = records.last_mut().unwrap();
        r.push_str(l);
        r.push('\n');
    }
    let other = records.iter().filter(|r| !r.starts_with('G')).take(2);
    let gps = records.iter().filter(|r| r.starts_with('G')).take(5);
    for r in other.chain(gps) {
        out.push_str(r);
    }
    out
}

fn seeds_obs() -> Option<Vec<Vec<u8>>> {
    static SEEDS: OnceLock<Option<Vec<Vec<u8>>>> = OnceLock::new();
    cached(&SEEDS, read_seeds_obs)
}

fn read_seeds_obs() -> Option<Vec<Vec<u8>>> {
    let v2 = shared_text("fuzz obs", "rinex/07590920.05o")?;
    let v3 = shared_text("fuzz obs", "spirent/Base-static_MO_Spirent.obs.gz")?;
    let first_epoch = |t: &str| -> String {
        let after = t.split_once("END OF HEADER").map(|x| x.1).unwrap_or("");
        after.lines().nth(1).unwrap_or("").chars().take(9).collect()
    };
    let day = first_epoch(&v2);
    let v2 = excerpt(&v2, "END OF HEADER", 60, |l| l.starts_with(&day));
    let v3 = excerpt(&v3, "END OF HEADER", 60, |l| l.starts_with('>'));
    Some(vec![v2.into_bytes(), v3.into_bytes()])
}

fn seeds_sp3() -> Option<Vec<Vec<u8>>> {
    static SEEDS: OnceLock<Option<Vec<Vec<u8>>>> = OnceLock::new();
    cached(&SEEDS, read_seeds_sp3)
}

fn read_seeds_sp3() -> Option<Vec<Vec<u8>>> {
    let t = shared_text("fuzz sp3", "sp3/igs15904.sp3")?;
    let mut out = String::new();
    let mut epochs = 0;
    for l in t.lines() {
        if l.starts_with('*') {
            epochs += 1;
            if epochs > 3 {
                break;
            }
        }
        out.push_str(l);
        out.push('\n');
    }
    out.push_str("EOF\n");
    Some(vec![out.into_bytes()])
}

fn scenario_seeds() -> Vec<(String, Vec<u8>)> {
    static SEEDS: OnceLock<Vec<(String, Vec<u8>)>> = OnceLock::new();
    cached(&SEEDS, read_scenario_seeds)
}

fn read_scenario_seeds() -> Vec<(String, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
        .collect();
    v.sort();
    assert!(v.len() >= 5, "scenario seeds: {}", v.len());
    v
}

fn tmp_file(tag: &str, name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgnss-fuzz-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    // Rewriting a file in place makes ext4 flush it on close (auto_da_alloc), 3 ms a case;
    // a fresh file is not flushed.
    let _ = std::fs::remove_file(&p);
    std::fs::write(&p, bytes).unwrap();
    p
}

const IMU_SEED: &str = "gps_week,tow_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s\n\
2057,410400.00,0.0100,-0.0200,-0.0980,0.000010,-0.000020,0.000030\n\
2057,410400.01,0.0110,-0.0190,-0.0981,0.000011,-0.000021,0.000031\n\
2057,410400.02,0.0120,-0.0180,-0.0979,0.000012,-0.000019,0.000029\n";

const IMU_SEED_T: &str = "t_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s\n\
0.00,0.0100,-0.0200,-0.0980,0.000010,-0.000020,0.000030\n\
0.01,0.0110,-0.0190,-0.0981,0.000011,-0.000021,0.000031\n";

const TRUTH_SEED: &str = "gps_week,tow_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s\n\
2057,410400.0,-2430601.828,-4702442.703,3546587.358,1.0,2.0,0.5\n\
2057,410401.0,-2430600.828,-4702440.703,3546587.858,1.0,2.0,0.5\n\
2057,410402.0,-2430599.828,-4702438.703,3546588.358,1.0,2.0,0.5\n";

const POS_SEED: &str = "% program   : dgnss\n\
%  GPST                  x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio\n\
2019/06/13 18:00:00.000  -2430601.8280  -4702442.7030   3546587.3580   2   9   0.5000   0.5000   0.5000   0.0000   0.0000   0.0000   1.00    0.0\n\
2019/06/13 18:00:01.000  -2430600.8280  -4702440.7030   3546587.8580   2   9   0.5000   0.5000   0.5000   0.0000   0.0000   0.0000   1.00    0.0\n";

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn scenario_toml_mutants_fail_cleanly(which in any::<Index>(), e in edits()) {
        let seeds = scenario_seeds();
        let (name, seed) = &seeds[which.index(seeds.len())];
        let text = String::from_utf8_lossy(&mutate(seed, &e)).into_owned();
        let file = PathBuf::from(format!("scenarios/fuzz-{name}"));
        let f2 = file.clone();
        let r = bounded(name, move || dgnss::scenario::ScenarioFile::from_toml_str(&text, &f2).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(msg.contains(&*file.to_string_lossy()), "{name}: error without the file: {msg}");
        }
    }

    #[test]
    fn rinex_nav_mutants_fail_cleanly(which in any::<Index>(), e in edits()) {
        let Some(seeds) = seeds_nav() else { return Ok(()) };
        let bytes = mutate(&seeds[which.index(seeds.len())], &e);
        let r = bounded("nav", move || NavFile::parse(&bytes).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(names_where(&msg), "nav error without a line: {msg}");
        }
    }

    #[test]
    fn rinex_obs_mutants_fail_cleanly(which in any::<Index>(), e in edits()) {
        let Some(seeds) = seeds_obs() else { return Ok(()) };
        let bytes = mutate(&seeds[which.index(seeds.len())], &e);
        let r = bounded("obs", move || ObsFile::parse(&bytes, ReceiverRole::Rover).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(names_where(&msg), "obs error without a line: {msg}");
        }
    }

    #[test]
    fn sp3_mutants_fail_cleanly(e in edits()) {
        let Some(seeds) = seeds_sp3() else { return Ok(()) };
        let bytes = mutate(&seeds[0], &e);
        let r = bounded("sp3", move || Sp3File::parse(&bytes).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(names_where(&msg), "sp3 error without a line: {msg}");
        }
    }

    #[test]
    fn imu_csv_mutants_fail_cleanly(which in any::<bool>(), e in edits()) {
        let seed = if which { IMU_SEED } else { IMU_SEED_T };
        let p = tmp_file("imu", "imu.csv", &mutate(seed.as_bytes(), &e));
        let p2 = p.clone();
        let start = GpsTime::from_week_tow(2057, 410_400.0);
        let r = bounded("imu", move || dgnss::recorded::read_imu_csv(&p2, start).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(msg.contains(&*p.to_string_lossy()), "imu error without the file: {msg}");
        }
    }

    #[test]
    fn truth_mutants_fail_cleanly(which in any::<bool>(), e in edits()) {
        let (name, seed) = if which { ("truth.csv", TRUTH_SEED) } else { ("truth.pos", POS_SEED) };
        let p = tmp_file("truth", name, &mutate(seed.as_bytes(), &e));
        let p2 = p.clone();
        let r = bounded("truth", move || dgnss::truth::Truth::read(&p2).map(|_| ()).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(msg.contains(&*p.to_string_lossy()), "truth error without the file: {msg}");
        }
    }
}

/// A complete one-job latency sweep directory with the mutated run file.
fn sweep_dir(tag: &str, run: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgnss-fuzz-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    let m = Manifest {
        command: dgnss::experiments::LATENCY_COMMAND.into(),
        scenario: "fuzz".into(),
        scenario_fingerprint: fingerprint("fuzz", 1),
        params: serde_json::json!({"latencies_s": [0.0], "kinds": ["line-fit"], "span_s": 500.0, "gamma": null}),
        total_jobs: 1,
    };
    std::fs::write(dir.join("manifest.json"), serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    std::fs::write(dir.join("runs/job-000000.json"), run).unwrap();
    dir
}

const RUN_SEED: &str = r#"{"latency_s":0.0,"correction":"line-fit","filters":[{"filter":"PVA","mean_h_m":0.41,"std_h_m":0.2,"p95_h_m":0.8,"within_1m_pct":97.5,"used_pct":99.1,"epochs":500},{"filter":"INS","mean_h_m":0.39,"std_h_m":0.19,"p95_h_m":0.75,"within_1m_pct":98.0,"used_pct":99.0,"epochs":500}],"ec":[{"sat":"G07","n":1200,"mean_m":0.05,"std_m":0.03},{"sat":"G08","n":1100,"mean_m":0.06,"std_m":0.02}],"scored_from_s":1300.0}"#;

proptest! {
    // Each case renders two PNG figures when the mutant is accepted: fewer cases by default.
    #![proptest_config(config(24))]

    #[test]
    fn merge_job_file_mutants_fail_cleanly(e in edits()) {
        let dir = sweep_dir("merge", &mutate(RUN_SEED.as_bytes(), &e));
        let out = dir.with_file_name(format!("{}-out", dir.file_name().unwrap().to_string_lossy()));
        let (d2, o2) = (dir.clone(), out.clone());
        let r = bounded("merge", move || dgnss::experiments::merge(&[d2], &o2).map_err(|e| e.to_string()));
        if let Err(msg) = r {
            prop_assert!(msg.contains("job-000000.json") || msg.contains("manifest"), "merge error without the file: {msg}");
        }
        let _ = std::fs::remove_dir_all(&out);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn fuzz_seeds_are_valid_inputs() {
    for (name, s) in scenario_seeds() {
        let text = String::from_utf8(s).unwrap();
        dgnss::scenario::ScenarioFile::from_toml_str(&text, Path::new(&name)).unwrap();
    }
    if let Some(s) = seeds_nav() {
        for b in s {
            assert!(!NavFile::parse(&b).unwrap().ephemerides.is_empty());
        }
    }
    if let Some(s) = seeds_obs() {
        for b in s {
            assert!(ObsFile::parse(&b, ReceiverRole::Rover).unwrap().epochs.len() > 2);
        }
    }
    if let Some(s) = seeds_sp3() {
        assert_eq!(Sp3File::parse(&s[0]).unwrap().epochs.len(), 3);
    }
    let start = GpsTime::from_week_tow(2057, 410_400.0);
    assert_eq!(
        dgnss::recorded::read_imu_csv(&tmp_file("seed", "imu.csv", IMU_SEED.as_bytes()), start)
            .unwrap()
            .len(),
        3
    );
    assert_eq!(
        dgnss::recorded::read_imu_csv(&tmp_file("seed", "imu2.csv", IMU_SEED_T.as_bytes()), start)
            .unwrap()
            .len(),
        2
    );
    dgnss::truth::Truth::read(&tmp_file("seed", "truth.csv", TRUTH_SEED.as_bytes())).unwrap();
    dgnss::truth::Truth::read(&tmp_file("seed", "truth.pos", POS_SEED.as_bytes())).unwrap();
    let dir = sweep_dir("seed", RUN_SEED.as_bytes());
    let out = dir.with_file_name(format!("{}-out", dir.file_name().unwrap().to_string_lossy()));
    dgnss::experiments::merge(std::slice::from_ref(&dir), &out).unwrap();
    assert!(out.join("latency.csv").exists());
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&dir);
}
