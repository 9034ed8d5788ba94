//! Filter covariance kernels and the PVA epoch, with baselines in the same run.
//!
//! PVA sizes n = 9 + m, m = 5–12 satellites (2(m − 1) DD rows: pseudorange and range rate):
//! - `pva_predict/<kernel>/n`: P ← Φ P Φᵀ + Q.
//! - `pva_update/<kernel>/n`: S = H P Hᵀ + R, Cholesky, K = P Hᵀ S⁻¹ (solve), δx, Joseph
//!   form — the PVA measurement update vs number of satellites.
//! - `pva_epoch/nalgebra_dyn/n`: one full `PvaFilter::process_gnss` (DD formation,
//!   prediction, update with screening, health check) on a synthetic epoch of m satellites,
//!   the rover standing (the standstill test holds it: the standing path).
//! - `pva_epoch/nalgebra_dyn_moving/n` (m = 5, 8, 12): the same with the rover driving a
//!   circle at 15 m/s (the moving path: the two-mode weights, no hold).
//!
//! GNSS/INS sizes n = 15 + m, m ∈ {5, 8, 10, 12} (the INS error state, same DD rows):
//! - `ins_predict/<kernel>/n`, `ins_update/<kernel>/n`: the same two kernels.
//! - `ins_accumulate_15/<kernel>`: the per-IMU-sample 15 × 15 transition chaining of the
//!   INS (Q ← Φᵢ Q Φᵢᵀ + Qᵢ, Φ ← Φᵢ Φ; 200 times per simulated second), including a
//!   reset copy of Φ and Q per iteration in every kernel.
//!
//! Kernels:
//! - `nalgebra_dyn`: the estimator's code (`estimator::navigation::filter::kalman::{predict_covariance,
//!   update}` on `DMatrix`, reused workspace, screening disabled; it also computes the NIS and
//!   symmetrizes) — for `ins_accumulate_15`, `DMatrix` gemm into preallocated buffers.
//! - `nalgebra_fixed`: the same equations on stack `SMatrix<f64, N, N>` with sizes known at
//!   compile time (symmetrized; `ins_accumulate_15`: the estimator's own `Mat15` code path).
//! - `faer` (with `--features faer`): preallocated `faer::Mat`, in-place LLᵀ and triangular
//!   solves, `Par::Seq`.
//!
//! Every kernel is checked against `nalgebra_dyn` on the benchmark's own inputs before it is
//! timed (max abs difference of P and δx < 1e-8).
//!
//! Run: `cargo bench --bench filter_update --features faer` (≈ 2 min).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use estimator::navigation::double_difference::{CompensatedMeasurement, DdKind, GnssEpoch};
use estimator::navigation::filter::kalman::{self, LinearMeasurement, RowLabel, Workspace};
use estimator::navigation::filter::pva::{PvaConfig, PvaFilter};
use estimator::navigation::filter::RoverFilter;
use estimator::navigation::outlier::NpTest;
use estimator::types::frames::{Ecef, Geodetic, Ned};
use estimator::types::sat::SatId;
use estimator::types::time::GpsTime;
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;

/// Satellites of the PVA sweep.
const PVA_SATS: [usize; 8] = [5, 6, 7, 8, 9, 10, 11, 12];

