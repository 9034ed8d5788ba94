//! Continuous-time ECEF INS error model and its discretization (seed eq. 29–31, 37).
//!
//! **Error state** δx = [δp, δv, ε, δb_a, δb_g, δM] ∈ ℝ^{15+m} (eq. 37), with offsets
//! [`POS`], [`VEL`], [`ATT`], [`BA`], [`BG`], [`MP`]. Errors are *true minus estimate*
//! (eq. 29: δx = x − x̂): δp = p − p̂ (ECEF, m), δv = v − v̂ (ECEF, m/s), δb = b − b̂ (body
//! axes). The attitude error ε (rad, ECEF axes) is the small rotation that takes the
//! estimated body→ECEF rotation to the true one, C_eb = (I + [ε×]) Ĉ_eb (Groves §14.2.1
//! uses the opposite sign convention δψ for Ĉ = (I + [δψ×]) C; Farrell §11.4 uses ρ with
//! C = (I − [ρ×]) Ĉ, so ε = −ρ).
//!
//! **IMU model** (seed eq. 26): f̃ = f + b_a + w_a, ω̃ = ω + b_g + w_g; the mechanization
//! uses f̂ = f̃ − b̂_a, ω̂ = ω̃ − b̂_g. Linearizing the ECEF mechanization equations
//! (Groves eq. 5.35–5.37; Farrell §11.2) about the estimate gives
//!
//! ```text
//! δṗ   = δv
//! δv̇   = Γ(p̂) δp − 2[ω_ie×] δv − [(Ĉ f̂)×] ε − Ĉ δb_a − Ĉ w_a
//! ε̇    = −[ω_ie×] ε − Ĉ δb_g − Ĉ w_g
//! δḃ_a = −δb_a/τ_a + w_ba,   δḃ_g = −δb_g/τ_g + w_bg
//! δṀ^s = −δM^s/τ_M + w_M     (one undifferenced multipath state per satellite)
//! ```
//!
//! with Γ = ∂g/∂p the gravity gradient (point-mass term −μ/r³ (I − 3 r̂r̂ᵀ) plus the
//! centrifugal term −[ω_ie×]², [`gravity_gradient`]; J2 changes it by ~0.1 %, negligible).
//! (Groves eq. 14.48 keeps only the radial part of Γ; Farrell §11.4.2 the full point-mass
//! form.)
//!
//! **Noise.** Q_c = diag(N_a² I, N_g² I, q_ba I, q_bg I) for w = [w_a, w_g, w_ba, w_bg];
//! because every sensor's noise is isotropic, G Q_c Gᵀ does not depend on Ĉ
//! (Ĉ N² I Ĉᵀ = N² I, [`gqgt`]). The biases are first-order Markov processes matched to the
//! IMU grade ([`SensorErrorModel`]): correlation time τ and driving PSD
//! q_b = 2σ_BI²/T_B + K², the sum of the bias-instability Gauss–Markov PSD (stationary
//! σ_BI) and the rate/acceleration random-walk PSD K² of seed Appendix B, so the model's
//! bias *increments* over the filter's memory (seconds to minutes) have the right variance.
//!
//! **Discretization** (eq. 29, 31). The error dynamics are linearized at the mean Ĉ, Ĉf̂, p̂
//! of a block of IMU samples (0.1 s sub-blocks, [`COVARIANCE_BLOCK_SAMPLES`], merged up to
//! the GNSS interval while F stays nearly constant, [`TransitionAccumulator`]) and discretized
//! over the block by the Taylor series of Van Loan's expression (Van Loan 1978; Farrell §4.7.2),
//! Φ_b = Σ (FΔt)^k/k!, Q_b = WΔt + (FW + WFᵀ)Δt²/2 + (F²W + 2FWFᵀ + WF²ᵀ)Δt³/6 + …
//! (W = G Q_c Gᵀ) to fifth order, seventh beyond 0.2 s ([`discretization::taylor`],
//! [`series_order`]). The longest coupling chain of F is bias → attitude → velocity → position (three
//! steps), so Φ's cubic terms are the last that carry anything beyond Earth rate, the gravity
//! gradient (|Γ|Δt² ~ 1e-8) and bias decay; Q's fifth-order term is the last that carries the
//! white sensor noise, and the gyro-bias driving noise reaches the position block one chain
//! step later, at seventh order (negligible over 0.1 s, not over 1 s: [`series_order`]).
//! [`discretization::van_loan`] is the exact reference the tests compare. [`TransitionAccumulator`] chains the block factors over a
//! GNSS interval: Φ_k = Φ_B ⋯ Φ_1 and Q_k by Q ← Φ_b Q Φ_bᵀ + Q_b, which is what propagating
//! the 15×15 INS covariance at every block would give. The full (15+m)² covariance is then
//! propagated once per GNSS epoch, P⁻ = Φ_k P⁺ Φ_kᵀ + Q_k (eq. 31), the per-satellite block
//! with its scalar exact Gauss–Markov factors. Why blocks and not one F per GNSS interval:
//! F changes within a second — during a U-turn Ĉ turns by ~30° per second and f̂ carries
//! ~0.5 g lateral acceleration, and F_vε = −[(Ĉf̂)×] is exactly the coupling that makes
//! heading observable; freezing F over the GNSS interval would misstate that coupling, while
//! a 0.1 s block sees ~3° of it (the accumulator's docs give the error term).
//!
//! Limitations: no scale-factor or misalignment states (the simulator's optional
//! scale-factor error is not estimated); the Ĉᵀω_ie part of ω_eb in the lever-arm velocity
//! is treated as error-free.

use crate::navigation::filter::discretization;
use crate::types::frames::{earth_rate_ecef_rad_s, skew, wgs84};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Offset of δp.
pub const POS: usize = 0;
/// Offset of δv.
pub const VEL: usize = 3;
/// Offset of the attitude error ε.
pub const ATT: usize = 6;
/// Offset of the accelerometer bias error δb_a.
pub const BA: usize = 9;
/// Offset of the gyro bias error δb_g.
pub const BG: usize = 12;
/// Offset of the first multipath state.
pub const MP: usize = 15;
/// Size of the inertial part of the error state.
pub const N_INS: usize = 15;

/// 15×15 matrix of the inertial error-state block.
pub type Mat15 = SMatrix<f64, 15, 15>;

/// Errors of the error-model configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A parameter is out of range.
    #[error("IMU error model `{sensor}.{field}` = {value}: {why}")]
    BadParameter {
        /// "accel" or "gyro".
        sensor: &'static str,
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// The rule.
        why: &'static str,
    },
}

/// The filter's stochastic model of one sensor type (all three axes alike), SI units of
/// the sensed quantity (m/s² for accelerometers, rad/s for gyros).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorErrorModel {
    /// White-noise coefficient N (velocity random walk m/s/√s, angle random walk rad/√s):
    /// PSD N².
    pub white_n: f64,
    /// Stationary σ of the bias-instability process, i.e. the bias at switch-on (m/s², rad/s).
    pub bias_sigma: f64,
    /// Correlation time of the bias-instability process T_B, s.
    pub bias_instability_tau_s: f64,
    /// Rate/acceleration random-walk coefficient K (PSD K²).
    pub bias_random_walk_k: f64,
    /// Correlation time the *filter* gives the bias state, s (≥ T_B: with a random-walk
    /// component the bias does not return to zero within T_B).
    pub filter_bias_tau_s: f64,
}

