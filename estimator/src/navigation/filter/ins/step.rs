//! One step of the GNSS/INS filter: the IMU-rate mechanization and error-model
//! accumulation, the covariance propagation over a GNSS interval, the shared GNSS update with
//! the lever arm, the land-vehicle constraints and the closed-loop injection.

use super::mechanization::ImuSample;
use super::model::{Linearization, Mat15, ATT, BA, BG, N_INS, POS, VEL};
use super::InsFilter;
use crate::navigation::double_difference::GnssEpoch;
use crate::navigation::filter::gnss_step::{self, AntennaPrior, GnssUpdate};
use crate::navigation::filter::replay::shared_position_fix;
use crate::navigation::filter::{discretization, kalman};
use crate::navigation::filter::{Divergence, FilterError, RoverFilter, Solution, SolutionStatus};
use crate::types::frames::{earth_rate_ecef_rad_s, skew, Body, Ecef};
use crate::types::time::GpsTime;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, SVector, UnitQuaternion, Vector3};

/// Time constant of the angular-rate low-pass used for the lever-arm velocity, s.
const OMEGA_SMOOTHING_S: f64 = 0.05;

/// Whether every value is finite: x · 0 is ±0 for a finite x and NaN for ±∞ or NaN, so the
/// sum of the products is 0 exactly when all are finite (one compare instead of one per
/// value; the same answer as `iter().all(is_finite)`).
#[inline(always)]
fn all_finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().fold(0.0, |acc, x| acc + x * 0.0) == 0.0
}

