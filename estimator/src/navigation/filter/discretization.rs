//! Discretization of a linear time-invariant stochastic system ẋ = F x + w, PSD(w) = W, over
//! an interval Δt: Φ = e^{FΔt} and Q_d = ∫₀^Δt e^{Fs} W e^{Fᵀs} ds. One home for the three
//! users: the PVA filter's Singer block ([`super::pva`]), the INS error-state blocks
//! ([`super::ins::model`]) and the world's IMU error processes (`sim::imu`).
//!
//! - [`van_loan`] is exact: C. F. Van Loan, "Computing integrals involving the matrix
//!   exponential", IEEE Trans. Automatic Control 23(3), 395–404, 1978 (also Farrell, *Aided
//!   Navigation*, §4.7.2). With M = [[−F, W], [0, Fᵀ]]Δt, e^M = [[·, Φ⁻¹Q_d], [0, Φᵀ]], so
//!   Φ = (lower right)ᵀ and Q_d = Φ · (upper right).
//! - [`taylor`] is the same integral's Taylor series, cheap for short intervals: it needs no
//!   matrix exponential of twice the size, only one product per order for Φ and one for Q_d.
//!
//! [`taylor`], [`chain`] and [`propagate`] are compiled twice, for baseline x86-64 (SSE2: two
//! f64 lanes) and with AVX2 (four lanes), the second chosen at run time where the CPU has it
//! (`is_x86_feature_detected!`, one cached load), as the update kernels of `kalman` are
//! (BENCHMARKS.md, session 17): AVX2 alone does not enable FMA and Rust never contracts a
//! multiply and an add, so both versions do the same IEEE operations on every element and
//! give the same bits. Why: their column sums over N = 15 rows are the INS discretization's
//! whole cost, and at two lanes they took about three instructions per multiply-add.

use nalgebra::{Const, DimMin, SMatrix};

/// Exact (Φ, Q_d) of ẋ = F x + w, PSD(w) = `w`, over `dt_s` by Van Loan's method (module
/// docs). `N2` must be 2·`N` (the size of the exponentiated block matrix; checked at compile
/// time). Q_d is symmetrized, which removes the rounding asymmetry of the product.
pub fn van_loan<const N: usize, const N2: usize>(
    f: &SMatrix<f64, N, N>,
    w: &SMatrix<f64, N, N>,
    dt_s: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>)
where
    Const<N2>: DimMin<Const<N2>, Output = Const<N2>>,
{
    const { assert!(N2 == 2 * N, "van_loan: N2 must be 2 N") };
    let mut m = SMatrix::<f64, N2, N2>::zeros();
    m.fixed_view_mut::<N, N>(0, 0).copy_from(&(-f * dt_s));
    m.fixed_view_mut::<N, N>(0, N).copy_from(&(w * dt_s));
    m.fixed_view_mut::<N, N>(N, N).copy_from(&(f.transpose() * dt_s));
    let e = m.exp();
    let phi: SMatrix<f64, N, N> = e.fixed_view::<N, N>(N, N).transpose();
    let q = phi * e.fixed_view::<N, N>(0, N);
    let q = 0.5 * (q + q.transpose());
    (phi, q)
}

dispatched_kernel! {
/// (Φ, Q_d) to Taylor order `order` over `dt_s` with F held constant:
/// Φ = Σ_{k=0}^{K} (FΔt)^k / k! and Q_d = Σ_{k=1}^{K} A_k with A_1 = WΔt,
/// A_{k+1} = (FΔt A_k + A_k (FΔt)ᵀ)/(k + 1) — the Taylor series of Van Loan's integral, which
/// obeys Q̇ = FQ + QFᵀ + W (Van Loan 1978; Farrell §4.7.2). Order 3 is the familiar
/// Q_d ≈ WΔt + (FW + WFᵀ)Δt²/2 + (F²W + 2FWFᵀ + WF²ᵀ)Δt³/6. A_k is symmetric, so
/// A_k (FΔt)ᵀ is the transpose of FΔt A_k.
pub fn taylor<const N: usize>(
    f: &SMatrix<f64, N, N>,
    w: &SMatrix<f64, N, N>,
    dt_s: f64,
    order: usize,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    taylor_body(f, w, dt_s, order)
}
}