impl SensorErrorModel {
    /// Driving PSD of the filter's first-order Markov bias, q_b = 2σ²/T_B + K².
    pub fn bias_psd(&self) -> f64 {
        2.0 * self.bias_sigma * self.bias_sigma / self.bias_instability_tau_s
            + self.bias_random_walk_k * self.bias_random_walk_k
    }

    /// Discrete factor e^{−Δt/τ} of the filter's bias state over `dt_s`.
    pub fn bias_phi(&self, dt_s: f64) -> f64 {
        (-dt_s / self.filter_bias_tau_s).exp()
    }

    fn validate(&self, sensor: &'static str) -> Result<(), ModelError> {
        let checks = [
            ("white_n", self.white_n, self.white_n >= 0.0),
            ("bias_sigma", self.bias_sigma, self.bias_sigma >= 0.0),
            ("bias_instability_tau_s", self.bias_instability_tau_s, self.bias_instability_tau_s > 0.0),
            ("bias_random_walk_k", self.bias_random_walk_k, self.bias_random_walk_k >= 0.0),
            ("filter_bias_tau_s", self.filter_bias_tau_s, self.filter_bias_tau_s > 0.0),
        ];
        for (field, value, ok) in checks {
            if !ok || !value.is_finite() {
                return Err(ModelError::BadParameter {
                    sensor,
                    field,
                    value,
                    why: "must be finite, ≥ 0 (τ > 0)",
                });
            }
        }
        Ok(())
    }
}

/// The discrete decay factors e^{−T/τ} of the nominal accelerometer and gyro bias estimates
/// over one IMU interval T, remembered for the last (T, τ_a, τ_g): at a fixed IMU rate T
/// repeats at every sample, so the two exponentials are evaluated once instead of 400 times
/// per second (the same values, bit for bit).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BiasDecay {
    /// (T, τ_a, τ_g) as bits, and the factors for them.
    last: Option<([u64; 3], f64, f64)>,
}

impl BiasDecay {
    /// (e^{−T/τ_a}, e^{−T/τ_g}) of `imu` over `dt_s` ([`SensorErrorModel::bias_phi`]).
    pub fn factors(&mut self, imu: &ImuErrorModel, dt_s: f64) -> (f64, f64) {
        let key =
            [dt_s.to_bits(), imu.accel.filter_bias_tau_s.to_bits(), imu.gyro.filter_bias_tau_s.to_bits()];
        // Word by word: the array's `==` loaded the key, just stored as three words, as one
        // 16-byte vector, a store-forwarding stall at every IMU sample (perf annotate).
        match self.last {
            Some((k, a, g)) if k[0] == key[0] && k[1] == key[1] && k[2] == key[2] => (a, g),
            _ => {
                let (a, g) = (imu.accel.bias_phi(dt_s), imu.gyro.bias_phi(dt_s));
                self.last = Some((key, a, g));
                (a, g)
            }
        }
    }
}

/// Ratio of the stationary σ of the seed's bias-instability Gauss–Markov process to B:
/// σ² = Q_B T_B / 2 with Q_B = 2B² ln2 / (π · 0.4365² · T_B) (seed eq. 46) gives
/// σ = B √(ln 2 / π) / 0.4365 ≈ 1.076 B.
pub fn gauss_markov_sigma_per_b() -> f64 {
    (std::f64::consts::LN_2 / std::f64::consts::PI).sqrt() / 0.4365
}

/// The filter's IMU error model (accelerometer and gyro).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuErrorModel {
    /// Accelerometers.
    pub accel: SensorErrorModel,
    /// Gyros.
    pub gyro: SensorErrorModel,
}

const DEG: f64 = std::f64::consts::PI / 180.0;

impl ImuErrorModel {
    /// Consumer grade, ADIS16360 class, from the same sources as the simulator's
    /// (`sim::imu::ImuSpec::adis16360`; the estimator does not depend on the simulator), read
    /// where the two differ as a receiver reads the data sheet (B from the Allan floor; no
    /// gyro K): accelerometer from seed Appendix B — N = 0.0037 m/s/√s,
    /// B = 0.00301 m/s², K = 0.00078 m/s/s^{3/2}, T_B = 25 s; gyro from the ADIS16360 data
    /// sheet (Analog Devices, Rev. B, Table 1): angular random walk 2.0 °/√h →
    /// N = 5.818e-4 rad/√s, in-run bias stability 0.007 °/s (Allan minimum 0.664 B) →
    /// B = 1.840e-4 rad/s, T_B = 25 s; the data sheet tabulates no rate random walk, so the
    /// gyro has K = 0 (until session 16 it was the accelerometer's K/B shape, an assumption
    /// the data sheet does not make: the gyro-bias driving PSD 2σ²/T_B + K² was 5.4e-9, now
    /// 3.1e-9 rad²/s³; `docs/findings.md`, "Seed 9012's INS tail, session 16"). Stationary
    /// bias σ = 1.076 B ([`gauss_markov_sigma_per_b`]); the filter's bias correlation time is
    /// 1000 s: a bias-instability (flicker) floor is not a 25-s Markov process, and the
    /// filter's bias must be free to wander over minutes (with the gyro's τ at T_B = 25 s the
    /// 16 claims seeds' worst INS H max is 4.3 m instead of 1.1 m, the same finding).
    pub fn adis16360() -> Self {
        let s = gauss_markov_sigma_per_b();
        let b_a = 0.00301;
        let b_g = 0.007 * DEG / 0.664;
        Self {
            accel: SensorErrorModel {
                white_n: 0.0037,
                bias_sigma: s * b_a,
                bias_instability_tau_s: 25.0,
                bias_random_walk_k: 0.00078,
                filter_bias_tau_s: 1000.0,
            },
            gyro: SensorErrorModel {
                white_n: 2.0 / 60.0 * DEG,
                bias_sigma: s * b_g,
                bias_instability_tau_s: 25.0,
                bias_random_walk_k: 0.0,
                filter_bias_tau_s: 1000.0,
            },
        }
    }

    /// Navigation grade (Groves §4.4.6 class figures, as the simulator's navigation-grade
    /// model): accelerometer bias 30 µg, noise 20 µg/√Hz; gyro bias 0.01 °/h, ARW
    /// 0.002 °/√h; T_B = 300 s; random walks 1e-3 of the bias per √s.
    pub fn navigation_grade() -> Self {
        let g0 = 9.806_65;
        let s = gauss_markov_sigma_per_b();
        let b_a = 30e-6 * g0;
        let b_g = 0.01 * DEG / 3600.0;
        Self {
            accel: SensorErrorModel {
                white_n: 20e-6 * g0,
                bias_sigma: s * b_a,
                bias_instability_tau_s: 300.0,
                bias_random_walk_k: b_a * 1e-3,
                filter_bias_tau_s: 3000.0,
            },
            gyro: SensorErrorModel {
                white_n: 0.002 * DEG / 60.0,
                bias_sigma: s * b_g,
                bias_instability_tau_s: 300.0,
                bias_random_walk_k: b_g * 1e-3,
                filter_bias_tau_s: 3000.0,
            },
        }
    }

