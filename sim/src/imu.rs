//! IMU error models: what the rover's strapdown IMU outputs, given the inertial truth.
//!
//! Measurement model per axis (seed Appendix B, eq. 41–42):
//! `ũ(t) = (1 + s_f) u(t) + z(t) + b_0`, `z = z_N + z_B + z_K`, where `u` is the true
//! angular rate (gyro) or specific force (accelerometer), `s_f` an optional constant
//! scale-factor error, `b_0` an optional constant turn-on bias (both drawn once per run), and
//! `z` the stochastic error:
//!
//! - `z_N`: white noise of PSD N² (angle / velocity random walk N);
//! - `z_B`: bias instability B as a first-order Gauss–Markov process with correlation time
//!   T_B, `ż_B = −z_B/T_B + ω_B`, PSD(ω_B) = `Q_B = 2B² ln2 / (π · 0.4365² · T_B)` (eq. 46) —
//!   chosen so that the process's Allan-deviation peak, `0.4365 √(Q_B T_B)`, equals the
//!   bias-instability floor `0.664 B = B √(2 ln2/π)`;
//! - `z_K`: rate / acceleration random walk, `ż_K = ω_K`, PSD(ω_K) = K².
//!
//! State-space form (eq. 43–45) `ẋ = A x + ω`, `z = C x + η`, `x = [z_B, z_K]ᵀ`,
//! `A = diag(−1/T_B, 0)`, `C = [1 1]`. Discretized exactly at the sample period T by Van
//! Loan's method (Farrell §4.7; Van Loan 1978): Φ = e^{AT}, `Q_d = ∫₀ᵀ e^{As} Q e^{Aᵀs} ds`
//! (eq. 47), the process noise drawn as `Σ_ω v`, `Q_d = Σ_ω Σ_ωᵀ` (Cholesky), `v ~ N(0, I)`;
//! η drawn with variance `N²/T` (eq. 49). The Gauss–Markov state starts from its stationary
//! distribution `N(0, Q_B T_B / 2)`, the random walk from 0.
//!
//! The sample `z(k)` is applied as the interval-average error of the k-th output: the
//! increments become `Δθ̃ = (1 + s_f) Δθ + (z + b_0) T` (and likewise Δṽ).
//!
//! ## Parameter sets
//! - [`ImuSpec::adis16360`] — the seed's consumer-grade model. Accelerometer exactly as the
//!   seed (App. B): N = 0.0037 m/s/√s, B = 0.00301 m/s², K = 0.00078 m/s/s^{3/2}, T_B = 25 s.
//!   Gyro from the ADIS16360 data sheet (Analog Devices, *ADIS16360/ADIS16365 Six Degrees of
//!   Freedom Inertial Sensor*, Rev. B, Table 1): angular random walk 2.0 °/√h →
//!   N = 2.0/60 °/√s = 5.818e-4 rad/√s; in-run bias stability 0.007 °/s (25 °/h) used as the
//!   coefficient B = 1.222e-4 rad/s, as the seed uses its accelerometer figure (so the
//!   Gauss–Markov peak is 0.664 B; with the white and random-walk terms the total Allan floor
//!   is higher, ≈ 1.4 B, exactly as the seed's accelerometer floor is ≈ 0.74 B instead of
//!   0.664 B). The data sheet tabulates no rate random walk; as the seed read the
//!   accelerometer's K from the Allan plot, we give the gyro the same curve shape,
//!   K/B = 0.00078/0.00301 s^{-1/2} and T_B = 25 s, i.e. K = 3.17e-5 rad/s/√s
//!   (1.8e-3 °/s/√s) — an assumption, flagged in [`ImuSpec::adis16360`]. The data-sheet
//!   figures are quoted from the ADIS16360 family data sheet; they could not be re-checked
//!   against the document in this environment.
//! - [`ImuSpec::navigation_grade`] — the class of the vehicle's real NV-IMU1000 in the seed
//!   (navigation grade). Its data sheet is not available to us; the values are Groves'
//!   navigation-grade class figures (Groves §4.4.6, Table 4.1/4.2): gyro bias instability
//!   0.01 °/h, ARW 0.002 °/√h; accelerometer bias instability 30 µg, noise 20 µg/√Hz; T_B =
//!   300 s; random walks negligible (1e-3 of the bias term per √s).
//! - [`ImuSpec::error_free`] — zero errors (the free-inertial check).
//!
//! Limitations: no quantization, misalignment/non-orthogonality, g-sensitivity, temperature
//! effects or output saturation; axes are independent.

use crate::trajectory::{EvalHint, Trajectory};
use estimator::navigation::filter::discretization::van_loan;
use estimator::navigation::filter::ins::mechanization::ImuSample;
use estimator::types::frames::Body;
use estimator::types::time::GpsTime;
use nalgebra::{Matrix2, Vector2};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Errors of IMU model construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImuError {
    /// A parameter is negative, zero where it must be positive, or not finite.
    #[error("IMU parameter `{field}` = {value} is invalid: {why}")]
    BadParameter {
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// Why it is invalid.
        why: &'static str,
    },
    /// The `[imu]` grade name is not known.
    #[error("IMU field `grade` = \"{0}\": expected \"adis16360\", \"navigation\" or \"error_free\"")]
    UnknownGrade(String),
    /// The discrete process-noise covariance is not positive semi-definite (cannot happen
    /// for valid parameters; reported rather than panicking).
    #[error("discrete process noise covariance of `{field}` is not positive semi-definite")]
    NotPsd {
        /// Sensor the covariance belongs to.
        field: &'static str,
    },
}

/// Stochastic and deterministic error parameters of one sensor type (all three axes alike),
/// SI units of the sensed quantity `u` (rad/s for a gyro, m/s² for an accelerometer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisErrorSpec {
    /// White-noise coefficient N (angle random walk rad/√s, velocity random walk m/s/√s).
    pub white_n: f64,
    /// Bias-instability coefficient B (rad/s, m/s²).
    pub bias_instability_b: f64,
    /// Bias-instability correlation time T_B, s.
    pub bias_corr_time_s: f64,
    /// Random-walk coefficient K (rad/s/√s, m/s²/√s).
    pub random_walk_k: f64,
    /// 1σ of the constant turn-on bias drawn once per run (rad/s, m/s²); 0 = none.
    pub turn_on_bias_sigma: f64,
    /// 1σ of the constant scale-factor error drawn once per run (dimensionless); 0 = none.
    pub scale_factor_sigma: f64,
}

impl AxisErrorSpec {
    /// No error at all.
    pub const ZERO: AxisErrorSpec = AxisErrorSpec {
        white_n: 0.0,
        bias_instability_b: 0.0,
        bias_corr_time_s: 1.0,
        random_walk_k: 0.0,
        turn_on_bias_sigma: 0.0,
        scale_factor_sigma: 0.0,
    };

    /// PSD of the Gauss–Markov driving noise, `Q_B = 2B² ln2 / (π · 0.4365² · T_B)` (eq. 46).
    pub fn q_b(&self) -> f64 {
        2.0 * self.bias_instability_b.powi(2) * std::f64::consts::LN_2
            / (std::f64::consts::PI * 0.4365f64.powi(2) * self.bias_corr_time_s)
    }