/// [`taylor`]'s body, compiled into both of its versions.
#[inline(always)]
fn taylor_body<const N: usize>(
    f: &SMatrix<f64, N, N>,
    w: &SMatrix<f64, N, N>,
    dt_s: f64,
    order: usize,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    let fdt = f * dt_s;
    let fdt_t = fdt.transpose();
    let right = SparseFactor::new(&fdt);
    // F A = (Aᵀ Fᵀ)ᵀ term by term (the same products in the same order), so the left
    // product is a right product with Fᵀ over contiguous columns.
    let right_t = SparseFactor::new(&fdt_t);
    let mut phi = SMatrix::<f64, N, N>::identity();
    // Products are written into these buffers, not returned by value (each is 1.8 kB for
    // the INS: moving them was a tenth of the series' time). The first term is FΔt itself:
    // the product I·FΔt it replaces gave the same entries (each a single nonzero product
    // x·1 plus exact zeros), except that an exact zero of FΔt may be −0 here where the
    // product gave +0, and no later value can tell: Φ adds it to I (0 + −0 = +0), and every
    // product's sums start at +0, which an added ±0 leaves +0. One sparse product fewer per
    // block (2.8 k instructions for the INS, the ins_epoch bench).
    let (mut t0, mut t1) = (fdt, SMatrix::<f64, N, N>::zeros());
    let (mut term, mut next) = (&mut t0, &mut t1);
    let mut x = SMatrix::<f64, N, N>::zeros();
    let mut a = w * dt_s;
    let mut q = a;
    // F A = (Aᵀ Fᵀ)ᵀ needs Aᵀ; every A_k with k ≥ 2 is exactly symmetric (its entries are
    // sums x_ji + x_ij, and floating-point addition commutes), so only A_1 = WΔt, for a W
    // that may not be, is transposed (always: testing W's symmetry costs more than that).
    let a1_t = a.transpose();
    for k in 1..=order {
        if k > 1 {
            right.right_of_into(term, next);
            divide_exactly(next, k);
            std::mem::swap(&mut term, &mut next);
        }
        phi += &*term;
        if k < order {
            // x = (F A)ᵀ, so F A + (F A)ᵀ = xᵀ + x, element by element the same sum.
            right_t.right_of_into(if k == 1 { &a1_t } else { &a }, &mut x);
            for j in 0..N {
                for i in 0..N {
                    a[(i, j)] = x[(j, i)] + x[(i, j)];
                }
            }
            divide_exactly(&mut a, k + 1);
            q += &a;
        }
    }
    (phi, q)
}

/// m ← m / d, bit for bit as `m / d as f64`, with the division (the series' costliest
/// element-wise operation) skipped for d = 1 and made a multiplication for d = 2, 4: x / 2ʲ
/// and x · 2⁻ʲ are both the correctly rounded value of the same real number.
#[inline(always)]
fn divide_exactly<const N: usize>(m: &mut SMatrix<f64, N, N>, d: usize) {
    match d {
        1 => {}
        2 => *m *= 0.5,
        4 => *m *= 0.25,
        _ => *m /= d as f64,
    }
}

dispatched_kernel! {
/// Φ Q Φᵀ + Q_b and Φ Φ_acc for a sparse Φ, as nalgebra's `phi * q * phi.transpose() + q_b`
/// and `phi * phi_acc` compute them, bit for bit ([`SparseFactor`]): the chaining step of
/// the INS's block transitions, where Φ of a short block has about half of its entries
/// exactly zero (the bias rows are diagonal, attitude does not depend on position or
/// velocity). `q` and `phi_acc` are replaced by the chained values.
pub(crate) fn chain<const N: usize>(
    phi: &SMatrix<f64, N, N>,
    q_b: &SMatrix<f64, N, N>,
    q: &mut SMatrix<f64, N, N>,
    phi_acc: &mut SMatrix<f64, N, N>,
) {
    chain_body(phi, q_b, q, phi_acc)
}
}

#[inline(always)]
fn chain_body<const N: usize>(
    phi: &SMatrix<f64, N, N>,
    q_b: &SMatrix<f64, N, N>,
    q: &mut SMatrix<f64, N, N>,
    phi_acc: &mut SMatrix<f64, N, N>,
) {
    let phi_t = phi.transpose();
    let right_t = SparseFactor::new(&phi_t);
    right_t.sandwich(q, q_b);
    let (mut a_t, mut x_t) = (SMatrix::<f64, N, N>::zeros(), SMatrix::<f64, N, N>::zeros());
    phi_acc.transpose_to(&mut a_t);
    right_t.right_of_into(&a_t, &mut x_t);
    x_t.transpose_to(phi_acc);
}

