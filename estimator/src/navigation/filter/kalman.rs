//! Kalman filter covariance machinery shared by every rover filter (PVA KF, GNSS/INS EKF).
//!
//! - Prediction P⁻ = Φ P⁺ Φᵀ + Q_d (seed eq. 23 / 31), written into a reused workspace.
//! - Update with a [`LinearMeasurement`] (residual dz = z − h(x̂⁻), Jacobian H, noise R):
//!   S = H P⁻ Hᵀ + R; Neyman–Pearson screening of each component on S_ii
//!   ([`crate::navigation::outlier`]); for the accepted subset the gain K = P⁻ Hᵀ S⁻¹ by a Cholesky solve
//!   (never an explicit inverse), the correction δx = K dz, and the Joseph-form covariance
//!   P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ, symmetrized (Bucy & Joseph 1968; Farrell §5.7;
//!   Bar-Shalom §5.2.3), evaluated in its expanded form P⁻ − K H P⁻ + (K S − P⁻ Hᵀ) Kᵀ; or,
//!   for a [`Workspace`] made with [`CovarianceForm::WhitenedGain`] (the PVA's and the INS's), by the
//!   whitened gain W = P⁻ Hᵀ L⁻ᵀ (S = L Lᵀ) as P⁻ − W Wᵀ and δx = W L⁻¹ dz, equal to rounding.
//!   The function returns δx instead of touching a state, so the linear KF
//!   adds it and an error-state EKF injects it into its nominal state.
//! - [`update_sequential`]: the same update processed one whitened scalar at a time (rows
//!   decorrelated by the Cholesky factor of R), the textbook equivalent of the batch form
//!   used by the tests to check the batch implementation.
//!
//! Limitations: dense storage. The products with a sparse factor (H, R, Φ) skip its exact
//! zeros (`gemm`), which changes no bit of the dense sum; the Joseph step forms only its
//! lower triangle (`joseph_lower`).

use crate::navigation::double_difference::DdKind;
use crate::navigation::outlier::{NpTest, Screening};
use crate::types::sat::SatId;
use nalgebra::{DMatrix, DVector};

/// What a measurement row is (for reporting and for the outlier statistics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RowLabel {
    /// Pseudorange or range-rate double difference.
    pub kind: DdKind,
    /// Non-pivot satellite.
    pub sat: SatId,
    /// Pivot satellite.
    pub pivot: SatId,
}

/// A linearized measurement: residual, Jacobian and noise covariance, one label per row.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearMeasurement {
    /// Residual dz = z − h(x̂⁻), length m.
    pub dz: DVector<f64>,
    /// Jacobian H, m × n.
    pub h: DMatrix<f64>,
    /// Noise covariance R, m × m, symmetric positive definite.
    pub r: DMatrix<f64>,
    /// Row labels, length m.
    pub labels: Vec<RowLabel>,
}

/// Errors of the covariance machinery.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KalmanError {
    /// Inconsistent matrix sizes.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// The innovation covariance of the accepted rows is not positive definite.
    #[error("innovation covariance ({0}x{0}) is not positive definite")]
    InnovationNotPositiveDefinite(usize),
    /// The measurement noise covariance is not positive definite (sequential update).
    #[error("measurement covariance ({0}x{0}) is not positive definite")]
    NoiseNotPositiveDefinite(usize),
}

/// Result of one measurement update.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateOutcome {
    /// State correction δx = K dz (zero if nothing was accepted).
    pub dx: DVector<f64>,
    /// Per-component screening result (over all rows).
    pub screening: Screening,
    /// Residuals of the accepted rows.
    pub innovations: DVector<f64>,
    /// Innovation covariance S of the accepted rows.
    pub s: DMatrix<f64>,
    /// Labels of the accepted rows.
    pub labels: Vec<RowLabel>,
    /// Normalized innovation squared dzᵀ S⁻¹ dz of the accepted rows.
    pub nis: f64,
    /// Marginal standard deviations √S_ii of all rows (before screening).
    pub sigma_all: Vec<f64>,
}

/// How [`update`] forms the updated covariance of the accepted rows (both equal in exact
/// arithmetic for the optimal gain K = P Hᵀ S⁻¹, which is the only gain [`update`] uses).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum CovarianceForm {
    /// The expanded Joseph step P − K (P Hᵀ)ᵀ + (K S − P Hᵀ) Kᵀ with the gain K solved
    /// explicitly (module docs): n·k² for the gain, n·k² for K S, n²·k for the step.
    #[default]
    ExpandedJoseph,
    /// With S = L Lᵀ and the whitened gain W = P Hᵀ L⁻ᵀ (one triangular solve, n·k²/2):
    /// P ← P − W Wᵀ on the lower triangle (n²·k/2), δx = W (L⁻¹ dz); K = W L⁻¹ is never
    /// formed (Bierman, *Factorization Methods for Discrete Sequential Estimation*, 1977,
    /// §II.4 and §V.3; Grewal & Andrews, *Kalman Filtering*, 4th ed., §6.5). The Joseph
    /// form's advantage, a P that is first-order insensitive to an error in K, buys nothing
    /// here: the expanded step above already subtracts the same K (P Hᵀ)ᵀ (the same
    /// cancellation when the update is strong), and its K S − P Hᵀ term is the solve's
    /// rounding residual. About a third of the products (BENCHMARKS.md, session 14).
    WhitenedGain,
}

/// Reused buffers for prediction and update (no allocation at steady state dimensions in
/// the prediction; the update allocates only its outputs, [`UpdateOutcome`]).
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// The covariance form of [`update`] and [`update_constraint`].
    form: CovarianceForm,
    tmp_nn: DMatrix<f64>,
    a_nn: DMatrix<f64>,
    pht: DMatrix<f64>,
    k: DMatrix<f64>,
    kr: DMatrix<f64>,
    /// The Cholesky factor of S and the whitened residual L⁻¹ dz.
    chol: Vec<f64>,
    whitened: Vec<f64>,
    /// Partial sums of [`solve_rows_in_place`].
    acc: Vec<f64>,
    /// The nonzero terms of H and each row's end in them ([`sparse_rows_times`]).
    terms: Vec<(usize, f64)>,
    ends: Vec<usize>,
    /// [`update_constraint`]'s selected columns, P Hᵀ and S.
    con_cols: Vec<usize>,
    con_pht: DMatrix<f64>,
    con_s: DMatrix<f64>,
    /// (P Hᵀ)ᵀ and one row of S ([`sparse_rows_times`]).
    xt: Vec<f64>,
    row: Vec<f64>,
    /// S_ii of all rows, the accepted rows' indices and their columns of P Hᵀ.
    s_diag: Vec<f64>,
    idx: Vec<usize>,
    pht_sel: DMatrix<f64>,
    /// The shared GNSS step's buffers ([`crate::navigation::filter::gnss_step::update`]).
    pub(crate) step: crate::navigation::filter::gnss_step::StepBuffers,
}

fn fit(m: &mut DMatrix<f64>, r: usize, c: usize) {
    if m.nrows() != r || m.ncols() != c {
        *m = DMatrix::zeros(r, c);
    }
}

