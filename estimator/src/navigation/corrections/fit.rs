//! Ordinary least-squares straight line with standard errors (seed §IV-C: "the line
//! a + b(t − t0) is fit to the data {d̃(t), t ∈ [t0 − L, t0]}").
//!
//! Numerics: times enter as offsets x = t − t0 (seconds, ≤ 0, so never the 1e9-size GPS
//! seconds), and the fit is computed about the sample mean x̄ (two-pass, centred sums), then
//! the intercept is moved to x = 0: a = ȳ − b·x̄. This is the textbook stable form (Golub &
//! Van Loan §5.3; any regression text): with centred sums, S_xx has no cancellation.
//!
//! Standard errors under i.i.d. noise of variance σ²: var(b) = σ²/S_xx,
//! var(a) = σ²(1/n + x̄²/S_xx), with σ² estimated by SSR/(n − 2). The base's residuals are
//! time-correlated (multipath), so these are lower bounds on the real uncertainty; they are
//! reported, not used for weighting.

/// A fitted line y ≈ a + b·x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Value at x = 0 (the time of applicability t0), same unit as y.
    pub a: f64,
    /// Slope, y unit per x unit.
    pub b: f64,
    /// Standard error of `a` (i.i.d. assumption), 0 for n = 2.
    pub sigma_a: f64,
    /// Standard error of `b` (i.i.d. assumption), 0 for n = 2.
    pub sigma_b: f64,
    /// Root-mean-square residual √(SSR/(n − 2)) (0 for n = 2).
    pub residual_rms: f64,
    /// Number of samples.
    pub n: usize,
    /// max x − min x.
    pub span: f64,
}