dispatched_kernel! {
/// P ← Φ P Φᵀ + Q for a sparse Φ, bit for bit nalgebra's `phi * p * phi.transpose() + q`
/// ([`SparseFactor`]): the INS's covariance propagation at the GNSS epoch, whose accumulated
/// Φ keeps the block's zeros (attitude and biases do not depend on position or velocity).
pub(crate) fn propagate<const N: usize>(
    phi: &SMatrix<f64, N, N>,
    p: &mut SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    propagate_body(phi, p, q)
}
}

#[inline(always)]
fn propagate_body<const N: usize>(
    phi: &SMatrix<f64, N, N>,
    p: &mut SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    let phi_t = phi.transpose();
    SparseFactor::new(&phi_t).sandwich(p, q);
}

/// The nonzero entries of each column of a square matrix with many exact zeros (an
/// error-state F: most of the INS's 15 × 15 blocks are zero), for its products A M with dense
/// matrices A. Each element is summed as nalgebra sums a fixed-size product, over k = 0, 1, …
/// with a separate multiply and add, skipping the terms with an exact zero factor: such a term
/// adds a zero, so for finite operands the result equals nalgebra's `*` bit for bit (up to the
/// sign of an exact-zero sum). Why: the series' products go over the factor's nonzeros only
/// (about a quarter of the entries for the INS), on contiguous columns.
struct SparseFactor<'a, const N: usize> {
    m: &'a SMatrix<f64, N, N>,
    /// For column j, the rows k with m_kj ≠ 0, ascending: `by_col[j][..col_len[j]]`.
    by_col: [[u8; N]; N],
    col_len: [u8; N],
}

impl<'a, const N: usize> SparseFactor<'a, N> {
    #[inline(always)]
    fn new(m: &'a SMatrix<f64, N, N>) -> Self {
        const { assert!(N <= 256, "SparseFactor: row indices are stored as u8") };
        let (mut by_col, mut col_len) = ([[0; N]; N], [0; N]);
        for (j, col) in m.data.0.iter().enumerate() {
            let mut len = 0;
            for (k, &v) in col.iter().enumerate() {
                // Listed without a branch: the pattern is irregular.
                by_col[j][len] = k as u8;
                len += usize::from(v != 0.0);
            }
            col_len[j] = len as u8;
        }
        Self { m, by_col, col_len }
    }

    /// C ← A M, each c_ij = Σ_k a_ik m_kj in ascending k.
    #[inline(always)]
    fn right_of_into(&self, a: &SMatrix<f64, N, N>, c: &mut SMatrix<f64, N, N>) {
        // The columns as fixed-size arrays (nalgebra's column-major storage): the inner loop's
        // length is the constant N, which the compiler unrolls and vectorizes whole; over a
        // slice of run-time bounds it kept a loop with its counter and a scalar tail (2.5 k
        // instructions a product for the INS, ins_epoch bench). Each element's sum is the same.
        let (a_cols, m_cols) = (&a.data.0, &self.m.data.0);
        for (j, c_j) in c.data.0.iter_mut().enumerate() {
            // The column is summed in a local array (kept in registers), not through memory.
            let mut sum = [0.0; N];
            for &k in &self.by_col[j][..usize::from(self.col_len[j])] {
                let k = usize::from(k);
                let v = m_cols[j][k];
                for (y, &x) in sum.iter_mut().zip(&a_cols[k]) {
                    *y += x * v;
                }
            }
            *c_j = sum;
        }
    }

    /// P ← Mᵀ P M + Q, i.e. Φ P Φᵀ + Q for this factor M = Φᵀ: both products have Φ on the
    /// left of a right product, Φ A = (Aᵀ Φᵀ)ᵀ term by term, and X Φᵀ is a right product.
    #[inline(always)]
    fn sandwich(&self, p: &mut SMatrix<f64, N, N>, q: &SMatrix<f64, N, N>) {
        let (mut a_t, mut x_t) = (SMatrix::<f64, N, N>::zeros(), SMatrix::<f64, N, N>::zeros());
        p.transpose_to(&mut a_t);
        self.right_of_into(&a_t, &mut x_t);
        x_t.transpose_to(&mut a_t);
        self.right_of_into(&a_t, p);
        *p += q;
    }

    /// A M (the tests' form of [`Self::right_of_into`]).
    #[cfg(test)]
    fn right_of(&self, a: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
        let mut c = SMatrix::<f64, N, N>::zeros();
        self.right_of_into(a, &mut c);
        c
    }

