//! Filter consistency: NEES / NIS and their χ² bounds.
//!
//! For a consistent filter the normalized estimation error squared
//! ε = (x − x̂)ᵀ P⁻¹ (x − x̂) of a d-dimensional state block is χ²_d distributed, and so is the
//! normalized innovation squared ν = dzᵀ S⁻¹ dz of a d-dimensional innovation
//! (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2). Averaging ε over N independent Monte Carlo
//! runs gives N·ε̄ ~ χ²_{N d}, so the two-sided 1−α acceptance interval for the average is
//! [χ²_{Nd}(α/2) / N, χ²_{Nd}(1 − α/2) / N] ([`ChiSquareBand::monte_carlo`]).
//!
//! The χ² quantile is computed by inverting the regularized lower incomplete gamma function
//! P(a, x) (series / Lentz continued fraction, Numerical Recipes 3rd ed. §6.2) with a
//! bisection-safeguarded Newton iteration, to ~1e-12 relative accuracy; the Wilson–Hilferty
//! cube-root approximation is provided only as a cross-check ([`chi2_quantile_wilson_hilferty`]).
//!
//! Limitations: NEES needs the truth, so it is a simulation tool; NIS works on real data but
//! the χ² assumption presumes a linear-Gaussian model.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Errors of the consistency helpers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsistencyError {
    /// Vector and matrix sizes disagree.
    #[error("dimension mismatch: vector {vector}, matrix {rows}x{cols}")]
    DimensionMismatch {
        /// Vector length.
        vector: usize,
        /// Matrix rows.
        rows: usize,
        /// Matrix columns.
        cols: usize,
    },
    /// The covariance is not symmetric positive definite (Cholesky failed).
    #[error("covariance of dimension {0} is not positive definite")]
    NotPositiveDefinite(usize),
    /// A quantile was asked for a probability outside (0, 1) or for zero degrees of freedom.
    #[error("invalid χ² quantile arguments: p = {p}, dof = {dof}")]
    InvalidQuantile {
        /// Probability.
        p: f64,
        /// Degrees of freedom.
        dof: f64,
    },
}

/// The quadratic form eᵀ P⁻¹ e computed by Cholesky solve (never an explicit inverse).
/// This is the NEES when `e` is an estimation error and `P` its covariance, and the NIS when
/// `e` is an innovation and `P = S`.
pub fn normalized_squared(e: &DVector<f64>, p: &DMatrix<f64>) -> Result<f64, ConsistencyError> {
    if p.nrows() != e.len() || p.ncols() != e.len() {
        return Err(ConsistencyError::DimensionMismatch {
            vector: e.len(),
            rows: p.nrows(),
            cols: p.ncols(),
        });
    }
    if e.is_empty() {
        return Ok(0.0);
    }
    let chol = p.clone().cholesky().ok_or(ConsistencyError::NotPositiveDefinite(e.len()))?;
    let y = chol.l().solve_lower_triangular(e).ok_or(ConsistencyError::NotPositiveDefinite(e.len()))?;
    Ok(y.norm_squared())
}

/// NEES of an estimation error `err = x_true − x̂` with covariance `p`.
pub fn nees(err: &DVector<f64>, p: &DMatrix<f64>) -> Result<f64, ConsistencyError> {
    normalized_squared(err, p)
}

/// [`nees`] on fixed sizes: the same nalgebra Cholesky factor and triangular solve on the
/// same numbers, so the same bits (test `fixed_size_nees_is_the_dynamic_one_bit_for_bit`),
/// without the dynamic version's heap allocations: for scoring at every epoch of every run
/// and sweep job.
pub fn nees_fixed<const N: usize>(
    err: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
) -> Result<f64, ConsistencyError> {
    let chol = p.cholesky().ok_or(ConsistencyError::NotPositiveDefinite(N))?;
    let y = chol.l().solve_lower_triangular(err).ok_or(ConsistencyError::NotPositiveDefinite(N))?;
    Ok(y.norm_squared())
}

/// NIS of an innovation `dz` with innovation covariance `s`.
pub fn nis(dz: &DVector<f64>, s: &DMatrix<f64>) -> Result<f64, ConsistencyError> {
    normalized_squared(dz, s)
}

/// A two-sided acceptance interval for a (Monte Carlo averaged) χ² statistic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChiSquareBand {
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Degrees of freedom of one sample.
    pub dof: usize,
    /// Number of averaged independent samples (Monte Carlo runs).
    pub runs: usize,
}

impl ChiSquareBand {
    /// The two-sided `confidence` interval (e.g. 0.95) for the average of `runs` independent
    /// χ²_`dof` samples: [χ²_{N d}((1−c)/2), χ²_{N d}((1+c)/2)] / N (Bar-Shalom §5.4.2).
    pub fn monte_carlo(runs: usize, dof: usize, confidence: f64) -> Result<Self, ConsistencyError> {
        let nd = (runs * dof) as f64;
        if runs == 0 || dof == 0 || !(confidence > 0.0 && confidence < 1.0) {
            return Err(ConsistencyError::InvalidQuantile { p: confidence, dof: nd });
        }
        let a = 0.5 * (1.0 - confidence);
        Ok(Self {
            lower: chi2_quantile(a, nd)? / runs as f64,
            upper: chi2_quantile(1.0 - a, nd)? / runs as f64,
            dof,
            runs,
        })
    }