/// Deterministic pseudo-random numbers in [−1, 1) (no RNG dependency in the bench).
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// A filter-shaped problem with `base` kinematic states (9: PVA p/v/a; 15: INS δp, δv, ε,
/// δb_a, δb_g) plus one multipath state per satellite: SPD P (n × n), structured Φ, SPD Q,
/// H (2(m − 1) × n) with the DD structure (pseudorange rows on position, attitude and the
/// multipath differences; range-rate rows on velocity, attitude and gyro bias for the INS),
/// full DD R (D Σ Dᵀ: 2 on the diagonal, 1 within a block).
fn problem(base: usize, m: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, LinearMeasurement) {
    let n = base + m;
    let rows = 2 * (m - 1);
    let mut seed = 42 + m as u64 + 1000 * base as u64;
    let a = DMatrix::from_fn(n, n, |_, _| lcg(&mut seed));
    let p = &a * a.transpose() + DMatrix::identity(n, n);
    let mut phi = DMatrix::identity(n, n);
    if base == 9 {
        for i in 0..6 {
            phi[(i, i + 3)] = 1.0;
        }
        for i in 0..3 {
            phi[(i, i + 6)] = 0.5;
            phi[(i + 6, i + 6)] = 0.7;
        }
    } else {
        for i in 0..3 {
            phi[(i, i + 3)] = 1.0; // δp ← δv
            phi[(i + 3, i + 9)] = 1.0; // δv ← δb_a
            phi[(i + 6, i + 12)] = -1.0; // ε ← δb_g
        }
        // δv ← ε through the specific force [f×].
        let f = [0.3, -0.2, 9.8];
        phi[(3, 7)] = -f[2];
        phi[(3, 8)] = f[1];
        phi[(4, 6)] = f[2];
        phi[(4, 8)] = -f[0];
        phi[(5, 6)] = -f[1];
        phi[(5, 7)] = f[0];
        for i in 9..15 {
            phi[(i, i)] = 0.999;
        }
    }
    for i in base..n {
        phi[(i, i)] = 0.97;
    }
    let b = DMatrix::from_fn(n, n, |_, _| 0.1 * lcg(&mut seed));
    let q = &b * b.transpose() + DMatrix::identity(n, n) * 1e-3;
    let mut h = DMatrix::zeros(rows, n);
    for j in 0..rows {
        let pr = j < m - 1;
        let off = if pr { 0 } else { 3 };
        for k in 0..3 {
            h[(j, off + k)] = lcg(&mut seed);
            if base == 15 {
                h[(j, 6 + k)] = 0.1 * lcg(&mut seed);
                if !pr {
                    h[(j, 12 + k)] = 0.1 * lcg(&mut seed);
                }
            }
        }
        if pr {
            h[(j, base + j + 1)] = 1.0;
            h[(j, base)] = -1.0;
        }
    }
    let mut r = DMatrix::zeros(rows, rows);
    for i in 0..rows {
        for j in 0..rows {
            let same = (i < m - 1) == (j < m - 1);
            r[(i, j)] = if i == j {
                2.0
            } else if same {
                1.0
            } else {
                0.0
            };
        }
    }
    let dz = DVector::from_fn(rows, |_, _| lcg(&mut seed));
    let sat = |i: usize| SatId::gps(i as u8 + 1).expect("prn");
    let labels = (0..rows)
        .map(|j| RowLabel {
            kind: if j < m - 1 { DdKind::Pseudorange } else { DdKind::RangeRate },
            sat: sat(j % (m - 1) + 1),
            pivot: sat(0),
        })
        .collect();
    (p, phi, q, LinearMeasurement { dz, h, r, labels })
}