    /// Validate both sensors.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.accel.validate("accel")?;
        self.gyro.validate("gyro")
    }
}

/// Gravity gradient Γ = ∂g/∂p in ECEF, s⁻²: point-mass gravitation −μ/r³ (I − 3 r̂ r̂ᵀ)
/// plus the centrifugal term −[ω_ie×]² (Farrell §11.4.2; the J2 part is ~0.1 % of it).
pub fn gravity_gradient(pos_m: &Vector3<f64>) -> Matrix3<f64> {
    let r = pos_m.norm();
    let u = pos_m / r;
    let w = skew(&earth_rate_ecef_rad_s().0);
    -(wgs84::GM_M3_S2 / (r * r * r)) * (Matrix3::identity() - 3.0 * u * u.transpose()) - w * w
}

/// The linearization point of the error dynamics at one IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization {
    /// Estimated rotation body → ECEF, Ĉ_eb.
    pub c_eb: Matrix3<f64>,
    /// Bias-compensated specific force f̂, body axes, m/s².
    pub f_ib_b_m_s2: Vector3<f64>,
    /// Estimated position, ECEF, m.
    pub pos_m: Vector3<f64>,
}

/// Continuous-time system matrix F of the 15-state inertial error model (module docs).
pub fn system_matrix(lin: &Linearization, imu: &ImuErrorModel) -> Mat15 {
    system_matrix_ecef(&lin.c_eb, &(lin.c_eb * lin.f_ib_b_m_s2), &lin.pos_m, imu)
}

/// F from its attitude-dependent blocks directly: Ĉ_eb (in F_vb and F_εb) and the ECEF
/// specific force Ĉ f̂ (in F_vε). F is linear in both, so passing their time averages over an
/// interval gives the interval's mean F ([`TransitionAccumulator`]).
pub fn system_matrix_ecef(
    c_eb: &Matrix3<f64>,
    f_ib_e_m_s2: &Vector3<f64>,
    pos_m: &Vector3<f64>,
    imu: &ImuErrorModel,
) -> Mat15 {
    let mut f = Mat15::zeros();
    let w = skew(&earth_rate_ecef_rad_s().0);
    f.fixed_view_mut::<3, 3>(POS, VEL).copy_from(&Matrix3::identity());
    f.fixed_view_mut::<3, 3>(VEL, POS).copy_from(&gravity_gradient(pos_m));
    f.fixed_view_mut::<3, 3>(VEL, VEL).copy_from(&(-2.0 * w));
    f.fixed_view_mut::<3, 3>(VEL, ATT).copy_from(&(-skew(f_ib_e_m_s2)));
    f.fixed_view_mut::<3, 3>(VEL, BA).copy_from(&(-c_eb));
    f.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&(-w));
    f.fixed_view_mut::<3, 3>(ATT, BG).copy_from(&(-c_eb));
    for k in 0..3 {
        f[(BA + k, BA + k)] = -1.0 / imu.accel.filter_bias_tau_s;
        f[(BG + k, BG + k)] = -1.0 / imu.gyro.filter_bias_tau_s;
    }
    f
}

/// W = G Q_c Gᵀ. Isotropic sensor noise makes it independent of the attitude.
pub fn gqgt(imu: &ImuErrorModel) -> Mat15 {
    let mut w = Mat15::zeros();
    for k in 0..3 {
        w[(VEL + k, VEL + k)] = imu.accel.white_n.powi(2);
        w[(ATT + k, ATT + k)] = imu.gyro.white_n.powi(2);
        w[(BA + k, BA + k)] = imu.accel.bias_psd();
        w[(BG + k, BG + k)] = imu.gyro.bias_psd();
    }
    w
}

/// IMU samples per covariance block of [`TransitionAccumulator`]: 20 × 5 ms = 0.1 s at the
/// default 200 Hz. The error dynamics change on the scale of a car's manoeuvres (a U-turn
/// turns Ĉ by ~30° per second), so a 0.1 s block sees at most ~3° of rotation; the
/// mechanization itself still runs at every sample.
pub const COVARIANCE_BLOCK_SAMPLES: usize = 20;

/// Taylor order of the per-block discretization ([`discretization::taylor`]). The coupling chains
/// of F are at most three long (b_g → ε → v → p), so Q's position block receives the gyro
/// noise only through the fifth-order term A_5 ∝ |f|² N_g² Δt⁵; order 5 keeps every block
/// of Q_d within 1e-6 of Van Loan's exact value over 0.1 s (module tests), the omitted
/// higher terms being closed only by Earth rate, gravity gradient and bias decay.
pub const COVARIANCE_SERIES_ORDER: usize = 5;

/// Bound on a merged block of [`TransitionAccumulator`], m/s: the block's duration times the
/// largest deviation of one of its 0.1 s sub-blocks' mean linearization from the block's mean
/// (m/s², [`sub_block_deviation`]).
///
/// Why this value: the error of holding F at its block mean is the second Magnus term,
/// ½∬[F(s₁), F(s₂)] (the accumulator's docs), of order Δt²·ΔF for a block of duration Δt
/// over which F changes by ΔF. The case the fixed 0.1 s blocks were shown to handle is a
/// U-turn (30 °/s, 0.5 g lateral: ΔF ≈ 0.8 m/s² per 0.1 s block, the module tests: Φ within
/// 1.8e-3 and Q within 2.4e-4 of the per-sample chaining over 1 s). With this bound, in
/// one-second turns of 0.5–30 °/s (0.5–5 m/s² lateral) the merged blocks stay within that
/// same error (largest: Φ 1.7e-3 at 5 °/s), while the fixed blocks at those rates are up to 30×
/// better than it: merging spends the margin the slow turns had, never more. Twice this value
/// (0.04) gives one block through a 0.5 °/s turn and 4.2e-3 (test
/// `merged_blocks_keep_the_u_turn_bound_and_cost_one_block_when_f_is_constant`). In the
/// reference U-turn no two sub-blocks merge (the fixed blocks, bit for bit); on a straight
/// road or at rest, where the sub-block means differ only by the sensors' noise (≈ 0.02 m/s² for
/// the ADIS16360's 0.05 m/s² per 5 ms sample), which [`COVARIANCE_BLOCK_NOISE_SIGMAS`] allows
/// for, one block spans the GNSS interval.
pub const COVARIANCE_BLOCK_CHANGE_LIMIT_M_S: f64 = 0.02;

/// Longest merged block, s: the GNSS interval (1 s) ends a block anyway; through a GNSS
/// outage blocks stop here, so the Taylor series never runs over more than 1 s (where it was
/// checked against Van Loan, module tests).
pub const COVARIANCE_BLOCK_MAX_S: f64 = 1.0;

/// Width of the noise allowance of [`sub_block_deviation`], in standard deviations of one
/// axis of the difference of two means of the specific force: the norm of a 3-D Gaussian
/// vector exceeds 4.03 σ with probability 1e-3 (χ² with 3 degrees of freedom: 16.27 at
/// 0.999), so the accelerometers' white noise alone ends a block at about one comparison in
/// a thousand.
pub const COVARIANCE_BLOCK_NOISE_SIGMAS: f64 = 4.03;

