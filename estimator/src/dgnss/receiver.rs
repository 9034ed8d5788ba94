//! The rover receiver's own processing of one epoch, the same for simulated and recorded data:
//! from raw observations, the corrections it holds and the broadcast ephemerides to the
//! [`GnssEpoch`] of DGNSS-compensated measurements the filters consume.
//!
//! The reception time needs the receiver clock b (t_rx = t_tag − b), and the satellite
//! positions at transmission, the light time and Klobuchar need an approximate receiver
//! position; neither is known from truth. So the receiver keeps its latest single-epoch
//! least-squares fix ([`crate::lsq`]) and iterates: compensate with the current guess, fix,
//! and repeat once if the fix moved the clock by more than 100 ns or the position by more than
//! 100 m (an error δb moves the satellites by up to ~800 m/s · δb along the line of sight).
//! The first guess is the Earth's centre with a zero clock. The clock the fix estimates is the
//! rover clock minus the base clock (the corrections carry the base's), which only shifts the
//! reception time by the base clock's microseconds: millimetres.
//!
//! Limitations: GPS L1 only; an epoch whose fix fails keeps the previous guess.

use super::rover::RoverCorrector;
use super::IonoModel;
use crate::ddiff::{GnssEpoch, NoiseModel};
use crate::ephemeris::EphemerisStore;
use crate::frames::{Ecef, SPEED_OF_LIGHT_M_S};
use crate::lsq::{single_epoch_fix, LsqOptions};
use crate::observation::ObservationEpoch;

/// Convergence of the reception-time iteration: receiver clock change, s.
const CLOCK_TOLERANCE_S: f64 = 1e-7;
/// Convergence of the reception-time iteration: position change, m.
const POSITION_TOLERANCE_M: f64 = 100.0;

/// The rover's approximate position and clock, carried from epoch to epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoverReceiver {
    approx_pos_m: Ecef,
    clock_s: f64,
}

impl Default for RoverReceiver {
    fn default() -> Self {
        Self::new()
    }
}

impl RoverReceiver {
    /// A receiver that knows nothing yet (the Earth's centre, zero clock).
    pub fn new() -> Self {
        Self { approx_pos_m: Ecef::zeros(), clock_s: 0.0 }
    }

    /// The latest approximate position and receiver clock (s).
    pub fn approx(&self) -> (Ecef, f64) {
        (self.approx_pos_m, self.clock_s)
    }

    /// Compensate `obs` with the corrections `corrector` holds and the ephemerides `ephs`
    /// (each measurement's satellite state from the IODE of its correction), with the
    /// filters' assumed `noise` model. The epoch may hold no measurement (no correction yet):
    /// the filters then predict. `None` only if the loop did not run.
    pub fn epoch(
        &mut self,
        obs: &ObservationEpoch,
        corrector: &mut RoverCorrector,
        ephs: &EphemerisStore,
        iono: &impl IonoModel,
        noise: &NoiseModel,
    ) -> Option<GnssEpoch> {
        let lsq = LsqOptions { initial_pos_m: Some(self.approx_pos_m), ..Default::default() };
        let mut epoch = None;
        for _ in 0..2 {
            let comp = corrector.compensate(obs, ephs, iono, &self.approx_pos_m, self.clock_s);
            let t_rx = obs.t.add_seconds(-self.clock_s);
            let ge = comp.to_gnss_epoch(obs, t_rx, noise);
            let Ok(fix) = single_epoch_fix(&ge, &lsq) else {
                epoch = Some(ge);
                break;
            };
            let new_clock_s = fix.clock_m / SPEED_OF_LIGHT_M_S;
            let converged = (new_clock_s - self.clock_s).abs() < CLOCK_TOLERANCE_S
                && (fix.pos_m.0 - self.approx_pos_m.0).norm() < POSITION_TOLERANCE_M;
            self.approx_pos_m = fix.pos_m;
            self.clock_s = new_clock_s;
            epoch = Some(ge);
            if converged {
                break;
            }
        }
        epoch
    }
}