fn max_abs_diff(a: impl IntoIterator<Item = f64>, b: impl IntoIterator<Item = f64>) -> f64 {
    a.into_iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The same equations on compile-time sizes.
mod fixed {
    use nalgebra::{SMatrix, SVector};

    pub fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
        for i in 0..N {
            for j in (i + 1)..N {
                let v = 0.5 * (p[(i, j)] + p[(j, i)]);
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
    }

    pub fn predict<const N: usize>(
        p: &mut SMatrix<f64, N, N>,
        phi: &SMatrix<f64, N, N>,
        q: &SMatrix<f64, N, N>,
    ) {
        *p = phi * *p * phi.transpose() + q;
        symmetrize(p);
    }

    /// δx, or `None` if S is not positive definite.
    pub fn update<const N: usize, const R: usize>(
        p: &mut SMatrix<f64, N, N>,
        h: &SMatrix<f64, R, N>,
        r: &SMatrix<f64, R, R>,
        dz: &SVector<f64, R>,
    ) -> Option<SVector<f64, N>> {
        let pht = *p * h.transpose();
        let s = h * pht + r;
        let chol = s.cholesky()?;
        let k = chol.solve(&pht.transpose()).transpose();
        let dx = k * dz;
        let a = SMatrix::<f64, N, N>::identity() - k * h;
        *p = a * *p * a.transpose() + k * r * k.transpose();
        symmetrize(p);
        Some(dx)
    }
}

#[cfg(feature = "faer")]
mod faer_impl {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Mat, Par};
    use nalgebra::DMatrix;

    pub fn to_faer(m: &DMatrix<f64>) -> Mat<f64> {
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
    }

    /// Preallocated faer buffers for one problem size.
    pub struct Ws {
        pub tmp: Mat<f64>,
        pub pht: Mat<f64>,
        pub s: Mat<f64>,
        pub kt: Mat<f64>,
        pub a: Mat<f64>,
        pub kr: Mat<f64>,
        pub dx: Mat<f64>,
        pub mem: MemBuffer,
    }

    impl Ws {
        pub fn new(n: usize, rows: usize) -> Self {
            let req = llt::factor::cholesky_in_place_scratch::<f64>(rows, Par::Seq, Default::default());
            Self {
                tmp: Mat::zeros(n, n),
                pht: Mat::zeros(n, rows),
                s: Mat::zeros(rows, rows),
                kt: Mat::zeros(rows, n),
                a: Mat::zeros(n, n),
                kr: Mat::zeros(n, rows),
                dx: Mat::zeros(n, 1),
                mem: MemBuffer::new(req),
            }
        }
    }

    pub fn predict(p: &mut Mat<f64>, phi: &Mat<f64>, q: &Mat<f64>, ws: &mut Ws) {
        matmul(ws.tmp.as_mut(), Accum::Replace, phi.as_ref(), p.as_ref(), 1.0, Par::Seq);
        p.copy_from(q);
        matmul(p.as_mut(), Accum::Add, ws.tmp.as_ref(), phi.transpose(), 1.0, Par::Seq);
    }

    /// Returns false if S is not positive definite.
    pub fn update(p: &mut Mat<f64>, h: &Mat<f64>, r: &Mat<f64>, dz: &Mat<f64>, ws: &mut Ws) -> bool {
        let n = p.nrows();
        matmul(ws.pht.as_mut(), Accum::Replace, p.as_ref(), h.transpose(), 1.0, Par::Seq);
        ws.s.copy_from(r);
        matmul(ws.s.as_mut(), Accum::Add, h.as_ref(), ws.pht.as_ref(), 1.0, Par::Seq);
        let stack = MemStack::new(&mut ws.mem);
        if llt::factor::cholesky_in_place(
            ws.s.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        )
        .is_err()
        {
            return false;
        }
        // Kᵀ = S⁻¹ (P Hᵀ)ᵀ via L Lᵀ solves in place.
        ws.kt.copy_from(ws.pht.transpose());
        llt::solve::solve_in_place(ws.s.as_ref(), ws.kt.as_mut(), Par::Seq, MemStack::new(&mut ws.mem));
        matmul(ws.dx.as_mut(), Accum::Replace, ws.kt.transpose(), dz.as_ref(), 1.0, Par::Seq);
        // A = I − K H.
        ws.a.fill(0.0);
        for i in 0..n {
            ws.a[(i, i)] = 1.0;
        }
        matmul(ws.a.as_mut(), Accum::Add, ws.kt.transpose(), h.as_ref(), -1.0, Par::Seq);
        matmul(ws.tmp.as_mut(), Accum::Replace, ws.a.as_ref(), p.as_ref(), 1.0, Par::Seq);
        matmul(ws.kr.as_mut(), Accum::Replace, ws.kt.transpose(), r.as_ref(), 1.0, Par::Seq);
        matmul(p.as_mut(), Accum::Replace, ws.kr.as_ref(), ws.kt.as_ref(), 1.0, Par::Seq);
        matmul(p.as_mut(), Accum::Add, ws.tmp.as_ref(), ws.a.transpose(), 1.0, Par::Seq);
        true
    }
}

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

/// The estimator's nalgebra dynamic prediction; returns P after one prediction from P0.
fn predict_dyn(g: &mut Group, base: usize, m: usize) -> DMatrix<f64> {
    let (p0, phi, q, _) = problem(base, m);
    let mut ws = Workspace::default();
    let mut p = p0.clone();
    g.bench_with_input(BenchmarkId::new("nalgebra_dyn", base + m), &m, |b, _| {
        b.iter(|| {
            p.copy_from(&p0);
            kalman::predict_covariance(black_box(&mut p), black_box(&phi), black_box(&q), &mut ws)
                .expect("predict");
        })
    });
    p.copy_from(&p0);
    kalman::predict_covariance(&mut p, &phi, &q, &mut ws).expect("predict");
    p
}

/// The estimator's nalgebra dynamic update (screening disabled); returns (P, δx).
fn update_dyn(g: &mut Group, base: usize, m: usize) -> (DMatrix<f64>, DVector<f64>) {
    let (p0, _, _, meas) = problem(base, m);
    let mut ws = Workspace::default();
    let mut p = p0.clone();
    let np = NpTest::disabled();
    g.bench_with_input(BenchmarkId::new("nalgebra_dyn", base + m), &m, |b, _| {
        b.iter(|| {
            p.copy_from(&p0);
            black_box(kalman::update(black_box(&mut p), black_box(&meas), &np, &mut ws).expect("update"));
        })
    });
    p.copy_from(&p0);
    let out = kalman::update(&mut p, &meas, &np, &mut ws).expect("update");
    (p, out.dx)
}

fn predict_fixed<const N: usize>(g: &mut Group, base: usize, m: usize, reference: &DMatrix<f64>) {
    use nalgebra::SMatrix;
    assert_eq!(N, base + m);
    let (p0, phi, q, _) = problem(base, m);
    let conv = |d: &DMatrix<f64>| SMatrix::<f64, N, N>::from_fn(|i, j| d[(i, j)]);
    let (p0, phi, q) = (conv(&p0), conv(&phi), conv(&q));
    let mut p = p0;
    fixed::predict(&mut p, &phi, &q);
    let diff = max_abs_diff(p.iter().copied(), reference.iter().copied());
    assert!(diff < 1e-8, "fixed and dynamic predictions disagree by {diff}");
    g.bench_with_input(BenchmarkId::new("nalgebra_fixed", N), &m, |b, _| {
        b.iter(|| {
            p = p0;
            fixed::predict(black_box(&mut p), black_box(&phi), black_box(&q));
        })
    });
}

fn update_fixed<const N: usize, const R: usize>(
    g: &mut Group,
    base: usize,
    m: usize,
    reference: &(DMatrix<f64>, DVector<f64>),
) {
    use nalgebra::{SMatrix, SVector};
    assert_eq!((N, R), (base + m, 2 * (m - 1)));
    let (p0, _, _, meas) = problem(base, m);
    let p0 = SMatrix::<f64, N, N>::from_fn(|i, j| p0[(i, j)]);
    let h = SMatrix::<f64, R, N>::from_fn(|i, j| meas.h[(i, j)]);
    let r = SMatrix::<f64, R, R>::from_fn(|i, j| meas.r[(i, j)]);
    let dz = SVector::<f64, R>::from_fn(|i, _| meas.dz[i]);
    let mut p = p0;
    let dx = fixed::update(&mut p, &h, &r, &dz).expect("S positive definite");
    let diff = max_abs_diff(p.iter().copied(), reference.0.iter().copied())
        .max(max_abs_diff(dx.iter().copied(), reference.1.iter().copied()));
    assert!(diff < 1e-8, "fixed and dynamic updates disagree by {diff}");
    g.bench_with_input(BenchmarkId::new("nalgebra_fixed", N), &m, |b, _| {
        b.iter(|| {
            p = p0;
            black_box(fixed::update(black_box(&mut p), black_box(&h), &r, &dz));
        })
    });
}

#[cfg(feature = "faer")]
fn predict_faer(g: &mut Group, base: usize, m: usize, reference: &DMatrix<f64>) {
    let n = base + m;
    let (p0, phi, q, _) = problem(base, m);
    let (fp0, fphi, fq) = (faer_impl::to_faer(&p0), faer_impl::to_faer(&phi), faer_impl::to_faer(&q));
    let mut fp = fp0.clone();
    let mut fws = faer_impl::Ws::new(n, 2 * (m - 1));
    faer_impl::predict(&mut fp, &fphi, &fq, &mut fws);
    let diff = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| (reference[(i, j)] - fp[(i, j)]).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-8, "faer and nalgebra predictions disagree by {diff}");
    g.bench_with_input(BenchmarkId::new("faer", n), &m, |b, _| {
        b.iter(|| {
            fp.copy_from(&fp0);
            faer_impl::predict(black_box(&mut fp), black_box(&fphi), black_box(&fq), &mut fws);
        })
    });
}