/// Deviation of a sub-block's mean linearization from a block's, m/s²: |Δ(Ĉf̂)| less the
/// accelerometer noise's allowance `fe_noise_m_s2` (at least 0), plus
/// |Ĉf̂|·‖ΔĈ‖_F/√2 (for a small rotation θ, ‖R − I‖_F = √2·θ, and F_vε = −[(Ĉf̂)×] moves by
/// |f|·θ when the body turns by θ under a fixed body-frame force). The two blocks of F that Ĉ
/// enters alone (F_vb_a = F_εb_g = −Ĉ) change by ‖ΔĈ‖, which this bounds with the weight
/// |f| ≈ g: the coupling that makes heading observable, F_vε, is the one weighted at its size.
///
/// Why the allowance: F is linearized at the *measured* f̂, whose white noise (PSD N_a²) makes
/// the means of two runs of samples differ by N_a·√(1/h₁ + 1/h₂) per axis even when the
/// specific force does not change. That difference is not a change of F that a shorter block
/// would follow — a 0.1 s block linearizes at its own noisy mean, further from the noise-free
/// F than a longer block's (test `noise_aware_blocks_merge_through_sensor_noise`) — so a
/// deviation within [`COVARIANCE_BLOCK_NOISE_SIGMAS`] of it does not end a block. The
/// attitude term carries the gyros' angle random walk only (≈ 2e-3 m/s² per 0.1 s for the
/// ADIS16360) and gets no allowance.
fn sub_block_deviation(
    c_sub: &Matrix3<f64>,
    fe_sub: &Vector3<f64>,
    c_block: &Matrix3<f64>,
    fe_block: &Vector3<f64>,
    fe_noise_m_s2: f64,
) -> f64 {
    ((fe_sub - fe_block).norm() - fe_noise_m_s2).max(0.0)
        + fe_block.norm() * (c_sub - c_block).norm() * std::f64::consts::FRAC_1_SQRT_2
}

/// Time sums of a linearization over a run of IMU samples (a sub-block or a block).
#[derive(Debug, Clone, Copy, PartialEq)]
struct LinearizationSums {
    samples: usize,
    dt_s: f64,
    /// Σ Ĉ_eb τ_i.
    c_dt: Matrix3<f64>,
    /// Σ Ĉ_eb f̂ τ_i, m/s.
    fe_dt: Vector3<f64>,
    /// Σ p̂ τ_i, m·s.
    pos_dt: Vector3<f64>,
}

impl Default for LinearizationSums {
    fn default() -> Self {
        Self {
            samples: 0,
            dt_s: 0.0,
            c_dt: Matrix3::zeros(),
            fe_dt: Vector3::zeros(),
            pos_dt: Vector3::zeros(),
        }
    }
}

impl LinearizationSums {
    fn add(&mut self, other: &Self) {
        self.samples += other.samples;
        self.dt_s += other.dt_s;
        self.c_dt += other.c_dt;
        self.fe_dt += other.fe_dt;
        self.pos_dt += other.pos_dt;
    }

    /// (mean Ĉ, mean Ĉf̂); only for dt_s > 0.
    fn means(&self) -> (Matrix3<f64>, Vector3<f64>) {
        (self.c_dt / self.dt_s, self.fe_dt / self.dt_s)
    }
}

/// Taylor order for a block of `dt_s` ([`discretization::taylor`]): [`COVARIANCE_SERIES_ORDER`]
/// up to 0.2 s, 7 beyond. Over a long block the gyro-bias driving noise reaches the position
/// block through the four-step chain w_bg → b_g → ε → v → p, i.e. the order-7 term of Q:
/// over 1 s order 5 leaves 6.5e-4 of Q's position block out, order 7 1.7e-7 and order 8
/// 4e-11 (relative to Van Loan's exact value, ADIS16360 model, module tests), against 1.1e-7 for
/// order 5 over 0.1 s; Φ is exact to 1e-14 at either order.
pub fn series_order(dt_s: f64) -> usize {
    if dt_s <= 0.2 {
        COVARIANCE_SERIES_ORDER
    } else {
        7
    }
}

/// Chains the inertial error transitions over one GNSS interval (module docs).
///
/// The mechanization runs at the IMU rate but F is built once per block of IMU samples, from
/// the block's time averages of Ĉ_eb, Ĉ f̂ and p̂ (F is linear in Ĉ and Ĉf̂, so this is the
/// block's mean F), and discretized over the whole block ([`discretization::taylor`]). Holding
/// the mean F over the block is the first term of the Magnus expansion of the time-varying
/// transition, Φ ≈ exp(∫F dt) (Magnus 1954; Blanes, Casas, Oteo & Ros, Phys. Rep. 470,
/// 2009, §2): the error is the second Magnus term, ½∬[F(s₁), F(s₂)], of order Δt²|F||Ḟ|
/// per block, i.e. it grows with the block length and with how fast the manoeuvre changes
/// F. A propagation interval of the error model longer than the IMU's is the usual INS/GNSS
/// design (Groves 2013, §14.2); the effect of the block sizes on NEES and on Table I is in
/// `docs/findings.md`.
///
/// Block length. Samples are summed in sub-blocks of [`COVARIANCE_BLOCK_SAMPLES`] (0.1 s at
/// 200 Hz). [`Self::default`] merges consecutive sub-blocks into one block while F stays
/// nearly constant — the block's duration times the largest deviation of a sub-block from
/// the block's mean stays within [`COVARIANCE_BLOCK_CHANGE_LIMIT_M_S`], and the block within
/// [`COVARIANCE_BLOCK_MAX_S`] — so a turn or a change of acceleration is cut into 0.1 s
/// blocks as before while a straight stretch or a stop costs one discretization per GNSS
/// interval instead of ten. [`Self::with_block`] gives fixed blocks (the per-sample
/// reference and the former 0.1 s blocks of the tests and benches).
/// Blocks are chained as Φ_k = Φ_B ⋯ Φ_1, Q ← Φ_b Q Φ_bᵀ + Q_b; a pending block at the end
/// of the interval is flushed by [`Self::finish`].
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionAccumulator {
    phi: Mat15,
    q: Mat15,
    /// Total time accumulated (flushed blocks and the pending one), s.
    pub dt_s: f64,
    block_samples: usize,
    /// Bound on a merged block's duration × deviation, m/s; 0 never merges.
    change_limit_m_s: f64,
    /// Width of the accelerometer-noise allowance, σ ([`COVARIANCE_BLOCK_NOISE_SIGMAS`]).
    noise_sigmas: f64,
    /// The pending block's closed sub-blocks.
    block: LinearizationSums,
    /// The largest deviation of one of them from the block's mean when it joined, m/s².
    block_deviation: f64,
    /// The open sub-block.
    sub: LinearizationSums,
    /// Blocks discretized since the interval began.
    discretizations: usize,
}

impl Default for TransitionAccumulator {
    fn default() -> Self {
        Self::merging(COVARIANCE_BLOCK_CHANGE_LIMIT_M_S)
    }
}

