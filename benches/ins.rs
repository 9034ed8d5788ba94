//! The GNSS/INS EKF's hot paths on the built-in default scenario (fixture:
//! `dgnss::run::prepare` over 200 s of the street route with the consumer IMU record;
//! the filter is run through the first 199 GNSS epochs so it is aligned and running):
//!
//! - `ins/mechanization_step`: one two-sample strapdown step (`Strapdown::step`) on a
//!   recorded 200 Hz IMU sample at the filter's current navigation state; ×200 per
//!   simulated second.
//! - `ins/covariance_per_second/block_N`: the 15-state inertial error transition over one
//!   simulated second — 200 `TransitionAccumulator::push` (F and its discretization once per
//!   block of N samples) and `finish`; N = 1 is the per-sample discretization, N = 20 the
//!   fixed 0.1 s blocks (`model::COVARIANCE_BLOCK_SAMPLES`). `ins/covariance_per_second/merged`:
//!   the filter's default accumulator, which merges those blocks while F stays nearly constant
//!   (here F is constant, so the second is one block at the order-7 series).
//! - `ins/covariance_per_gnss_epoch/n`: the full (15 + m)² propagation P ← Φ P Φᵀ + Q once
//!   per GNSS epoch, with the running filter's P and the accumulated Φ, Q of 200 samples.
//! - `ins/gnss_epoch_update/m`: one `process_gnss` on the running filter (bridging,
//!   propagation, DD formation, measurement update with screening, injection) with the
//!   last epoch's first m satellites (the largest m is the full epoch); includes the filter
//!   clone, measured separately as `ins/filter_clone_baseline`.
//! - `ins/imu_sample_full`: `InsFilter::process_imu_sample` (mechanization + accumulator),
//!   what the filter does per IMU sample.
//!
//! Run: `cargo bench --bench ins`.
mod common;

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use estimator::navigation::double_difference::GnssEpoch;
use estimator::navigation::filter::ins::mechanization::Strapdown;
use estimator::navigation::filter::ins::model::{self, Linearization, TransitionAccumulator};
use estimator::navigation::filter::kalman::{predict_covariance, Workspace};
use estimator::navigation::filter::RoverFilter;
use estimator::types::frames::Body;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Duration;

fn benches(c: &mut Criterion) {
    let p = common::prepared(common::default_seed(), 200.0);
    let (f, last) = common::ins_before_last_epoch(&p);
    let cfg = *f.config();
    let nav = *f.nav_state();
    // The IMU sample right after the filter's state.
    let k = p.imu.iter().position(|s| s.t > nav.t).unwrap_or(p.imu.len() - 1);
    let sample = p.imu[k];
    let dt_s = sample.dt_s;
    let mut g = c.benchmark_group("ins");
    g.sample_size(30).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));

    // 1. Mechanization step.
    let mut mech = Strapdown::new();
    let _ = mech.step(&nav, &p.imu[k - 1], &Body::zeros(), &Body::zeros());
    let (ba, bg) = f.biases();
    g.bench_function("mechanization_step", |b| {
        b.iter(|| mech.clone().step(black_box(&nav), black_box(&sample), &ba, &bg))
    });

    // 2a. Covariance work per IMU sample (15 states).
    let w = model::gqgt(&cfg.imu);
    let lin = Linearization {
        c_eb: nav.att_ecef_from_body.to_rotation_matrix().into_inner(),
        f_ib_b_m_s2: sample.f_ib_b_m_s2().0 - ba.0,
        pos_m: nav.pos_m.0,
    };
    for block in [Some(1), Some(model::COVARIANCE_BLOCK_SAMPLES), None] {
        let name = block.map_or("merged".to_string(), |n| format!("block_{n}"));
        g.bench_function(BenchmarkId::new("covariance_per_second", name), |b| {
            b.iter_batched_ref(
                || block.map_or_else(TransitionAccumulator::default, TransitionAccumulator::with_block),
                |acc| {
                    for _ in 0..200 {
                        acc.push(black_box(&lin), &cfg.imu, &w, dt_s);
                    }
                    acc.finish(&cfg.imu, &w).0[(0, 0)]
                },
                BatchSize::SmallInput,
            )
        });
    }

    // 2b. Full propagation once per GNSS epoch, n = 15 + m (the running filter's P).
    let mut acc = TransitionAccumulator::default();
    for _ in 0..200 {
        acc.push(&lin, &cfg.imu, &w, dt_s);
    }
    let (acc_phi, acc_q) = acc.finish(&cfg.imu, &w);
    let p0 = f.covariance().clone();
    let n = p0.nrows();
    let mut phi = DMatrix::<f64>::identity(n, n);
    let mut q = DMatrix::<f64>::zeros(n, n);
    for i in 0..15 {
        for j in 0..15 {
            phi[(i, j)] = acc_phi[(i, j)];
            q[(i, j)] = acc_q[(i, j)];
        }
    }
    for i in 15..n {
        phi[(i, i)] = (-1.0f64 / 30.0).exp();
        q[(i, i)] = 0.1;
    }
    let mut ws = Workspace::default();
    g.bench_function(BenchmarkId::new("covariance_per_gnss_epoch", n), |b| {
        b.iter_batched_ref(
            || p0.clone(),
            |pm| predict_covariance(pm, black_box(&phi), &q, &mut ws),
            BatchSize::SmallInput,
        )
    });

    // 3. One GNSS epoch on the running filter, m satellites.
    let m_all = last.meas.len();
    for m in (5..m_all).step_by(2).chain([m_all]) {
        let ep = GnssEpoch { t: last.t, meas: last.meas[..m].to_vec() };
        let mut probe = f.clone();
        let used = probe.process_gnss(&ep).map(|s| s.counts.used()).unwrap_or(0);
        eprintln!("ins/gnss_epoch_update/{m}: n = {n} error states, {used} DD rows used");
        g.bench_function(BenchmarkId::new("gnss_epoch_update", m), |b| {
            b.iter_batched(
                || f.clone(),
                |mut fi| fi.process_gnss(black_box(&ep)).map(|s| s.counts.used()),
                BatchSize::SmallInput,
            )
        });
    }
    g.bench_function("filter_clone_baseline", |b| b.iter(|| black_box(f.clone())));

    // 4. What the filter does per IMU sample.
    g.bench_function("imu_sample_full", |b| {
        b.iter_batched_ref(
            || f.clone(),
            |fi| fi.process_imu_sample(black_box(&sample)),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(ins, benches);
criterion_main!(ins);
