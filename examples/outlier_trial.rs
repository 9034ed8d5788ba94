//! One trial of the outlier Monte Carlo (seed §IX, Fig. 3) looked at epoch by epoch: the
//! same trial seed as `dgnss outliers` (trial index K), run with and without the §IX-A
//! outliers at one μ and γ, printing per filter the mean horizontal error after the warm-up
//! and the epochs where the corrupted run is worse than its clean twin by more than 0.5 m.
//!
//! Run: `cargo run --release --example outlier_trial [MU_M] [GAMMA] [TRIALS]`
//! (default μ = 6 m, γ = 3, trials 0..20). Environment switches:
//! - `STARTS=1`: list every (re)start (and lock release) of each filter with its error then and 10 s later
//!   (`CLEAN=1`: of the outlier-free twin instead);
//! - `VERBOSE=1`: the epochs where the corrupted run is worse than its twin by 0.5 m, and
//!   every epoch in `T0`..`T1` (s); `TRIAL=K` restricts them to trial K;
//! - `FROM=s`: score from this time instead of the end of the warm-up.

use dgnss::experiments::{filter_set, prepared_for};
use dgnss::run::{load_scenario, run_rover, RunSpec};
use sim::outliers::OutlierModel;

fn main() {
    let arg = |i: usize, d: f64| std::env::args().nth(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (mu, gamma, trials) = (arg(1, 6.0), arg(2, 3.0), arg(3, 20.0) as usize);
    let verbose = std::env::var("VERBOSE").is_ok();
    let only: Option<usize> = std::env::var("TRIAL").ok().and_then(|s| s.parse().ok());
    let t0: f64 = std::env::var("T0").ok().and_then(|s| s.parse().ok()).unwrap_or(f64::INFINITY);
    let t1: f64 = std::env::var("T1").ok().and_then(|s| s.parse().ok()).unwrap_or(f64::NEG_INFINITY);
    let loaded = load_scenario(None).expect("default scenario");
    let sc = &loaded.scenario;
    let warmup = sc.warmup_s();
    let p = prepared_for(sc, warmup + 300.0).expect("prepare");
    let kind = sc.corrections().kind();
    let latency = sc.channel.fixed_latency_s().unwrap_or(0.0);
    for trial in 0..trials {
        let seed = sim::rng::run_seed(sc.seed, "outliers/trial", trial as u64);
        let run = |o: Option<OutlierModel>| {
            let mut spec = RunSpec::for_scenario(sc, kind, Some(latency), seed).expect("spec");
            spec.outliers = o;
            let mut f = filter_set(&p, gamma).expect("filters");
            run_rover(&p.dataset, &spec, &mut f).expect("run")
        };
        let clean = run(None);
        let dirty = run(Some(OutlierModel::new(mu).unwrap()));
        for (fi, name) in dirty.filters.iter().enumerate() {
            let after = |r: &dgnss::run::RunRecords| -> Vec<dgnss::run::EpochRecord> {
                r.records[fi]
                    .iter()
                    .filter(|e| {
                        e.t_s > std::env::var("FROM").ok().and_then(|s| s.parse().ok()).unwrap_or(warmup)
                    })
                    .cloned()
                    .collect()
            };
            let (c, d) = (after(&clean), after(&dirty));
            let mean = |v: &[dgnss::run::EpochRecord]| {
                v.iter().map(|e| e.horizontal_m()).sum::<f64>() / v.len().max(1) as f64
            };
            let used = |v: &[dgnss::run::EpochRecord]| {
                100.0 * v.iter().map(|e| e.used).sum::<usize>() as f64
                    / v.iter().map(|e| e.available).sum::<usize>().max(1) as f64
            };
            println!(
                "trial {trial:2} {name:4} clean {:.3} m ({:.1} % used)  outliers {:.3} m ({:.1} % used)  ratio {:.2}",
                mean(&c),
                used(&c),
                mean(&d),
                used(&d),
                mean(&d) / mean(&c)
            );
            if verbose {
                println!(
                    "   first record: clean {:?} dirty {:?}; dirty epochs {} clean {}",
                    c.first().map(|e| e.t_s),
                    d.first().map(|e| e.t_s),
                    d.len(),
                    c.len()
                );
            }
            if std::env::var("STARTS").is_ok() {
                let all =
                    if std::env::var("CLEAN").is_ok() { &clean.records[fi] } else { &dirty.records[fi] };
                for (k, e) in all.iter().enumerate() {
                    let new = k == 0 || e.t_s - all[k - 1].t_s > 1.5 || e.reinit;
                    if new {
                        let later = all.iter().find(|x| x.t_s >= e.t_s + 10.0);
                        println!(
                            "   {name} start {:6.1}  H {:.2} V {:+.2}  (+10 s: H {:.2} V {:+.2})",
                            e.t_s,
                            e.horizontal_m(),
                            e.err_ned_m[2],
                            later.map_or(f64::NAN, |x| x.horizontal_m()),
                            later.map_or(f64::NAN, |x| x.err_ned_m[2])
                        );
                    }
                }
            }
            if verbose && (only.is_none() || only == Some(trial)) {
                for b in &d {
                    let Some(a) = c.iter().find(|a| (a.t_s - b.t_s).abs() < 1e-6) else { continue };
                    if b.horizontal_m() > a.horizontal_m() + 0.5 || (b.t_s >= t0 && b.t_s <= t1) {
                        println!(
                            "   t {:7.1}  clean {:.2}  dirty {:.2} NED ({:+.2},{:+.2},{:+.2}) used {}/{} rej {} sigN {:.2} nis {:?} reinit {}",
                            b.t_s, a.horizontal_m(), b.horizontal_m(), b.err_ned_m[0], b.err_ned_m[1], b.err_ned_m[2],
                            b.used, b.available, b.rejected, b.sigma_ned_m[0], b.nis, b.reinit
                        );
                    }
                }
            }
        }
    }
}