/// Fit y = a + b·x to `samples` (x, y). Returns `None` if fewer than two samples or all x
/// are equal (slope undefined).
pub fn fit_line<I>(samples: I) -> Option<LineFit>
where
    I: IntoIterator<Item = (f64, f64)>,
    I::IntoIter: Clone,
{
    let it = samples.into_iter();
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    let (mut xmin, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in it.clone() {
        n += 1;
        sx += x;
        sy += y;
        xmin = xmin.min(x);
        xmax = xmax.max(x);
    }
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let (xm, ym) = (sx / nf, sy / nf);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (x, y) in it.clone() {
        let dx = x - xm;
        sxx += dx * dx;
        sxy += dx * (y - ym);
    }
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    let a = ym - b * xm;
    let ssr: f64 = it.map(|(x, y)| (y - (a + b * x)).powi(2)).sum();
    let (sigma2, rms) = if n > 2 {
        let s2 = ssr / (nf - 2.0);
        (s2, s2.sqrt())
    } else {
        (0.0, 0.0)
    };
    Some(LineFit {
        a,
        b,
        sigma_a: (sigma2 * (1.0 / nf + xm * xm / sxx)).sqrt(),
        sigma_b: (sigma2 / sxx).sqrt(),
        residual_rms: rms,
        n,
        span: xmax - xmin,
    })
}

/// Weights w_i of the least-squares line's value at offset `x_eval` from the window end,
/// for samples at x_i = −(n−1)·dt, …, −dt, 0 (so the value is Σ w_i y_i).
fn line_value_weights(n: usize, dt_s: f64, x_eval_s: f64) -> Vec<f64> {
    let nf = n as f64;
    let xs = |i: usize| -((n - 1 - i) as f64) * dt_s;
    let xm = (0..n).map(xs).sum::<f64>() / nf;
    let sxx: f64 = (0..n).map(|i| (xs(i) - xm).powi(2)).sum();
    (0..n).map(|i| 1.0 / nf + (xs(i) - xm) * (x_eval_s - xm) / sxx).collect()
}

/// Σᵢⱼ uᵢ uⱼ φ^|i−j| for φ = e^{−dt/τ}, computed in O(n) with the AR(1) recursion
/// s_j = φ s_{j−1} + u_j (forward and backward sums).
fn gm_quadratic_form(u: &[f64], phi: f64) -> f64 {
    let n = u.len();
    let mut fwd = vec![0.0; n];
    let mut acc = 0.0;
    for j in 0..n {
        acc = phi * acc + u[j];
        fwd[j] = acc;
    }
    // Σ_i u_i (Σ_{j≤i} φ^{i−j} u_j) counts the diagonal once and each pair (j<i) once.
    let lower: f64 = (0..n).map(|i| u[i] * fwd[i]).sum();
    let diag: f64 = u.iter().map(|x| x * x).sum();
    2.0 * lower - diag
}

/// Latency sensitivity of the line-fit correction to a first-order Gauss–Markov error of unit
/// variance and correlation time `tau_s` (the base multipath model), sampled every `dt_s`:
/// returns (endpoint, e_c) variance factors, where
///
/// * endpoint = Var(line value at t0) — the part of the input that leaks into ĉ(t0; t0) when
///   the common mode is linear (1 = no attenuation);
/// * e_c = Var(ĉ(k; k) − ĉ(k; k − ℓ)) — the eq. 40 error for latency `latency_s`, from two
///   windows of `window_s` that overlap unless ℓ ≥ L.
///
/// Exact for the discrete process (Σᵢⱼ wᵢwⱼ φ^|i−j|, φ = e^{−dt/τ}). Example: L = 500 s, 1 Hz,
/// τ = 120 s gives endpoint 0.97 and e_c standard deviation factors 0.47/0.93/2.06/2.69 at
/// ℓ = 60/120/300/500 s, so a multipath σ_M of 0.27 m already makes mean + 1σ of e_c (for a
/// zero-mean normal e, (√(2/π) + √(1 − 2/π))·σ ≈ 1.40σ) reach 1 m at 500 s.
pub fn gm_line_variance_factors(window_s: f64, dt_s: f64, tau_s: f64, latency_s: f64) -> (f64, f64) {
    gm_smoothed_line_variance_factors(window_s, dt_s, tau_s, 0.0, latency_s)
}

/// As [`gm_line_variance_factors`], for a line fitted to the input after a steady-state
/// Hatch filter of time constant `smoothing_tau_s` ([`super::smoothing`]: the exponential
/// filter χ̄_k = χ̄_{k−1} + α(χ_k − χ̄_{k−1}), α = dt/τ_s, applied to the code error; 0 = no
/// smoothing). The smoothed value at a window sample is Σ_m α(1 − α)^m x_{k−m}, so the line's
/// weights become weights on the raw process, reaching back 20 τ_s before the window (the
/// truncated tail weighs < e^{−20}). Exact for the discrete process in steady state.
/// Example (L = 500 s, 1 Hz, τ = 120 s): endpoint 0.97 raw, 0.714 with τ_s = 100 s, 0.36 with
/// τ_s = 300 s; for white noise (τ → 0) 0.0080 raw, 0.0045 with τ_s = 100 s.
pub fn gm_smoothed_line_variance_factors(
    window_s: f64,
    dt_s: f64,
    tau_s: f64,
    smoothing_tau_s: f64,
    latency_s: f64,
) -> (f64, f64) {
    let n = (window_s / dt_s).round() as usize + 1;
    let lag = (latency_s / dt_s).round() as usize;
    let phi = (-dt_s / tau_s).exp();
    let end = line_value_weights(n, dt_s, 0.0);
    // e_c weights over the samples k−ℓ−L … k: + endpoint of the window ending at k, − the
    // older window's line evaluated ℓ after its end.
    let old = line_value_weights(n, dt_s, lag as f64 * dt_s);
    let mut u = vec![0.0; n + lag];
    for i in 0..n {
        u[lag + i] += end[i];
        u[i] -= old[i];
    }
    if smoothing_tau_s > 0.0 {
        let h = hatch_impulse_response(dt_s, smoothing_tau_s);
        (
            gm_quadratic_form(&smoothed_weights(&end, &h), phi),
            gm_quadratic_form(&smoothed_weights(&u, &h), phi),
        )
    } else {
        (gm_quadratic_form(&end, phi), gm_quadratic_form(&u, phi))
    }
}

/// The steady-state Hatch filter's weights α(1 − α)^m on the raw samples x_{k−m}, α = dt/τ_s,
/// truncated at 20 τ_s (the tail weighs < e^{−20}).
fn hatch_impulse_response(dt_s: f64, smoothing_tau_s: f64) -> Vec<f64> {
    let alpha = (dt_s / smoothing_tau_s).min(1.0);
    let taps = ((20.0 * smoothing_tau_s / dt_s).ceil() as usize).max(1);
    (0..taps).map(|m| alpha * (1.0 - alpha).powi(m as i32)).collect()
}

/// Weights `w` on the smoothed samples carried back to the raw samples through the impulse
/// response `h`: a convolution reaching `h.len() − 1` samples before the first.
fn smoothed_weights(w: &[f64], h: &[f64]) -> Vec<f64> {
    let taps = h.len();
    let mut out = vec![0.0; w.len() + taps - 1];
    for (i, wi) in w.iter().enumerate() {
        for (m, hm) in h.iter().enumerate() {
            out[i + taps - 1 - m] += wi * hm;
        }
    }
    out
}

/// The correlation between the end values of two line fits whose windows (each `window_s`,
/// sampled every `dt_s`) end `shift_s` apart, for a Gauss–Markov input of correlation time
/// `tau_s` after a steady-state Hatch filter of `smoothing_tau_s` (as
/// [`gm_smoothed_line_variance_factors`]; 0 = no smoothing): how long the fresh correction's
/// error from the base's multipath keeps its value while the window renews (a base publishing
/// every second renews it by one sample a message). Cov(a·x, b·x) = (Q(a + b) − Q(a − b))/4
/// with Q the process's quadratic form. 1 at `shift_s` = 0.
pub fn gm_smoothed_line_end_correlation(
    window_s: f64,
    dt_s: f64,
    tau_s: f64,
    smoothing_tau_s: f64,
    shift_s: f64,
) -> f64 {
    let n = (window_s / dt_s).round() as usize + 1;
    let lag = (shift_s / dt_s).round() as usize;
    let phi = (-dt_s / tau_s).exp();
    let end = line_value_weights(n, dt_s, 0.0);
    let (mut a, mut b) = (vec![0.0; n + lag], vec![0.0; n + lag]);
    a[..n].copy_from_slice(&end);
    b[lag..lag + n].copy_from_slice(&end);
    let (a, b) = if smoothing_tau_s > 0.0 {
        let h = hatch_impulse_response(dt_s, smoothing_tau_s);
        (smoothed_weights(&a, &h), smoothed_weights(&b, &h))
    } else {
        (a, b)
    };
    let sum: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    let diff: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let cov = (gm_quadratic_form(&sum, phi) - gm_quadratic_form(&diff, phi)) / 4.0;
    cov / gm_quadratic_form(&a, phi)
}

#[cfg(test)]
mod tests {

    #[test]
    fn end_correlation_is_one_at_no_shift_and_falls_with_the_window() {
        let c0 = gm_smoothed_line_end_correlation(500.0, 1.0, 120.0, 100.0, 0.0);
        assert!((c0 - 1.0).abs() < 1e-12, "{c0}");
        let c = |s: f64| gm_smoothed_line_end_correlation(500.0, 1.0, 120.0, 100.0, s);
        assert!(
            c(50.0) < 1.0 && c(50.0) > c(200.0) && c(200.0) > c(600.0),
            "{} {} {}",
            c(50.0),
            c(200.0),
            c(600.0)
        );
        // White input, no smoothing: windows 600 s apart share no sample.
        assert!(gm_smoothed_line_end_correlation(500.0, 1.0, 1e-9, 0.0, 600.0).abs() < 1e-12);
    }
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn exact_line_is_recovered() {
        let f = fit_line((0..50).map(|i| (-(i as f64), 3.0 - 0.25 * i as f64))).unwrap();
        assert!((f.a - 3.0).abs() < 1e-12);
        assert!((f.b - 0.25).abs() < 1e-12);
        assert!(f.residual_rms < 1e-12);
        assert_eq!(f.n, 50);
        assert_eq!(f.span, 49.0);
    }

    #[test]
    fn degenerate_inputs() {
        assert!(fit_line(std::iter::empty::<(f64, f64)>()).is_none());
        assert!(fit_line([(1.0, 2.0)]).is_none());
        assert!(fit_line([(1.0, 2.0), (1.0, 3.0)]).is_none());
    }

    /// A known line + white noise: over many independent realisations, the standardized
    /// errors (â − a)/σ_a and (b̂ − b)/σ_b have mean ≈ 0 and variance ≈ 1 (they are Student-t
    /// with n − 2 = 498 dof, variance 1.004). With M = 400 trials the sample mean has standard
    /// error 0.05 and the sample variance ≈ √(2/M) = 0.07; bounds at ~4 standard errors.
    #[test]
    fn noisy_line_errors_match_standard_errors() {
        const TRIALS: usize = 400;
        const MEAN_TOL: f64 = 0.2;
        const VAR_TOL: f64 = 0.3;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.8).unwrap();
        let (a_true, b_true) = (1.7, -2.0e-3);
        let (mut za, mut zb) = (Vec::new(), Vec::new());
        for _ in 0..TRIALS {
            let data: Vec<(f64, f64)> = (0..=499)
                .map(|i| {
                    let x = -(i as f64);
                    (x, a_true + b_true * x + noise.sample(&mut rng))
                })
                .collect();
            let f = fit_line(data.iter().copied()).unwrap();
            za.push((f.a - a_true) / f.sigma_a);
            zb.push((f.b - b_true) / f.sigma_b);
            assert!((f.residual_rms - 0.8).abs() < 0.1);
        }
        for z in [za, zb] {
            let m = z.iter().sum::<f64>() / TRIALS as f64;
            let v = z.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (TRIALS - 1) as f64;
            assert!(m.abs() < MEAN_TOL, "mean of standardized error {m}");
            assert!((v - 1.0).abs() < VAR_TOL, "variance of standardized error {v}");
        }
    }

    /// Monte Carlo of (endpoint variance, e_c variance) of a line over `n` samples, for `m`
    /// series of `n + lag` samples drawn by `series`: the window ending at the series' end
    /// evaluated there, minus the window `lag` samples older evaluated `lag` after its end.
    fn monte_carlo_factors(
        m: usize,
        n: usize,
        lag: usize,
        mut series: impl FnMut() -> Vec<f64>,
    ) -> (f64, f64) {
        let fit = |s: &[f64], at: f64| {
            let f = fit_line(s.iter().enumerate().map(|(i, y)| (i as f64 - (n - 1) as f64, *y))).unwrap();
            f.a + f.b * at
        };
        let (mut se, mut sc) = (0.0, 0.0);
        for _ in 0..m {
            let s = series();
            let now = fit(&s[lag..], 0.0);
            let old = fit(&s[..n], lag as f64);
            se += now * now;
            sc += (now - old).powi(2);
        }
        (se / m as f64, sc / m as f64)
    }

    /// The analytic factors against a Monte Carlo of the GM process (M = 4000 realisations,
    /// L = 100 s, τ = 30 s, ℓ = 50 s); the sample variance has relative standard error
    /// √(2/M) ≈ 0.022, bound 5 × that. Plus the closed-form check: for τ → 0 (white noise)
    /// the endpoint factor is the i.i.d. value 1/n + x̄²/S_xx = 2(2n−1)/(n(n+1)).
    #[test]
    fn gm_factors_match_monte_carlo_and_white_limit() {
        let (l, tau, lag) = (100.0, 30.0, 50usize);
        let (fe, fc) = gm_line_variance_factors(l, 1.0, tau, lag as f64);
        let phi = (-1.0f64 / tau).exp();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let w = Normal::new(0.0, 1.0).unwrap();
        let (m, n) = (4000, 101);
        let (ve, vc) = monte_carlo_factors(m, n, lag, || {
            let mut x = w.sample(&mut rng);
            (0..n + lag)
                .map(|_| {
                    let v = x;
                    x = phi * x + (1.0 - phi * phi).sqrt() * w.sample(&mut rng);
                    v
                })
                .collect()
        });
        let tol = 5.0 * (2.0 / m as f64).sqrt();
        assert!((ve / fe - 1.0).abs() < tol, "endpoint {ve} vs {fe}");
        assert!((vc / fc - 1.0).abs() < tol, "e_c {vc} vs {fc}");
        let nf = 501.0;
        let white = gm_line_variance_factors(500.0, 1.0, 1e-9, 0.0).0;
        assert!((white - 2.0 * (2.0 * nf - 1.0) / (nf * (nf + 1.0))).abs() < 1e-12);
        let (e120, _) = gm_line_variance_factors(500.0, 1.0, 120.0, 0.0);
        assert!((e120 - 0.97).abs() < 0.01, "{e120}");
    }

    /// The smoothed factors against a Monte Carlo of a GM process passed through the
    /// steady-state exponential (Hatch) filter, then fitted (M = 4000, L = 100 s, τ = 30 s,
    /// τ_s = 20 s, ℓ = 50 s; 400 s burn-in ≫ τ_s; bound 5 × √(2/M)). Plus the documented
    /// values: 0.714 for L = 500 s, τ = 120 s, τ_s = 100 s.
    #[test]
    fn smoothed_gm_factors_match_monte_carlo() {
        let (l, tau, ts, lag) = (100.0, 30.0, 20.0, 50usize);
        let (fe, fc) = gm_smoothed_line_variance_factors(l, 1.0, tau, ts, lag as f64);
        let phi = (-1.0f64 / tau).exp();
        let alpha = 1.0 / ts;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let w = Normal::new(0.0, 1.0).unwrap();
        let (m, n, burn) = (4000, 101, 400);
        let (ve, vc) = monte_carlo_factors(m, n, lag, || {
            let mut x: f64 = w.sample(&mut rng);
            let mut y = x;
            (0..burn + n + lag)
                .map(|_| {
                    x = phi * x + (1.0 - phi * phi).sqrt() * w.sample(&mut rng);
                    y += alpha * (x - y);
                    y
                })
                .skip(burn)
                .collect()
        });
        let tol = 5.0 * (2.0 / m as f64).sqrt();
        assert!((ve / fe - 1.0).abs() < tol, "endpoint {ve} vs {fe}");
        assert!((vc / fc - 1.0).abs() < tol, "e_c {vc} vs {fc}");
        assert_eq!(
            gm_smoothed_line_variance_factors(500.0, 1.0, 120.0, 0.0, 300.0),
            gm_line_variance_factors(500.0, 1.0, 120.0, 300.0)
        );
        let (e100, _) = gm_smoothed_line_variance_factors(500.0, 1.0, 120.0, 100.0, 0.0);
        assert!((e100 - 0.714).abs() < 0.001, "{e100}");
    }

    /// The centred form is exact even with offsets as large as a GPS week in seconds.
    #[test]
    fn large_offsets_stay_accurate() {
        let x0 = 604_000.0;
        let f = fit_line((0..500).map(|i| (x0 + i as f64, 2.0 + 1e-3 * i as f64))).unwrap();
        assert!((f.b - 1e-3).abs() < 1e-12);
        assert!((f.a + f.b * x0 - 2.0).abs() < 1e-6);
    }
}