#[cfg(feature = "faer")]
fn update_faer(g: &mut Group, base: usize, m: usize, reference: &(DMatrix<f64>, DVector<f64>)) {
    let n = base + m;
    let (p0, _, _, meas) = problem(base, m);
    let (fp0, fh, fr) = (faer_impl::to_faer(&p0), faer_impl::to_faer(&meas.h), faer_impl::to_faer(&meas.r));
    let fdz = faer::Mat::from_fn(meas.dz.len(), 1, |i, _| meas.dz[i]);
    let mut fp = fp0.clone();
    let mut fws = faer_impl::Ws::new(n, 2 * (m - 1));
    assert!(faer_impl::update(&mut fp, &fh, &fr, &fdz, &mut fws));
    let mut diff: f64 = 0.0;
    for i in 0..n {
        diff = diff.max((reference.1[i] - fws.dx[(i, 0)]).abs());
        for j in 0..n {
            diff = diff.max((reference.0[(i, j)] - fp[(i, j)]).abs());
        }
    }
    assert!(diff < 1e-8, "faer and nalgebra updates disagree by {diff}");
    g.bench_with_input(BenchmarkId::new("faer", n), &m, |b, _| {
        b.iter(|| {
            fp.copy_from(&fp0);
            black_box(faer_impl::update(black_box(&mut fp), &fh, &fr, &fdz, &mut fws));
        })
    });
}

