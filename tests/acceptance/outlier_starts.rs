//! The outlier Monte Carlo's hardest point for the INS (seed §IX, Fig. 3; issue 14 item 4):
//! μ = 6 m, γ = 3, two pseudorange outliers at every epoch. Under them the least-squares
//! fixes scatter by metres; with three *consecutive* agreeing fixes the start consensus was
//! met minutes late (the windowed consensus of session 11 starts within 30 s), and the INS then
//! starts from a stationary levelling carried by uncompensated gyros for that long. Its
//! tilt σ must have grown with the time since the levelling (`ins::start`); while it stayed
//! at the levelling's 0.02° the first Doppler rows after a late start failed by 20–50σ, the
//! INS coasted off by tens of metres, and its mean error over the scored 300 s was 3.5×
//! its outlier-free twin's (docs/findings.md, session 9).

use dgnss::experiments::{filter_set, prepared_for};
use dgnss::run::{load_scenario, run_rover, Prepared, RunSpec};
use estimator::navigation::filter::ins::InsFilter;
use estimator::navigation::filter::pva::PvaFilter;
use estimator::navigation::filter::replay::ImuReplay;
use estimator::navigation::filter::RoverFilter;
use sim::outliers::OutlierModel;

/// Ten trials of `dgnss outliers`' default scenario and trial seeds at μ = 6 m, γ = 3: the
/// INS's mean horizontal error over the scored span, summed over the trials, against its
/// outlier-free twin's. Measured 1.2× (trials 0–9, 20 trials 1.4×); 3.5× before the tilt σ
/// fix, so the 2× bound separates the two with margin either way.
#[test]
fn ins_under_mu6_outliers_stays_within_twice_its_outlier_free_error() {
    let loaded = load_scenario(None).expect("default scenario");
    let sc = &loaded.scenario;
    let warmup = sc.warmup_s();
    let p = prepared_for(sc, warmup + 300.0).expect("prepare");
    let kind = sc.corrections().kind();
    let latency = sc.channel.fixed_latency_s().unwrap_or(0.0);
    let (mut clean_sum, mut dirty_sum) = (0.0, 0.0);
    for trial in 0..10u64 {
        let seed = sim::rng::run_seed(sc.seed, "outliers/trial", trial);
        let mean_h = |outliers: Option<OutlierModel>| -> f64 {
            let mut spec = RunSpec::for_scenario(sc, kind, Some(latency), seed).expect("spec");
            spec.outliers = outliers;
            let mut filters = filter_set(&p, 3.0).expect("filters");
            let run = run_rover(&p.dataset, &spec, &mut filters).expect("run");
            let ins = run.filters.iter().position(|f| f == "INS").expect("an INS");
            let h: Vec<f64> =
                run.records[ins].iter().filter(|r| r.t_s > warmup).map(|r| r.horizontal_m()).collect();
            assert!(h.len() > 200, "trial {trial}: INS solved only {} scored epochs", h.len());
            h.iter().sum::<f64>() / h.len() as f64
        };
        let (clean, dirty) = (mean_h(None), mean_h(Some(OutlierModel::new(6.0).unwrap())));
        println!("trial {trial}: INS mean H {dirty:.3} m with outliers, {clean:.3} m without");
        clean_sum += clean;
        dirty_sum += dirty;
    }
    let ratio = dirty_sum / clean_sum;
    println!("INS mean H with / without μ = 6 m outliers: {ratio:.2}");
    assert!(ratio < 2.0, "INS degraded {ratio:.2}× by μ = 6 m outliers at γ = 3");
}

/// How the filters of a trial start and guard themselves: as `dgnss outliers` builds them
/// ([`Start::Default`]), or with the start of before session 11 (three *consecutive*
/// agreeing fixes, no heading-free INS start, the first passing LS exclusion stage), with or
/// without the lock monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    Default,
    Consecutive { lock_monitor: bool },
}