impl TransitionAccumulator {
    /// An empty accumulator building F every `block_samples` samples (at least 1; 1 is the
    /// per-sample discretization), never merging blocks.
    pub fn with_block(block_samples: usize) -> Self {
        Self {
            phi: Mat15::identity(),
            q: Mat15::zeros(),
            dt_s: 0.0,
            block_samples: block_samples.max(1),
            change_limit_m_s: 0.0,
            noise_sigmas: 0.0,
            block: LinearizationSums::default(),
            block_deviation: 0.0,
            sub: LinearizationSums::default(),
            discretizations: 0,
        }
    }

    /// Sub-blocks of [`COVARIANCE_BLOCK_SAMPLES`] merged while a block's duration × its
    /// largest sub-block deviation (with the accelerometer-noise allowance of
    /// [`COVARIANCE_BLOCK_NOISE_SIGMAS`]) stays within `change_limit_m_s` (the default:
    /// [`COVARIANCE_BLOCK_CHANGE_LIMIT_M_S`]).
    pub fn merging(change_limit_m_s: f64) -> Self {
        Self {
            change_limit_m_s,
            noise_sigmas: COVARIANCE_BLOCK_NOISE_SIGMAS,
            ..Self::with_block(COVARIANCE_BLOCK_SAMPLES)
        }
    }

    /// Start a new interval.
    pub fn reset(&mut self) {
        *self = Self {
            change_limit_m_s: self.change_limit_m_s,
            noise_sigmas: self.noise_sigmas,
            ..Self::with_block(self.block_samples)
        };
    }

    /// Add one IMU interval linearized at `lin`.
    #[inline]
    pub fn push(&mut self, lin: &Linearization, imu: &ImuErrorModel, w: &Mat15, dt_s: f64) {
        self.sub.c_dt += lin.c_eb * dt_s;
        self.sub.fe_dt += lin.c_eb * (lin.f_ib_b_m_s2 * dt_s);
        self.sub.pos_dt += lin.pos_m * dt_s;
        self.sub.dt_s += dt_s;
        self.sub.samples += 1;
        self.dt_s += dt_s;
        if self.sub.samples >= self.block_samples {
            self.close_sub(imu, w);
        }
    }

    /// End the open sub-block: it joins the pending block if F stayed nearly constant,
    /// otherwise the pending block is discretized and the sub-block starts the next one.
    fn close_sub(&mut self, imu: &ImuErrorModel, w: &Mat15) {
        let sub = std::mem::take(&mut self.sub);
        if sub.samples == 0 || sub.dt_s <= 0.0 {
            return;
        }
        if self.change_limit_m_s > 0.0 && self.block.samples > 0 && self.block.dt_s > 0.0 {
            let (c_b, fe_b) = self.block.means();
            let (c_s, fe_s) = sub.means();
            // The accelerometers' white noise in the difference of the two means, per axis.
            let noise =
                self.noise_sigmas * imu.accel.white_n * (1.0 / sub.dt_s + 1.0 / self.block.dt_s).sqrt();
            let deviation = self.block_deviation.max(sub_block_deviation(&c_s, &fe_s, &c_b, &fe_b, noise));
            let dt = self.block.dt_s + sub.dt_s;
            if dt <= COVARIANCE_BLOCK_MAX_S * (1.0 + 1e-9) && dt * deviation <= self.change_limit_m_s {
                self.block.add(&sub);
                self.block_deviation = deviation;
                return;
            }
        }
        self.flush(imu, w);
        self.block = sub;
        self.block_deviation = 0.0;
    }

    /// Discretize the pending block and chain it.
    fn flush(&mut self, imu: &ImuErrorModel, w: &Mat15) {
        let b = std::mem::take(&mut self.block);
        let t = b.dt_s;
        if b.samples > 0 && t > 0.0 {
            let f = system_matrix_ecef(&(b.c_dt / t), &(b.fe_dt / t), &(b.pos_dt / t), imu);
            let (phi_b, q_b) = discretization::taylor(&f, w, t, series_order(t));
            if self.discretizations == 0 {
                // The interval's first block: Q = 0 and Φ = I since `reset`, and the chained
                // values Φ_b·0·Φ_bᵀ + Q_b and Φ_b·I are Q_b and Φ_b themselves (every sum of
                // the products is a single term x·1 or exact zeros starting at +0, and Q_b's
                // and Φ_b's zeros are +0 by the same argument), so they are copied instead of
                // computed: three sparse products and four transposes fewer per interval
                // (≈ 14 k instructions, the ins_epoch bench). For a non-finite Φ_b the
                // products would give NaN where the copy keeps ±inf: non-finite either way,
                // which the health check rejects.
                self.q = q_b;
                self.phi = phi_b;
            } else {
                // Φ_b Q Φ_bᵀ + Q_b and Φ_b Φ over Φ_b's nonzeros, bit for bit the dense products.
                discretization::chain(&phi_b, &q_b, &mut self.q, &mut self.phi);
            }
            self.discretizations += 1;
        }
        self.block_deviation = 0.0;
    }

    /// Blocks discretized since the interval began (after [`Self::finish`]: over the interval).
    pub fn discretizations(&self) -> usize {
        self.discretizations
    }