    /// Check every field; `sensor` names the sensor in the error.
    pub fn validate(&self, sensor: &'static str) -> Result<(), ImuError> {
        let _ = sensor;
        let nonneg = |field: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ImuError::BadParameter { field, value: v, why: "must be finite and ≥ 0" })
            }
        };
        nonneg("white_n", self.white_n)?;
        nonneg("bias_instability_b", self.bias_instability_b)?;
        nonneg("random_walk_k", self.random_walk_k)?;
        nonneg("turn_on_bias_sigma", self.turn_on_bias_sigma)?;
        nonneg("scale_factor_sigma", self.scale_factor_sigma)?;
        if !(self.bias_corr_time_s.is_finite() && self.bias_corr_time_s > 0.0) {
            return Err(ImuError::BadParameter {
                field: "bias_corr_time_s",
                value: self.bias_corr_time_s,
                why: "must be finite and > 0",
            });
        }
        Ok(())
    }
}

/// Error specification of a whole IMU.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuSpec {
    /// Accelerometer errors (SI: m/s², m/s/√s, m/s²/√s).
    pub accel: AxisErrorSpec,
    /// Gyro errors (SI: rad/s, rad/√s, rad/s/√s).
    pub gyro: AxisErrorSpec,
}

const DEG: f64 = std::f64::consts::PI / 180.0;
const G0_M_S2: f64 = 9.806_65;

impl ImuSpec {
    /// Consumer grade, ADIS16360 (seed App. B; see the module docs for sources and
    /// conversions). The gyro random-walk coefficient is an assumption (not tabulated).
    pub fn adis16360() -> Self {
        let accel = AxisErrorSpec {
            white_n: 0.0037,
            bias_instability_b: 0.00301,
            bias_corr_time_s: 25.0,
            random_walk_k: 0.00078,
            ..AxisErrorSpec::ZERO
        };
        let b_g = 0.007 * DEG;
        let gyro = AxisErrorSpec {
            white_n: 2.0 / 60.0 * DEG,
            bias_instability_b: b_g,
            bias_corr_time_s: 25.0,
            random_walk_k: b_g * 0.00078 / 0.00301,
            ..AxisErrorSpec::ZERO
        };
        Self { accel, gyro }
    }

    /// The named grade (`"adis16360"`, `"navigation"`, `"error_free"`).
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "adis16360" | "consumer" => Some(Self::adis16360()),
            "navigation" | "nv-imu1000" => Some(Self::navigation_grade()),
            "error_free" | "none" => Some(Self::error_free()),
            _ => None,
        }
    }

    /// Navigation grade (the class of the seed's NV-IMU1000; Groves §4.4.6 class figures).
    pub fn navigation_grade() -> Self {
        let b_a = 30e-6 * G0_M_S2;
        let accel = AxisErrorSpec {
            white_n: 20e-6 * G0_M_S2, // 20 µg/√Hz = 1.96e-4 m/s/√s
            bias_instability_b: b_a,
            bias_corr_time_s: 300.0,
            random_walk_k: b_a * 1e-3,
            ..AxisErrorSpec::ZERO
        };
        let b_g = 0.01 * DEG / 3600.0;
        let gyro = AxisErrorSpec {
            white_n: 0.002 * DEG / 60.0,
            bias_instability_b: b_g,
            bias_corr_time_s: 300.0,
            random_walk_k: b_g * 1e-3,
            ..AxisErrorSpec::ZERO
        };
        Self { accel, gyro }
    }

    /// No errors.
    pub fn error_free() -> Self {
        Self { accel: AxisErrorSpec::ZERO, gyro: AxisErrorSpec::ZERO }
    }

    /// Validate both sensors.
    pub fn validate(&self) -> Result<(), ImuError> {
        self.accel.validate("accel")?;
        self.gyro.validate("gyro")
    }
}

/// Lower Cholesky factor of a 2×2 positive semi-definite matrix (zero pivots allowed).
fn chol2(q: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let (a, b, d) = (q[(0, 0)], q[(1, 0)], q[(1, 1)]);
    let tol = 1e-14 * (a.abs() + d.abs());
    if a < -tol {
        return None;
    }
    let l11 = a.max(0.0).sqrt();
    let l21 = if l11 > 0.0 { b / l11 } else { 0.0 };
    let r = d - l21 * l21;
    if r < -tol {
        return None;
    }
    Some(Matrix2::new(l11, 0.0, l21, r.max(0.0).sqrt()))
}

/// The discrete error process of one sensor axis (eq. 47–48).
#[derive(Debug, Clone)]
pub struct AxisErrorProcess {
    phi: Matrix2<f64>,
    sigma_w: Matrix2<f64>,
    sigma_eta: f64,
    x: Vector2<f64>,
    turn_on_bias: f64,
    scale_factor: f64,
}

impl AxisErrorProcess {
    /// Build and initialize (stationary Gauss–Markov state, zero random walk, turn-on bias
    /// and scale factor drawn from `rng`) at sample period `dt_s`.
    pub fn new(
        spec: &AxisErrorSpec,
        dt_s: f64,
        sensor: &'static str,
        rng: &mut impl Rng,
    ) -> Result<Self, ImuError> {
        spec.validate(sensor)?;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ImuError::BadParameter { field: "dt_s", value: dt_s, why: "must be finite and > 0" });
        }
        let a = Matrix2::new(-1.0 / spec.bias_corr_time_s, 0.0, 0.0, 0.0);
        let q = Matrix2::new(spec.q_b(), 0.0, 0.0, spec.random_walk_k.powi(2));
        let (phi, qd) = van_loan::<2, 4>(&a, &q, dt_s);
        let sigma_w = chol2(&qd).ok_or(ImuError::NotPsd { field: sensor })?;
        let sigma_b0 = (spec.q_b() * spec.bias_corr_time_s / 2.0).sqrt();
        let n = |rng: &mut _| -> f64 { StandardNormal.sample(rng) };
        let x = Vector2::new(sigma_b0 * n(rng), 0.0);
        let turn_on_bias = spec.turn_on_bias_sigma * n(rng);
        let scale_factor = spec.scale_factor_sigma * n(rng);
        Ok(Self { phi, sigma_w, sigma_eta: spec.white_n / dt_s.sqrt(), x, turn_on_bias, scale_factor })
    }

    /// The current slowly varying bias `z_B + z_K + b_0` (without white noise), SI units.
    pub fn bias(&self) -> f64 {
        self.x[0] + self.x[1] + self.turn_on_bias
    }

    /// The constant scale-factor error of this axis.
    pub fn scale_factor(&self) -> f64 {
        self.scale_factor
    }

    /// Next additive error sample `z(k) + b_0` (eq. 48), then advance the state (eq. 47).
    #[inline]
    pub fn next_error(&mut self, rng: &mut impl Rng) -> f64 {
        let eta: f64 = StandardNormal.sample(rng);
        let z = self.bias() + self.sigma_eta * eta;
        let v = Vector2::new(StandardNormal.sample(rng), StandardNormal.sample(rng));
        self.x = self.phi * self.x + self.sigma_w * v;
        z
    }

    /// Corrupt a true interval-average value `u` (eq. 41).
    #[inline]
    pub fn measure(&mut self, u: f64, rng: &mut impl Rng) -> f64 {
        (1.0 + self.scale_factor) * u + self.next_error(rng)
    }
}

/// A simulated 3-axis IMU: three accelerometer and three gyro error processes.
#[derive(Debug, Clone)]
pub struct ImuErrorModel {
    dt_s: f64,
    /// The six axes in draw order: accelerometer x, y, z, then gyro x, y, z.
    axes: [AxisErrorProcess; 6],
}

