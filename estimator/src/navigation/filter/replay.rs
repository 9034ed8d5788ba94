//! Feeding a recorded IMU stream to a rover filter in step with its GNSS epochs.
//!
//! Experiment chains (and log replays of real data) deliver GNSS epochs one by one through
//! [`RoverFilter::process_gnss`]; [`ImuReplay`] wraps any filter with a time-ordered list
//! of IMU samples and, before each GNSS epoch at t, hands the filter every sample whose
//! interval ends at or before t + ½·(sample interval) — so the nominal inertial state ends
//! within half a sample of the epoch (the INS filter bridges that offset). Filters without
//! an IMU ignore the samples (the trait's default), so the same wrapper can carry every
//! filter of a comparison.
//!
//! The filters of one replay see the same epochs: [`shared_position_fix`] lets those that
//! need the same single-epoch fix (the lock monitors) compute it once per epoch.

use super::ins::mechanization::ImuSample;
use super::{FilterError, RoverFilter, Solution};
use crate::navigation::double_difference::GnssEpoch;
use crate::navigation::lsq::{single_epoch_position_fix_closed_form_start, LsqError, LsqOptions, PointFix};
use std::cell::RefCell;
use std::sync::Arc;

/// A filter plus the IMU samples it has not consumed yet (the record is shared: the INS of
/// every γ or latency of a sweep replays one copy).
#[derive(Debug, Clone)]
pub struct ImuReplay<F> {
    inner: F,
    samples: Arc<[ImuSample]>,
    next: usize,
}

impl<F: RoverFilter> ImuReplay<F> {
    /// Wrap `inner` with `samples` (sorted by time): a `Vec` or an already shared record.
    pub fn new(inner: F, samples: impl Into<Arc<[ImuSample]>>) -> Self {
        Self { inner, samples: samples.into(), next: 0 }
    }

    /// The wrapped filter.
    pub fn inner(&self) -> &F {
        &self.inner
    }

    /// Feed every sample ending by `t_limit`.
    fn feed_until(&mut self, epoch: &GnssEpoch) -> Result<(), FilterError> {
        while let Some(s) = self.samples.get(self.next) {
            if s.t.seconds_since(epoch.t) > 0.5 * s.dt_s {
                break;
            }
            self.inner.process_imu(s.t, &s.f_ib_b_m_s2(), &s.omega_ib_b_rad_s())?;
            self.next += 1;
        }
        Ok(())
    }
}

impl<F: RoverFilter> RoverFilter for ImuReplay<F> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn process_gnss(&mut self, epoch: &GnssEpoch) -> Result<Solution, FilterError> {
        self.feed_until(epoch)?;
        self.inner.process_gnss(epoch)
    }

    fn is_initialized(&self) -> bool {
        self.inner.is_initialized()
    }

    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// The lock monitors' single-epoch fix ([`single_epoch_position_fix_closed_form_start`]: the
/// Gauss–Newton from the closed-form solution, not the Earth's centre), remembered per thread
/// for the last (epoch, options): a pure function of the two, so every filter of one replay
/// that asks for it with the same options — the INS of every γ of an outlier draw — gets the
/// value the first one computed, bit for bit, instead of repeating the search over the
/// one- and two-satellite exclusions. The memo is keyed by the whole epoch and the options
/// compared as values, so a thread running another replay in between only costs a miss.
pub fn shared_position_fix(epoch: &GnssEpoch, opts: &LsqOptions) -> Result<PointFix, LsqError> {
    LAST.with(|last| {
        let mut last = last.borrow_mut();
        if let Some(m) = last.as_ref().filter(|m| m.opts == *opts && m.epoch == *epoch) {
            return m.fix.clone();
        }
        let fix = single_epoch_position_fix_closed_form_start(epoch, opts);
        remember(&mut last, epoch, opts, &fix);
        fix
    })
}

/// A GNSS epoch with the fix [`shared_position_fix`] would compute for it, computed ahead on
/// another thread (`dgnss process` forms it on the receiver's thread, while the filters are
/// busy with earlier epochs).
#[derive(Debug, Clone)]
pub struct EpochWithFix {
    epoch: GnssEpoch,
    fix: Option<(LsqOptions, Result<PointFix, LsqError>)>,
}

impl EpochWithFix {
    /// `epoch` and its fix with `opts`; with `None`, no fix (the filters compute their own).
    pub fn new(epoch: GnssEpoch, opts: Option<LsqOptions>) -> Self {
        let fix = opts.map(|o| (o, single_epoch_position_fix_closed_form_start(&epoch, &o)));
        Self { epoch, fix }
    }