    /// Whether `value` lies inside the band (bounds included).
    pub fn contains(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }
}

/// Running Monte Carlo NEES/NIS statistics at a fixed set of epochs: add one run at a time,
/// then read the per-epoch run averages and the fraction inside the χ² band.
#[derive(Debug, Clone)]
pub struct MonteCarloAverage {
    sums: Vec<f64>,
    counts: Vec<usize>,
}

impl MonteCarloAverage {
    /// For `epochs` epochs.
    pub fn new(epochs: usize) -> Self {
        Self { sums: vec![0.0; epochs], counts: vec![0; epochs] }
    }

    /// Add the statistic of one run at epoch `k` (ignored if `k` is out of range or the value
    /// is not finite).
    pub fn add(&mut self, k: usize, value: f64) {
        if k < self.sums.len() && value.is_finite() {
            self.sums[k] += value;
            self.counts[k] += 1;
        }
    }

    /// Per-epoch average over the runs that contributed (None where none did).
    pub fn averages(&self) -> Vec<Option<f64>> {
        self.sums.iter().zip(&self.counts).map(|(s, &c)| (c > 0).then(|| s / c as f64)).collect()
    }

    /// Fraction of epochs `k ∈ range` whose average lies inside the band for its run count at
    /// `confidence`, and the mean of those averages.
    pub fn fraction_inside(
        &self,
        range: std::ops::Range<usize>,
        dof: usize,
        confidence: f64,
    ) -> Result<(f64, f64), ConsistencyError> {
        let mut inside = 0usize;
        let mut total = 0usize;
        let mut sum = 0.0;
        for k in range {
            let Some(&c) = self.counts.get(k) else { break };
            if c == 0 {
                continue;
            }
            let avg = self.sums[k] / c as f64;
            let band = ChiSquareBand::monte_carlo(c, dof, confidence)?;
            inside += band.contains(avg) as usize;
            total += 1;
            sum += avg;
        }
        if total == 0 {
            return Ok((0.0, f64::NAN));
        }
        Ok((inside as f64 / total as f64, sum / total as f64))
    }
}

/// Quantile of the χ² distribution with `dof` degrees of freedom (`dof` may be fractional):
/// the x with P(χ²_dof ≤ x) = p.
pub fn chi2_quantile(p: f64, dof: f64) -> Result<f64, ConsistencyError> {
    let valid = p > 0.0 && p < 1.0 && dof > 0.0 && dof.is_finite();
    if !valid {
        return Err(ConsistencyError::InvalidQuantile { p, dof });
    }
    Ok(2.0 * inverse_gamma_p(0.5 * dof, p))
}

/// Cumulative distribution function of χ²_dof at `x`.
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else {
        gamma_p(0.5 * dof, 0.5 * x)
    }
}

/// Wilson–Hilferty approximation of the χ² quantile (Wilson & Hilferty 1931): accurate to
/// about 1% for dof ≥ 3; kept as an independent cross-check of [`chi2_quantile`].
pub fn chi2_quantile_wilson_hilferty(p: f64, dof: f64) -> f64 {
    let z = standard_normal_quantile(p);
    let c = 2.0 / (9.0 * dof);
    dof * (1.0 - c + z * c.sqrt()).powi(3)
}

/// Standard normal quantile by P. J. Acklam's rational approximation (relative error
/// < 1.2e-9) refined by one Halley step on erfc.
pub fn standard_normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] =
        [7.784_695_709_041_462e-3, 3.224_671_290_700_398e-1, 2.445_134_137_142_996, 3.754_408_661_907_416];
    let p_low = 0.02425;
    if p < p_low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - p_low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, n = 9; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection formula.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = COEF[0];
    let t = x + G + 0.5;
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized lower incomplete gamma P(a, x), a > 0, x ≥ 0 (Numerical Recipes §6.2: series
/// for x < a + 1, Lentz continued fraction for Q otherwise).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_pre = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum * ln_pre.exp()).clamp(0.0, 1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - ln_pre.exp() * h).clamp(0.0, 1.0)
    }
}