impl ImuErrorModel {
    /// Build from a spec at sample period `dt_s`. All draws come from `rng` (one stream for the
    /// IMU, e.g. `sim::rng::stream(seed, "imu/rover")`), axes in the order ax, ay, az, gx, gy, gz.
    pub fn new(spec: &ImuSpec, dt_s: f64, rng: &mut impl Rng) -> Result<Self, ImuError> {
        let a0 = AxisErrorProcess::new(&spec.accel, dt_s, "accel", rng)?;
        let a1 = AxisErrorProcess::new(&spec.accel, dt_s, "accel", rng)?;
        let a2 = AxisErrorProcess::new(&spec.accel, dt_s, "accel", rng)?;
        let g0 = AxisErrorProcess::new(&spec.gyro, dt_s, "gyro", rng)?;
        let g1 = AxisErrorProcess::new(&spec.gyro, dt_s, "gyro", rng)?;
        let g2 = AxisErrorProcess::new(&spec.gyro, dt_s, "gyro", rng)?;
        Ok(Self { dt_s, axes: [a0, a1, a2, g0, g1, g2] })
    }

    /// Sample period the discretization was built for, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Current true accelerometer bias (slow part, without white noise), m/s², body axes.
    pub fn accel_bias_m_s2(&self) -> Body {
        Body::new(self.axes[0].bias(), self.axes[1].bias(), self.axes[2].bias())
    }

    /// Current true gyro bias (slow part, without white noise), rad/s, body axes.
    pub fn gyro_bias_rad_s(&self) -> Body {
        Body::new(self.axes[3].bias(), self.axes[4].bias(), self.axes[5].bias())
    }

    /// The measured sample for a true one (same interval). The true sample's interval should
    /// equal the model's `dt_s` (the discretization is exact only for it).
    pub fn corrupt(&mut self, truth: &ImuSample, rng: &mut impl Rng) -> ImuSample {
        let t = truth.dt_s;
        let w = truth.omega_ib_b_rad_s();
        let f = truth.f_ib_b_m_s2();
        // One loop over the six axes in draw order, the axis step inlined into it once: the
        // call per axis cost ≈ 18 instructions of prologue and epilogue beside ≈ 165 (net
        // −5 an axis in callgrind after the loop's own).
        let u = [f[0], f[1], f[2], w[0], w[1], w[2]];
        let mut m = [0.0; 6];
        for (m, (axis, &u)) in m.iter_mut().zip(self.axes.iter_mut().zip(&u)) {
            *m = axis.measure(u, rng);
        }
        ImuSample::from_rates(truth.t, t, Body::new(m[3], m[4], m[5]), Body::new(m[0], m[1], m[2]))
    }
}

/// The `[imu]` section of a scenario as written (SI units except where the name says deg).
/// The sample rate is the scenario's `[time] imu_rate_hz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfigRaw {
    /// Error model: `"adis16360"` (consumer grade, seed App. B), `"navigation"` (NV-IMU1000
    /// class) or `"error_free"`.
    pub grade: String,
    /// GNSS antenna phase centre relative to the IMU reference point, body axes
    /// (forward, right, down), m.
    #[serde(deserialize_with = "crate::validation::exact_array")]
    pub antenna_lever_arm_m: [f64; 3],
    /// 1σ of the per-axis constant accelerometer turn-on bias, m/s² (0 = none).
    pub turn_on_bias_accel_m_s2: f64,
    /// 1σ of the per-axis constant gyro turn-on bias, deg/s (0 = none).
    pub turn_on_bias_gyro_deg_s: f64,
    /// 1σ of the per-axis constant scale-factor error, ppm (0 = none, as in the seed).
    pub scale_factor_ppm: f64,
}

impl Default for ImuConfigRaw {
    /// The seed's setup: ADIS16360 errors; antenna on the roof 1.1 m above and
    /// 0.4 m ahead of the IMU; no turn-on bias or scale-factor error (seed App. B ignores them).
    fn default() -> Self {
        Self {
            grade: "adis16360".into(),
            antenna_lever_arm_m: [0.4, 0.0, -1.1],
            turn_on_bias_accel_m_s2: 0.0,
            turn_on_bias_gyro_deg_s: 0.0,
            scale_factor_ppm: 0.0,
        }
    }
}

/// A validated `[imu]` configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuConfig {
    /// Error specification (grade plus the optional deterministic errors).
    pub spec: ImuSpec,
    /// Antenna lever arm, body axes, m.
    pub antenna_lever_arm_b_m: Body,
}

impl TryFrom<ImuConfigRaw> for ImuConfig {
    type Error = ImuError;
    fn try_from(r: ImuConfigRaw) -> Result<Self, ImuError> {
        let mut spec = ImuSpec::by_name(&r.grade).ok_or_else(|| ImuError::UnknownGrade(r.grade.clone()))?;
        for v in r.antenna_lever_arm_m {
            if !(v.is_finite() && v.abs() <= 20.0) {
                return Err(ImuError::BadParameter {
                    field: "antenna_lever_arm_m",
                    value: v,
                    why: "components must be within ±20 m",
                });
            }
        }
        spec.accel.turn_on_bias_sigma = r.turn_on_bias_accel_m_s2;
        spec.gyro.turn_on_bias_sigma = r.turn_on_bias_gyro_deg_s * DEG;
        spec.accel.scale_factor_sigma = r.scale_factor_ppm * 1e-6;
        spec.gyro.scale_factor_sigma = r.scale_factor_ppm * 1e-6;
        // Physical ranges: consumer MEMS data sheets give turn-on biases of tens of mg and a
        // few deg/s and scale-factor errors of a few per cent; the bounds sit above those.
        for (field, v, max, why) in [
            ("turn_on_bias_accel_m_s2", r.turn_on_bias_accel_m_s2, 1.0, "must be in [0, 1] m/s²"),
            ("turn_on_bias_gyro_deg_s", r.turn_on_bias_gyro_deg_s, 10.0, "must be in [0, 10] deg/s"),
            ("scale_factor_ppm", r.scale_factor_ppm, 1e5, "must be in [0, 100000] ppm"),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(ImuError::BadParameter { field, value: v, why });
            }
        }
        spec.validate()?;
        let [x, y, z] = r.antenna_lever_arm_m;
        Ok(Self { spec, antenna_lever_arm_b_m: Body::new(x, y, z) })
    }
}

impl Default for ImuConfig {
    /// [`ImuConfigRaw::default`], validated.
    fn default() -> Self {
        Self { spec: ImuSpec::adis16360(), antenna_lever_arm_b_m: Body::new(0.4, 0.0, -1.1) }
    }
}

/// Header of `imu.csv` / `imu_truth.csv` (issue 4): interval-end time and interval-average
/// specific force and angular rate, body axes forward-right-down.
pub const IMU_CSV_HEADER: &str = "t_s,fx_m_s2,fy_m_s2,fz_m_s2,wx_rad_s,wy_rad_s,wz_rad_s";

/// One CSV row for `sample`, time as seconds since `t0` (e.g. the scenario start): the text
/// of `format!("{:.3},{:.9},{:.9},{:.9},{:.12},{:.12},{:.12}", t, f.x, f.y, f.z, w.x, w.y, w.z)`.
pub fn imu_csv_row(sample: &ImuSample, t0: GpsTime) -> String {
    let f = sample.f_ib_b_m_s2();
    let w = sample.omega_ib_b_rad_s();
    let mut row = String::with_capacity(128);
    push_fixed(&mut row, sample.t.seconds_since(t0), 3);
    for (x, prec) in [(f.x, 9), (f.y, 9), (f.z, 9), (w.x, 12), (w.y, 12), (w.z, 12)] {
        row.push(',');
        push_fixed(&mut row, x, prec);
    }
    row
}