    /// Close the open sub-block, flush the pending block and return (Φ_k, Q_k) over the
    /// whole interval.
    pub fn finish(&mut self, imu: &ImuErrorModel, w: &Mat15) -> (&Mat15, &Mat15) {
        self.close_sub(imu, w);
        self.flush(imu, w);
        (&self.phi, &self.q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::filter::discretization::{taylor, van_loan};
    use crate::types::frames::{gravity_ecef_m_s2, Ecef, Geodetic};
    use nalgebra::UnitQuaternion;

    fn lin() -> Linearization {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let c_en = site.rot_ned_from_ecef().transpose();
        let q_nb = UnitQuaternion::from_euler_angles(0.03, -0.02, 1.2);
        Linearization {
            c_eb: c_en * q_nb.to_rotation_matrix().into_inner(),
            f_ib_b_m_s2: Vector3::new(2.0, -4.5, -9.9),
            pos_m: site.to_ecef().0,
        }
    }

    #[test]
    fn gravity_gradient_matches_finite_differences_of_gravity_model() {
        let p = lin().pos_m;
        let gam = gravity_gradient(&p);
        let h = 10.0;
        for j in 0..3 {
            let mut dp = Vector3::zeros();
            dp[j] = h;
            let d = (gravity_ecef_m_s2(&Ecef(p + dp)).0 - gravity_ecef_m_s2(&Ecef(p - dp)).0) / (2.0 * h);
            // Γ entries are ~3e-6 s⁻²; J2 (omitted) contributes ~1e-3 of that.
            for i in 0..3 {
                assert!((d[i] - gam[(i, j)]).abs() < 1e-8, "({i},{j}) {} vs {}", d[i], gam[(i, j)]);
            }
        }
    }

    #[test]
    fn series_matches_van_loan_over_one_imu_interval() {
        let imu = ImuErrorModel::adis16360();
        let f = system_matrix(&lin(), &imu);
        let w = gqgt(&imu);
        let dt = 0.005;
        let (phi_s, q_s) = taylor(&f, &w, dt, 3);
        let (phi_v, q_v) = van_loan::<15, 30>(&f, &w, dt);
        // Truncation: the omitted quartic terms of Φ need a four-step coupling chain, which
        // only Earth rate / gravity gradient close (≲ 1e-12); the omitted Q terms are of
        // relative order |f|Δt² ≈ 2.5e-4 on the position–attitude cross terms.
        for i in 0..15 {
            for j in 0..15 {
                assert!((phi_s[(i, j)] - phi_v[(i, j)]).abs() < 1e-11, "phi ({i},{j})");
                let scale = (q_v[(i, i)] * q_v[(j, j)]).sqrt().max(1e-300);
                assert!((q_s[(i, j)] - q_v[(i, j)]).abs() <= 1e-3 * scale, "Q ({i},{j})");
            }
        }
    }

    #[test]
    fn accumulated_transition_matches_van_loan_for_constant_f() {
        // Over a 1 s GNSS interval with F held constant, 200 chained series steps must equal
        // one exact Van Loan step (both are exact to the series truncation per step).
        let imu = ImuErrorModel::adis16360();
        let l = lin();
        let f = system_matrix(&l, &imu);
        let w = gqgt(&imu);
        let mut acc = TransitionAccumulator::default();
        for _ in 0..200 {
            acc.push(&l, &imu, &w, 0.005);
        }
        assert!((acc.dt_s - 1.0).abs() < 1e-12);
        let (acc_phi, acc_q) = acc.finish(&imu, &w);
        let (acc_phi, acc_q) = (*acc_phi, *acc_q);
        let (phi_v, q_v) = van_loan::<15, 30>(&f, &w, 1.0);
        for i in 0..15 {
            for j in 0..15 {
                // 200 steps × per-step truncation ≲ 1e-12 (see above) → 1e-9 allows for
                // round-off; the chained Q's error is the per-step O(Δt⁴) term summed, a
                // relative ~1e-6 at most.
                assert!(
                    (acc_phi[(i, j)] - phi_v[(i, j)]).abs() < 1e-9 * (1.0 + phi_v[(i, j)].abs()),
                    "phi ({i},{j})"
                );
                let scale = (q_v[(i, i)] * q_v[(j, j)]).sqrt().max(1e-300);
                assert!(
                    (acc_q[(i, j)] - q_v[(i, j)]).abs() <= 1e-6 * scale,
                    "Q ({i},{j}) {} vs {}",
                    acc_q[(i, j)],
                    q_v[(i, j)]
                );
            }
        }
    }

    #[test]
    fn taylor_order_five_matches_van_loan_over_a_block() {
        let imu = ImuErrorModel::adis16360();
        let f = system_matrix(&lin(), &imu);
        let w = gqgt(&imu);
        let dt = 0.005 * COVARIANCE_BLOCK_SAMPLES as f64;
        let (phi_t, q_t) = taylor(&f, &w, dt, COVARIANCE_SERIES_ORDER);
        let (phi_v, q_v) = van_loan::<15, 30>(&f, &w, dt);
        let mut worst_q: f64 = 0.0;
        for i in 0..15 {
            for j in 0..15 {
                assert!((phi_t[(i, j)] - phi_v[(i, j)]).abs() < 1e-11, "phi ({i},{j})");
                let scale = (q_v[(i, i)] * q_v[(j, j)]).sqrt().max(1e-300);
                worst_q = worst_q.max((q_t[(i, j)] - q_v[(i, j)]).abs() / scale);
            }
        }
        assert!(worst_q < 1e-6, "Q relative error {worst_q}");
        // The cubic series misses the gyro noise in the position block (A_5): over the same
        // block it is visibly off, which is why the block uses order 5.
        let (_, q3) = taylor(&f, &w, dt, 3);
        let rel_pp = ((q3[(0, 0)] - q_v[(0, 0)]) / q_v[(0, 0)]).abs();
        assert!(rel_pp > 1e-4, "cubic position variance error {rel_pp}");
    }

    /// A U-turn: yaw rate 30 °/s, 0.5 g centripetal specific force turning with the body.
    fn u_turn(k: usize, dt: f64) -> Linearization {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let c_en = site.rot_ned_from_ecef().transpose();
        let yaw = 30f64.to_radians() * dt * k as f64;
        let q_nb = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        Linearization {
            c_eb: c_en * q_nb.to_rotation_matrix().into_inner(),
            f_ib_b_m_s2: Vector3::new(0.0, 4.9, -9.8),
            pos_m: site.to_ecef().0,
        }
    }

    /// Worst element error of Φ against a reference, relative to 1 + |reference|.
    fn worst_phi_error(a: &Mat15, r: &Mat15) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..15 {
            for j in 0..15 {
                worst = worst.max((a[(i, j)] - r[(i, j)]).abs() / (1.0 + r[(i, j)].abs()));
            }
        }
        worst
    }

    fn worst_relative(a: &Mat15, b: &Mat15, scale_of: &Mat15) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..15 {
            for j in 0..15 {
                let scale = (scale_of[(i, i)] * scale_of[(j, j)]).sqrt().max(1e-300);
                worst = worst.max((a[(i, j)] - b[(i, j)]).abs() / scale);
            }
        }
        worst
    }

    #[test]
    fn blocks_follow_per_sample_chaining_through_a_u_turn() {
        // Over 1 s of a U-turn, 0.1 s blocks of mean F must reproduce the per-sample chained
        // transition (the reference: F at every 5 ms sample) closely, and one frozen F over
        // the whole second must not (the reason for the blocks).
        let imu = ImuErrorModel::adis16360();
        let w = gqgt(&imu);
        let dt = 0.005;
        let run = |block: usize| {
            let mut acc = TransitionAccumulator::with_block(block);
            for k in 0..200 {
                acc.push(&u_turn(k, dt), &imu, &w, dt);
            }
            let (phi, q) = acc.finish(&imu, &w);
            (*phi, *q)
        };
        let (phi_ref, q_ref) = run(1);
        let (phi_b, q_b) = run(COVARIANCE_BLOCK_SAMPLES);
        let (phi_1, q_1) = run(200);
        // Φ's scale: a unit-variance state's response, so compare Φ entries absolutely
        // against 1 + |Φ| (δv per rad of ε is ~10 m/s).
        let phi_err = |a: &Mat15| {
            let mut worst: f64 = 0.0;
            for i in 0..15 {
                for j in 0..15 {
                    worst = worst.max((a[(i, j)] - phi_ref[(i, j)]).abs() / (1.0 + phi_ref[(i, j)].abs()));
                }
            }
            worst
        };
        let (e_phi_b, e_q_b) = (phi_err(&phi_b), worst_relative(&q_b, &q_ref, &q_ref));
        let (e_phi_1, e_q_1) = (phi_err(&phi_1), worst_relative(&q_1, &q_ref, &q_ref));
        eprintln!("U-turn, 1 s: blocks Φ {e_phi_b:e} Q {e_q_b:e}; one F Φ {e_phi_1:e} Q {e_q_1:e}");
        assert!(e_phi_b < 5e-3 && e_q_b < 1e-2, "blocks: Φ {e_phi_b:e}, Q {e_q_b:e}");
        assert!(e_phi_1 > 10.0 * e_phi_b, "frozen F: Φ {e_phi_1:e} vs blocks {e_phi_b:e}");
        assert!(e_q_1 > e_q_b, "frozen F: Q {e_q_1:e} vs blocks {e_q_b:e}");
    }