fn bench_pva_kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("pva_predict");
    for m in PVA_SATS {
        let _reference = predict_dyn(&mut g, 9, m);
        #[cfg(feature = "faer")]
        predict_faer(&mut g, 9, m, &_reference);
    }
    g.finish();
    let mut g = c.benchmark_group("pva_update");
    for m in PVA_SATS {
        let _reference = update_dyn(&mut g, 9, m);
        #[cfg(feature = "faer")]
        update_faer(&mut g, 9, m, &_reference);
    }
    g.finish();
}

/// (m, n = 15 + m, rows = 2(m − 1)) of the INS comparison, as literals for the const sizes.
macro_rules! ins_sizes {
    ($mac:ident) => {
        $mac!(5, 20, 8);
        $mac!(8, 23, 14);
        $mac!(10, 25, 18);
        $mac!(12, 27, 22);
    };
}

fn bench_ins_kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("ins_predict");
    macro_rules! predict_all {
        ($m:literal, $n:literal, $r:literal) => {{
            let reference = predict_dyn(&mut g, 15, $m);
            predict_fixed::<$n>(&mut g, 15, $m, &reference);
            #[cfg(feature = "faer")]
            predict_faer(&mut g, 15, $m, &reference);
        }};
    }
    ins_sizes!(predict_all);
    g.finish();
    let mut g = c.benchmark_group("ins_update");
    macro_rules! update_all {
        ($m:literal, $n:literal, $r:literal) => {{
            let reference = update_dyn(&mut g, 15, $m);
            update_fixed::<$n, $r>(&mut g, 15, $m, &reference);
            #[cfg(feature = "faer")]
            update_faer(&mut g, 15, $m, &reference);
        }};
    }
    ins_sizes!(update_all);
    g.finish();
}