    /// The epoch, its fix remembered on this thread: a filter asking [`shared_position_fix`]
    /// for it with the same options gets that fix (the same function of the same values, so
    /// the same bits); with other options, it computes its own.
    pub fn into_remembered(self) -> GnssEpoch {
        if let Some((opts, fix)) = &self.fix {
            LAST.with(|last| remember(&mut last.borrow_mut(), &self.epoch, opts, fix));
        }
        self.epoch
    }
}

thread_local! {
    static LAST: RefCell<Option<FixMemo>> = const { RefCell::new(None) };
}

fn remember(
    last: &mut Option<FixMemo>,
    epoch: &GnssEpoch,
    opts: &LsqOptions,
    fix: &Result<PointFix, LsqError>,
) {
    match last.as_mut() {
        // The epoch's vector is reused: no allocation per epoch once it is large enough.
        Some(m) => {
            m.epoch.t = epoch.t;
            m.epoch.meas.clear();
            m.epoch.meas.extend_from_slice(&epoch.meas);
            m.opts = *opts;
            m.fix = fix.clone();
        }
        None => *last = Some(FixMemo { epoch: epoch.clone(), opts: *opts, fix: fix.clone() }),
    }
}

/// The last fix [`shared_position_fix`] computed on a thread, with what it was computed from.
#[derive(Debug)]
struct FixMemo {
    epoch: GnssEpoch,
    opts: LsqOptions,
    fix: Result<PointFix, LsqError>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::double_difference::CompensatedMeasurement;
    use crate::types::frames::{Ecef, Geodetic};
    use crate::types::time::GpsTime;

    /// Nine satellites with a 12 m and a 3 m outlier (so the fix searches its exclusions),
    /// `shift_m` added to every pseudorange.
    fn epoch(tow_s: f64, shift_m: f64) -> GnssEpoch {
        let site = Geodetic::from_deg(33.97, -117.33, 250.0);
        let p0 = site.to_ecef();
        let mut azel = crate::navigation::test_sky::AZEL_DEG.to_vec();
        azel.push((130.0, 15.0));
        let outliers = [12.0, 3.0];
        let meas = crate::navigation::test_sky::satellites_around(&site, &azel)
            .into_iter()
            .enumerate()
            .map(|(i, (sat, sp, e))| CompensatedMeasurement {
                sat,
                pseudorange_m: (p0.0 - sp.0).norm()
                    + 50.0
                    + shift_m
                    + outliers.get(i).copied().unwrap_or(0.0),
                range_rate_m_s: None,
                sat_pos_m: sp,
                sat_vel_m_s: Ecef::zeros(),
                el_rad: e,
                cn0_dbhz: None,
                sigma_pr_m: 0.5,
                sigma_rr_m_s: 0.05,
                correction_age_s: None,
            })
            .collect();
        GnssEpoch { t: GpsTime::from_week_tow(2100, tow_s), meas }
    }

    /// The shared fix is the direct one (`Debug` text equal, every digit), whether it was
    /// computed now or remembered, and a change of the epoch (its time alone, or one
    /// pseudorange) or of the options is computed afresh, not served from the memo.
    #[test]
    fn shared_fix_equals_the_direct_one_and_follows_epoch_and_options() {
        let direct = |e: &GnssEpoch, o: &LsqOptions| {
            format!("{:?}", single_epoch_position_fix_closed_form_start(e, o))
        };
        let shared = |e: &GnssEpoch, o: &LsqOptions| format!("{:?}", shared_position_fix(e, o));
        let opts = LsqOptions::default();
        let moved = LsqOptions { initial_pos_m: Some(Ecef::zeros()), extra_pr_sigma_m: 2.0, ..opts };
        let a = epoch(0.0, 0.0);
        let later = epoch(1.0, 0.0);
        let shifted = epoch(0.0, 0.25);
        let mut one_row = a.clone();
        one_row.meas[4].pseudorange_m += 1.0;
        for _ in 0..2 {
            for (e, o) in [
                (&a, &opts),
                (&a, &opts),
                (&a, &moved),
                (&later, &opts),
                (&shifted, &opts),
                (&one_row, &opts),
            ] {
                assert_eq!(shared(e, o), direct(e, o));
            }
        }
        // The three epochs' fixes differ, so a stale memo would have been caught above.
        assert_ne!(direct(&a, &opts), direct(&later, &opts));
        assert_ne!(direct(&a, &opts), direct(&shifted, &opts));
        assert_ne!(direct(&a, &opts), direct(&one_row, &opts));
        assert_ne!(direct(&a, &opts), direct(&a, &moved));
    }
}
