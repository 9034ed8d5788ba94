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
//! **Discretization** (eq. 29, 31). Over one IMU interval τ = 5 ms the error dynamics are
//! linearized at the interval's start (Ĉ, f̂, p̂ of that sample) and discretized by the
//! series Φ_i = I + Fτ + F²τ²/2 + F³τ³/6, Q_i = Wτ + (FW + WFᵀ)τ²/2 + (F²W + 2FWFᵀ + WF²ᵀ)τ³/6
//! (W = G Q_c Gᵀ),
//! the first terms of Van Loan's exact expression (Van Loan 1978; Farrell §4.7.2). The
//! longest coupling chain of F is bias → attitude → velocity → position (three steps), so
//! cubic terms are the first that reach every block; the omitted quartic terms involve
//! only Earth rate and the gravity gradient (|Γ|τ² ~ 1e-10). [`van_loan`] is the exact
//! reference the tests compare. [`TransitionAccumulator`] chains the per-sample factors over a GNSS
//! interval: Φ_k = Φ_N ⋯ Φ_1 and Q_k by Q ← Φ_i Q Φ_iᵀ + Q_i, which is *exactly* what
//! propagating the 15×15 INS covariance at every IMU sample would give. The full
//! (15+m)² covariance is then propagated once per GNSS epoch, P⁻ = Φ_k P⁺ Φ_kᵀ + Q_k (eq. 31),
//! the multipath block with its scalar exact Gauss–Markov factors. Why at the IMU rate:
//! F changes within a second — during a U-turn Ĉ turns by ~30° per second and f̂ carries
//! ~0.5 g lateral acceleration, and F_vε = −[(Ĉf̂)×] is exactly the coupling that makes
//! heading observable; freezing F over the GNSS interval would misstate that coupling. The
//! cost is a few 15×15 products per sample (see `benches/ins.rs`).
//!
//! Limitations: no scale-factor or misalignment states (the simulator's optional
//! scale-factor error is not estimated); the Ĉᵀω_ie part of ω_eb in the lever-arm velocity
//! is treated as error-free.

use crate::frames::{earth_rate_ecef_rad_s, skew, wgs84};
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector3};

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
    /// Consumer grade, ADIS16360 class. The *parameters* duplicate those the simulator uses
    /// (`sim::imu::ImuSpec::adis16360`; the estimator does not depend on the simulator) with
    /// their sources: accelerometer from seed Appendix B — N = 0.0037 m/s/√s,
    /// B = 0.00301 m/s², K = 0.00078 m/s/s^{3/2}, T_B = 25 s; gyro from the ADIS16360 data
    /// sheet (Analog Devices, Rev. B, Table 1): angular random walk 2.0 °/√h →
    /// N = 5.818e-4 rad/√s, in-run bias stability 0.007 °/s (Allan minimum 0.664 B) →
    /// B = 1.840e-4 rad/s, T_B = 25 s; gyro K not tabulated, taken with the accelerometer's
    /// K/B shape (an assumption). Stationary bias σ = 1.076 B
    /// ([`gauss_markov_sigma_per_b`]); the filter's bias correlation time is 1000 s (the
    /// random-walk component dominates after a few minutes).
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
                bias_random_walk_k: b_g * 0.00078 / 0.00301,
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
    let mut f = Mat15::zeros();
    let w = skew(&earth_rate_ecef_rad_s().0);
    let fe = lin.c_eb * lin.f_ib_b_m_s2;
    f.fixed_view_mut::<3, 3>(POS, VEL).copy_from(&Matrix3::identity());
    f.fixed_view_mut::<3, 3>(VEL, POS).copy_from(&gravity_gradient(&lin.pos_m));
    f.fixed_view_mut::<3, 3>(VEL, VEL).copy_from(&(-2.0 * w));
    f.fixed_view_mut::<3, 3>(VEL, ATT).copy_from(&(-skew(&fe)));
    f.fixed_view_mut::<3, 3>(VEL, BA).copy_from(&(-lin.c_eb));
    f.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&(-w));
    f.fixed_view_mut::<3, 3>(ATT, BG).copy_from(&(-lin.c_eb));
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