impl InsFilter {
    /// Process one IMU sample (increments over `[t − dt, t]`).
    pub fn process_imu_sample(&mut self, sample: &ImuSample) -> Result<(), FilterError> {
        // The dispatch of `dispatched_kernel!` written out: through the macro's free function
        // taking the filter, this body compiled to 8 % more instructions (302 → 327 M in
        // `dgnss run`, callgrind, session 18), the same bits.
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            fn wide(f: &mut InsFilter, sample: &ImuSample) -> Result<(), FilterError> {
                f.imu_sample_body(sample)
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: `wide` is safe code compiled with AVX2 enabled; the CPU was just
                // found to have AVX2, which is all that calling it requires.
                #[allow(unsafe_code)]
                let out = unsafe { wide(self, sample) };
                return out;
            }
        }
        self.imu_sample_body(sample)
    }

    /// [`Self::process_imu_sample`]'s body, compiled for baseline x86-64 and with AVX2 as
    /// the strapdown step is ([`Strapdown::advance`](super::mechanization::Strapdown::advance)):
    /// the same bits, without SSE2's register copies.
    #[inline(always)]
    fn imu_sample_body(&mut self, sample: &ImuSample) -> Result<(), FilterError> {
        if let Some(prev) = self.last_imu_t {
            if sample.t <= prev {
                return Err(FilterError::TimeNotIncreasing { previous: prev, t: sample.t });
            }
        }
        self.last_imu_t = Some(sample.t);
        let f_b = sample.f_ib_b_m_s2().0;
        let w_b = sample.omega_ib_b_rad_s().0;
        if !all_finite(&[f_b.x, f_b.y, f_b.z, w_b.x, w_b.y, w_b.z, sample.dt_s]) {
            // A corrupt sample is skipped (not integrated); the gap shows in the next epoch.
            self.mech.reset();
            self.leveller.clear();
            return Ok(());
        }
        self.detector.push(f_b, w_b);
        // Low-pass (τ = OMEGA_SMOOTHING_S) angular rate for the lever-arm velocity: a single
        // 5 ms gyro sample carries N/√τ ≈ 8e-3 rad/s of white noise (ADIS16360), i.e. ~1 cm/s
        // of spurious antenna velocity per metre of lever arm; a car's rates vary over
        // seconds, so 50 ms of smoothing costs nothing in lag.
        // A function of the interval alone, remembered for the last one (a division fewer at
        // every sample of a fixed-rate IMU; the same value).
        let alpha = match self.omega_alpha {
            Some((bits, a)) if bits == sample.dt_s.to_bits() => a,
            _ => {
                let a = (sample.dt_s / OMEGA_SMOOTHING_S).min(1.0);
                self.omega_alpha = Some((sample.dt_s.to_bits(), a));
                a
            }
        };
        self.last_omega_ib_b += alpha * (w_b - self.bg - self.last_omega_ib_b);
        if self.running {
            let lin = Linearization {
                c_eb: self.nav.att_ecef_from_body.to_rotation_matrix().into_inner(),
                f_ib_b_m_s2: f_b - self.ba,
                pos_m: self.nav.pos_m.0,
            };
            self.acc.push(&lin, &self.cfg.imu, &self.w, sample.dt_s);
            if let Some(hf) = self.heading_free.as_mut() {
                hf.dv_m_s += lin.c_eb * lin.f_ib_b_m_s2 * sample.dt_s;
            }
            // The step's body inlined here (this body is compiled for AVX2 already).
            if self.mech.advance_body(&mut self.nav, sample, &Body(self.ba), &Body(self.bg)).is_err() {
                self.imu_fault = Some(Divergence::NonFiniteState { index: POS });
            }
            let (ea, eg) = self.bias_decay.factors(&self.cfg.imu, sample.dt_s);
            self.ba *= ea;
            self.bg *= eg;
        } else {
            if self.cfg.motion_level {
                self.leveller.push(sample.dt_s, &f_b, &w_b);
            }
            let Some(pv) = self.provisional.as_mut() else { return Ok(()) };
            if self.mech.advance_body(&mut pv.nav, sample, &Body::zeros(), &Body::zeros()).is_err() {
                self.provisional = None;
            }
        }
        Ok(())
    }

    /// Antenna position and velocity of the nominal state.
    fn antenna(&self) -> (Ecef, Ecef) {
        let l = self.cfg.lever_arm_b_m;
        (self.nav.antenna_position_m(&l), self.nav.antenna_velocity_m_s(&l, &Body(self.last_omega_ib_b)))
    }

    /// Jacobian (6 × n) of the antenna [position; velocity] w.r.t. the error state.
    fn antenna_jacobian(&self) -> DMatrix<f64> {
        let n = N_INS;
        let c = self.nav.att_ecef_from_body.to_rotation_matrix().into_inner();
        let l = self.cfg.lever_arm_b_m.0;
        let omega_eb = self.last_omega_ib_b - c.transpose() * earth_rate_ecef_rad_s().0;
        let mut j = DMatrix::zeros(6, n);
        for k in 0..3 {
            j[(k, POS + k)] = 1.0;
            j[(3 + k, VEL + k)] = 1.0;
        }
        j.view_mut((0, ATT), (3, 3)).copy_from(&(-skew(&(c * l))));
        j.view_mut((3, ATT), (3, 3)).copy_from(&(-skew(&(c * omega_eb.cross(&l)))));
        j.view_mut((3, BG), (3, 3)).copy_from(&(c * skew(&l)));
        j
    }

    /// Covariance propagation over the GNSS interval (eq. 31) with the accumulated Φ, Q.
    /// Φ = diag(Φ_I, D) with D diagonal (the per-satellite states only decay), so the
    /// product is done by blocks — P_II ← Φ_I P_II Φ_Iᵀ + Q_I, P_IB ← Φ_I P_IB D,
    /// P_BB ← D P_BB D + Q_B — and the satellites never enter a dense (15+m)² product.
    fn predict_covariance(&mut self, dt_s: f64) -> Result<(), FilterError> {
        let n = self.n();
        if self.p.shape() != (n, n) {
            return Err(kalman::KalmanError::Dimension(format!("P {:?}, state {n}", self.p.shape())).into());
        }
        if self.phi.shape() != (n, n) {
            self.phi = DMatrix::zeros(n, n);
            self.q = DMatrix::zeros(n, n);
        }
        // The bias block writes its diagonal factors into Φ, Q (and decays its estimates).
        self.biases.predict(dt_s, &mut self.phi, &mut self.q);
        // If the IMU supplied nothing (dt 0 accumulated) the INS block stays Φ = I, Q = 0:
        // the gap guard decides whether that is acceptable.
        // Borrowed from the accumulator (reset at the end), not copied out.
        let (phi_i, q_i) = self.acc.finish(&self.cfg.imu, &self.w);
        // Kept for the GNSS step: the manoeuvre mode inflates this interval's inertial noise.
        self.q.fixed_view_mut::<N_INS, N_INS>(0, 0).copy_from(q_i);
        let mut p_ii: Mat15 = self.p.fixed_view::<N_INS, N_INS>(0, 0).into_owned();
        // Φ_I P_II Φ_Iᵀ + Q_I over Φ_I's nonzeros, bit for bit the dense product.
        discretization::propagate(phi_i, &mut p_ii, q_i);
        self.p.fixed_view_mut::<N_INS, N_INS>(0, 0).copy_from(&p_ii);
        for j in N_INS..n {
            let d_j = self.phi[(j, j)];
            let col: SVector<f64, N_INS> = self.p.fixed_view::<N_INS, 1>(0, j).into_owned();
            let col = phi_i * col * d_j;
            self.p.fixed_view_mut::<N_INS, 1>(0, j).copy_from(&col);
            self.p.fixed_view_mut::<1, N_INS>(j, 0).copy_from(&col.transpose());
            for k in N_INS..n {
                self.p[(j, k)] *= d_j * self.phi[(k, k)];
            }
            self.p[(j, j)] += self.q[(j, j)];
        }
        self.acc.reset();
        kalman::symmetrize(&mut self.p);
        Ok(())
    }

    /// J_p P_II J_pᵀ, the antenna position's covariance, for J_p = [I, 0, −[(Ĉl)×], 0, 0], the
    /// position rows of [`Self::antenna_jacobian`], over J_p's nonzeros only. Each element is
    /// summed as nalgebra's product of the dense 3 × 15 rows summed it (3 rows are below its
    /// `matrixmultiply` threshold, so `gemv`: ascending state index, a multiply then an add),
    /// minus the terms with an exact-zero factor of J_p, which add nothing (up to the sign of
    /// an exact-zero sum): bit for bit the former `j.rows(0, 3) * P * j.rows(0, 3)ᵀ`, without
    /// the 6 × 15 Jacobian's allocation and 80 % of the multiply-adds (the lock monitor's input at
    /// every epoch).
    fn antenna_position_covariance(&self) -> Matrix3<f64> {
        let c = self.nav.att_ecef_from_body.to_rotation_matrix().into_inner();
        let s = -skew(&(c * self.cfg.lever_arm_b_m.0));
        let p = &self.p;
        // X = J_p P: row a is P's row POS + a, then s_ak times P's row ATT + k.
        let mut x = [[0.0; N_INS]; 3];
        for (a, row) in x.iter_mut().enumerate() {
            for (i, x_ai) in row.iter_mut().enumerate() {
                let mut acc = p[(POS + a, i)];
                for k in 0..3 {
                    let v = s[(a, k)];
                    if v != 0.0 {
                        acc += v * p[(ATT + k, i)];
                    }
                }
                *x_ai = acc;
            }
        }
        // X J_pᵀ, the same pattern on the right.
        Matrix3::from_fn(|a, b| {
            let mut acc = x[a][POS + b];
            for k in 0..3 {
                let v = s[(b, k)];
                if v != 0.0 {
                    acc += x[a][ATT + k] * v;
                }
            }
            acc
        })
    }

    /// The antenna at the nominal state, extrapolated by `lag_s`, and its Jacobian.
    fn antenna_prior(&self, lag_s: f64) -> AntennaPrior {
        let (pa, va) = self.antenna();
        AntennaPrior { pos_m: Ecef(pa.0 + va.0 * lag_s), vel_m_s: va, jacobian: self.antenna_jacobian() }
    }

    /// The land-vehicle constraints at the GNSS epoch (Shin, *Estimation Techniques for
    /// Low-Cost Inertial Navigation*, UCGE 20219, 2005, §5.3; Godha & Cannon, GPS Solutions
    /// 2007): at rest (the IMU stationarity detector and a filter speed below
    /// `zupt_max_speed_m_s`) a zero-velocity update, v = 0 with σ
    /// `zupt_sigma_m_s`; moving faster than `nhc_min_speed_m_s`, the non-holonomic constraint
    /// that a car does not slide sideways or leave the road: the body-frame lateral and
    /// vertical velocity of the constraint point (the rear axle's centre, at
    /// `nhc_lever_arm_b_m` from the IMU) are 0 with σ `nhc_sigma_m_s` (it covers slip and
    /// suspension travel). With v_c = Ĉᵀ v + ω_eb × l_c, C = (I + [ε×]) Ĉ and
    /// ω_eb = ω̃_ib − b_g − Cᵀ ω_ie: δv_c = Ĉᵀ δv + Ĉᵀ [v̂×] ε + [l_c×] δb_g (v_c is the
    /// predicted odometer/NHC velocity of the i2Nav group's KF-GINS-Matlab `ODONHCUpdate.m`
    /// with the vehicle frame along the body axes; the attitude term of Cᵀ ω_ie, 7e-5 m/s per
    /// metre of lever arm, is left out). Applied after the GNSS update, fed back like it.
    fn vehicle_constraints(&mut self) -> Result<(), FilterError> {
        let n = self.n();
        let v = self.nav.vel_m_s.0;
        let c = self.nav.att_ecef_from_body.to_rotation_matrix().into_inner();
        // The IMU detector alone cannot tell rest from cruising at constant velocity (neither
        // rotates nor accelerates): rest also needs the filter's own, Doppler-aided speed below
        // `zupt_max_speed_m_s` (a car creeping to a stop at constant deceleration fools the
        // IMU detector too).
        // The cheap tests first: whether the ZUPT is on at all (it is off by default), then
        // the speed (one norm), and only then the detector's pass over its window (12 k
        // instructions an epoch, the ins_epoch bench): all pure, so the order changes nothing
        // but the cost.
        let zupt = self.cfg.zupt_sigma_m_s > 0.0
            && v.norm() < self.cfg.zupt_max_speed_m_s
            && self.detector.is_stationary();
        let (dz, h, sigma) = if zupt {
            let mut h = DMatrix::zeros(3, n);
            for k in 0..3 {
                h[(k, VEL + k)] = 1.0;
            }
            (DVector::from_iterator(3, (-v).iter().copied()), h, self.cfg.zupt_sigma_m_s)
        } else if self.cfg.nhc_sigma_m_s > 0.0
            && v.norm() > self.cfg.nhc_min_speed_m_s
            && self.heading_free.is_none()
        {
            let ct = c.transpose();
            let l_c = self.cfg.nhc_lever_arm_b_m.0;
            let omega_eb = self.last_omega_ib_b - ct * earth_rate_ecef_rad_s().0;
            let v_b = ct * v + omega_eb.cross(&l_c);
            let h_att = ct * skew(&v);
            let h_bg = skew(&l_c);
            let mut h = DMatrix::zeros(2, n);
            for (r, axis) in [1usize, 2].iter().enumerate() {
                for k in 0..3 {
                    h[(r, VEL + k)] = ct[(*axis, k)];
                    h[(r, ATT + k)] = h_att[(*axis, k)];
                    h[(r, BG + k)] = h_bg[(*axis, k)];
                }
            }
            (DVector::from_vec(vec![-v_b.y, -v_b.z]), h, self.cfg.nhc_sigma_m_s)
        } else {
            return Ok(());
        };
        let r = DMatrix::identity(dz.len(), dz.len()) * sigma * sigma;
        let (dx, _) = kalman::update_constraint(&mut self.p, &dz, &h, &r, &mut self.ws)?;
        self.inject(&dx);
        Ok(())
    }

    /// Inject δx into the nominal state (closed loop) — the error state is then zero.
    fn inject(&mut self, dx: &DVector<f64>) {
        self.nav.pos_m.0 += dx.fixed_rows::<3>(POS);
        self.nav.vel_m_s.0 += dx.fixed_rows::<3>(VEL);
        let eps: Vector3<f64> = dx.fixed_rows::<3>(ATT).into_owned();
        self.nav.att_ecef_from_body = UnitQuaternion::from_scaled_axis(eps) * self.nav.att_ecef_from_body;
        self.ba += dx.fixed_rows::<3>(BA);
        self.bg += dx.fixed_rows::<3>(BG);
        self.biases.apply(dx);
    }

    /// The shared GNSS step, then the closed-loop injection.
    pub(super) fn update(
        &mut self,
        epoch: &GnssEpoch,
        lag_s: f64,
        adapt: bool,
    ) -> Result<GnssUpdate, FilterError> {
        let antenna = self.antenna_prior(lag_s);
        // The 15 inertial states' IMU noise is what a dynamics mismatch inflates.
        let upd = gnss_step::update_with_process_noise(
            epoch,
            &antenna,
            &mut self.biases,
            &mut self.p,
            &self.cfg.step,
            (&self.q, N_INS, adapt),
            &mut self.mode,
            &mut self.ws,
        )?;
        if let Some(out) = &upd.outcome {
            self.inject(&out.dx);
        }
        Ok(upd)
    }

    pub(super) fn check_health(&mut self) -> Result<(), Divergence> {
        let nav_vals = self
            .nav
            .pos_m
            .iter()
            .chain(self.nav.vel_m_s.iter())
            .chain(self.nav.att_ecef_from_body.coords.iter())
            .chain(self.ba.iter())
            .chain(self.bg.iter())
            .chain(self.biases.estimates().iter());
        if let Some(index) = nav_vals.enumerate().find(|(_, v)| !v.is_finite()).map(|(i, _)| i) {
            return Err(Divergence::NonFiniteState { index });
        }
        if !self.ws.is_positive_definite(&self.p) {
            return Err(Divergence::CovarianceNotPositiveDefinite);
        }
        Ok(())
    }

    pub(super) fn solution(
        &self,
        t: GpsTime,
        status: SolutionStatus,
        reinit: Option<Divergence>,
        upd: GnssUpdate,
    ) -> Solution {
        let GnssUpdate { pivot, counts, outcome: out, .. } = upd;
        let (pa, va) = self.antenna();
        let j = self.antenna_jacobian();
        let c = &j * self.p.view((0, 0), (N_INS, N_INS)) * j.transpose();
        let cov = Matrix6::from_fn(|a, b| 0.5 * (c[(a, b)] + c[(b, a)]));
        let (innovations, innovation_cov, innovation_labels, nis) = match out {
            Some(o) if !o.labels.is_empty() => (o.innovations, o.s, o.labels, Some(o.nis)),
            _ => (DVector::zeros(0), DMatrix::zeros(0, 0), Vec::new(), None),
        };
        let status = if status == SolutionStatus::Updated && counts.used() == 0 {
            SolutionStatus::Predicted
        } else {
            status
        };
        Solution {
            t,
            pos_m: pa,
            vel_m_s: va,
            cov_pos_vel: cov,
            status,
            reinit,
            pivot,
            counts,
            innovations,
            innovation_cov,
            innovation_labels,
            nis,
        }
    }

    /// The lock monitor at this epoch ([`gnss_step::LockMonitor`]): on a release, move the
    /// position by the fixes' robust offset, give it that offset's covariance (uncorrelated
    /// with the other states: the old correlations describe the locked state), and put the
    /// bias states back to their priors, since they had absorbed the offset. Attitude,
    /// velocity and the IMU biases are kept: the Doppler rows kept them observed.
    fn watch_lock(
        &mut self,
        epoch: &GnssEpoch,
        counts: &crate::navigation::filter::MeasurementCounts,
    ) -> Option<Divergence> {
        self.lock.as_ref()?;
        // Shared with the other filters of a replay that ask for the same fix of this epoch.
        let fix = shared_position_fix(epoch, &self.cfg.lsq).ok()?;
        let pa = self.nav.antenna_position_m(&self.cfg.lever_arm_b_m);
        let c = self.antenna_position_covariance();
        let cov = Matrix3::from_fn(|a, b| 0.5 * (c[(a, b)] + c[(b, a)]));
        let rel = self.lock.as_mut()?.observe(&fix, &pa, &cov, counts)?;
        self.nav.pos_m.0 += rel.offset_m;
        let divergence = rel.reset_covariance(&mut self.p, POS, &mut self.biases);
        self.guard.reset();
        Some(divergence)
    }

    /// Signed time from the nominal state to the epoch (0 when aligned).
    pub(super) fn imu_lag_s(&self, t: GpsTime) -> f64 {
        if self.acc.dt_s == 0.0 && self.nav.t != t && self.last_imu_t.is_none() {
            return 0.0;
        }
        t.seconds_since(self.nav.t)
    }
}