    /// A turn at `rate_deg_s` with the lateral force ω·v of a car at 10 m/s, turning with the
    /// body.
    fn turn(k: usize, dt: f64, rate_deg_s: f64) -> Linearization {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let c_en = site.rot_ned_from_ecef().transpose();
        let rate = rate_deg_s.to_radians();
        let q_nb = UnitQuaternion::from_euler_angles(0.0, 0.0, rate * dt * k as f64);
        Linearization {
            c_eb: c_en * q_nb.to_rotation_matrix().into_inner(),
            f_ib_b_m_s2: Vector3::new(0.0, rate * 10.0, -9.8),
            pos_m: site.to_ecef().0,
        }
    }

    /// (Φ, Q) of 1 s of `lin` samples through `acc`.
    fn one_second(mut acc: TransitionAccumulator, lin: impl Fn(usize) -> Linearization) -> (Mat15, Mat15) {
        let imu = ImuErrorModel::adis16360();
        let w = gqgt(&imu);
        for k in 0..200 {
            acc.push(&lin(k), &imu, &w, 0.005);
        }
        let (phi, q) = acc.finish(&imu, &w);
        (*phi, *q)
    }

    /// The merged blocks of the default accumulator: in the reference U-turn they are the
    /// fixed 0.1 s blocks bit for bit (no two sub-blocks merge); at constant F the whole
    /// second is one block, closer to Van Loan's exact step than ten chained blocks; and
    /// through turns from 0.5 to 30 °/s their error against the per-sample chaining stays
    /// within the bound the fixed blocks meet in the U-turn.
    #[test]
    fn merged_blocks_keep_the_u_turn_bound_and_cost_one_block_when_f_is_constant() {
        let dt = 0.005;
        let fixed = |lin: &dyn Fn(usize) -> Linearization| {
            one_second(TransitionAccumulator::with_block(COVARIANCE_BLOCK_SAMPLES), lin)
        };
        let (phi_f, q_f) = fixed(&|k| u_turn(k, dt));
        let (phi_m, q_m) = one_second(TransitionAccumulator::default(), |k| u_turn(k, dt));
        assert!(phi_m == phi_f && q_m == q_f, "U-turn: merged blocks differ from the fixed ones");

        let imu = ImuErrorModel::adis16360();
        let w = gqgt(&imu);
        let l = lin();
        let (phi_v, q_v) = van_loan::<15, 30>(&system_matrix(&l, &imu), &w, 1.0);
        let (phi_1, q_1) = one_second(TransitionAccumulator::default(), |_| l);
        let (phi_10, q_10) = fixed(&|_| l);
        let (e1, e10) = ((phi_1 - phi_v).abs().max(), (phi_10 - phi_v).abs().max());
        assert!(e1 < 1e-9, "constant F, one block: Φ off by {e1:e}");
        assert!(worst_relative(&q_1, &q_v, &q_v) < 1e-6, "constant F, one block: Q");
        assert!(worst_relative(&q_10, &q_v, &q_v) < 1e-6 && e10 < 1e-9, "constant F, fixed blocks");
        // One block means one series: Φ over 1 s is not the 10-fold product's rounding.
        assert!(phi_1 != phi_10, "constant F: one block expected");

        let (phi_r, q_r) = one_second(TransitionAccumulator::with_block(1), |k| u_turn(k, dt));
        let (bound_phi, bound_q) = (worst_phi_error(&phi_f, &phi_r), worst_relative(&q_f, &q_r, &q_r));
        for rate in [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0] {
            let lin = |k| turn(k, dt, rate);
            let (phi_r, q_r) = one_second(TransitionAccumulator::with_block(1), lin);
            let (phi_m, q_m) = one_second(TransitionAccumulator::default(), lin);
            let (phi_f, q_f) = fixed(&lin);
            let (e_phi, e_q) = (worst_phi_error(&phi_m, &phi_r), worst_relative(&q_m, &q_r, &q_r));
            let (f_phi, f_q) = (worst_phi_error(&phi_f, &phi_r), worst_relative(&q_f, &q_r, &q_r));
            eprintln!("turn {rate} °/s: merged Φ {e_phi:e} Q {e_q:e}, fixed 0.1 s Φ {f_phi:e} Q {f_q:e}");
            assert!(
                e_phi <= bound_phi.max(f_phi) && e_q <= bound_q.max(f_q),
                "{rate} °/s: merged Φ {e_phi:e}, Q {e_q:e}; U-turn bound {bound_phi:e}, {bound_q:e}"
            );
        }
    }