/// Series discretization over a short interval: Φ = I + FΔt + F²Δt²/2 + F³Δt³/6,
/// Q_d = WΔt + (FW + WFᵀ)Δt²/2 + (F²W + 2FWFᵀ + WF²ᵀ)Δt³/6 (leading terms of Van Loan's
/// series; the cubic Q term is the first one that reaches the position block).
pub fn discretize_series(f: &Mat15, w: &Mat15, dt_s: f64) -> (Mat15, Mat15) {
    let fdt = f * dt_s;
    let fdt2 = fdt * fdt;
    let phi = Mat15::identity() + fdt + 0.5 * fdt2 + fdt2 * fdt / 6.0;
    let fw = f * w;
    let ffw = f * fw;
    let fwft = fw * f.transpose();
    let q = w * dt_s
        + (fw + fw.transpose()) * (0.5 * dt_s * dt_s)
        + (ffw + ffw.transpose() + 2.0 * fwft) * (dt_s * dt_s * dt_s / 6.0);
    (phi, q)
}

/// Exact discretization by Van Loan's method (Van Loan 1978; Farrell §4.7.2): with
/// M = [[−F, W], [0, Fᵀ]]Δt, e^M = [[·, Φ⁻¹Q_d], [0, Φᵀ]]. Any size; used as the
/// reference in tests and for long intervals.
pub fn van_loan(f: &DMatrix<f64>, w: &DMatrix<f64>, dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = f.nrows();
    let mut m = DMatrix::zeros(2 * n, 2 * n);
    m.view_mut((0, 0), (n, n)).copy_from(&(-f * dt_s));
    m.view_mut((0, n), (n, n)).copy_from(&(w * dt_s));
    m.view_mut((n, n), (n, n)).copy_from(&(f.transpose() * dt_s));
    let e = m.exp();
    let phi = e.view((n, n), (n, n)).transpose();
    let q = &phi * e.view((0, n), (n, n));
    let q = 0.5 * (&q + q.transpose());
    (phi, q)
}

/// Chains per-IMU-sample transitions over one GNSS interval (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionAccumulator {
    /// Φ_k = Φ_N ⋯ Φ_1.
    pub phi: Mat15,
    /// Q_k accumulated as Q ← Φ_i Q Φ_iᵀ + Q_i.
    pub q: Mat15,
    /// Total time accumulated, s.
    pub dt_s: f64,
}

impl Default for TransitionAccumulator {
    fn default() -> Self {
        Self { phi: Mat15::identity(), q: Mat15::zeros(), dt_s: 0.0 }
    }
}

impl TransitionAccumulator {
    /// Start a new interval.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Add one IMU interval linearized at `lin`.
    pub fn push(&mut self, lin: &Linearization, imu: &ImuErrorModel, w: &Mat15, dt_s: f64) {
        let f = system_matrix(lin, imu);
        let (phi_i, q_i) = discretize_series(&f, w, dt_s);
        self.q = phi_i * self.q * phi_i.transpose() + q_i;
        self.phi = phi_i * self.phi;
        self.dt_s += dt_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{gravity_ecef_m_s2, Ecef, Geodetic};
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
        let (phi_s, q_s) = discretize_series(&f, &w, dt);
        let fd = DMatrix::from_column_slice(15, 15, f.as_slice());
        let wd = DMatrix::from_column_slice(15, 15, w.as_slice());
        let (phi_v, q_v) = van_loan(&fd, &wd, dt);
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
        let fd = DMatrix::from_column_slice(15, 15, f.as_slice());
        let wd = DMatrix::from_column_slice(15, 15, w.as_slice());
        let (phi_v, q_v) = van_loan(&fd, &wd, 1.0);
        for i in 0..15 {
            for j in 0..15 {
                // 200 steps × per-step truncation ≲ 1e-12 (see above) → 1e-9 allows for
                // round-off; the chained Q's error is the per-step O(Δt⁴) term summed, a
                // relative ~1e-6 at most.
                assert!(
                    (acc.phi[(i, j)] - phi_v[(i, j)]).abs() < 1e-9 * (1.0 + phi_v[(i, j)].abs()),
                    "phi ({i},{j})"
                );
                let scale = (q_v[(i, i)] * q_v[(j, j)]).sqrt().max(1e-300);
                assert!(
                    (acc.q[(i, j)] - q_v[(i, j)]).abs() <= 1e-6 * scale,
                    "Q ({i},{j}) {} vs {}",
                    acc.q[(i, j)],
                    q_v[(i, j)]
                );
            }
        }
    }

    #[test]
    fn van_loan_reproduces_scalar_gauss_markov() {
        let tau = 25.0;
        let q = 3.0;
        let dt = 2.0;
        let (phi, qd) =
            van_loan(&DMatrix::from_element(1, 1, -1.0 / tau), &DMatrix::from_element(1, 1, q), dt);
        let e = (-dt / tau).exp();
        assert!((phi[(0, 0)] - e).abs() < 1e-14);
        assert!((qd[(0, 0)] - q * tau / 2.0 * (1.0 - e * e)).abs() < 1e-12);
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