dispatched_kernel! {
/// C ← α A B + β C, or α A Bᵀ + β C with `b_transposed`, on column-major matrices, for
/// products with a sparse B (measurement Jacobians, DD covariances, transition matrices).
/// Each element is accumulated in the order k = 0, 1, … with a separate multiply and add,
/// i.e. nalgebra's own arithmetic for products with a dimension ≤ 5 (above that nalgebra hands
/// the product to `matrixmultiply`, whose FMA may round differently in the last bit), and a
/// term with an exact zero factor is skipped: it adds an exact zero, so for finite operands
/// the result equals the dense sum bit for bit. Why not nalgebra: it multiplies the zeros,
/// and `matrixmultiply` allocates and packs on every call (BENCHMARKS.md, "Kalman
/// kernels"). α ∉ {1, −1} or β ∉ {0, 1} are left to nalgebra.
///
/// Panics if the shapes do not match (an internal invariant: callers check their inputs).
pub(crate) fn gemm(
    c: &mut DMatrix<f64>,
    alpha: f64,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    b_transposed: bool,
    beta: f64,
) {
    let (m, inner) = a.shape();
    let n = c.ncols();
    let (b_rows, b_cols) = if b_transposed { (b.ncols(), b.nrows()) } else { b.shape() };
    assert!(
        c.nrows() == m && b_rows == inner && b_cols == n,
        "gemm: C {:?} = A {:?} B {:?} (transposed: {b_transposed})",
        c.shape(),
        a.shape(),
        b.shape()
    );
    let unit = alpha == 1.0 || alpha == -1.0;
    if !unit || !(beta == 0.0 || beta == 1.0) {
        if b_transposed {
            c.gemm(alpha, a, &b.transpose(), beta);
        } else {
            c.gemm(alpha, a, b, beta);
        }
        return;
    }
    let ld_b = b.nrows();
    let (a_s, b_s) = (a.as_slice(), b.as_slice());
    let c_s = c.as_mut_slice();
    // The nonzero terms of each column of B, listed without branches (the sparsity pattern
    // is irregular, so a branch per term mispredicts).
    let mut nonzero = [0usize; MAX_INNER];
    for j in 0..n {
        let col = &mut c_s[j * m..(j + 1) * m];
        if beta == 0.0 {
            col.fill(0.0);
        }
        let b_at = |k: usize| if b_transposed { b_s[j + k * ld_b] } else { b_s[k + j * ld_b] };
        let count = if inner <= MAX_INNER {
            let mut count = 0;
            for k in 0..inner {
                nonzero[count] = k;
                count += usize::from(b_at(k) != 0.0);
            }
            count
        } else {
            0
        };
        let terms = if inner <= MAX_INNER { &nonzero[..count] } else { &[] };
        let mut add = |k: usize| {
            // (α a) b = a (α b) exactly for α = ±1; y + ab rounds as nalgebra's ab + y.
            let s = alpha * b_at(k);
            for (y, &x) in col.iter_mut().zip(&a_s[k * m..(k + 1) * m]) {
                *y += x * s;
            }
        };
        if inner <= MAX_INNER {
            terms.iter().for_each(|&k| add(k));
        } else {
            (0..inner).filter(|&k| b_at(k) != 0.0).for_each(add);
        }
    }
}
}

/// C ← R + H X for a sparse H (m × n) and a dense X (n × k), element by element from R's
/// value, adding x h over H's nonzero terms in column order: the arithmetic of [`gemm`] with
/// β = 1 on Cᵀ = Rᵀ + Xᵀ Hᵀ, bit for bit (`sparse_rows_times_equals_gemm_on_the_transpose`).
/// `terms` receives H's nonzero (column, value) pairs, `ends` each row's end in them; `xt`
/// receives Xᵀ and `row` one row of C: each row of C is summed over all its k elements at
/// once, down the contiguous rows of Xᵀ (one vector operation per lane group and term instead
/// of a gather per element), each element's terms still added in the same order.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn sparse_rows_times(
    c: &mut DMatrix<f64>,
    r: &DMatrix<f64>,
    h: &DMatrix<f64>,
    x: &DMatrix<f64>,
    terms: &mut Vec<(usize, f64)>,
    ends: &mut Vec<usize>,
    xt: &mut Vec<f64>,
    row: &mut Vec<f64>,
) {
    nonzero_terms(h, terms, ends);
    sparse_rows_times_listed(c, r, h.ncols(), x, terms, ends, xt, row);
}

/// [`sparse_rows_times`] with H's nonzero terms already listed ([`nonzero_terms`]).
#[allow(clippy::too_many_arguments)]
fn sparse_rows_times_listed(
    c: &mut DMatrix<f64>,
    r: &DMatrix<f64>,
    n: usize,
    x: &DMatrix<f64>,
    terms: &[(usize, f64)],
    ends: &[usize],
    xt: &mut Vec<f64>,
    row: &mut Vec<f64>,
) {
    let (m, k) = (ends.len(), x.ncols());
    debug_assert!(c.shape() == (m, k) && r.shape() == (m, k) && x.nrows() == n);
    transpose_into(x.as_slice(), n, k, xt);
    row.clear();
    row.resize(k, 0.0);
    rows_times_kernel(c.as_mut_slice(), r.as_slice(), m, k, terms, ends, xt, row);
}

/// H's nonzero (column, value) pairs row by row, each row's columns ascending, into `terms`,
/// and each row's end in them into `ends`.
fn nonzero_terms(h: &DMatrix<f64>, terms: &mut Vec<(usize, f64)>, ends: &mut Vec<usize>) {
    let (m, n) = h.shape();
    let hs = h.as_slice();
    terms.clear();
    ends.clear();
    for a in 0..m {
        for col in 0..n {
            let v = hs[a + col * m];
            if v != 0.0 {
                terms.push((col, v));
            }
        }
        ends.push(terms.len());
    }
}

dispatched_kernel! {
/// C = P Hᵀ (n × m, column-major) from H's listed nonzero terms ([`nonzero_terms`]):
/// column a the sum over row a's terms (col, h), in column order from an exact zero, of P's
/// column col times h, which is [`gemm`]'s arithmetic on P Hᵀ (α = 1, β = 0: the same
/// terms, skipped zeros and order) bit for bit, with H's terms listed once per update for
/// this product and S instead of once for each (`pht_from_terms_equals_gemm_bit_for_bit`).
fn pht_from_terms(c: &mut [f64], p: &[f64], n: usize, terms: &[(usize, f64)], ends: &[usize]) {
    let mut start = 0;
    for (col, &end) in c.chunks_exact_mut(n).zip(ends) {
        col.fill(0.0);
        for &(k, hv) in &terms[start..end] {
            for (y, &x) in col.iter_mut().zip(&p[k * n..(k + 1) * n]) {
                *y += x * hv;
            }
        }
        start = end;
    }
}
}

/// Xᵀ (k × n, column-major) of the n × k column-major `x`, into `xt`.
fn transpose_into(x: &[f64], n: usize, k: usize, xt: &mut Vec<f64>) {
    xt.clear();
    xt.resize(n * k, 0.0);
    for (b, col) in x.chunks_exact(n).enumerate().take(k) {
        for (i, &v) in col.iter().enumerate() {
            xt[b + i * k] = v;
        }
    }
}

dispatched_kernel! {
/// The sums of [`sparse_rows_times`], row by row of C (m × k, column-major, as R).
#[allow(clippy::too_many_arguments)]
fn rows_times_kernel(
    c: &mut [f64],
    r: &[f64],
    m: usize,
    k: usize,
    terms: &[(usize, f64)],
    ends: &[usize],
    xt: &[f64],
    row: &mut [f64],
) {
    let mut start = 0;
    for (a, &end) in ends.iter().enumerate().take(m) {
        for (b, v) in row.iter_mut().enumerate() {
            *v = r[a + b * m];
        }
        for &(col, hv) in &terms[start..end] {
            for (v, &x) in row.iter_mut().zip(&xt[col * k..(col + 1) * k]) {
                *v += x * hv;
            }
        }
        for (b, &v) in row.iter().enumerate() {
            c[a + b * m] = v;
        }
        start = end;
    }
}
}

/// Longest inner dimension for which [`gemm`] lists the nonzero terms on the stack.
const MAX_INNER: usize = 64;