/// Appends `x` with `prec` (≤ 12) fractional digits, the same text as `format!("{x:.prec$}")`
/// (the exact binary value rounded half to even, the sign of negative values and −0 kept),
/// by integer arithmetic on the significand: `x·10^prec = m·10^prec·2^e` exactly in 128 bits.
/// The standard library's exact mode falls back to bignum arithmetic (Dragon4) for a large
/// share of the IMU record's numbers, which made the two IMU files most of `dgnss simulate`'s
/// time. Non-finite values and those beyond the 128-bit range take `format!`.
fn push_fixed(out: &mut String, x: f64, prec: usize) {
    const POW10: [u64; 13] = [
        1,
        10,
        100,
        1_000,
        10_000,
        100_000,
        1_000_000,
        10_000_000,
        100_000_000,
        1_000_000_000,
        10_000_000_000,
        100_000_000_000,
        1_000_000_000_000,
    ];
    use std::fmt::Write;
    debug_assert!(prec <= 12);
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (m, e) = if biased == 0 { (fraction, -1074) } else { (fraction | 1u64 << 52, biased - 1075) };
    // m < 2^53 and 10^12 < 2^40: the product has at most 93 bits.
    let scale = u128::from(POW10[prec]);
    let scaled = u128::from(m) * scale;
    let units = if biased == 0x7ff || e > 34 {
        let _ = write!(out, "{x:.prec$}");
        return;
    } else if e >= 0 {
        scaled << e
    } else if -e >= 94 {
        // Below half a unit of the last digit (scaled < 2^93 ≤ 2^(s−1)): rounds to zero.
        0
    } else {
        let shift = (-e) as u32;
        let (q, r, half) = (scaled >> shift, scaled & ((1u128 << shift) - 1), 1u128 << (shift - 1));
        q + u128::from(r > half || (r == half && q & 1 == 1))
    };
    if bits >> 63 == 1 {
        out.push('-');
    }
    match u64::try_from(units) {
        // The IMU record's numbers (|x| < 2^64 / 10^prec): 64-bit division and digits by hand
        // (the generic integer formatting was half the remaining time).
        Ok(units) => {
            let scale = POW10[prec];
            // Filled from the end: fraction (zero-padded to prec), point, integer part.
            let mut digits = [0u8; 40];
            let mut at = digits.len();
            let mut prepend = |mut v: u64, min_len: usize, point: bool| {
                let end = at;
                while v > 0 || end - at < min_len {
                    at -= 1;
                    digits[at] = b'0' + (v % 10) as u8;
                    v /= 10;
                }
                if point {
                    at -= 1;
                    digits[at] = b'.';
                }
                at
            };
            if prec > 0 {
                prepend(units % scale, prec, true);
            }
            let first = prepend(units / scale, 1, false);
            // ASCII digits, a point and nothing else: always valid UTF-8.
            out.push_str(std::str::from_utf8(&digits[first..]).unwrap_or_default());
        }
        Err(_) => {
            let _ = write!(out, "{}", units / scale);
            if prec > 0 {
                let _ = write!(out, ".{:0prec$}", units % scale);
            }
        }
    }
}

const GL4_X: [f64; 4] =
    [-0.861_136_311_594_052_6, -0.339_981_043_584_856_3, 0.339_981_043_584_856_3, 0.861_136_311_594_052_6];
const GL4_W: [f64; 4] =
    [0.347_854_845_137_453_9, 0.652_145_154_862_546_1, 0.652_145_154_862_546_1, 0.347_854_845_137_453_9];

/// Exact (to quadrature precision) IMU increments `∫ω_ib^b dt`, `∫f^b dt` of a trajectory over
/// the route-time interval `[tau0_s, tau1_s]`: 4-point Gauss–Legendre on each piece between the
/// trajectory's breakpoints `bps` (where the motion's derivatives jump), so every piece is
/// smooth and the quadrature error is ~T⁸ f⁽⁸⁾ (negligible). The integrand is the analytic
/// inertial truth of [`crate::trajectory::TruthState::omega_ib_b_rad_s`] and `f_ib_b_m_s2`.
pub fn true_increments<T: Trajectory + ?Sized>(
    traj: &T,
    bps: &[f64],
    tau0_s: f64,
    tau1_s: f64,
) -> (Body, Body) {
    let first = bps.partition_point(|&b| b <= tau0_s);
    // The pieces' edges: tau0, the breakpoints inside, tau1 (walked in place: this runs at
    // every 200 Hz sample, and a vector per sample cost an allocation each).
    let inner = bps[first..].iter().copied().take_while(|&b| b < tau1_s);
    let mut dth = nalgebra::Vector3::zeros();
    let mut dv = nalgebra::Vector3::zeros();
    let mut edge = tau0_s;
    for b in inner.chain(std::iter::once(tau1_s)) {
        let a = std::mem::replace(&mut edge, b);
        if b <= a {
            continue;
        }
        let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
        for i in 0..4 {
            let st = traj.state_at_offset_s(m + h * GL4_X[i]);
            dth += GL4_W[i] * h * st.omega_ib_b_rad_s().0;
            dv += GL4_W[i] * h * st.f_ib_b_m_s2().0;
        }
    }
    (Body(dth), Body(dv))
}

/// Generator of the rover's IMU output: true increments of a trajectory at a fixed rate (one
/// trajectory evaluation per sample where the motion is smooth, see `true_sample`),
/// aligned with the trajectory start (sample k covers `[start + (k−1)T, start + kT]`, so with
/// T = 5 ms every 200th sample ends on a 1 Hz GNSS epoch if the start is on one), and the
/// measured ones from an [`ImuErrorModel`].
#[derive(Debug)]
pub struct ImuSimulator<'a, T: Trajectory + ?Sized, R: Rng> {
    traj: &'a T,
    bps: Vec<f64>,
    dt_ns: i64,
    model: ImuErrorModel,
    rng: R,
    next_k: i64,
    /// The inertial truth at the midpoints of the last samples, slot `k mod 4` for sample k
    /// (a mask, not the division of `k mod 3`): each midpoint serves three consecutive
    /// samples of [`ImuSimulator::true_sample`].
    mids: [Option<Midpoint>; 4],
    /// Where the last sample's window stood among the breakpoints.
    bp_cursor: BreakpointCursor,
    /// Where the last midpoint's evaluation stood among the trajectory's pieces.
    eval_hint: EvalHint,
}

/// Whether a window `[lo, hi]` holds a breakpoint, for windows that move forward: the
/// answer of `bps.partition_point(|&b| b < lo) == bps.partition_point(|&b| b <= hi)` (none
/// inside) for increasing breakpoints, with the first index at or past `lo` carried from
/// the last window instead of two binary searches per 200 Hz sample (1.4 % of a default
/// `dgnss run` in a profile).
#[derive(Debug, Clone, Copy, Default)]
struct BreakpointCursor {
    /// `bps.partition_point(|&b| b < lo)` of the last window.
    first_at_or_after_lo: usize,
}

impl BreakpointCursor {
    /// No breakpoint in `[lo, hi]`. A window that moved back is searched for afresh.
    fn none_within(&mut self, bps: &[f64], lo: f64, hi: f64) -> bool {
        let mut i = self.first_at_or_after_lo.min(bps.len());
        if i > 0 && bps[i - 1] >= lo {
            i = bps.partition_point(|&b| b < lo);
        }
        while i < bps.len() && bps[i] < lo {
            i += 1;
        }
        self.first_at_or_after_lo = i;
        // The breakpoints from i on are ≥ lo; the first of them decides `b <= hi`.
        i == bps.len() || bps[i] > hi
    }
}