    /// M A, each c_ij = Σ_k m_ik a_kj in ascending k (the reference the tests compare; the
    /// hot paths use the transposed right product).
    #[cfg(test)]
    fn left_of(&self, a: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
        let mut c = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            for k in 0..N {
                let v = self.m[(i, k)];
                if v != 0.0 {
                    for j in 0..N {
                        c[(i, j)] += v * a[(k, j)];
                    }
                }
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3};

    /// White-noise acceleration (a double integrator driven by white acceleration of PSD q):
    /// Φ = [1 Δt; 0 1], Q_d = q [Δt³/3 Δt²/2; Δt²/2 Δt] (Bar-Shalom, Li & Kirubarajan,
    /// *Estimation with Applications to Tracking and Navigation*, eq. 6.2.2-12).
    #[test]
    fn van_loan_matches_the_white_noise_acceleration_closed_form() {
        let f = Matrix2::new(0.0, 1.0, 0.0, 0.0);
        for (q, dt) in [(1.0, 1.0), (0.3, 0.1), (2.0, 7.5)] {
            let w = Matrix2::new(0.0, 0.0, 0.0, q);
            let (phi, qd) = van_loan::<2, 4>(&f, &w, dt);
            let phi_exact = Matrix2::new(1.0, dt, 0.0, 1.0);
            let q_exact = q * Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt);
            assert!((phi - phi_exact).abs().max() < 1e-12, "{phi}");
            assert!((qd - q_exact).abs().max() < 1e-12 * q_exact.abs().max(), "{qd} vs {q_exact}");
        }
    }

    /// The products over the nonzeros equal nalgebra's dense products bit for bit (`==`, so
    /// an exact zero may differ in sign only), on an INS-like pattern of zero blocks and on a
    /// dense matrix; and so does the whole series.
    #[test]
    fn sparse_products_equal_the_dense_ones_bit_for_bit() {
        let val = |i: usize, j: usize| ((i * 31 + j * 17) % 23) as f64 / 7.0 - 1.5;
        let pattern = |i: usize, j: usize| {
            let (bi, bj) = (i / 3, j / 3);
            matches!((bi, bj), (0, 1) | (1, 0) | (1, 2) | (1, 3) | (2, 2) | (2, 4) | (3, 3) | (4, 4))
        };
        let sparse = SMatrix::<f64, 15, 15>::from_fn(|i, j| if pattern(i, j) { val(i, j) } else { 0.0 });
        let dense = SMatrix::<f64, 15, 15>::from_fn(|i, j| val(j, i) + 0.25);
        let a = SMatrix::<f64, 15, 15>::from_fn(|i, j| (val(i, j) * 1e-3).sin() + 1e-7 * (i + j) as f64);
        for m in [&sparse, &dense] {
            let f = SparseFactor::new(m);
            assert!(f.right_of(&a) == a * m);
            assert!(f.left_of(&a) == m * a);
        }
        let diagonal =
            SMatrix::<f64, 15, 15>::from_fn(|i, j| if i == j { 1e-4 * (1 + i) as f64 } else { 0.0 });
        // A W that is not symmetric: the series transposes A_1 = WΔt, and only it (A_k for
        // k ≥ 2 is exactly symmetric); without that transpose this W fails the comparison.
        let skewed =
            diagonal + SMatrix::<f64, 15, 15>::from_fn(|i, j| if i < j { 1e-6 * val(i, j) } else { 0.0 });
        assert!(skewed != skewed.transpose());
        let dense_series = |f: &SMatrix<f64, 15, 15>, w: &SMatrix<f64, 15, 15>, dt: f64, order: usize| {
            let fdt = f * dt;
            let (mut phi, mut term, mut a) = (SMatrix::identity(), SMatrix::identity(), w * dt);
            let mut q = a;
            for k in 1..=order {
                term = term * fdt / k as f64;
                phi += term;
                if k < order {
                    let fa = fdt * a;
                    a = (fa + fa.transpose()) / (k + 1) as f64;
                    q += a;
                }
            }
            (phi, q)
        };
        for w in [&diagonal, &skewed] {
            for (dt, order) in [(0.005, 5), (0.1, 5), (1.0, 5), (1.0, 7)] {
                assert!(taylor(&sparse, w, dt, order) == dense_series(&sparse, w, dt, order), "dt {dt}");
            }
        }
    }