/// Make `p` exactly symmetric: P ← (P + Pᵀ)/2.
pub fn symmetrize(p: &mut DMatrix<f64>) {
    let n = p.nrows();
    for i in 0..n {
        for j in (i + 1)..n {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

/// P ← Φ P Φᵀ + Q (eq. 23), symmetrized.
pub fn predict_covariance(
    p: &mut DMatrix<f64>,
    phi: &DMatrix<f64>,
    q: &DMatrix<f64>,
    ws: &mut Workspace,
) -> Result<(), KalmanError> {
    let n = p.nrows();
    if p.ncols() != n || phi.shape() != (n, n) || q.shape() != (n, n) {
        return Err(KalmanError::Dimension(format!(
            "P {:?}, Phi {:?}, Q {:?}",
            p.shape(),
            phi.shape(),
            q.shape()
        )));
    }
    // Φ P = (P Φᵀ)ᵀ term by term in the same order, P being exactly symmetric: so both
    // products have the sparse Φ on the right, where [`gemm`] skips its zeros.
    fit(&mut ws.a_nn, n, n);
    gemm(&mut ws.a_nn, 1.0, p, phi, true, 0.0);
    fit(&mut ws.tmp_nn, n, n);
    ws.tmp_nn.tr_copy_from(&ws.a_nn);
    p.copy_from(q);
    gemm(p, 1.0, &ws.tmp_nn, phi, true, 1.0);
    symmetrize(p);
    Ok(())
}

fn check_dims(p: &DMatrix<f64>, meas: &LinearMeasurement) -> Result<(usize, usize), KalmanError> {
    let n = p.nrows();
    let m = meas.dz.len();
    if p.ncols() != n || meas.h.shape() != (m, n) || meas.r.shape() != (m, m) || meas.labels.len() != m {
        return Err(KalmanError::Dimension(format!(
            "P {:?}, H {:?}, R {:?}, dz {}, labels {}",
            p.shape(),
            meas.h.shape(),
            meas.r.shape(),
            m,
            meas.labels.len()
        )));
    }
    Ok((n, m))
}

/// Batch measurement update of `p` with Neyman–Pearson screening; returns δx.
pub fn update(
    p: &mut DMatrix<f64>,
    meas: &LinearMeasurement,
    test: &NpTest,
    ws: &mut Workspace,
) -> Result<UpdateOutcome, KalmanError> {
    let (n, m) = check_dims(p, meas)?;
    // P Hᵀ (n × m) and S = H P Hᵀ + R over all rows, both from one list of H's nonzero terms.
    fit(&mut ws.pht, n, m);
    nonzero_terms(&meas.h, &mut ws.terms, &mut ws.ends);
    pht_from_terms(ws.pht.as_mut_slice(), p.as_slice(), n, &ws.terms, &ws.ends);
    // S = R + H (P Hᵀ): each element R_ab + Σ_k H_ak (P Hᵀ)_kb over H's nonzero terms in
    // column order, the terms and order of `gemm` on the transposed product (Rᵀ + (P Hᵀ)ᵀ Hᵀ,
    // which put the sparse H on the right), without forming the transposes.
    let mut s_all = DMatrix::zeros(m, m);
    sparse_rows_times_listed(&mut s_all, &meas.r, n, &ws.pht, &ws.terms, &ws.ends, &mut ws.xt, &mut ws.row);
    let sigma_all: Vec<f64> = (0..m).map(|i| s_all[(i, i)].max(0.0).sqrt()).collect();
    ws.s_diag.clear();
    ws.s_diag.extend((0..m).map(|i| s_all[(i, i)]));
    let screening =
        test.screen(meas.dz.as_slice(), &ws.s_diag).map_err(|e| KalmanError::Dimension(e.to_string()))?;
    let mut idx = std::mem::take(&mut ws.idx);
    idx.clear();
    idx.extend(screening.accepted.iter().enumerate().filter_map(|(i, &a)| a.then_some(i)));
    let k_rows = idx.len();
    let labels: Vec<RowLabel> = idx.iter().map(|&i| meas.labels[i]).collect();
    if k_rows == 0 {
        ws.idx = idx;
        return Ok(UpdateOutcome {
            dx: DVector::zeros(n),
            screening,
            innovations: DVector::zeros(0),
            s: DMatrix::zeros(0, 0),
            labels,
            nis: 0.0,
            sigma_all,
        });
    }
    let pht_all = std::mem::take(&mut ws.pht);
    let result = if k_rows == m {
        gain_and_joseph(p, &meas.dz, &s_all, &pht_all, ws).map(|(dx, nis)| (dx, nis, meas.dz.clone(), s_all))
    } else {
        // The covariance of a sub-vector is the sub-block (rows and columns) of S.
        let s = DMatrix::from_fn(k_rows, k_rows, |a, b| s_all[(idx[a], idx[b])]);
        let dz = DVector::from_fn(k_rows, |a, _| meas.dz[idx[a]]);
        let mut pht = std::mem::take(&mut ws.pht_sel);
        fit(&mut pht, n, k_rows);
        for (b, &i) in idx.iter().enumerate() {
            pht.column_mut(b).copy_from(&pht_all.column(i));
        }
        let result = gain_and_joseph(p, &dz, &s, &pht, ws).map(|(dx, nis)| (dx, nis, dz, s));
        ws.pht_sel = pht;
        result
    };
    ws.pht = pht_all;
    ws.idx = idx;
    let (dx, nis, innovations, s) = result?;
    Ok(UpdateOutcome { dx, screening, innovations, s, labels, nis, sigma_all })
}

/// Gain by Cholesky solve and Joseph-form covariance update for rows already screened:
/// returns (δx, NIS).
fn gain_and_joseph(
    p: &mut DMatrix<f64>,
    dz: &DVector<f64>,
    s: &DMatrix<f64>,
    pht: &DMatrix<f64>,
    ws: &mut Workspace,
) -> Result<(DVector<f64>, f64), KalmanError> {
    let (n, k_rows) = (p.nrows(), dz.len());
    ws.chol.clear();
    ws.chol.extend_from_slice(s.as_slice());
    if !cholesky_in_place(&mut ws.chol, k_rows) {
        return Err(KalmanError::InnovationNotPositiveDefinite(k_rows));
    }
    if ws.form == CovarianceForm::WhitenedGain {
        return Ok(whitened_gain_update(p, dz, pht, ws));
    }
    // K = P Hᵀ S⁻¹  ⇔  S Kᵀ = H P  (S symmetric): one Cholesky solve for Kᵀ, done on K's
    // rows all at once.
    fit(&mut ws.k, n, k_rows);
    ws.k.copy_from(pht);
    solve_rows_in_place(&ws.chol, ws.k.as_mut_slice(), n, &mut ws.acc);
    let dx = &ws.k * dz;
    // NIS via the triangular factor: ‖L⁻¹ dz‖² (the solve reads only the lower triangle).
    ws.whitened.clear();
    ws.whitened.extend_from_slice(dz.as_slice());
    let nis = if (0..k_rows).any(|i| ws.chol[i + i * k_rows] == 0.0) {
        f64::NAN
    } else {
        solve_lower_in_place(&ws.chol, &mut ws.whitened);
        0.0 + dot(&ws.whitened, &ws.whitened)
    };
    // Joseph form P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ, expanded with S = H P Hᵀ + R into
    // P − K (P Hᵀ)ᵀ + (K S − P Hᵀ) Kᵀ (the two sides are equal for every K, so the form
    // keeps its insensitivity to gain errors: K S − P Hᵀ vanishes at the optimal gain and its
    // product is second order in the error), the symmetric result formed on its lower
    // triangle only: n × k products instead of the two n × n × n ones of A P Aᵀ.
    fit(&mut ws.kr, n, k_rows);
    ws.kr.copy_from(pht);
    ws.kr.neg_mut();
    gemm(&mut ws.kr, 1.0, &ws.k, s, false, 1.0);
    joseph_lower(p, &ws.k, pht, &ws.kr);
    Ok((dx, nis))
}

/// [`CovarianceForm::WhitenedGain`] after the Cholesky factor of S is in `ws.chol`:
/// W = P Hᵀ L⁻ᵀ, the NIS ‖L⁻¹ dz‖², δx = W (L⁻¹ dz), P ← P − W Wᵀ. Returns (δx, NIS).
fn whitened_gain_update(
    p: &mut DMatrix<f64>,
    dz: &DVector<f64>,
    pht: &DMatrix<f64>,
    ws: &mut Workspace,
) -> (DVector<f64>, f64) {
    let (n, k_rows) = (p.nrows(), dz.len());
    fit(&mut ws.k, n, k_rows);
    ws.k.copy_from(pht);
    forward_rows_in_place(&ws.chol, ws.k.as_mut_slice(), n);
    ws.whitened.clear();
    ws.whitened.extend_from_slice(dz.as_slice());
    // The pivots are > 0 (the factorization refuses any other).
    solve_lower_in_place(&ws.chol, &mut ws.whitened);
    let nis = 0.0 + dot(&ws.whitened, &ws.whitened);
    let mut dx = DVector::zeros(n);
    for (w_col, &e) in ws.k.as_slice().chunks_exact(n).zip(&ws.whitened) {
        for (y, &w) in dx.iter_mut().zip(w_col) {
            *y += w * e;
        }
    }
    minus_outer_lower(p, &ws.k);
    (dx, nis)
}

dispatched_kernel! {
/// P ← P − W Wᵀ on and below the diagonal, four columns of W per pass (as [`joseph_lower`]),
/// two columns of P per pass (j and j + 1: the rows below j + 1 share their loads of W),
/// then the lower triangle mirrored to the upper. Every element's terms are those of one
/// column at a time, in the same order (`minus_outer_lower_equals_the_column_by_column_loop_bit_for_bit`).
fn minus_outer_lower(p: &mut DMatrix<f64>, w: &DMatrix<f64>) {
    let n = p.nrows();
    let rows = w.ncols();
    let ws = w.as_slice();
    let ps = p.as_mut_slice();
    let quads = rows / 4;
    let mut j = 0;
    while j + 2 <= n {
        let (left, right) = ps.split_at_mut((j + 1) * n);
        let (head0, col0) = left[j * n + j..].split_at_mut(1);
        let col1 = &mut right[j + 1..n];
        let y00 = &mut head0[0];
        for q in 0..quads {
            let c = 4 * q;
            let f0 = [0, 1, 2, 3].map(|d| -ws[j + (c + d) * n]);
            let f1 = [0, 1, 2, 3].map(|d| -ws[j + 1 + (c + d) * n]);
            let w_cols = [0, 1, 2, 3].map(|d| &ws[(c + d) * n + j..(c + d + 1) * n]);
            *y00 += w_cols[0][0] * f0[0] + w_cols[1][0] * f0[1] + w_cols[2][0] * f0[2] + w_cols[3][0] * f0[3];
            let below = w_cols[0][1..]
                .iter()
                .zip(&w_cols[1][1..])
                .zip(&w_cols[2][1..])
                .zip(&w_cols[3][1..]);
            for ((y0, y1), (((&a, &b), &c2), &d)) in col0.iter_mut().zip(col1.iter_mut()).zip(below) {
                *y0 += a * f0[0] + b * f0[1] + c2 * f0[2] + d * f0[3];
                *y1 += a * f1[0] + b * f1[1] + c2 * f1[2] + d * f1[3];
            }
        }
        for c in 4 * quads..rows {
            let (f0, f1) = (-ws[j + c * n], -ws[j + 1 + c * n]);
            let w_col = &ws[c * n + j..(c + 1) * n];
            *y00 += w_col[0] * f0;
            for ((y0, y1), &v) in col0.iter_mut().zip(col1.iter_mut()).zip(&w_col[1..]) {
                *y0 += v * f0;
                *y1 += v * f1;
            }
        }
        j += 2;
    }
    if j < n {
        let col = &mut ps[j * n + j..(j + 1) * n];
        for q in 0..quads {
            let c = 4 * q;
            let f = [0, 1, 2, 3].map(|d| -ws[j + (c + d) * n]);
            let w_cols = [0, 1, 2, 3].map(|d| &ws[(c + d) * n + j..(c + d + 1) * n]);
            for (i, y) in col.iter_mut().enumerate() {
                *y += w_cols[0][i] * f[0] + w_cols[1][i] * f[1] + w_cols[2][i] * f[2] + w_cols[3][i] * f[3];
            }
        }
        for c in 4 * quads..rows {
            let f = -ws[j + c * n];
            for (y, &v) in col.iter_mut().zip(&ws[c * n + j..(c + 1) * n]) {
                *y += v * f;
            }
        }
    }
    for j in 0..n {
        for i in j + 1..n {
            ps[j + i * n] = ps[i + j * n];
        }
    }
}
}

dispatched_kernel! {
/// P ← P − K (P Hᵀ)ᵀ + B Kᵀ (the expanded Joseph step, B = K S − P Hᵀ) on and below the
/// diagonal, column by column of P (each term an axpy down the column's lower part), then
/// the lower triangle mirrored to the upper: the result is symmetric by construction, at
/// half the products of the full square.
fn joseph_lower(p: &mut DMatrix<f64>, k: &DMatrix<f64>, pht: &DMatrix<f64>, b: &DMatrix<f64>) {
    let n = p.nrows();
    let rows = k.ncols();
    let (ks, hs, bs) = (k.as_slice(), pht.as_slice(), b.as_slice());
    let ps = p.as_mut_slice();
    // Four measurement columns per pass down P's column, each element's terms still added
    // one after the other in the order c = 0, 1, …: the same sums, with the column loaded and
    // stored once per four terms instead of once per term.
    let quads = rows / 4;
    for j in 0..n {
        let col = &mut ps[j * n + j..(j + 1) * n];
        let len = n - j;
        for q in 0..quads {
            let c = 4 * q;
            let minus_ph = [0, 1, 2, 3].map(|d| -hs[j + (c + d) * n]);
            let k_jc = [0, 1, 2, 3].map(|d| ks[j + (c + d) * n]);
            let k_cols = [0, 1, 2, 3].map(|d| &ks[(c + d) * n + j..(c + d + 1) * n]);
            let b_cols = [0, 1, 2, 3].map(|d| &bs[(c + d) * n + j..(c + d + 1) * n]);
            for i in 0..len {
                let mut y = col[i];
                y += k_cols[0][i] * minus_ph[0] + b_cols[0][i] * k_jc[0];
                y += k_cols[1][i] * minus_ph[1] + b_cols[1][i] * k_jc[1];
                y += k_cols[2][i] * minus_ph[2] + b_cols[2][i] * k_jc[2];
                y += k_cols[3][i] * minus_ph[3] + b_cols[3][i] * k_jc[3];
                col[i] = y;
            }
        }
        for c in 4 * quads..rows {
            let minus_ph = -hs[j + c * n];
            let k_jc = ks[j + c * n];
            let k_col = &ks[c * n + j..(c + 1) * n];
            let b_col = &bs[c * n + j..(c + 1) * n];
            for ((y, &kv), &bv) in col.iter_mut().zip(k_col).zip(b_col) {
                *y += kv * minus_ph + bv * k_jc;
            }
        }
    }
    for j in 0..n {
        for i in j + 1..n {
            ps[j + i * n] = ps[i + j * n];
        }
    }
}
}

/// Cholesky factorization L Lᵀ of the n × n column-major SPD matrix `a`, in place: the lower
/// triangle becomes L, the strict upper triangle is left as it was. False where nalgebra's
/// `cholesky()` returns `None` (a pivot zero, negative or NaN). The column-by-column
/// (left-looking) algorithm of nalgebra 0.34's `Cholesky::new_internal`, with the same
/// operations in the same order (y ← y + (−L_jk)·x, then the division by the pivot), so
/// the factor is nalgebra's bit for bit (`cholesky_and_solves_equal_nalgebra_bit_for_bit`),
/// on a reused buffer instead of a fresh matrix.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    cholesky_columns(a, n, 0).is_ok()
}

dispatched_kernel! {
/// [`cholesky_in_place`] from column `from` on, the columns before it already holding the
/// factor's (column j of the left-looking algorithm reads only columns < j and rows ≥ j,
/// so a factor whose leading columns are known continues with the same operations). On a
/// refusal, the column whose pivot was refused.
pub(crate) fn cholesky_columns(a: &mut [f64], n: usize, from: usize) -> Result<(), usize> {
    debug_assert_eq!(a.len(), n * n);
    for j in from..n {
        let (left, right) = a.split_at_mut(j * n);
        let col_j = &mut right[j..n];
        // Four columns k per pass over column j, each element's updates still applied one k
        // after the other in increasing k (the same roundings), but column j loaded and stored
        // once per four instead of once per k: the left-looking loop was bound by that traffic.
        let mut k = 0;
        while k + 4 <= j {
            let c0 = &left[k * n + j..(k + 1) * n];
            let c1 = &left[(k + 1) * n + j..(k + 2) * n];
            let c2 = &left[(k + 2) * n + j..(k + 3) * n];
            let c3 = &left[(k + 3) * n + j..(k + 4) * n];
            let (f0, f1, f2, f3) = (-c0[0], -c1[0], -c2[0], -c3[0]);
            for ((((y, &x0), &x1), &x2), &x3) in col_j.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3) {
                let mut v = *y;
                v += f0 * x0;
                v += f1 * x1;
                v += f2 * x2;
                v += f3 * x3;
                *y = v;
            }
            k += 4;
        }
        for k in k..j {
            let col_k = &left[k * n + j..(k + 1) * n];
            let factor = -col_k[0];
            for (y, &x) in col_j.iter_mut().zip(col_k) {
                *y += factor * x;
            }
        }
        let diag = col_j[0];
        // nalgebra: `None` for a zero pivot, and `try_sqrt` refuses what is not ≥ 0.
        if diag.is_nan() || diag <= 0.0 {
            return Err(j);
        }
        let denom = diag.sqrt();
        col_j[0] = denom;
        for v in &mut col_j[1..] {
            *v /= denom;
        }
    }
    Ok(())
}
}

dispatched_kernel! {
/// b ← L⁻¹ b for the lower-triangular factor `l` (n × n column-major, n = b's length):
/// nalgebra's `solve_lower_triangular` column solve, operation for operation.
pub(crate) fn solve_lower_in_place(l: &[f64], b: &mut [f64]) {
    let n = b.len();
    for i in 0..n {
        let coeff = b[i] / l[i + i * n];
        b[i] = coeff;
        let neg = -coeff;
        for (y, &x) in b[i + 1..].iter_mut().zip(&l[i * n + i + 1..(i + 1) * n]) {
            *y += neg * x;
        }
    }
}
}

/// b ← L⁻ᵀ b: nalgebra's `ad_solve_lower_triangular` column solve (each unknown from the
/// dot product of the factor's column below the diagonal with the unknowns already found);
/// the one-column form of [`solve_rows_in_place`].
pub(crate) fn solve_lower_transposed_in_place(l: &[f64], b: &mut [f64]) {
    let n = b.len();
    for i in (0..n).rev() {
        let d = dot(&l[i * n + i + 1..(i + 1) * n], &b[i + 1..]);
        b[i] = (b[i] - d) / l[i + i * n];
    }
}

/// X ← X S⁻¹ for S = L Lᵀ (`l`: k × k column-major) and X n × k column-major: each row x of
/// X solved as xᵀ ← L⁻ᵀ L⁻¹ xᵀ with exactly the operations of [`solve_lower_in_place`] then
/// [`solve_lower_transposed_in_place`] on it (so nalgebra's `solve_mut` on Xᵀ bit for bit),
/// but all rows at once, column by column of X: the divisions of the n rows are independent
/// and pipeline, where one row's chain of them waits on each. `acc` holds the partial sums.
pub(crate) fn solve_rows_in_place(l: &[f64], x: &mut [f64], n: usize, acc: &mut Vec<f64>) {
    if n == 0 {
        return;
    }
    let k = x.len() / n;
    forward_rows_in_place(l, x, n);
    backward_rows_in_place(l, x, n, k, acc);
}

dispatched_kernel! {
/// X ← X L⁻ᵀ (each row xᵀ ← L⁻¹ xᵀ, [`solve_lower_in_place`]'s operations), all rows at once
/// column by column of X: the first half of [`solve_rows_in_place`].
fn forward_rows_in_place(l: &[f64], x: &mut [f64], n: usize) {
    if n == 0 {
        return;
    }
    let k = x.len() / n;
    debug_assert_eq!(l.len(), k * k);
    for i in 0..k {
        let d = l[i + i * k];
        let (done, rest) = x.split_at_mut((i + 1) * n);
        let col_i = &mut done[i * n..];
        for v in col_i.iter_mut() {
            *v /= d;
        }
        for (r, col_r) in (i + 1..k).zip(rest.chunks_exact_mut(n)) {
            let l_ri = l[r + i * k];
            for (y, &c) in col_r.iter_mut().zip(col_i.iter()) {
                *y += -c * l_ri;
            }
        }
    }
}
}

dispatched_kernel! {
/// X ← X L⁻¹ (each row xᵀ ← L⁻ᵀ xᵀ, [`solve_lower_transposed_in_place`]'s operations): the
/// second half of [`solve_rows_in_place`]; `acc` holds the partial sums.
fn backward_rows_in_place(l: &[f64], x: &mut [f64], n: usize, k: usize, acc: &mut Vec<f64>) {
    acc.clear();
    acc.resize(9 * n, 0.0);
    for i in (0..k).rev() {
        let (head, tail) = x.split_at_mut((i + 1) * n);
        let col_i = &mut head[i * n..];
        let below = &l[i * k + i + 1..(i + 1) * k];
        let blocks = below.len() / 8;
        let (sums, res) = acc.split_at_mut(8 * n);
        sums.fill(0.0);
        for (lb, xb) in below.chunks_exact(8).zip(tail.chunks_exact(8 * n)) {
            for q in 0..8 {
                for (a, &v) in sums[q * n..(q + 1) * n].iter_mut().zip(&xb[q * n..(q + 1) * n]) {
                    *a += lb[q] * v;
                }
            }
        }
        for (c, r) in res.iter_mut().enumerate() {
            let s = |q: usize| sums[q * n + c];
            let mut v = 0.0;
            v += s(0) + s(4);
            v += s(1) + s(5);
            v += s(2) + s(6);
            v += s(3) + s(7);
            *r = v;
        }
        for (&l_ri, col_r) in below[8 * blocks..].iter().zip(tail[8 * blocks * n..].chunks_exact(n)) {
            for (r, &v) in res.iter_mut().zip(col_r) {
                *r += l_ri * v;
            }
        }
        for (v, &r) in col_i.iter_mut().zip(res.iter()) {
            *v = (*v - r) / l[i + i * k];
        }
    }
}
}

/// The dot product of two equal-length slices as nalgebra 0.34 sums a dynamic one
/// (`Matrix::dotx`): eight interleaved partial sums over blocks of eight, combined as
/// (s₀ + s₄) + (s₁ + s₅) + (s₂ + s₆) + (s₃ + s₇), then the remaining terms one by one.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let mut res = 0.0;
    let mut acc = [0.0f64; 8];
    let blocks = a.len() / 8;
    for (xa, xb) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        for q in 0..8 {
            acc[q] += xa[q] * xb[q];
        }
    }
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (xa, xb) in a[8 * blocks..].iter().zip(&b[8 * blocks..]) {
        res += xa * xb;
    }
    res
}