/// Per-IMU-sample chaining of the 15-state inertial transition: Q ← Φᵢ Q Φᵢᵀ + Qᵢ, Φ ← Φᵢ Φ.
fn bench_accumulate(c: &mut Criterion) {
    use estimator::navigation::filter::ins::model::Mat15;
    let (_, phi_d, q_d, _) = problem(15, 5);
    let dt = 0.005;
    // Φᵢ ≈ I + F dt, Qᵢ small: one 200 Hz step.
    let phi_i = DMatrix::from_fn(15, 15, |i, j| if i == j { 1.0 } else { dt * phi_d[(i, j)] });
    let q_i = DMatrix::from_fn(15, 15, |i, j| dt * q_d[(i, j)]);
    let phi0 = DMatrix::<f64>::identity(15, 15);
    let q0 = DMatrix::from_fn(15, 15, |i, j| q_d[(i, j)]);
    let mut g = c.benchmark_group("ins_accumulate_15");

    // Reference: dynamic.
    let (mut phi, mut q) = (phi0.clone(), q0.clone());
    let (mut tmp, mut tmp2) = (DMatrix::zeros(15, 15), DMatrix::zeros(15, 15));
    let mut dyn_step = |phi: &mut DMatrix<f64>, q: &mut DMatrix<f64>| {
        tmp.gemm(1.0, &phi_i, &*q, 0.0);
        q.copy_from(&q_i);
        q.gemm(1.0, &tmp, &phi_i.transpose(), 1.0);
        tmp2.gemm(1.0, &phi_i, &*phi, 0.0);
        phi.copy_from(&tmp2);
    };
    dyn_step(&mut phi, &mut q);
    let (ref_phi, ref_q) = (phi.clone(), q.clone());
    g.bench_function("nalgebra_dyn", |b| {
        b.iter(|| {
            phi.copy_from(&phi0);
            q.copy_from(&q0);
            dyn_step(black_box(&mut phi), black_box(&mut q));
        })
    });

    let conv = |d: &DMatrix<f64>| Mat15::from_fn(|i, j| d[(i, j)]);
    let (sphi_i, sq_i, sphi0, sq0) = (conv(&phi_i), conv(&q_i), conv(&phi0), conv(&q0));
    let fixed_step = |phi: &mut Mat15, q: &mut Mat15| {
        *q = sphi_i * *q * sphi_i.transpose() + sq_i;
        *phi = sphi_i * *phi;
    };
    let (mut sphi, mut sq) = (sphi0, sq0);
    fixed_step(&mut sphi, &mut sq);
    let diff = max_abs_diff(sphi.iter().copied(), ref_phi.iter().copied())
        .max(max_abs_diff(sq.iter().copied(), ref_q.iter().copied()));
    assert!(diff < 1e-10, "fixed and dynamic accumulation disagree by {diff}");
    g.bench_function("nalgebra_fixed", |b| {
        b.iter(|| {
            sphi = sphi0;
            sq = sq0;
            fixed_step(black_box(&mut sphi), black_box(&mut sq));
        })
    });

    #[cfg(feature = "faer")]
    {
        use faer::linalg::matmul::matmul;
        use faer::{Accum, Par};
        let f = faer_impl::to_faer;
        let (fphi_i, fq_i, fphi0, fq0) = (f(&phi_i), f(&q_i), f(&phi0), f(&q0));
        let (mut fphi, mut fq) = (fphi0.clone(), fq0.clone());
        let (mut t1, mut t2) = (faer::Mat::<f64>::zeros(15, 15), faer::Mat::<f64>::zeros(15, 15));
        let mut step = |phi: &mut faer::Mat<f64>, q: &mut faer::Mat<f64>| {
            matmul(t1.as_mut(), Accum::Replace, fphi_i.as_ref(), q.as_ref(), 1.0, Par::Seq);
            q.copy_from(&fq_i);
            matmul(q.as_mut(), Accum::Add, t1.as_ref(), fphi_i.transpose(), 1.0, Par::Seq);
            matmul(t2.as_mut(), Accum::Replace, fphi_i.as_ref(), phi.as_ref(), 1.0, Par::Seq);
            phi.copy_from(&t2);
        };
        step(&mut fphi, &mut fq);
        let mut diff: f64 = 0.0;
        for i in 0..15 {
            for j in 0..15 {
                diff =
                    diff.max((fphi[(i, j)] - ref_phi[(i, j)]).abs()).max((fq[(i, j)] - ref_q[(i, j)]).abs());
            }
        }
        assert!(diff < 1e-10, "faer and nalgebra accumulation disagree by {diff}");
        g.bench_function("faer", |b| {
            b.iter(|| {
                fphi.copy_from(&fphi0);
                fq.copy_from(&fq0);
                step(black_box(&mut fphi), black_box(&mut fq));
            })
        });
    }
    g.finish();
}

/// A synthetic epoch of `m` satellites spread in azimuth/elevation around a static rover.
fn epoch(m: usize, t: GpsTime, rx: &Geodetic) -> GnssEpoch {
    moving_epoch(m, t, rx, (Ecef::new(0.0, 0.0, 0.0), Ecef::new(0.0, 0.0, 0.0)))
}

/// Radius, m, and speed, m/s, of the moving rover's circle ([`circling`]): 0.75 m/s² of
/// centripetal acceleration, a lap in about two minutes, far from standing.
const CIRCLE_RADIUS_M: f64 = 300.0;
const CIRCLE_SPEED_M_S: f64 = 15.0;

/// ECEF offset from `centre` and velocity of a rover driving the circle at `t_s`.
fn circling(centre: &Geodetic, t_s: f64) -> (Ecef, Ecef) {
    let w = CIRCLE_SPEED_M_S / CIRCLE_RADIUS_M;
    let (s, c) = (w * t_s).sin_cos();
    let off = centre.ecef_from_ned_vector(&Ned::new(CIRCLE_RADIUS_M * c, CIRCLE_RADIUS_M * s, 0.0));
    let vel = centre.ecef_from_ned_vector(&Ned::new(-CIRCLE_SPEED_M_S * s, CIRCLE_SPEED_M_S * c, 0.0));
    (off, vel)
}