/// The ideal gyro and accelerometer outputs `ω_ib^b`, `f^b` at the midpoint of sample `k`.
#[derive(Debug, Clone, Copy)]
struct Midpoint {
    k: i64,
    omega_ib_b_rad_s: nalgebra::Vector3<f64>,
    f_ib_b_m_s2: nalgebra::Vector3<f64>,
}

/// A true IMU sample and its measured (corrupted) counterpart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuPair {
    /// Error-free increments.
    pub truth: ImuSample,
    /// What the IMU outputs.
    pub measured: ImuSample,
    /// True accelerometer bias (slow part) when the sample was taken, m/s².
    pub accel_bias_m_s2: Body,
    /// True gyro bias (slow part) when the sample was taken, rad/s.
    pub gyro_bias_rad_s: Body,
}

impl<'a, T: Trajectory + ?Sized, R: Rng> ImuSimulator<'a, T, R> {
    /// Simulator for `traj` with errors `spec` at `rate_hz` (must divide 1e9 ns evenly, e.g.
    /// 100, 200, 400, 1000 Hz); `rng` is the IMU's own stream.
    pub fn new(traj: &'a T, spec: &ImuSpec, rate_hz: f64, mut rng: R) -> Result<Self, ImuError> {
        let period_ns = 1e9 / rate_hz;
        if !(rate_hz.is_finite() && rate_hz > 0.0)
            || (period_ns - period_ns.round()).abs() > 1e-6
            || period_ns < 1.0
        {
            return Err(ImuError::BadParameter {
                field: "rate_hz",
                value: rate_hz,
                why: "must be > 0 with an integer-ns period",
            });
        }
        let dt_ns = period_ns.round() as i64;
        let model = ImuErrorModel::new(spec, dt_ns as f64 * 1e-9, &mut rng)?;
        Ok(Self {
            traj,
            bps: traj.breakpoints_s(),
            dt_ns,
            model,
            rng,
            next_k: 1,
            mids: [None; 4],
            bp_cursor: BreakpointCursor::default(),
            eval_hint: EvalHint::default(),
        })
    }

    /// Route time `k` periods after the start (the end of sample `k`'s interval), s.
    fn tau_s(&self, k: i64) -> f64 {
        (k * self.dt_ns) as f64 * 1e-9
    }

    /// The ideal sensor outputs at the midpoint of sample `k` (evaluated once, then cached).
    fn midpoint(&mut self, k: i64) -> Midpoint {
        let slot = (k & 3) as usize;
        if let Some(m) = self.mids[slot].filter(|m| m.k == k) {
            return m;
        }
        let tau_s = 0.5 * (self.tau_s(k - 1) + self.tau_s(k));
        let st = self.traj.state_at_offset_s_hinted(tau_s, &mut self.eval_hint);
        let m = Midpoint { k, omega_ib_b_rad_s: st.omega_ib_b_rad_s().0, f_ib_b_m_s2: st.f_ib_b_m_s2().0 };
        self.mids[slot] = Some(m);
        m
    }

    /// True increments `(Δθ, Δv)` of sample `k` over `[tau0_s, tau1_s]`.
    ///
    /// Where the motion is smooth over the sample and its two neighbours (no breakpoint of
    /// the trajectory within one period of the interval, and inside the route), the
    /// interval average of an integrand g is the midpoint value plus the midpoint rule's
    /// leading error term, `ḡ = g_k + T² g″/24 + T⁴ g⁗/1920 + …` (Taylor expansion about the
    /// midpoint), with `T² g″` from the central second difference of the neighbouring
    /// samples' midpoints, `g_{k−1} − 2g_k + g_{k+1} = T² g″ + T⁴ g⁗/12 + …`. The integral's
    /// error is then `−17 T⁵ g⁗/5760`, fourth order like two-point Gauss–Legendre, for one
    /// trajectory evaluation per sample instead of four (each midpoint serves three
    /// samples). Elsewhere (the few samples near a breakpoint, and trajectories whose
    /// breakpoints are denser than the samples, e.g. a recorded motion) the four-point
    /// Gauss–Legendre of [`true_increments`] on each smooth piece.
    fn true_sample(&mut self, k: i64, tau0_s: f64, tau1_s: f64) -> (Body, Body) {
        let t_s = tau1_s - tau0_s;
        let (lo, hi) = (tau0_s - t_s, tau1_s + t_s);
        let smooth =
            lo >= 0.0 && hi <= self.traj.duration_s() && self.bp_cursor.none_within(&self.bps, lo, hi);
        if !smooth {
            return true_increments(self.traj, &self.bps, tau0_s, tau1_s);
        }
        let (prev, mid, next) = (self.midpoint(k - 1), self.midpoint(k), self.midpoint(k + 1));
        let average = |g: fn(&Midpoint) -> nalgebra::Vector3<f64>| {
            let second_difference = g(&prev) - 2.0 * g(&mid) + g(&next);
            t_s * (g(&mid) + second_difference / 24.0)
        };
        (Body(average(|m| m.omega_ib_b_rad_s)), Body(average(|m| m.f_ib_b_m_s2)))
    }

    /// Sample period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_ns as f64 * 1e-9
    }

    /// The next sample, or `None` past the trajectory's end.
    pub fn next_pair(&mut self) -> Option<ImuPair> {
        let truth = self.next_truth()?;
        let accel_bias_m_s2 = self.model.accel_bias_m_s2();
        let gyro_bias_rad_s = self.model.gyro_bias_rad_s();
        let measured = self.model.corrupt(&truth, &mut self.rng);
        Some(ImuPair { truth, measured, accel_bias_m_s2, gyro_bias_rad_s })
    }

    /// The next measured sample alone: the `measured` of [`ImuSimulator::next_pair`] (the
    /// same draws), for a record that keeps only what the IMU outputs, without building and
    /// copying the rest of the pair at every sample.
    pub fn next_measured(&mut self) -> Option<ImuSample> {
        let truth = self.next_truth()?;
        Some(self.model.corrupt(&truth, &mut self.rng))
    }

    /// The measured samples from the next one on whose interval ends at or before `end` (and
    /// within the trajectory): the `next_measured` samples a caller would take while their
    /// time is ≤ `end`, the same draws, made straight into their shared slice. Their count is
    /// known beforehand, so the slice is allocated once at its length and filled in place;
    /// collected into a vector first, the record (23 MB on the default route) was copied
    /// once more into the `Arc` every INS of a sweep shares.
    pub fn measured_until(&mut self, end: GpsTime) -> std::sync::Arc<[ImuSample]> {
        let n = self.count_until(end);
        // A `Range` mapped is a trusted-length iterator: the slice is filled without a copy.
        (0..n).map(|_| self.advance_measured()).collect()
    }

    /// How many samples from `next_k` on exist (interval end within the trajectory, the test
    /// of `next_truth`) and end at or before `end`. Both tests are monotonic in k: the count
    /// is found from a closed-form guess corrected by the tests themselves.
    fn count_until(&self, end: GpsTime) -> usize {
        let exists = |k: i64| {
            self.tau_s(k) <= self.traj.duration_s() + 1e-12
                && self.traj.start().nanos() + k * self.dt_ns <= end.nanos()
        };
        let from = self.next_k;
        let by_time = (end.nanos() - self.traj.start().nanos()).div_euclid(self.dt_ns);
        let by_span = ((self.traj.duration_s() + 1e-12) * 1e9 / self.dt_ns as f64).floor();
        // Clamped into [from − 1, i64 range]: a guess, corrected below.
        let mut last = by_time.min(by_span.min(i64::MAX as f64 / 2.0) as i64).max(from - 1);
        while last >= from && !exists(last) {
            last -= 1;
        }
        while exists(last + 1) {
            last += 1;
        }
        usize::try_from(last - from + 1).unwrap_or(0)
    }

    /// The measured sample `next_k` (its existence already checked by the caller).
    fn advance_measured(&mut self) -> ImuSample {
        let truth = self.advance_truth();
        self.model.corrupt(&truth, &mut self.rng)
    }

    /// The next true sample (the error model not advanced), or `None` past the end.
    fn next_truth(&mut self) -> Option<ImuSample> {
        if self.tau_s(self.next_k) > self.traj.duration_s() + 1e-12 {
            return None;
        }
        Some(self.advance_truth())
    }

    /// The true sample `next_k`, then the next.
    fn advance_truth(&mut self) -> ImuSample {
        let k = self.next_k;
        let dt_s = self.dt_s();
        let tau1 = self.tau_s(k);
        self.next_k += 1;
        let tau0 = self.tau_s(k - 1);
        let (dth, dv) = self.true_sample(k, tau0, tau1);
        let t = GpsTime::from_nanos(self.traj.start().nanos() + k * self.dt_ns);
        ImuSample { t, dt_s, delta_theta_b_rad: dth, delta_v_b_m_s: dv }
    }

    /// All samples whose interval ends in `(from, to]` (earlier samples are generated and
    /// discarded so the error processes stay on their stream).
    pub fn samples_until(&mut self, from: GpsTime, to: GpsTime) -> Vec<ImuPair> {
        let mut out = Vec::new();
        while let Some(p) = self.next_pair() {
            if p.truth.t > from {
                out.push(p);
            }
            if p.truth.t >= to {
                break;
            }
        }
        out
    }
}