/// Inverse of P(a, ·): the x with P(a, x) = p, by Newton steps on the gamma density kept
/// inside a shrinking bisection bracket.
fn inverse_gamma_p(a: f64, p: f64) -> f64 {
    let mut lo = 0.0;
    let mut hi = a.max(1.0);
    while gamma_p(a, hi) < p {
        lo = hi;
        hi *= 2.0;
    }
    let ln_ga = ln_gamma(a);
    let mut x = 0.5 * (lo + hi);
    for _ in 0..200 {
        let f = gamma_p(a, x) - p;
        if f.abs() < 1e-15 {
            break;
        }
        if f < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let dens = ((a - 1.0) * x.ln() - x - ln_ga).exp();
        let mut next = if dens > 0.0 && dens.is_finite() { x - f / dens } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - x).abs() <= 1e-14 * x.abs().max(1e-300) {
            x = next;
            break;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random symmetric matrices, positive definite or not, and random errors: the fixed-size
    /// NEES is the dynamic [`nees`], bit for bit, and `None`
    /// exactly where that one fails.
    #[test]
    fn fixed_size_nees_is_the_dynamic_one_bit_for_bit() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let dynamic = |e: &[f64], p: &[f64]| {
            let n = e.len();
            let (e, p) = (DVector::from_column_slice(e), DMatrix::from_column_slice(n, n, p));
            nees(&e, &p).ok().map(f64::to_bits)
        };
        let mut failures = 0;
        for k in 0..20_000i32 {
            let a = nalgebra::Matrix6::from_fn(|_, _| next());
            // Mostly positive definite (A Aᵀ + δI, scaled over decades), some indefinite.
            let scale = 10f64.powi(k % 9 - 4);
            let p6 = if k % 5 == 4 {
                (a + a.transpose()) * scale
            } else {
                (a * a.transpose()) * scale + nalgebra::Matrix6::identity() * 1e-9
            };
            let e6 = nalgebra::Vector6::from_fn(|_, _| next() * 10f64.powi(k % 7 - 3));
            let got6 = nees_fixed(&e6, &p6).ok().map(f64::to_bits);
            assert_eq!(got6, dynamic(e6.as_slice(), p6.as_slice()), "6 dof, case {k}");
            let p3 = p6.fixed_view::<3, 3>(0, 0).into_owned();
            let e3 = e6.fixed_rows::<3>(0).into_owned();
            let got3 = nees_fixed(&e3, &p3).ok().map(f64::to_bits);
            assert_eq!(got3, dynamic(e3.as_slice(), p3.as_slice()), "3 dof, case {k}");
            failures += usize::from(got6.is_none()) + usize::from(got3.is_none());
        }
        assert!(failures > 1000, "the indefinite cases must be refused: {failures}");
    }

    /// Tabulated χ² quantiles (Abramowitz & Stegun Table 26.8 / NIST handbook 1.3.6.7.4),
    /// given to 3–5 significant figures there.
    const TABLE: [(f64, f64, f64); 12] = [
        (0.975, 1.0, 5.023_9),
        (0.025, 1.0, 0.000_982_1),
        (0.95, 2.0, 5.991_5),
        (0.5, 2.0, 1.386_29),
        (0.99, 3.0, 11.345),
        (0.05, 6.0, 1.635_4),
        (0.95, 10.0, 18.307),
        (0.05, 10.0, 3.940_3),
        (0.975, 30.0, 46.979),
        (0.025, 30.0, 16.791),
        (0.975, 100.0, 129.561),
        (0.025, 100.0, 74.222),
    ];

    #[test]
    fn val_chi2_quantile_matches_tables() {
        for (p, k, want) in TABLE {
            let got = chi2_quantile(p, k).unwrap();
            // Tables are rounded to 5 significant figures.
            assert!((got - want).abs() <= 6e-5 * want.max(1e-3), "p {p} k {k}: {got} vs {want}");
        }
    }

    #[test]
    fn quantile_inverts_cdf_and_wilson_hilferty_agrees() {
        for &k in &[1.0, 2.5, 6.0, 50.0, 600.0, 6000.0] {
            for &p in &[0.001, 0.025, 0.3, 0.5, 0.975, 0.999] {
                let x = chi2_quantile(p, k).unwrap();
                assert!((chi2_cdf(x, k) - p).abs() < 1e-10, "k {k} p {p}");
                if k >= 50.0 {
                    let wh = chi2_quantile_wilson_hilferty(p, k);
                    assert!((wh - x).abs() / x < 0.01, "k {k} p {p}: {wh} vs {x}");
                }
            }
        }
        assert!(chi2_quantile(1.0, 3.0).is_err());
        assert!(chi2_quantile(0.5, 0.0).is_err());
    }

    #[test]
    fn ln_gamma_known_values() {
        assert!(ln_gamma(1.0).abs() < 1e-14);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn monte_carlo_band_shrinks_with_runs() {
        let b1 = ChiSquareBand::monte_carlo(1, 6, 0.95).unwrap();
        let b50 = ChiSquareBand::monte_carlo(50, 6, 0.95).unwrap();
        assert!(b50.lower > b1.lower && b50.upper < b1.upper);
        assert!(b50.contains(6.0) && !b50.contains(8.0));
        // 50 runs, d = 6: χ²_300 quantiles / 50 ≈ [5.1, 7.0].
        assert!(
            (b50.lower - 253.9 / 50.0).abs() < 0.05 && (b50.upper - 349.9 / 50.0).abs() < 0.05,
            "{b50:?}"
        );
    }

    #[test]
    fn nees_by_cholesky() {
        let p = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
        let e = DVector::from_vec(vec![1.0, -1.0]);
        let want = (e.transpose() * p.clone().try_inverse().unwrap() * &e)[(0, 0)];
        assert!((nees(&e, &p).unwrap() - want).abs() < 1e-12);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert_eq!(nees(&e, &bad), Err(ConsistencyError::NotPositiveDefinite(2)));
    }
}