/// Update with a pseudo-measurement that is not a GNSS row (a vehicle constraint: zero
/// velocity, non-holonomic): residual `dz`, Jacobian `h`, noise `r`, no screening. Returns
/// (δx, NIS).
pub fn update_constraint(
    p: &mut DMatrix<f64>,
    dz: &DVector<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
    ws: &mut Workspace,
) -> Result<(DVector<f64>, f64), KalmanError> {
    let (n, m) = (p.nrows(), dz.len());
    if p.ncols() != n || h.shape() != (m, n) || r.shape() != (m, m) {
        return Err(KalmanError::Dimension(format!(
            "P {:?}, H {:?}, R {:?}, dz {m}",
            p.shape(),
            h.shape(),
            r.shape()
        )));
    }
    let mut cols = std::mem::take(&mut ws.con_cols);
    if !selected_columns(h, &mut cols) {
        ws.con_cols = cols;
        let pht = &*p * h.transpose();
        let s = h * &pht + r;
        return gain_and_joseph(p, dz, &s, &pht, ws);
    }
    // Each row of H picks one state with a unit coefficient (a zero-velocity or held
    // acceleration row): P Hᵀ is those columns of P and H P Hᵀ those rows of them, exactly, as
    // every other term of nalgebra's sums is an exact zero, so S = R + P_sel is nalgebra's
    // value bit for bit, without its products' allocations and packing.
    let (mut pht, mut s) = (std::mem::take(&mut ws.con_pht), std::mem::take(&mut ws.con_s));
    fit(&mut pht, n, m);
    fit(&mut s, m, m);
    let ps = p.as_slice();
    for (b, &cb) in cols.iter().enumerate() {
        pht.column_mut(b).copy_from_slice(&ps[cb * n..(cb + 1) * n]);
        for (a, &ca) in cols.iter().enumerate() {
            s[(a, b)] = ps[ca + cb * n] + r[(a, b)];
        }
    }
    let out = gain_and_joseph(p, dz, &s, &pht, ws);
    (ws.con_pht, ws.con_s, ws.con_cols) = (pht, s, cols);
    out
}