/// Both filters of `p` at threshold `gamma`, built as [`dgnss::run::filters`] builds them,
/// with the start and lock monitor of `start`.
fn filters_for(p: &Prepared, gamma: f64, start: Start) -> Vec<Box<dyn RoverFilter + Send>> {
    let Start::Consecutive { lock_monitor } = start else {
        return filter_set(p, gamma).expect("filters");
    };
    let sc = &p.scenario;
    let settings = sc.filter().with_gamma(gamma).expect("gamma");
    let mut pva = settings.pva();
    let mut ins = settings.ins(sc.imu.antenna_lever_arm_b_m, 1.0 / sc.time.imu_rate_hz);
    pva.init_consensus_window = pva.init_consensus_epochs;
    ins.init_consensus_window = ins.init_consensus_epochs;
    // The start of before session 13 too: the INS waits for motion, the LS exclusion takes
    // the first passing stage (with the heading-free start INS trial 7 at μ = 10 m, γ = 4
    // starts at 15 s and does not lock: 0.230 m against 0.216 m outlier-free).
    ins.stationary_start = false;
    pva.lsq.most_consistent_exclusion = false;
    ins.lsq.most_consistent_exclusion = false;
    if !lock_monitor {
        pva.lock_monitor = None;
        ins.lock_monitor = None;
    }
    let pva = PvaFilter::new(pva).expect("PVA");
    let ins = InsFilter::new(ins).expect("INS");
    vec![Box::new(pva), Box::new(ImuReplay::new(ins, p.imu.clone()))]
}

/// One trial of `dgnss outliers`' default scenario: `filter`'s mean horizontal error over the
/// scored span without and with outliers of mean size `mu_m` at NP threshold `gamma`.
fn trial_mean_h(filter: &str, trial: u64, mu_m: f64, gamma: f64, start: Start) -> (f64, f64) {
    let loaded = load_scenario(None).expect("default scenario");
    let sc = &loaded.scenario;
    let warmup = sc.warmup_s();
    let p = prepared_for(sc, warmup + 300.0).expect("prepare");
    let kind = sc.corrections().kind();
    let latency = sc.channel.fixed_latency_s().unwrap_or(0.0);
    let seed = sim::rng::run_seed(sc.seed, "outliers/trial", trial);
    let mean_h = |outliers: Option<OutlierModel>| -> f64 {
        let mut spec = RunSpec::for_scenario(sc, kind, Some(latency), seed).expect("spec");
        spec.outliers = outliers;
        let mut filters = filters_for(&p, gamma, start);
        let run = run_rover(&p.dataset, &spec, &mut filters).expect("run");
        let k = run.filters.iter().position(|f| f == filter).expect("the filter");
        let h: Vec<f64> =
            run.records[k].iter().filter(|r| r.t_s > warmup).map(|r| r.horizontal_m()).collect();
        assert!(h.len() > 200, "{filter} solved only {} scored epochs", h.len());
        h.iter().sum::<f64>() / h.len() as f64
    };
    (mean_h(None), mean_h(Some(OutlierModel::new(mu_m).unwrap())))
}

/// The position lock (issue 14 item 4): trial 7 of `dgnss outliers` at μ = 10 m, γ = 4, with
/// the consecutive start consensus, starts its INS at 108 s with the fix 2 m off
/// horizontally and 7 m vertically; within 10 s it sits 7–8 m off with a (0.6 m)² position
/// covariance, rejecting about half of its code rows, and without the lock monitor it
/// stayed there for the whole scored span: mean H 8.07 m against 0.228 m outlier-free (35×).
/// The monitor releases it at 177 s onto the median of the recent fixes (docs/findings.md,
/// session 10). (With the default windowed consensus this trial starts at 65 s and does not
/// lock, so the lock is made with the old start.)
#[test]
fn ins_locked_metres_off_by_mu10_outliers_is_released() {
    assert_lock_released("INS", 7, 10.0, 4.0);
}

/// Trial `trial` at μ = `mu_m`, γ = `gamma` with the consecutive start consensus: without the
/// lock monitor `filter` locks (more than 3× its outlier-free mean H), with it it is back
/// within 1.3× (issue 14 item 4's INS bound).
fn assert_lock_released(filter: &str, trial: u64, mu_m: f64, gamma: f64) {
    let locked = trial_mean_h(filter, trial, mu_m, gamma, Start::Consecutive { lock_monitor: false });
    let (clean, dirty) = trial_mean_h(filter, trial, mu_m, gamma, Start::Consecutive { lock_monitor: true });
    println!(
        "trial {trial}, μ = {mu_m} m, γ = {gamma}: {filter} mean H {dirty:.3} m with outliers, \
         {clean:.3} m without; {:.3} m without the monitor",
        locked.1
    );
    assert!(locked.1 > 3.0 * locked.0, "no lock to release: {:.3} m against {:.3} m", locked.1, locked.0);
    assert!(dirty < 1.3 * clean, "{filter} {dirty:.3} m against {clean:.3} m outlier-free: still locked");
}

/// The same lock in the PVA filter: trial 7 at μ = 12 m, γ = 4 with the consecutive start
/// consensus, mean H 2.17 m against 0.217 m outlier-free without the lock monitor (10×;
/// trial 9 6.4×).
#[test]
fn pva_locked_metres_off_by_mu12_outliers_is_released() {
    assert_lock_released("PVA", 7, 12.0, 4.0);
}

