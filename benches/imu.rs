//! IMU hot paths: generating IMU samples from the street route (exact increments by
//! Gauss–Legendre quadrature of the inertial truth + ADIS16360 error model), the error model
//! alone, one strapdown mechanization step (the GNSS/INS filter's 200 Hz propagation), and
//! the whole 1 800 s measured record of the default route as `dgnss run` makes it (in place
//! in its shared slice) and as it was made before (a vector, then copied into the slice).
//! Run: `cargo bench --bench imu`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use estimator::navigation::filter::ins::mechanization::{propagate, NavState, Strapdown};
use estimator::types::frames::Body;
use estimator::types::time::GpsTime;
use sim::imu::{ImuErrorModel, ImuSimulator, ImuSpec};
use sim::rng::stream;
use sim::trajectory::street::{RouteConfig, StreetTrajectory};
use sim::trajectory::Trajectory;
use std::hint::black_box;
use std::time::Duration;

fn bench_imu(c: &mut Criterion) {
    let start = GpsTime::from_week_tow(2000, 345_600.0);
    let route =
        StreetTrajectory::new(start, &RouteConfig::default(), &mut stream(1, "route/traffic")).unwrap();
    let mut g = c.benchmark_group("imu");
    g.sample_size(30).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    g.throughput(Throughput::Elements(1));

    // One IMU sample (true + measured) per iteration, cycling through the whole route.
    let mut sim = ImuSimulator::new(&route, &ImuSpec::adis16360(), 200.0, stream(1, "imu/rover")).unwrap();
    g.bench_function("sample_generation_truth_plus_adis16360", |b| {
        b.iter(|| match sim.next_pair() {
            Some(p) => black_box(p),
            None => {
                sim =
                    ImuSimulator::new(&route, &ImuSpec::adis16360(), 200.0, stream(1, "imu/rover")).unwrap();
                black_box(sim.next_pair().unwrap())
            }
        })
    });

    // The error model alone on a fixed true sample.
    let truth = ImuSimulator::new(&route, &ImuSpec::error_free(), 200.0, stream(1, "imu/x"))
        .unwrap()
        .nth(40_000)
        .unwrap()
        .truth;
    let mut rng = stream(2, "imu/rover");
    let mut model = ImuErrorModel::new(&ImuSpec::adis16360(), 0.005, &mut rng).unwrap();
    g.bench_function("adis16360_error_model", |b| {
        b.iter(|| black_box(model.corrupt(black_box(&truth), &mut rng)))
    });

    // One mechanization step.
    let s0 = route.state_at(truth.t.add_seconds(-0.005));
    let nav =
        NavState { t: s0.t, pos_m: s0.pos_m, vel_m_s: s0.vel_m_s, att_ecef_from_body: s0.att_ecef_from_body };
    let mut mech = Strapdown::new();
    let (ba, bg) = (Body::new(1e-3, -2e-3, 3e-3), Body::new(1e-5, 2e-5, -1e-5));
    g.bench_function("strapdown_step_two_sample", |b| {
        b.iter(|| black_box(mech.step(black_box(&nav), black_box(&truth), &ba, &bg).unwrap()))
    });
    g.bench_function("propagate_single_sample", |b| {
        b.iter(|| black_box(propagate(black_box(&nav), black_box(&truth), &ba, &bg).unwrap()))
    });
    g.finish();
}

/// The measured record of the default 1 800 s route (360 000 samples, 23 MB), per record.
fn bench_imu_record(c: &mut Criterion) {
    let start = GpsTime::from_week_tow(2000, 345_600.0);
    let route =
        StreetTrajectory::new(start, &RouteConfig::default(), &mut stream(1, "route/traffic")).unwrap();
    let end = start.add_seconds(1_800.005);
    let simulator =
        || ImuSimulator::new(&route, &ImuSpec::adis16360(), 200.0, stream(1, "imu/rover")).unwrap();
    let mut g = c.benchmark_group("imu_record");
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(6));
    g.bench_function("default_1800s_vec_then_arc", |b| {
        b.iter(|| {
            let mut sim = simulator();
            let v: Vec<_> = std::iter::from_fn(|| sim.next_measured()).take_while(|s| s.t <= end).collect();
            let shared: std::sync::Arc<[_]> = v.into();
            black_box(shared)
        })
    });
    g.bench_function("default_1800s_in_place", |b| b.iter(|| black_box(simulator().measured_until(end))));
    g.finish();
}

criterion_group!(benches, bench_imu, bench_imu_record);
criterion_main!(benches);