    /// Seconds of 200 Hz linearizations of a car on a straight road whose forward specific force
    /// ramps by `jerk_m_s3`, the measured f̂ carrying the ADIS16360's white noise when `noisy`
    /// (seeded), else the noise-free F. The attitude is exact: the allowance is for f̂'s noise.
    fn straight(seconds: usize, jerk_m_s3: f64, noisy: bool) -> Vec<Linearization> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let dt: f64 = 0.005;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
        let na = Normal::new(0.0, ImuErrorModel::adis16360().accel.white_n / dt.sqrt()).unwrap();
        let base = lin();
        (0..seconds * 200)
            .map(|k| {
                let mut f = base.f_ib_b_m_s2 + Vector3::new(jerk_m_s3 * dt * k as f64, 0.0, 0.0);
                if noisy {
                    f += Vector3::from_fn(|_, _| na.sample(&mut rng));
                }
                Linearization { f_ib_b_m_s2: f, ..base }
            })
            .collect()
    }

    /// At rest or on a straight road the sub-block means differ by the sensors' noise alone:
    /// the noise-aware test merges each second into one block, where the test without the
    /// allowance cuts most seconds into several. Against the per-sample chaining of the
    /// *noise-free* F, the merged block is closer than the fixed 0.1 s blocks and the
    /// per-sample chaining, both linearized at the noisy f̂ (so the finer blocks followed the
    /// noise, not F). A slow ramp of the specific force (0.05 m/s³, whose sub-block changes
    /// are within the allowance) merges too: its own error (the ramp without noise, one block
    /// per second) is below that noise floor, though above the U-turn bound of
    /// [`COVARIANCE_BLOCK_CHANGE_LIMIT_M_S`], and with the noise the merged blocks are then
    /// worse than the fixed ones (the figures are printed; `docs/findings.md`).
    #[test]
    fn noise_aware_blocks_merge_through_sensor_noise() {
        let imu = ImuErrorModel::adis16360();
        let w = gqgt(&imu);
        let dt = 0.005;
        let seconds = 20;
        let run = |mut acc: TransitionAccumulator, lins: &[Linearization]| {
            let mut out = Vec::new();
            for sec in lins.chunks(200) {
                for l in sec {
                    acc.push(l, &imu, &w, dt);
                }
                let (phi, q) = acc.finish(&imu, &w);
                out.push((*phi, *q, acc.discretizations()));
                acc.reset();
            }
            out
        };
        // Worst (Φ, Q) error over the seconds of `got` against `truth`.
        let worst = |got: &[(Mat15, Mat15, usize)], truth: &[(Mat15, Mat15, usize)]| {
            got.iter().zip(truth).fold((0f64, 0f64), |acc, (g, t)| {
                (acc.0.max(worst_phi_error(&g.0, &t.0)), acc.1.max(worst_relative(&g.1, &t.1, &t.1)))
            })
        };
        for jerk in [0.0, 0.05] {
            let truth = run(TransitionAccumulator::with_block(1), &straight(seconds, jerk, false));
            let noisy = straight(seconds, jerk, true);
            let merged = run(TransitionAccumulator::default(), &noisy);
            let fixed = run(TransitionAccumulator::with_block(COVARIANCE_BLOCK_SAMPLES), &noisy);
            let per_sample = run(TransitionAccumulator::with_block(1), &noisy);
            let clean =
                worst(&run(TransitionAccumulator::default(), &straight(seconds, jerk, false)), &truth);
            let one_block = merged.iter().filter(|m| m.2 == 1).count();
            let (e_m, e_f, e_s) = (worst(&merged, &truth), worst(&fixed, &truth), worst(&per_sample, &truth));
            eprintln!(
                "straight, jerk {jerk} m/s³: {one_block}/{seconds} s in one block; against the noise-free F: merged Φ {:e} Q {:e}, fixed 0.1 s Φ {:e} Q {:e}, per sample Φ {:e} Q {:e}; merged without noise Φ {:e} Q {:e}",
                e_m.0, e_m.1, e_f.0, e_f.1, e_s.0, e_s.1, clean.0, clean.1
            );
            assert!(one_block + 1 >= seconds, "jerk {jerk}: only {one_block} of {seconds} s in one block");
            if jerk == 0.0 {
                // Noise alone: the longer block's mean is the better linearization.
                for (e, what) in [(e_f, "fixed"), (e_s, "per sample")] {
                    assert!(e_m.0 <= e.0 && e_m.1 <= e.1, "jerk {jerk}: merged {e_m:?}, {what} {e:?}");
                }
            } else {
                // The ramp the allowance cannot see costs less than linearizing at the measured f̂
                // already does at every sample (the noise floor of any linearization).
                assert!(
                    clean.0 <= e_s.0 && clean.1 <= e_s.1,
                    "jerk {jerk}: merged ramp {clean:?}, noise floor {e_s:?}"
                );
            }
        }
        // Without the allowance the same noise cuts most seconds into several blocks.
        let former = run(
            TransitionAccumulator { noise_sigmas: 0.0, ..TransitionAccumulator::default() },
            &straight(seconds, 0.0, true),
        );
        let cut = former.iter().filter(|m| m.2 > 1).count();
        eprintln!("no allowance: {cut}/{seconds} s in more than one block");
        assert!(cut * 2 > seconds, "no allowance: only {cut} of {seconds} s cut");
    }

    #[test]
    fn partial_block_is_flushed_at_the_end_of_the_interval() {
        let imu = ImuErrorModel::adis16360();
        let w = gqgt(&imu);
        let l = lin();
        let mut acc = TransitionAccumulator::default();
        for _ in 0..(COVARIANCE_BLOCK_SAMPLES + 3) {
            acc.push(&l, &imu, &w, 0.005);
        }
        let (phi, q) = acc.finish(&imu, &w);
        let (phi, q) = (*phi, *q);
        let f = system_matrix(&l, &imu);
        let (phi_v, q_v) = van_loan::<15, 30>(&f, &w, 0.005 * (COVARIANCE_BLOCK_SAMPLES + 3) as f64);
        assert!((phi - phi_v).abs().max() < 1e-10);
        assert!(worst_relative(&q, &q_v, &q_v) < 1e-6);
        assert!((acc.dt_s - 0.115).abs() < 1e-12);
        acc.reset();
        assert_eq!(acc, TransitionAccumulator::default());
    }

    #[test]
    fn attitude_error_drives_velocity_error_as_tilt_times_gravity() {
        // A vehicle at rest with a 1 mrad tilt error about north: the velocity error grows at
        // g·1e-3 m/s² towards east/west (Farrell §11.5 Schuler-loop start), with the sign of
        // −[(Ĉf̂)×] ε.
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let c_ne = site.rot_ned_from_ecef();
        let c_en = c_ne.transpose();
        let pos = site.to_ecef();
        let f_e = -gravity_ecef_m_s2(&pos).0;
        let l = Linearization { c_eb: c_en, f_ib_b_m_s2: c_en.transpose() * f_e, pos_m: pos.0 };
        let f = system_matrix(&l, &ImuErrorModel::adis16360());
        let eps_ned = Vector3::new(1e-3, 0.0, 0.0);
        let mut dx = SMatrix::<f64, 15, 1>::zeros();
        dx.fixed_rows_mut::<3>(ATT).copy_from(&(c_en * eps_ned));
        let dvdot_ned = c_ne * (f * dx).fixed_rows::<3>(VEL);
        // True attitude = (I + [ε×]) Ĉ, ε about north: the true body is rolled right, so the
        // true specific force (up) tilts towards −east in the estimate's frame... check by
        // direct computation instead of by words:
        let c_true = (Matrix3::identity() + skew(&(c_en * eps_ned))) * c_en;
        let want = c_ne * (c_true * l.f_ib_b_m_s2 - c_en * l.f_ib_b_m_s2);
        assert!((dvdot_ned - want).norm() < 1e-9 * want.norm(), "{dvdot_ned} vs {want}");
        assert!((want.norm() - 9.79e-3).abs() < 1e-4);
    }

    /// The remembered decay factors are `bias_phi`'s, bit for bit, through changes of the
    /// interval and of the model.
    #[test]
    fn remembered_bias_decay_equals_bias_phi() {
        let mut d = BiasDecay::default();
        let (a, mut b) = (ImuErrorModel::adis16360(), ImuErrorModel::navigation_grade());
        b.accel.filter_bias_tau_s = a.accel.filter_bias_tau_s;
        for (imu, dt) in [(&a, 0.005), (&a, 0.005), (&a, 0.01), (&b, 0.01), (&a, 0.01), (&a, 0.005)] {
            let want = (imu.accel.bias_phi(dt), imu.gyro.bias_phi(dt));
            let got = d.factors(imu, dt);
            assert!(
                got.0.to_bits() == want.0.to_bits() && got.1.to_bits() == want.1.to_bits(),
                "{got:?} {want:?}"
            );
        }
    }

    #[test]
    fn adis_parameters_and_validation() {
        let m = ImuErrorModel::adis16360();
        assert!(m.validate().is_ok());
        assert!((m.accel.bias_sigma / 0.00301 - 1.0763).abs() < 1e-3);
        let mut bad = m;
        bad.gyro.filter_bias_tau_s = 0.0;
        assert!(matches!(bad.validate(), Err(ModelError::BadParameter { sensor: "gyro", .. })));
    }
}