/// The first solution's time of each filter (PVA, INS) in one run of trial `trial` at μ =
/// `mu_m` (None: outlier-free), γ = 3, with the filters of `start`.
fn first_solutions_s(p: &Prepared, trial: u64, mu_m: Option<f64>, start: Start) -> Vec<f64> {
    let sc = &p.scenario;
    let kind = sc.corrections().kind();
    let latency = sc.channel.fixed_latency_s().unwrap_or(0.0);
    let seed = sim::rng::run_seed(sc.seed, "outliers/trial", trial);
    let mut spec = RunSpec::for_scenario(sc, kind, Some(latency), seed).expect("spec");
    spec.outliers = mu_m.map(|mu| OutlierModel::new(mu).unwrap());
    let mut filters = filters_for(p, 3.0, start);
    let run = run_rover(&p.dataset, &spec, &mut filters).expect("run");
    run.records.iter().map(|r| r.first().map_or(f64::INFINITY, |e| e.t_s)).collect()
}

/// Issue 14 item 4's first bound: under the §IX-A outliers at μ = 6 m, γ = 3 (trials 0–9)
/// each filter's first solution comes within 30 s of its outlier-free twin's (PVA at 11 s;
/// INS at 63 s, when the car pulls away after the route's 60 s dwell: the ADIS16360 cannot
/// gyrocompass, so the INS takes its heading from the moving car's velocity). Measured: PVA
/// at most 22 s, INS at most 84 s (20 trials). With three *consecutive* agreeing fixes the
/// first starts came at 213 s (PVA) and 290 s (INS) on average, the latest after 500 s.
#[test]
fn both_filters_start_within_30_s_of_their_outlier_free_start_under_mu6_outliers() {
    let loaded = load_scenario(None).expect("default scenario");
    let sc = &loaded.scenario;
    let p = prepared_for(sc, sc.warmup_s() + 300.0).expect("prepare");
    let clean = first_solutions_s(&p, 0, None, Start::Default);
    println!("outlier-free first solutions: PVA {:.0} s, INS {:.0} s", clean[0], clean[1]);
    let mut late = Vec::new();
    for trial in 0..10u64 {
        let dirty = first_solutions_s(&p, trial, Some(6.0), Start::Default);
        println!("trial {trial}: first solutions PVA {:.0} s, INS {:.0} s", dirty[0], dirty[1]);
        for (name, (d, c)) in ["PVA", "INS"].iter().zip(dirty.iter().zip(&clean)) {
            if *d > c + 30.0 {
                late.push(format!("trial {trial} {name} at {d:.0} s (outlier-free {c:.0} s)"));
            }
        }
    }
    assert!(late.is_empty(), "started more than 30 s late: {late:?}");
}

/// Issue 14 item 4's first bound read literally: both filters start within 30 s of the run
/// start under the §IX-A outliers, γ = 3, at μ = 6, 8 and 10 m (trials 0–9 each). The INS
/// starts at rest with its heading free (`ins::start::HeadingFree`): before it, it waited for
/// the car to pull away after the route's 60 s dwell (63 s outlier-free), since the
/// ADIS16360 cannot gyrocompass. The LS fixes' most consistent exclusion over one and two
/// satellites keeps the consensus from waiting on fixes with one outlier left in (without
/// it, μ = 8 m trials 7 and 8 started at 45 and 35 s). Measured: at most 30 s (μ = 8 and 10 m,
/// trial 7), both filters at the same epoch (docs/findings.md, session 13).
#[test]
fn both_filters_start_within_30_s_of_the_run_start_under_mu_6_8_10_outliers() {
    let loaded = load_scenario(None).expect("default scenario");
    let sc = &loaded.scenario;
    let p = prepared_for(sc, sc.warmup_s() + 300.0).expect("prepare");
    let mut late = Vec::new();
    for mu in [6.0, 8.0, 10.0] {
        for trial in 0..10u64 {
            let first = first_solutions_s(&p, trial, Some(mu), Start::Default);
            println!(
                "μ = {mu} m, trial {trial}: first solutions PVA {:.0} s, INS {:.0} s",
                first[0], first[1]
            );
            for (name, t) in ["PVA", "INS"].iter().zip(&first) {
                if *t > 30.0 {
                    late.push(format!("μ = {mu} m trial {trial} {name} at {t:.0} s"));
                }
            }
        }
    }
    assert!(late.is_empty(), "started more than 30 s after the run start: {late:?}");
}