impl<T: Trajectory + ?Sized, R: Rng> Iterator for ImuSimulator<'_, T, R> {
    type Item = ImuPair;
    fn next(&mut self) -> Option<ImuPair> {
        self.next_pair()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn van_loan_matches_closed_form_for_the_seed_model() {
        // A = diag(−μ, 0), Q = diag(Q_B, K²): Φ = diag(e^{−μT}, 1),
        // Q_d = diag(Q_B (1 − e^{−2μT}) / (2μ), K² T).
        let s = ImuSpec::adis16360().accel;
        let t = 0.005;
        let mu = 1.0 / s.bias_corr_time_s;
        let (phi, qd) = van_loan::<2, 4>(
            &Matrix2::new(-mu, 0.0, 0.0, 0.0),
            &Matrix2::new(s.q_b(), 0.0, 0.0, s.random_walk_k.powi(2)),
            t,
        );
        assert!((phi[(0, 0)] - (-mu * t).exp()).abs() < 1e-15);
        assert!((phi[(1, 1)] - 1.0).abs() < 1e-15 && phi[(0, 1)].abs() < 1e-15);
        let qb_d = s.q_b() * (1.0 - (-2.0 * mu * t).exp()) / (2.0 * mu);
        assert!((qd[(0, 0)] / qb_d - 1.0).abs() < 1e-10);
        assert!((qd[(1, 1)] / (s.random_walk_k.powi(2) * t) - 1.0).abs() < 1e-10);
        assert!(qd[(0, 1)].abs() < 1e-20);
    }

    #[test]
    fn van_loan_coupled_system_against_numerical_integral() {
        // Non-diagonal A (damped oscillator): Q_d vs trapezoidal ∫ e^{As} Q e^{Aᵀs} ds.
        let a = Matrix2::new(0.0, 1.0, -4.0, -0.3);
        let q = Matrix2::new(0.0, 0.0, 0.0, 2.0);
        let t = 0.7;
        let (phi, qd) = van_loan::<2, 4>(&a, &q, t);
        assert!((phi - (a * t).exp()).norm() < 1e-12);
        let n = 20_000;
        let mut acc = Matrix2::zeros();
        for i in 0..=n {
            let s = t * i as f64 / n as f64;
            let e = (a * s).exp();
            let w = if i == 0 || i == n { 0.5 } else { 1.0 };
            acc += w * e * q * e.transpose();
        }
        acc *= t / n as f64;
        assert!((acc - qd).norm() < 1e-8, "{acc} vs {qd}");
    }

    #[test]
    fn q_b_gives_the_bias_instability_floor() {
        // 0.4365² Q_B T_B = 2 ln2/π B² = (0.664 B)².
        let s = ImuSpec::adis16360().accel;
        let peak = 0.4365 * (s.q_b() * s.bias_corr_time_s).sqrt();
        assert!(
            (peak / s.bias_instability_b - (2.0 * std::f64::consts::LN_2 / std::f64::consts::PI).sqrt())
                .abs()
                < 1e-12
        );
        assert!((peak / s.bias_instability_b - 0.664).abs() < 5e-4);
    }

    #[test]
    fn error_free_model_is_transparent() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut m = ImuErrorModel::new(&ImuSpec::error_free(), 0.005, &mut rng).unwrap();
        let truth = ImuSample::from_rates(
            estimator::types::time::GpsTime::EPOCH,
            0.005,
            Body::new(0.1, -0.2, 0.3),
            Body::new(1.0, 2.0, -9.8),
        );
        let meas = m.corrupt(&truth, &mut rng);
        assert!((meas.delta_theta_b_rad.0 - truth.delta_theta_b_rad.0).norm() < 1e-18);
        assert!((meas.delta_v_b_m_s.0 - truth.delta_v_b_m_s.0).norm() < 1e-16);
    }

    #[test]
    fn turn_on_bias_and_scale_factor_statistics() {
        // Across many runs the drawn constants have the configured σ (tolerance: 5σ of the
        // sample standard deviation, σ/√(2n)).
        let spec =
            AxisErrorSpec { turn_on_bias_sigma: 0.02, scale_factor_sigma: 1e-3, ..AxisErrorSpec::ZERO };
        let n = 4000;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut sb, mut ss) = (0.0, 0.0);
        for _ in 0..n {
            let p = AxisErrorProcess::new(&spec, 0.005, "accel", &mut rng).unwrap();
            sb += p.bias().powi(2);
            ss += p.scale_factor().powi(2);
        }
        let tol = 5.0 / (2.0 * n as f64).sqrt();
        assert!(((sb / n as f64).sqrt() / 0.02 - 1.0).abs() < tol);
        assert!(((ss / n as f64).sqrt() / 1e-3 - 1.0).abs() < tol);
    }

    #[test]
    fn imu_config_from_toml() {
        let raw: ImuConfigRaw = toml::from_str("grade = \"navigation\"\nscale_factor_ppm = 300.0\n").unwrap();
        let cfg = ImuConfig::try_from(raw).unwrap();
        assert!((cfg.spec.gyro.scale_factor_sigma - 3e-4).abs() < 1e-15);
        assert_eq!(cfg.spec.accel.white_n, ImuSpec::navigation_grade().accel.white_n);
        assert!(toml::from_str::<ImuConfigRaw>("grade = \"adis16360\"\nnoise = 1\n").is_err());
        let bad = ImuConfigRaw { grade: "mems".into(), ..ImuConfigRaw::default() };
        assert!(matches!(ImuConfig::try_from(bad), Err(ImuError::UnknownGrade(_))));
        let bad = ImuConfigRaw { scale_factor_ppm: -1.0, ..ImuConfigRaw::default() };
        assert!(matches!(
            ImuConfig::try_from(bad),
            Err(ImuError::BadParameter { field: "scale_factor_ppm", .. })
        ));
        assert_eq!(ImuConfig::try_from(ImuConfigRaw::default()).unwrap(), ImuConfig::default());
    }

    #[test]
    fn simulator_samples_are_aligned_and_consistent_with_truth() {
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let start = GpsTime::from_week_tow(2000, 100.0);
        let route =
            StreetTrajectory::new(start, &RouteConfig::default(), &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let mut sim =
            ImuSimulator::new(&route, &ImuSpec::adis16360(), 200.0, ChaCha8Rng::seed_from_u64(4)).unwrap();
        let span = sim.samples_until(start.add_seconds(300.0), start.add_seconds(301.0));
        assert_eq!(span.len(), 200);
        assert_eq!(span.last().unwrap().truth.t, start.add_seconds(301.0));
        assert_eq!(span[0].truth.t, start.add_seconds(300.005));
        // The interval-average truth equals the midpoint rate to O(T²).
        for p in &span {
            let mid = route.state_at_offset(p.truth.t.seconds_since(start) - 0.0025);
            let w = p.truth.omega_ib_b_rad_s().0 - mid.omega_ib_b_rad_s().0;
            let f = p.truth.f_ib_b_m_s2().0 - mid.f_ib_b_m_s2().0;
            assert!(w.norm() < 1e-4 && f.norm() < 1e-3, "{w} {f}");
        }
        let row = imu_csv_row(&span[0].measured, start);
        assert_eq!(row.split(',').count(), IMU_CSV_HEADER.split(',').count());
        assert!(row.starts_with("300.005,"));
    }

    /// `true_increments` as it was before it walked the edges in place (verbatim).
    fn reference_true_increments<T: Trajectory + ?Sized>(
        traj: &T,
        bps: &[f64],
        tau0_s: f64,
        tau1_s: f64,
    ) -> (Body, Body) {
        let first = bps.partition_point(|&b| b <= tau0_s);
        let mut edges = vec![tau0_s];
        edges.extend(bps[first..].iter().copied().take_while(|&b| b < tau1_s));
        edges.push(tau1_s);
        let mut dth = nalgebra::Vector3::zeros();
        let mut dv = nalgebra::Vector3::zeros();
        for w in edges.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b <= a {
                continue;
            }
            let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
            for i in 0..4 {
                let st = traj.state_at_offset_s(m + h * GL4_X[i]);
                dth += GL4_W[i] * h * st.omega_ib_b_rad_s().0;
                dv += GL4_W[i] * h * st.f_ib_b_m_s2().0;
            }
        }
        (Body(dth), Body(dv))
    }

    /// The carried cursor answers as the two binary searches it replaced, on the default
    /// route's breakpoints with the simulator's own windows (every sample, then every 97th
    /// from the start again: the window jumps back), on windows that step across every
    /// breakpoint, its neighbouring doubles and beyond both ends, and with no breakpoints.
    /// The measured samples alone are the pairs' measured samples, bit for bit, over a
    /// whole default route.
    #[test]
    fn measured_samples_alone_equal_the_pairs_bit_for_bit() {
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let route = StreetTrajectory::new(
            GpsTime::from_week_tow(2000, 0.0),
            &RouteConfig::default(),
            &mut crate::rng::stream(2, "route/traffic"),
        )
        .unwrap();
        let spec = ImuSpec::adis16360();
        let mut pairs = ImuSimulator::new(&route, &spec, 200.0, crate::rng::stream(2, "imu/rover")).unwrap();
        let mut alone = ImuSimulator::new(&route, &spec, 200.0, crate::rng::stream(2, "imu/rover")).unwrap();
        let mut n = 0;
        while let Some(p) = pairs.next_pair() {
            assert_eq!(
                format!("{:?}", alone.next_measured()),
                format!("{:?}", Some(p.measured)),
                "sample {n}"
            );
            n += 1;
        }
        assert_eq!(alone.next_measured(), None);
        assert!(n > 100_000, "{n} samples");
    }

    /// The record made in place is the samples `next_measured` hands out while their time is
    /// ≤ the end, bit for bit and as many: for ends before the first sample, on a sample, between
    /// two, at the route's end and past it, from a fresh simulator and from one already
    /// advanced (the error processes continue on their stream).
    #[test]
    fn record_made_in_place_equals_the_samples_taken_one_by_one() {
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let start = GpsTime::from_week_tow(2000, 0.0);
        let route = StreetTrajectory::new(
            start,
            &RouteConfig::default(),
            &mut crate::rng::stream(3, "route/traffic"),
        )
        .unwrap();
        let spec = ImuSpec::adis16360();
        let span_s = route.duration_s();
        for (skip, end_s) in [
            (0, -1.0),
            (0, 0.004),
            (0, 0.005),
            (0, 37.0025),
            (0, 600.0),
            (500, 600.005),
            (0, span_s),
            (0, span_s + 0.005),
            (0, span_s + 100.0),
        ] {
            let end = start.add_seconds(end_s);
            let mut one =
                ImuSimulator::new(&route, &spec, 200.0, crate::rng::stream(3, "imu/rover")).unwrap();
            let mut all =
                ImuSimulator::new(&route, &spec, 200.0, crate::rng::stream(3, "imu/rover")).unwrap();
            for _ in 0..skip {
                one.next_measured();
                all.next_measured();
            }
            let expected: Vec<ImuSample> =
                std::iter::from_fn(|| one.next_measured()).take_while(|s| s.t <= end).collect();
            let record = all.measured_until(end);
            assert_eq!(record.len(), expected.len(), "end {end_s} s after {skip}");
            assert_eq!(format!("{:?}", &record[..]), format!("{expected:?}"), "end {end_s} s after {skip}");
            if end_s >= 0.005 && end_s < span_s {
                assert!(!expected.is_empty());
            }
        }
    }

    #[test]
    fn breakpoint_cursor_answers_as_the_binary_searches() {
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let reference = |bps: &[f64], lo: f64, hi: f64| {
            bps.partition_point(|&b| b < lo) == bps.partition_point(|&b| b <= hi)
        };
        let route = StreetTrajectory::new(
            GpsTime::from_week_tow(2000, 0.0),
            &RouteConfig::default(),
            &mut crate::rng::stream(5, "route/traffic"),
        )
        .unwrap();
        let bps = route.breakpoints_s();
        assert!(bps.len() > 20, "{} breakpoints", bps.len());
        let t = 0.005;
        let n = (route.duration_s() / t) as i64;
        let mut windows: Vec<(f64, f64)> = (1..n).map(|k| ((k - 2) as f64 * t, (k + 1) as f64 * t)).collect();
        windows.extend((1..n).step_by(97).map(|k| ((k - 2) as f64 * t, (k + 1) as f64 * t)));
        for &b in &bps {
            for x in [b.next_down(), b, b.next_up()] {
                windows.extend([(x, x), (x, x + t), (x - t, x), (x - 2.0 * t, x - t), (x + t, x + 2.0 * t)]);
            }
        }
        windows.extend([(-1.0, -0.5), (-0.01, 0.0), (1e9, 1e9 + 1.0), (0.0, 1e9)]);
        let (mut cursor, mut inside) = (BreakpointCursor::default(), 0);
        for &(lo, hi) in &windows {
            let expected = reference(&bps, lo, hi);
            assert_eq!(cursor.none_within(&bps, lo, hi), expected, "[{lo}, {hi}]");
            inside += usize::from(!expected);
        }
        assert!(inside > 100, "only {inside} windows hold a breakpoint");
        let mut empty = BreakpointCursor::default();
        assert!(windows.iter().all(|&(lo, hi)| empty.none_within(&[], lo, hi)));
    }

    #[test]
    fn increments_walked_in_place_equal_the_edge_vector_bit_for_bit() {
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let start = GpsTime::from_week_tow(2000, 0.0);
        let route =
            StreetTrajectory::new(start, &RouteConfig::default(), &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let bps = route.breakpoints_s();
        let bits =
            |(a, b): (Body, Body)| a.0.iter().chain(b.0.iter()).map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut intervals =
            vec![(0.0, 0.005), (-1.0, 0.0), (10.0, 10.0), (12.0, 11.0), (0.0, route.duration_s())];
        for w in bps.windows(3) {
            // Ending on, starting on, straddling one and spanning two breakpoints.
            intervals.extend([(w[1] - 0.005, w[1]), (w[1], w[1] + 0.005), (w[1] - 0.003, w[1] + 0.002)]);
            intervals.push((w[0] - 0.001, w[2] + 0.001));
        }
        let mut split = 0;
        for &(a, b) in &intervals {
            let new = true_increments(&route, &bps, a, b);
            assert_eq!(bits(new), bits(reference_true_increments(&route, &bps, a, b)), "[{a}, {b}]");
            split += usize::from(bps.iter().any(|&t| a < t && t < b));
        }
        assert!(split > bps.len(), "{split} intervals contain a breakpoint");
    }

    #[test]
    fn midpoint_truth_matches_gauss_legendre_far_below_the_sensor_noise() {
        // Every sample of two default routes: the simulator's true increments against the
        // four-point Gauss-Legendre of `true_increments` on each smooth piece (the method
        // the midpoint rule replaced; its own error is ~T^9 g^(8), nothing at this scale).
        // Scale of what matters: the ADIS16360's white noise over one 5 ms sample is
        // N sqrt(T) = 2.6e-4 m/s (velocity random walk) and 4.1e-5 rad (angle random walk).
        use crate::trajectory::street::{RouteConfig, StreetTrajectory};
        let spec = ImuSpec::adis16360();
        let (vrw_m_s, arw_rad) = (spec.accel.white_n * 0.005f64.sqrt(), spec.gyro.white_n * 0.005f64.sqrt());
        for seed in [3, 5] {
            let start = GpsTime::from_week_tow(2000, 0.0);
            let route =
                StreetTrajectory::new(start, &RouteConfig::default(), &mut ChaCha8Rng::seed_from_u64(seed))
                    .unwrap();
            let bps = route.breakpoints_s();
            let sim = ImuSimulator::new(&route, &ImuSpec::error_free(), 200.0, ChaCha8Rng::seed_from_u64(1))
                .unwrap();
            let (mut max_dv, mut max_dth, mut max_plain_dv) = (0.0f64, 0.0f64, 0.0f64);
            let (mut sum_dv, mut sum_dth) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros());
            let (mut n, mut changed) = (0i64, 0usize);
            for p in sim {
                n += 1;
                let (tau0, tau1) = (((n - 1) * 5_000_000) as f64 * 1e-9, (n * 5_000_000) as f64 * 1e-9);
                let (dth, dv) = true_increments(&route, &bps, tau0, tau1);
                let (e_th, e_v) = (p.truth.delta_theta_b_rad.0 - dth.0, p.truth.delta_v_b_m_s.0 - dv.0);
                max_dv = max_dv.max(e_v.amax());
                max_dth = max_dth.max(e_th.amax());
                sum_dv += e_v;
                sum_dth += e_th;
                changed += usize::from(e_v != nalgebra::Vector3::zeros());
                let plain = route.state_at_offset(0.5 * (tau0 + tau1)).f_ib_b_m_s2().0 * (tau1 - tau0);
                max_plain_dv = max_plain_dv.max((plain - dv.0).amax());
            }
            println!(
                "seed {seed}: {n} samples, {changed} by the midpoint rule; max |error| per sample \
                 dv {max_dv:.2e} m/s, dtheta {max_dth:.2e} rad; summed over the route dv {:.2e} m/s, \
                 dtheta {:.2e} rad; the plain midpoint rule's dv {max_plain_dv:.2e} m/s",
                sum_dv.amax(),
                sum_dth.amax()
            );
            assert!(n as f64 >= 1800.0 * 200.0);
            assert!(
                changed as f64 > 0.99 * n as f64,
                "the midpoint rule serves most samples: {changed} of {n}"
            );
            // Per sample 1e-7 of one sample's noise (measured: 3e-8 and 5e-9 of it); summed
            // over the route, i.e. the velocity and attitude drift it causes, 1e-5 of one
            // sample's noise (measured: 7e-7 and 6e-7, mostly rounding). The plain midpoint
            // rule (T^3 g''/24 per sample) fails the first bound.
            assert!(max_dv < 1e-7 * vrw_m_s && max_dth < 1e-7 * arw_rad, "{max_dv:e} m/s, {max_dth:e} rad");
            assert!(sum_dv.amax() < 1e-5 * vrw_m_s && sum_dth.amax() < 1e-5 * arw_rad);
            assert!(max_plain_dv > 1e-7 * vrw_m_s, "{max_plain_dv:e} m/s");
        }
    }

    #[test]
    fn fixed_point_text_equals_format_for_every_kind_of_value() {
        let check = |x: f64, prec: usize| {
            let mut mine = String::new();
            push_fixed(&mut mine, x, prec);
            assert_eq!(mine, format!("{x:.prec$}"), "{x:e} ({:#018x}) at .{prec}", x.to_bits());
        };
        let special = [
            0.0,
            -0.0,
            0.5,
            1.5,
            2.5,
            -2.5,
            0.125,
            0.375,
            -0.000_4,
            0.000_5,
            0.000_500_000_000_1,
            1e-13,
            -4e-13,
            5e-13,
            9.999_999_999_999_5,
            f64::MIN_POSITIVE,
            -5e-324,
            f64::EPSILON,
            9_007_199_254_740_993.0,
            1.7e10,
            -3.4e20,
            1e300,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &x in &special {
            for prec in 0..=12 {
                check(x, prec);
            }
        }
        // Exact ties at the last digit: k/2^j with j ≤ prec + 1 digits of 5.
        for k in 0..4000 {
            for j in 1..12 {
                let x = f64::from(k) / f64::from(1u32 << j);
                for prec in [0, 1, 2, 3, 9, 12] {
                    check(x, prec);
                    check(-x, prec);
                }
            }
        }
        // Random bit patterns over the magnitudes the IMU record and the tests meet.
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        for _ in 0..300_000 {
            let x = rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-16..12));
            for prec in [3, 9, 12] {
                check(x, prec);
            }
        }
        for _ in 0..100_000 {
            check(f64::from_bits(rng.random()), rng.random_range(0..=12));
        }
    }

    #[test]
    fn rejects_invalid_parameters() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let bad = AxisErrorSpec { bias_corr_time_s: 0.0, ..AxisErrorSpec::ZERO };
        assert!(matches!(
            AxisErrorProcess::new(&bad, 0.005, "gyro", &mut rng),
            Err(ImuError::BadParameter { field: "bias_corr_time_s", .. })
        ));
        let bad = AxisErrorSpec { white_n: -1.0, ..AxisErrorSpec::ZERO };
        assert!(AxisErrorProcess::new(&bad, 0.005, "gyro", &mut rng).is_err());
    }
}