    /// The chaining step over the nonzeros equals nalgebra's dense expression bit for bit
    /// (`==`), for a block transition with the INS's zero pattern, a dense one, and an
    /// accumulated Q that is not exactly symmetric (as a chained Q is not).
    #[test]
    fn chain_and_propagate_equal_the_dense_expressions_bit_for_bit() {
        let val = |i: usize, j: usize| ((i * 13 + j * 29) % 19) as f64 / 5.0 - 1.7;
        let w = SMatrix::<f64, 15, 15>::from_fn(|i, j| if i == j { 1e-4 * (1 + i) as f64 } else { 0.0 });
        let ins_like = SMatrix::<f64, 15, 15>::from_fn(|i, j| {
            let (bi, bj) = (i / 3, j / 3);
            let on = matches!((bi, bj), (0, 1) | (1, 0) | (1, 1) | (1, 2) | (1, 3) | (2, 2) | (2, 4))
                || (bi >= 3 && i == j);
            if on {
                val(i, j) * 0.3
            } else {
                0.0
            }
        });
        let (phi_sparse, _) = taylor(&ins_like, &w, 0.1, 5);
        let phi_dense =
            SMatrix::<f64, 15, 15>::from_fn(|i, j| val(j, i) * 0.1 + if i == j { 1.0 } else { 0.0 });
        let q = SMatrix::<f64, 15, 15>::from_fn(|i, j| (val(i, j) * 1e-2).cos() * 1e-3 + 1e-9 * i as f64);
        assert!(q != q.transpose());
        let q_b = w * 0.1;
        let acc =
            SMatrix::<f64, 15, 15>::from_fn(|i, j| (val(i, j) * 0.37).sin() + if i == j { 1.0 } else { 0.0 });
        for phi in [&phi_sparse, &phi_dense] {
            let (mut q_new, mut phi_new) = (q, acc);
            chain(phi, &q_b, &mut q_new, &mut phi_new);
            assert!(q_new == phi * q * phi.transpose() + q_b);
            assert!(phi_new == phi * acc);
            let mut p = q;
            propagate(phi, &mut p, &acc);
            assert!(p == phi * q * phi.transpose() + acc);
        }
        assert!(phi_sparse.iter().filter(|v| **v == 0.0).count() > 60, "{phi_sparse}");
    }

    /// A scalar Gauss–Markov process: Φ = e^{−Δt/τ}, Q_d = qτ/2 (1 − e^{−2Δt/τ}).
    #[test]
    fn van_loan_matches_the_gauss_markov_closed_form() {
        let (tau, q, dt) = (40.0, 0.7, 3.0);
        let (phi, qd) =
            van_loan::<1, 2>(&SMatrix::<f64, 1, 1>::new(-1.0 / tau), &SMatrix::<f64, 1, 1>::new(q), dt);
        let e = (-dt / tau).exp();
        assert!((phi[(0, 0)] - e).abs() < 1e-15);
        assert!((qd[(0, 0)] - q * tau / 2.0 * (1.0 - e * e)).abs() < 1e-14);
    }

    /// The series converges to the exact exponential: for a Singer-like F the error falls by
    /// orders of magnitude with the order, and at order 20 both Φ and Q_d equal Van Loan's.
    #[test]
    fn taylor_converges_to_the_exact_exponential() {
        let f = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0 / 3.0);
        let w = Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let dt = 1.0;
        let (phi_v, q_v) = van_loan::<3, 6>(&f, &w, dt);
        let err = |order| {
            let (phi, q) = taylor(&f, &w, dt, order);
            ((phi - phi_v).abs().max(), (q - q_v).abs().max() / q_v.abs().max())
        };
        // Q's recursion doubles each order (FA + AFᵀ), so it converges as (2|F|Δt)^K / (K+1)!.
        let (e3, e6, e20) = (err(3), err(6), err(20));
        assert!(e6.0 < 1e-2 * e3.0 && e6.1 < 1e-2 * e3.1, "{e3:?} {e6:?}");
        assert!(e20.0 < 1e-12 && e20.1 < 1e-12, "{e20:?}");
        // Order 3's Q_d is the cubic closed form of the docs.
        let (_, q3) = taylor(&f, &w, dt, 3);
        let fw = f * w;
        let cubic = w * dt
            + (fw + fw.transpose()) * (dt * dt / 2.0)
            + (f * fw + (f * fw).transpose() + 2.0 * fw * f.transpose()) * (dt.powi(3) / 6.0);
        assert!((q3 - cubic).abs().max() < 1e-15, "{q3} vs {cubic}");
    }
}