/// Whether every row of `h` has exactly one nonzero entry and it is 1 (the other entries
/// exactly 0, all finite); `cols` receives each row's column.
fn selected_columns(h: &DMatrix<f64>, cols: &mut Vec<usize>) -> bool {
    let (m, n) = h.shape();
    cols.clear();
    for a in 0..m {
        let mut found = None;
        for c in 0..n {
            let v = h[(a, c)];
            if v == 0.0 {
                continue;
            }
            if v != 1.0 || found.is_some() {
                return false;
            }
            found = Some(c);
        }
        match found {
            Some(c) => cols.push(c),
            None => return false,
        }
    }
    true
}

/// Sequential form of the update without screening: decorrelate the rows with the Cholesky
/// factor L of R (z' = L⁻¹ dz, H' = L⁻¹ H, R' = I), then apply m scalar updates, each with
/// its own gain and Joseph step, re-linearizing nothing (the problem is linear in δx). Equal
/// to [`update`] with screening disabled up to rounding; returns δx.
pub fn update_sequential(
    p: &mut DMatrix<f64>,
    meas: &LinearMeasurement,
) -> Result<DVector<f64>, KalmanError> {
    let (n, m) = check_dims(p, meas)?;
    let chol = meas.r.clone().cholesky().ok_or(KalmanError::NoiseNotPositiveDefinite(m))?;
    let l = chol.l();
    let zw = l.solve_lower_triangular(&meas.dz).ok_or(KalmanError::NoiseNotPositiveDefinite(m))?;
    let hw = l.solve_lower_triangular(&meas.h).ok_or(KalmanError::NoiseNotPositiveDefinite(m))?;
    let mut dx = DVector::zeros(n);
    for i in 0..m {
        let hi = hw.row(i).transpose();
        let ph = &*p * &hi;
        let s = hi.dot(&ph) + 1.0;
        if s.is_nan() || s <= 0.0 {
            return Err(KalmanError::InnovationNotPositiveDefinite(1));
        }
        let k = &ph / s;
        let resid = zw[i] - hi.dot(&dx);
        dx += &k * resid;
        let mut a = DMatrix::identity(n, n);
        a -= &k * hi.transpose();
        *p = &a * &*p * a.transpose() + &k * k.transpose();
        symmetrize(p);
    }
    Ok(dx)
}