impl RoverFilter for InsFilter {
    fn name(&self) -> &'static str {
        "INS"
    }

    fn process_gnss(&mut self, epoch: &GnssEpoch) -> Result<Solution, FilterError> {
        if let Some(prev) = self.last_gnss_t {
            if epoch.t <= prev {
                return Err(FilterError::TimeNotIncreasing { previous: prev, t: epoch.t });
            }
        }
        if !self.running {
            return self.align_epoch(epoch, None);
        }
        let prev = self.last_gnss_t.unwrap_or(epoch.t);
        let dt = epoch.t.seconds_since(prev);
        let lag = self.imu_lag_s(epoch.t);
        if dt > self.cfg.max_gap_s {
            return self.restart(epoch, Divergence::Gap { gap_s: dt });
        }
        if lag.abs() > self.cfg.max_imu_lag_s {
            // The IMU did not reach this epoch: inertial propagation is missing.
            return self.restart(epoch, Divergence::Gap { gap_s: lag.abs() });
        }
        if let Some(d) = self.imu_fault.take() {
            return self.restart(epoch, d);
        }
        self.last_gnss_t = Some(epoch.t);
        self.biases.refresh(epoch, self.cfg.drop_after_s, &mut self.p);
        let step = self
            .predict_covariance(dt)
            .map(|_| self.heading_free_predict(dt))
            .and_then(|_| self.update(epoch, lag, true))
            .and_then(|upd| self.vehicle_constraints().map(|_| upd));
        let result = match step {
            Ok(r) => self.check_health().map(|_| r),
            Err(FilterError::Kalman(k)) => Err(Divergence::Kalman(k)),
            Err(e) => return Err(e),
        };
        match result {
            Ok(upd) => {
                self.fix_free_heading();
                if let Some(d) = self.guard.observe(&upd.counts) {
                    return self.restart(epoch, d);
                }
                let released = self.watch_lock(epoch, &upd.counts);
                Ok(self.solution(epoch.t, SolutionStatus::Updated, released, upd))
            }
            Err(d) => self.restart(epoch, d),
        }
    }

    fn process_imu(
        &mut self,
        t: GpsTime,
        specific_force_b_m_s2: &Body,
        angular_rate_b_rad_s: &Body,
    ) -> Result<(), FilterError> {
        let dt = match self.last_imu_t {
            Some(prev) => t.seconds_since(prev),
            None => self.cfg.imu_dt_s,
        };
        if dt <= 0.0 {
            return Err(FilterError::TimeNotIncreasing { previous: self.last_imu_t.unwrap_or(t), t });
        }
        let s = ImuSample::from_rates(t, dt, *angular_rate_b_rad_s, *specific_force_b_m_s2);
        self.process_imu_sample(&s)
    }

    fn is_initialized(&self) -> bool {
        self.running
    }

    fn reset(&mut self) {
        self.running = false;
        self.provisional = None;
        self.heading_free = None;
        self.detector.clear();
        self.leveller.clear();
        self.mech.reset();
        self.acc.reset();
        self.biases.clear();
        self.p = DMatrix::zeros(N_INS, N_INS);
        self.ba = Vector3::zeros();
        self.bg = Vector3::zeros();
        self.guard.reset();
        self.imu_fault = None;
        self.consensus.clear();
        if let Some(lock) = self.lock.as_mut() {
            lock.clear();
        }
    }
}

#[cfg(test)]
mod finite_tests {
    use super::all_finite;

    /// The product test agrees with `is_finite` on every kind of value, in every position.
    #[test]
    fn all_finite_agrees_with_is_finite() {
        let kinds = [
            0.0,
            -0.0,
            1.5,
            -3e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for (i, &x) in kinds.iter().enumerate() {
            for pos in 0..3 {
                let mut v = [1.0, -2.0, 0.25];
                v[pos] = x;
                assert_eq!(all_finite(&v), v.iter().all(|y| y.is_finite()), "kind {i} at {pos}");
            }
        }
        assert!(all_finite(&[f64::MAX, -f64::MAX, f64::MAX]));
    }
}