/// The epoch of [`epoch`]'s satellites (placed around `rx`) seen by a rover at `rx` + the
/// ECEF offset `rover.0` moving with velocity `rover.1`.
fn moving_epoch(m: usize, t: GpsTime, rx: &Geodetic, rover: (Ecef, Ecef)) -> GnssEpoch {
    let rx_e = rx.to_ecef();
    let (off, v_rx) = rover;
    let meas = (0..m)
        .map(|i| {
            let az = (i as f64) * std::f64::consts::TAU / m as f64;
            // Elevations spread by the golden-ratio sequence: distinct for every m (an equal
            // elevation ring makes height and clock inseparable).
            let el = (15.0 + 70.0 * ((i as f64 * 0.618_034) % 1.0)).to_radians();
            let u = rx.ecef_from_ned_vector(&Ned::new(az.cos() * el.cos(), az.sin() * el.cos(), -el.sin()));
            let sp = Ecef(rx_e.0 + u.0 * 21_000e3);
            let sv = Ecef::new(1000.0, -2000.0 + i as f64 * 300.0, 800.0);
            let pos = rx_e.0 + off.0;
            let los = (pos - sp.0).normalize();
            CompensatedMeasurement {
                sat: SatId::gps(i as u8 + 1).unwrap(),
                pseudorange_m: (pos - sp.0).norm() + 100.0,
                range_rate_m_s: Some(los.dot(&(v_rx.0 - sv.0))),
                sat_pos_m: sp,
                sat_vel_m_s: sv,
                el_rad: el,
                cn0_dbhz: None,
                sigma_pr_m: 0.5,
                sigma_rr_m_s: 0.05,
                correction_age_s: None,
            }
        })
        .collect();
    GnssEpoch { t, meas }
}

fn bench_epoch(c: &mut Criterion) {
    let mut g = c.benchmark_group("pva_epoch");
    let rx = Geodetic::from_deg(33.97, -117.33, 250.0);
    for m in PVA_SATS {
        let mut f = PvaFilter::new(PvaConfig::default()).unwrap();
        let t0 = GpsTime::from_week_tow(2100, 1000.0);
        // The filter starts only after consecutive agreeing fixes (start consensus): feed
        // epochs until it is initialized.
        let mut k = 0;
        while !f.is_initialized() && k < 20 {
            let _ = f.process_gnss(&epoch(m, t0.add_seconds(k as f64), &rx));
            k += 1;
        }
        assert!(f.is_initialized(), "PVA filter not initialized on the synthetic {m}-satellite epochs");
        g.bench_with_input(BenchmarkId::new("nalgebra_dyn", 9 + m), &m, |b, _| {
            b.iter_batched(
                || {
                    k += 1;
                    epoch(m, t0.add_seconds(k as f64), &rx)
                },
                |e| black_box(f.process_gnss(&e).expect("PVA epoch")),
                criterion::BatchSize::SmallInput,
            )
        });
    }
    // The epochs above stand still: the standstill test holds them (`hold_still`'s
    // constraint update) and the two-mode weights never run. A car driving a circle takes
    // the moving path instead: the three Doppler S and the leave-one-out likelihoods.
    for m in [5, 8, 12] {
        let mut f = PvaFilter::new(PvaConfig::default()).unwrap();
        let t0 = GpsTime::from_week_tow(2100, 1000.0);
        let at = |k: usize| moving_epoch(m, t0.add_seconds(k as f64), &rx, circling(&rx, k as f64));
        let mut k = 0;
        while !f.is_initialized() && k < 20 {
            let _ = f.process_gnss(&at(k));
            k += 1;
        }
        assert!(f.is_initialized(), "PVA filter not initialized on the moving {m}-satellite epochs");
        // Past the start's transient, and check the epochs are what they claim to be.
        for _ in 0..30 {
            let s = f.process_gnss(&at(k)).expect("PVA epoch");
            k += 1;
            assert!(s.counts.used() > 0, "moving epoch not used");
        }
        let speed = f.vel_m_s().0.norm();
        assert!((speed - CIRCLE_SPEED_M_S).abs() < 1.0, "moving PVA at {speed} m/s");
        g.bench_with_input(BenchmarkId::new("nalgebra_dyn_moving", 9 + m), &m, |b, _| {
            b.iter_batched(
                || {
                    k += 1;
                    at(k)
                },
                |e| black_box(f.process_gnss(&e).expect("PVA epoch")),
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_secs(1));
    targets = bench_pva_kernels, bench_ins_kernels, bench_accumulate, bench_epoch
}
criterion_main!(benches);