/// Whether `p` is symmetric positive definite (Cholesky succeeds) and finite.
pub fn is_positive_definite(p: &DMatrix<f64>) -> bool {
    p.iter().all(|v| v.is_finite()) && p.clone().cholesky().is_some()
}

impl Workspace {
    /// A workspace whose updates use the covariance form `form`.
    pub fn with_form(form: CovarianceForm) -> Self {
        Self { form, ..Self::default() }
    }

    /// The covariance form of this workspace's updates.
    pub fn form(&self) -> CovarianceForm {
        self.form
    }

    /// [`is_positive_definite`] with the factorization done in this workspace's n × n buffer
    /// (free between the prediction and the update, which overwrite it) instead of a fresh
    /// copy of `p`: the same factorization, so the same answer, without an allocation per
    /// epoch once the dimension is steady.
    pub fn is_positive_definite(&mut self, p: &DMatrix<f64>) -> bool {
        let n = p.nrows();
        // Through the slices: nalgebra's element iterator and `copy_from` walk (row, column)
        // pairs, a fifth of the PVA's check in `dgnss run` (instruction counts) over a slice
        // loop and `memcpy`.
        if p.ncols() != n || !p.as_slice().iter().all(|v| v.is_finite()) {
            return false;
        }
        fit(&mut self.tmp_nn, n, n);
        self.tmp_nn.as_mut_slice().copy_from_slice(p.as_slice());
        cholesky_in_place(self.tmp_nn.as_mut_slice(), n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn label(i: u8) -> RowLabel {
        RowLabel {
            kind: DdKind::Pseudorange,
            sat: SatId::gps(i + 1).unwrap(),
            pivot: SatId::gps(40).unwrap(),
        }
    }

    /// A random SPD matrix A Aᵀ + εI from a seed-free deterministic generator.
    fn spd(n: usize, vals: &[f64], eps: f64) -> DMatrix<f64> {
        let a =
            DMatrix::from_fn(n, n, |i, j| vals[(i * n + j) % vals.len()] * (1.0 + (i + 2 * j) as f64 * 0.1));
        &a * a.transpose() + DMatrix::identity(n, n) * eps
    }

    fn problem(n: usize, m: usize, v: &[f64]) -> (DMatrix<f64>, LinearMeasurement) {
        let p = spd(n, v, 0.5);
        let h = DMatrix::from_fn(m, n, |i, j| v[(3 * i + 5 * j + 1) % v.len()]);
        let mut r = spd(m, &v[1..], 0.2);
        // Add a DD-like common term (pivot variance everywhere).
        r.add_scalar_mut(0.3);
        let dz = DVector::from_fn(m, |i, _| v[(7 * i + 2) % v.len()] * 2.0);
        (p, LinearMeasurement { dz, h, r, labels: (0..m as u8).map(label).collect() })
    }

    proptest! {
        #[test]
        fn batch_equals_sequential_and_stays_spd(
            v in proptest::collection::vec(-1.0f64..1.0, 16..40),
            n in 3usize..12,
            m in 1usize..8,
        ) {
            let (p0, meas) = problem(n, m, &v);
            let mut pb = p0.clone();
            let mut ws = Workspace::default();
            let out = update(&mut pb, &meas, &NpTest::disabled(), &mut ws).unwrap();
            let mut ps = p0.clone();
            let dxs = update_sequential(&mut ps, &meas).unwrap();
            let scale = p0.abs().max().max(1.0);
            prop_assert!((&out.dx - &dxs).abs().max() < 1e-8 * scale * (1.0 + dxs.abs().max()));
            prop_assert!((&pb - &ps).abs().max() < 1e-8 * scale);
            prop_assert!(is_positive_definite(&pb));
            prop_assert!(pb == pb.transpose());
            // The update never increases the variance of any state.
            for i in 0..n { prop_assert!(pb[(i, i)] <= p0[(i, i)] * (1.0 + 1e-9) + 1e-12); }
        }

        /// The Joseph step four measurement columns per pass equals the one-column-per-pass
        /// loop it replaced bit for bit (every row count, remainders included).
        #[test]
        fn joseph_lower_equals_the_column_by_column_loop_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 16..60),
            n in 1usize..24,
            rows in 1usize..16,
        ) {
            let at = |i: usize| v[i % v.len()];
            let p0 = DMatrix::from_fn(n, n, |i, j| at(i + j) + at(i * j + 3));
            let k = DMatrix::from_fn(n, rows, |i, j| at(3 * i + j + 1));
            let pht = DMatrix::from_fn(n, rows, |i, j| at(i + 5 * j + 2));
            let b = DMatrix::from_fn(n, rows, |i, j| 1e-3 * at(7 * i + j));
            let mut want = p0.clone();
            {
                let (ks, hs, bs) = (k.as_slice(), pht.as_slice(), b.as_slice());
                let ps = want.as_mut_slice();
                for j in 0..n {
                    let col = &mut ps[j * n + j..(j + 1) * n];
                    for c in 0..rows {
                        let minus_ph = -hs[j + c * n];
                        let k_jc = ks[j + c * n];
                        for (i, y) in col.iter_mut().enumerate() {
                            *y += ks[c * n + j + i] * minus_ph + bs[c * n + j + i] * k_jc;
                        }
                    }
                }
                for j in 0..n {
                    for i in j + 1..n {
                        ps[j + i * n] = ps[i + j * n];
                    }
                }
            }
            let mut got = p0.clone();
            joseph_lower(&mut got, &k, &pht, &b);
            let bits = |s: &DMatrix<f64>| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&got), bits(&want));
        }

        /// The whitened-gain covariance step against the expanded Joseph step it replaces in
        /// the PVA and the INS: the same δx, NIS, S and P to rounding. The bound, 1e-12 of the scale of
        /// P (or of δx), is ~10⁴ ulps: both forms round O(n + k) products per element and
        /// solve with the same Cholesky factor of S, whose condition numbers stay below 10⁴
        /// here (R ≥ 0.2 I plus a common term, P ≥ 0.5 I); a formula error (W Wᵀ for
        /// K Kᵀ, a missing L⁻¹) is of the order of P itself.
        #[test]
        fn whitened_gain_equals_the_expanded_joseph_step_to_rounding(
            v in proptest::collection::vec(-1.0f64..1.0, 16..40),
            n in 3usize..24,
            m in 1usize..16,
            screen in any::<bool>(),
        ) {
            let (p0, meas) = problem(n, m, &v);
            // With screening, a test tight enough to refuse some rows: the forms must agree on
            // the sub-block update too.
            let test = if screen { NpTest::new(0.5).unwrap() } else { NpTest::disabled() };
            let (mut pj, mut pw) = (p0.clone(), p0.clone());
            let oj = update(&mut pj, &meas, &test, &mut Workspace::default()).unwrap();
            let ow = update(&mut pw, &meas, &test, &mut Workspace::with_form(CovarianceForm::WhitenedGain)).unwrap();
            prop_assert_eq!(&oj.screening, &ow.screening);
            prop_assert_eq!(&oj.s, &ow.s);
            let scale = p0.abs().max();
            prop_assert!((&pj - &pw).abs().max() <= 1e-12 * scale, "P {}", (&pj - &pw).abs().max());
            prop_assert!(pw == pw.transpose());
            let dx_scale = oj.dx.abs().max().max(1e-300);
            prop_assert!((&oj.dx - &ow.dx).abs().max() <= 1e-12 * dx_scale.max(scale * meas.dz.abs().max()));
            prop_assert!((oj.nis - ow.nis).abs() <= 1e-12 * oj.nis.abs().max(1.0));
        }

        #[test]
        fn prediction_stays_spd(v in proptest::collection::vec(-1.0f64..1.0, 16..40), n in 2usize..15) {
            let mut p = spd(n, &v, 0.1);
            let phi = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.1 * v[(i + j) % v.len()] });
            let q = spd(n, &v[2..], 1e-3);
            let want = &phi * &p * phi.transpose() + &q;
            predict_covariance(&mut p, &phi, &q, &mut Workspace::default()).unwrap();
            prop_assert!((&p - &want).abs().max() < 1e-12 * want.abs().max().max(1.0));
            prop_assert!(is_positive_definite(&p));
        }
    }

    /// [`minus_outer_lower`] as it was written, one column of P per pass: the reference of
    /// the two-column passes.
    fn minus_outer_lower_by_columns(p: &mut DMatrix<f64>, w: &DMatrix<f64>) {
        let n = p.nrows();
        let rows = w.ncols();
        let ws = w.as_slice();
        let ps = p.as_mut_slice();
        let quads = rows / 4;
        for j in 0..n {
            let col = &mut ps[j * n + j..(j + 1) * n];
            for q in 0..quads {
                let c = 4 * q;
                let f = [0, 1, 2, 3].map(|d| -ws[j + (c + d) * n]);
                let w_cols = [0, 1, 2, 3].map(|d| &ws[(c + d) * n + j..(c + d + 1) * n]);
                for (i, y) in col.iter_mut().enumerate() {
                    *y +=
                        w_cols[0][i] * f[0] + w_cols[1][i] * f[1] + w_cols[2][i] * f[2] + w_cols[3][i] * f[3];
                }
            }
            for c in 4 * quads..rows {
                let f = -ws[j + c * n];
                for (y, &v) in col.iter_mut().zip(&ws[c * n + j..(c + 1) * n]) {
                    *y += v * f;
                }
            }
        }
        for j in 0..n {
            for i in j + 1..n {
                ps[j + i * n] = ps[i + j * n];
            }
        }
    }

    proptest! {
        /// The two-column passes of P − W Wᵀ equal the one-column passes bit for bit, odd
        /// and even sizes, every remainder of the four-wide W passes.
        #[test]
        fn minus_outer_lower_equals_the_column_by_column_loop_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 16..60),
            n in 1usize..26,
            rows in 1usize..24,
        ) {
            let p0 = spd(n, &v, 0.5);
            let w = DMatrix::from_fn(n, rows, |i, j| v[(7 * i + 3 * j + 1) % v.len()]);
            let (mut got, mut want) = (p0.clone(), p0.clone());
            minus_outer_lower(&mut got, &w);
            minus_outer_lower_by_columns(&mut want, &w);
            let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(got.as_slice()), bits(want.as_slice()));
        }
    }

    proptest! {
        /// A constraint whose rows each select one state (the PVA's held stand, the INS's
        /// zero-velocity update) takes the columns of P instead of nalgebra's products: the
        /// same δx, NIS and P bit for bit, in both covariance forms, on one workspace reused
        /// across sizes.
        #[test]
        fn selection_constraint_equals_the_nalgebra_products_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 16..40),
            n in 6usize..24,
            rows in 1usize..7,
            whitened in proptest::bool::ANY,
        ) {
            let form = if whitened { CovarianceForm::WhitenedGain } else { CovarianceForm::ExpandedJoseph };
            let mut ws = Workspace::with_form(form);
            let mut ws_ref = Workspace::with_form(form);
            for size in [n, n + 1, n] {
                let p0 = spd(size, &v, 0.5);
                let rows = rows.min(size);
                let mut h = DMatrix::zeros(rows, size);
                for a in 0..rows {
                    h[(a, (3 * a + 1) % size)] = 1.0;
                }
                let r = DMatrix::from_fn(rows, rows, |a, b| if a == b { 1e-4 * (1.0 + v[a % v.len()].abs()) } else { 0.0 });
                let dz = DVector::from_fn(rows, |a, _| v[(5 * a + 2) % v.len()]);
                let mut p = p0.clone();
                let got = update_constraint(&mut p, &dz, &h, &r, &mut ws);
                let mut p_ref = p0.clone();
                let pht = &p_ref * h.transpose();
                let s = &h * &pht + &r;
                let want = gain_and_joseph(&mut p_ref, &dz, &s, &pht, &mut ws_ref);
                let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                match (got, want) {
                    (Ok((dx, nis)), Ok((dx_ref, nis_ref))) => {
                        prop_assert_eq!(bits(dx.as_slice()), bits(dx_ref.as_slice()));
                        prop_assert_eq!(nis.to_bits(), nis_ref.to_bits());
                        prop_assert_eq!(bits(p.as_slice()), bits(p_ref.as_slice()));
                    }
                    (got, want) => prop_assert_eq!(got.is_err(), want.is_err()),
                }
            }
        }
    }

    /// The workspace's check gives the allocating check's answer, on positive definite,
    /// indefinite, singular and non-finite matrices of changing sizes, after an update has
    /// used the same buffer, and keeps working after a refusal.
    #[test]
    fn workspace_positive_definiteness_equals_the_allocating_check() {
        let v: Vec<f64> = (0..37).map(|k| ((k * 7919) % 113) as f64 / 56.5 - 1.0).collect();
        let mut ws = Workspace::default();
        let (mut p, meas) = problem(9, 4, &v);
        update(&mut p, &meas, &NpTest::disabled(), &mut ws).unwrap();
        let mut indefinite = spd(6, &v, 0.1);
        indefinite[(2, 2)] = -1.0;
        let mut nan = spd(5, &v, 0.1);
        nan[(1, 3)] = f64::NAN;
        let cases = [
            (p.clone(), true),
            (indefinite, false),
            (spd(4, &v, 0.3), true),
            (DMatrix::zeros(7, 7), false),
            (nan, false),
            (spd(12, &v, 1e-3), true),
            (DMatrix::from_element(3, 3, 1.0), false),
            (p, true),
        ];
        for (k, (m, want)) in cases.iter().enumerate() {
            assert_eq!(is_positive_definite(m), *want, "case {k}");
            assert_eq!(ws.is_positive_definite(m), *want, "case {k}");
        }
        assert!(!ws.is_positive_definite(&DMatrix::zeros(2, 3)));
    }

    proptest! {
        /// The in-place Cholesky factorization, the two triangular solves and the dot product
        /// against nalgebra's `cholesky()`, `solve_mut`, `solve_lower_triangular` and
        /// `norm_squared`, bit for bit (lower triangle, solutions, squared norm), on SPD
        /// matrices of 1–24 rows (the dot product's blocks of eight and its tail), and the
        /// same refusals on indefinite ones.
        #[test]
        fn cholesky_and_solves_equal_nalgebra_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 30..60),
            n in 1usize..25,
            eps in 1e-6f64..2.0,
            flip in 0usize..30,
        ) {
            let mut a = spd(n, &v, eps);
            if flip < n {
                // Some become indefinite: both must refuse them.
                a[(flip, flip)] -= 3.0 * a[(flip, flip)] * v[flip % v.len()].abs();
            }
            let b = DMatrix::from_fn(n, 3, |i, j| v[(5 * i + 11 * j + 3) % v.len()] * 7.0);
            let mut mine = a.as_slice().to_vec();
            let ok = cholesky_in_place(&mut mine, n);
            let theirs = a.clone().cholesky();
            prop_assert_eq!(ok, theirs.is_some());
            if let Some(chol) = theirs {
                let l = chol.l_dirty();
                for j in 0..n {
                    for i in j..n {
                        prop_assert_eq!(mine[i + j * n].to_bits(), l[(i, j)].to_bits(), "L[{}, {}]", i, j);
                    }
                }
                let mut x = b.clone();
                chol.solve_mut(&mut x);
                let mut y = b.clone();
                for col in y.as_mut_slice().chunks_exact_mut(n) {
                    solve_lower_in_place(&mine, col);
                    solve_lower_transposed_in_place(&mine, col);
                }
                for (p, q) in x.iter().zip(y.iter()) {
                    prop_assert_eq!(p.to_bits(), q.to_bits());
                }
                // The same solve on the rows of a 3 × n matrix at once.
                let mut rows = b.transpose();
                solve_rows_in_place(&mine, rows.as_mut_slice(), 3, &mut Vec::new());
                for (p, q) in x.transpose().iter().zip(rows.iter()) {
                    prop_assert_eq!(p.to_bits(), q.to_bits());
                }
                let z = b.column(1).into_owned();
                let w = l.solve_lower_triangular(&z).unwrap();
                let mut u = z.as_slice().to_vec();
                solve_lower_in_place(&mine, &mut u);
                prop_assert_eq!((0.0 + dot(&u, &u)).to_bits(), w.norm_squared().to_bits());
            }
        }
    }

    proptest! {
        /// The loops against nalgebra's product: bit for bit where nalgebra multiplies and adds
        /// separately (a dimension ≤ 5), within the rounding of an FMA chain above.
        #[test]
        fn gemm_equals_nalgebra(
            v in proptest::collection::vec(-1.0f64..1.0, 8..40),
            m in 1usize..24, k in 0usize..24, n in 1usize..24,
            alpha in prop_oneof![Just(1.0), Just(-1.0), Just(0.37)],
            beta in prop_oneof![Just(0.0), Just(1.0), Just(-2.5)],
            transposed in proptest::bool::ANY,
        ) {
            // Zero columns of A and zero entries of B, as in measurement Jacobians.
            let a = DMatrix::from_fn(m, k, |i, j| if j % 3 == 1 { 0.0 } else { v[(i + 3 * j) % v.len()] });
            let b = DMatrix::from_fn(k, n, |i, j| {
                let x = v[(5 * i + j + 1) % v.len()] * 1.5;
                if x.abs() < 0.4 { 0.0 } else { x }
            });
            let c0 = DMatrix::from_fn(m, n, |i, j| v[(i * j + 2) % v.len()]);
            let mut want = c0.clone();
            want.gemm(alpha, &a, &b, beta);
            let mut got = c0.clone();
            if transposed {
                gemm(&mut got, alpha, &a, &b.transpose(), true, beta);
            } else {
                gemm(&mut got, alpha, &a, &b, false, beta);
            }
            if m <= 5 || n <= 5 || k <= 5 {
                prop_assert_eq!(&got, &want);
            } else {
                let bound = 4.0 * k as f64 * f64::EPSILON * (1.0 + c0.abs().max()) * 1.5 * (1.0 + beta.abs());
                prop_assert!((&got - &want).abs().max() <= bound, "{} > {bound}", (&got - &want).abs().max());
            }
        }
    }

    proptest! {
        /// S = R + H (P Hᵀ) from H's nonzero terms equals `gemm` on the transposed product
        /// (the update's former formulation) bit for bit, H with exact zeros.
        #[test]
        fn sparse_rows_times_equals_gemm_on_the_transpose(
            v in proptest::collection::vec(-1.0f64..1.0, 8..40),
            m in 1usize..24, n in 1usize..30, k in 1usize..24,
        ) {
            let h = DMatrix::from_fn(m, n, |i, j| {
                let x = v[(5 * i + j + 1) % v.len()] * 1.5;
                if x.abs() < 0.5 { 0.0 } else { x }
            });
            let x = DMatrix::from_fn(n, k, |i, j| v[(i + 3 * j) % v.len()]);
            let r = DMatrix::from_fn(m, k, |i, j| v[(i * j + 2) % v.len()]);
            let mut want = r.transpose();
            gemm(&mut want, 1.0, &x.transpose(), &h, true, 1.0);
            let want = want.transpose();
            let mut got = DMatrix::zeros(m, k);
            sparse_rows_times(&mut got, &r, &h, &x, &mut Vec::new(), &mut Vec::new(), &mut Vec::new(), &mut Vec::new());
            let bits = |s: &DMatrix<f64>| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&got), bits(&want));
        }
    }

    proptest! {
        /// P Hᵀ from H's listed nonzero terms equals `gemm`'s (the update's former product)
        /// bit for bit, H with exact zeros.
        #[test]
        fn pht_from_terms_equals_gemm_bit_for_bit(
            v in proptest::collection::vec(-1.0f64..1.0, 8..40),
            m in 1usize..24, n in 1usize..30,
        ) {
            let h = DMatrix::from_fn(m, n, |i, j| {
                let x = v[(5 * i + j + 1) % v.len()] * 1.5;
                if x.abs() < 0.5 { 0.0 } else { x }
            });
            let p = DMatrix::from_fn(n, n, |i, j| v[(i + 3 * j) % v.len()]);
            let mut want = DMatrix::zeros(n, m);
            gemm(&mut want, 1.0, &p, &h, true, 0.0);
            let (mut terms, mut ends) = (Vec::new(), Vec::new());
            nonzero_terms(&h, &mut terms, &mut ends);
            let mut got = DMatrix::from_element(n, m, f64::NAN);
            pht_from_terms(got.as_mut_slice(), p.as_slice(), n, &terms, &ends);
            let bits = |s: &DMatrix<f64>| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&got), bits(&want));
        }
    }

    #[test]
    fn screening_uses_subblock_of_r() {
        let v: Vec<f64> = (0..30).map(|i| ((i * 37 % 17) as f64 - 8.0) / 8.0).collect();
        let (p0, mut meas) = problem(6, 4, &v);
        meas.dz[2] = 1e3; // an outlier
        let mut p = p0.clone();
        let out = update(&mut p, &meas, &NpTest::new(3.0).unwrap(), &mut Workspace::default()).unwrap();
        assert_eq!(out.screening.rejected, 1);
        assert!(!out.screening.accepted[2]);
        // Same as updating with the three remaining rows and their R sub-block.
        let keep = [0usize, 1, 3];
        let sub = LinearMeasurement {
            dz: meas.dz.select_rows(&keep),
            h: meas.h.select_rows(&keep),
            r: meas.r.select_rows(&keep).select_columns(&keep),
            labels: keep.iter().map(|&i| meas.labels[i]).collect(),
        };
        let mut p2 = p0.clone();
        let dx2 = update_sequential(&mut p2, &sub).unwrap();
        assert!((&out.dx - dx2).abs().max() < 1e-9);
        assert!((&p - p2).abs().max() < 1e-9);
        assert_eq!(out.labels.len(), 3);
        assert!(out.nis.is_finite() && out.nis >= 0.0);
    }

    #[test]
    fn dimension_errors_are_reported() {
        let mut p = DMatrix::identity(3, 3);
        let meas = LinearMeasurement {
            dz: DVector::zeros(2),
            h: DMatrix::zeros(2, 4),
            r: DMatrix::identity(2, 2),
            labels: vec![label(0), label(1)],
        };
        assert!(matches!(
            update(&mut p, &meas, &NpTest::default(), &mut Workspace::default()),
            Err(KalmanError::Dimension(_))
        ));
    }
}
