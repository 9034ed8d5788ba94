//! `dgnss process` on recorded files, stage by stage, on the files `dgnss simulate` writes
//! for the built-in default scenario over 900 s (RINEX 2.11, 1 Hz; the 500 s line-fit
//! windows fill, so the base's steady state is included):
//!
//! - `process/read_rover_obs`: read and parse the rover observation file.
//! - `process/load`: both observation files and the navigation file read, checked, and the
//!   base station run over all its epochs (line-fit publications only, as `process` does).
//! - `process/replay_pva`: the rover chain (channel, corrector, receiver, PVA filter) over
//!   every rover epoch, keeping the solutions.
//! - `process/solution_files`: the `.pos` and NMEA GGA text of those solutions.
//!
//! The whole process against RTKLIB `rnx2rtkp` is measured from outside (BENCHMARKS.md).
//! Run: `cargo bench --bench process`.
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use dgnss::recorded::{Recorded, RecordedFiles};
use dgnss::run::{max_age_for_latency_s, RunSpec};
use dgnss::solution_files::{gga_file, pos_file};
use estimator::formats::rinex::obs::ObsFile;
use estimator::navigation::corrections::CorrectionKind;
use estimator::navigation::filter::pva::PvaFilter;
use estimator::navigation::filter::RoverFilter;
use estimator::types::observation::ReceiverRole;
use sim::channel::{ChannelConfig, LatencyModel};
use sim::world::World;
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let sc = common::scenario(common::default_seed(), 900.0);
    let dir = std::env::temp_dir().join(format!("dgnss-bench-process-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dgnss::world_output::write_run(World::from_scenario(&sc).expect("world"), &dir).expect("write files");
    let files = RecordedFiles::simulated_in(&dir);
    let kind = CorrectionKind::LineFit;
    let load = || Recorded::load(&files, sc.corrections().clone(), Some(kind)).expect("load");
    let rec = load();
    let spec = RunSpec {
        kind,
        channel: ChannelConfig::default()
            .with_latency(LatencyModel::Fixed { latency_s: 0.0 })
            .expect("fixed latency"),
        seed: 0,
        outliers: None,
        noise: sc.filter().noise(),
        max_age_s: max_age_for_latency_s(sc.corrections().max_age_s(), 0.0),
    };
    let replay = || {
        let mut filters: Vec<Box<dyn RoverFilter + Send>> =
            vec![Box::new(PvaFilter::new(sc.filter().pva()).expect("pva"))];
        rec.replay(&spec, &mut filters).expect("replay")
    };
    let fixes = replay().fixes.remove(0);

    let mut g = c.benchmark_group("process");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function("read_rover_obs", |b| {
        b.iter(|| black_box(ObsFile::read(&files.rover, ReceiverRole::Rover).expect("read")))
    });
    g.bench_function("load", |b| b.iter(|| black_box(load())));
    g.bench_function("replay_pva", |b| b.iter(|| black_box(replay())));
    g.bench_function("solution_files", |b| {
        b.iter(|| black_box((pos_file(&fixes, &[]).len(), gga_file(&fixes).len())))
    });
    g.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
