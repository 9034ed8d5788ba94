//! A scenario simulated once: the world's epochs, the base station's messages of both
//! correction kinds, and the rover's IMU record.

use super::RunError;
use crate::scenario::ScenarioFile;
use estimator::models::atmosphere::{klobuchar_l1_delay_m, KlobucharParams, TropoSite};
use estimator::models::ephemeris::{BroadcastEphemeris, EphemerisStore};
use estimator::navigation::corrections::{BaseStation, CorrectionConfig, CorrectionKind, CorrectionMessage};
use estimator::navigation::filter::ins::mechanization::ImuSample;
use estimator::types::frames::{Ecef, Geodetic};
use estimator::types::observation::ObservationEpoch;
use estimator::types::time::GpsTime;
use sim::imu::ImuSimulator;
use sim::scenario::Scenario;
use sim::trajectory::Trajectory;
use sim::world::{World, WorldEpoch};
use std::collections::HashMap;

/// Everything simulated once per scenario: the world's epochs and the base station's
/// messages of both kinds at every publication.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// First epoch.
    pub start: GpsTime,
    /// The world's output, epoch by epoch.
    pub epochs: Vec<WorldEpoch>,
    /// Broadcast ionosphere coefficients (what every receiver knows).
    pub klobuchar: KlobucharParams,
    /// Published messages per kind, indexed like `epochs` (empty between publications).
    pub messages: HashMap<CorrectionKind, Vec<Vec<CorrectionMessage>>>,
    /// The correction configuration used by the base.
    pub corrections: CorrectionConfig,
}

/// The broadcast Klobuchar model as a delay function of (time, receiver, azimuth, elevation).
pub(super) fn klobuchar_model(p: KlobucharParams) -> impl Fn(GpsTime, &Geodetic, f64, f64) -> f64 {
    move |t, rx, az, el| klobuchar_l1_delay_m(&p, t, rx, az, el)
}

/// The base station as every run drives it: its own ephemeris store (what its receiver
/// decoded), the broadcast Klobuchar model for its carrier smoothing, the standard
/// troposphere; at each publication the messages of both correction kinds, so the line fit
/// and the RTCM baseline are compared on identical data.
#[derive(Debug)]
pub struct BasePublisher {
    base: BaseStation,
    ephs: EphemerisStore,
    klobuchar: KlobucharParams,
    kind: CorrectionKind,
    only: Option<CorrectionKind>,
    /// The base's troposphere site (standard atmosphere, zenith delays), built once: the
    /// base asks for every satellite from its one position.
    tropo_site: (Geodetic, TropoSite),
}

/// What one base epoch published, per kind (both empty between publications).
pub type Published = [(CorrectionKind, Vec<CorrectionMessage>); 2];

impl BasePublisher {
    /// A base at its surveyed `pos_m` with `corrections`, publishing both kinds.
    pub fn new(
        pos_m: Ecef,
        corrections: CorrectionConfig,
        klobuchar: KlobucharParams,
        t: GpsTime,
    ) -> Result<Self, RunError> {
        let kind = corrections.kind();
        let base = BaseStation::new(pos_m, corrections).map_err(|source| RunError::Base { t, source })?;
        let geo = pos_m.to_geodetic();
        let tropo_site = (geo, TropoSite::new(&geo));
        Ok(Self { base, ephs: EphemerisStore::new(), klobuchar, kind, only: None, tropo_site })
    }

    /// Publish only `kind` (the other stays empty): a run that uses one kind need not fit
    /// the other.
    pub fn only(mut self, kind: CorrectionKind) -> Self {
        self.only = Some(kind);
        self
    }

    /// Take the navigation records `nav` first received now, process `obs`, return what was
    /// published.
    pub fn epoch(
        &mut self,
        obs: &ObservationEpoch,
        nav: &[BroadcastEphemeris],
    ) -> Result<Published, RunError> {
        for n in nav {
            self.ephs.insert(n.clone());
        }
        let iono = klobuchar_model(self.klobuchar);
        // `tropo_slant_delay_m` bit for bit (TropoSite's contract), without rebuilding the site.
        let (site_geo, site) = self.tropo_site;
        let tropo = move |_t: GpsTime, rx: &Geodetic, el: f64| {
            if *rx == site_geo {
                site.slant_delay_m(el, 0.0)
            } else {
                estimator::models::atmosphere::tropo_slant_delay_m(rx, el)
            }
        };
        let report = self
            .base
            .process_epoch(obs, &self.ephs, &iono, &tropo)
            .map_err(|source| RunError::Base { t: obs.t, source })?;
        let published = !report.messages.is_empty();
        let kind = self.kind;
        let mut out: Published = [(CorrectionKind::LineFit, Vec::new()), (CorrectionKind::Rtcm, Vec::new())];
        let mut own = Some(report.messages);
        for (k, msgs) in out.iter_mut() {
            if !published || self.only.is_some_and(|o| o != *k) {
                continue;
            }
            *msgs = if *k == kind { own.take().unwrap_or_default() } else { self.base.build_messages(*k) };
        }
        Ok(out)
    }
}

impl Dataset {
    /// Run the world to its end and the base station on its observations.
    pub fn simulate(world: World, corrections: CorrectionConfig) -> Result<Self, RunError> {
        Self::simulate_publishing(world, corrections, None)
    }

    /// [`Dataset::simulate`], the messages of `only` kind when it is given: a run that
    /// replays one kind need not fit the other (the RTCM fits nobody replays were 1.4 % of
    /// `dgnss run`'s instructions). The other kind is absent, not empty, so replaying it is
    /// [`RunError::MissingCorrections`]; the base station's state, and so the kept kind's
    /// messages, are the same either way (its fits of the other kind only read it).
    pub fn simulate_publishing(
        world: World,
        corrections: CorrectionConfig,
        only: Option<CorrectionKind>,
    ) -> Result<Self, RunError> {
        let klobuchar = world.klobuchar();
        let base_pos = world.config().base_site.to_ecef();
        let start = world.config().start;
        let mut base = BasePublisher::new(base_pos, corrections.clone(), klobuchar, start)?;
        if let Some(kind) = only {
            base = base.only(kind);
        }
        let mut epochs = Vec::new();
        let mut messages: HashMap<CorrectionKind, Vec<Vec<CorrectionMessage>>> = HashMap::new();
        for ep in world {
            for (kind, msgs) in base.epoch(&ep.base, &ep.nav)? {
                if only.is_none_or(|o| o == kind) {
                    messages.entry(kind).or_default().push(msgs);
                }
            }
            epochs.push(ep);
        }
        Ok(Self { start, epochs, klobuchar, messages, corrections })
    }

    /// Seconds since the first epoch.
    pub fn elapsed_s(&self, t: GpsTime) -> f64 {
        t.seconds_since(self.start)
    }

    /// How many epochs lie in an analysed span starting at `from_s` (t > `from_s`, as
    /// [`crate::report::analysed`] counts): what a filter solving every epoch would report.
    pub fn epochs_after(&self, from_s: f64) -> usize {
        self.epochs.iter().filter(|e| self.elapsed_s(e.t) > from_s).count()
    }
}

/// A scenario simulated once: the world + base station data set and the rover's measured
/// IMU samples.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The scenario.
    pub scenario: ScenarioFile,
    /// World epochs and correction messages.
    pub dataset: Dataset,
    /// Measured IMU samples (interval increments, body axes), time ordered; shared by every
    /// INS of a sweep without a copy.
    pub imu: std::sync::Arc<[ImuSample]>,
}

/// Simulate `sc`: its world ([`World::from_scenario`]: the antenna at the scenario's lever
/// arm from the car's IMU point), base station, and the IMU record along the same trajectory.
pub fn prepare(sc: &ScenarioFile) -> Result<Prepared, RunError> {
    prepare_in(sc, World::from_scenario(sc)?)
}

/// [`prepare`] with the base's messages of one `kind` only
/// ([`Dataset::simulate_publishing`]): what a run replaying that kind alone needs.
pub fn prepare_publishing(sc: &ScenarioFile, kind: CorrectionKind) -> Result<Prepared, RunError> {
    prepare_world(sc, World::from_scenario(sc)?, Some(kind))
}

/// [`prepare`] on a world the caller built from `sc` with a setting the scenario file does
/// not carry (a test's rover-only elevation mask): the same visibility check, IMU record and
/// base station.
pub fn prepare_in(sc: &ScenarioFile, world: World) -> Result<Prepared, RunError> {
    prepare_world(sc, world, None)
}

fn prepare_world(
    sc: &ScenarioFile,
    world: World,
    only: Option<CorrectionKind>,
) -> Result<Prepared, RunError> {
    // A sky without a fix anywhere would only end in "no epochs to summarize": name the mask.
    sc.check_visibility(world.ephemerides()).map_err(RunError::Visibility)?;
    // The IMU record (its own stream, along the world's trajectory) and the world with its
    // base station share nothing but the trajectory, and each is about half the simulation:
    // the record is made on a thread of its own while the world runs (as `process` runs its
    // stages), the same data, since each draws only from its own streams.
    let traj = world.shared_rover_trajectory();
    let corrections = sc.corrections().clone();
    let (imu, dataset) = std::thread::scope(|scope| {
        let imu = scope.spawn(|| rover_imu(sc, &*traj));
        let dataset = Dataset::simulate_publishing(world, corrections, only);
        (imu.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)), dataset)
    });
    // The IMU's error first, as when the record was made before the world ran.
    let imu = imu?;
    Ok(Prepared { scenario: sc.clone(), dataset: dataset?, imu })
}

/// The rover's measured IMU record along `traj` (the IMU-point trajectory), from the
/// scenario's own stream `"imu/rover"`, made in place in the slice the filters share.
fn rover_imu(sc: &Scenario, traj: &dyn Trajectory) -> Result<std::sync::Arc<[ImuSample]>, RunError> {
    let rng = sim::rng::stream(sc.seed, "imu/rover");
    let mut imu_sim = ImuSimulator::new(traj, &sc.imu.spec, sc.time.imu_rate_hz, rng)?;
    // The record stops with the scenario (the route's own span may be longer): one interval
    // past the last GNSS epoch covers the INS's propagation to it. The scenario's validation
    // bounds the count (`MAX_IMU_SAMPLES`).
    let end = sc.time.start.add_seconds(sc.time.duration_s + 1.0 / sc.time.imu_rate_hz);
    let imu = imu_sim.measured_until(end);
    // An IMU outage (`[faults] imu_gap`): the samples whose interval ends inside it are lost.
    Ok(match sc.faults.imu_gap {
        Some(gap) => {
            imu.iter().filter(|s| !gap.contains(s.t.seconds_since(sc.time.start))).copied().collect()
        }
        None => imu,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The IMU record ends with the scenario, not with the (longer) street route.
    #[test]
    fn imu_record_stops_with_the_scenario() {
        let sc = crate::run::load_scenario(None).expect("built-in scenario").scenario;
        let sc = sc.edit_world(|w| w.time.duration_s = 60.0).expect("a 60 s run");
        let p = prepare(&sc).expect("prepare");
        let dt_s = 1.0 / sc.time.imu_rate_hz;
        let end = sc.time.start.add_seconds(sc.time.duration_s);
        let last = p.imu.last().expect("samples").t.seconds_since(end);
        assert!((-dt_s..=dt_s + 1e-9).contains(&last), "last sample {last} s after the end");
        let first = p.imu[0].t;
        let expected = (end.seconds_since(first) / dt_s).round() as usize + 1;
        assert!(p.imu.len().abs_diff(expected) <= 1, "{} samples, expected {expected}", p.imu.len());
    }

    /// Publishing one kind keeps that kind's messages, the world and the IMU record as they
    /// are with both, and leaves the other kind absent (a replay of it is refused).
    #[test]
    fn publishing_one_kind_keeps_its_messages_and_drops_the_other() {
        let sc = crate::run::load_scenario(None).expect("built-in scenario").scenario;
        let sc = sc.edit_world(|w| w.time.duration_s = 120.0).expect("a 120 s run");
        let both = prepare(&sc).expect("prepare");
        for kind in [CorrectionKind::LineFit, CorrectionKind::Rtcm] {
            let one = prepare_publishing(&sc, kind).expect("prepare one kind");
            let published = one.dataset.messages.get(&kind).expect("the kind kept");
            assert_eq!(Some(published), both.dataset.messages.get(&kind), "{kind:?}");
            assert!(published.iter().any(|m| !m.is_empty()), "{kind:?}: nothing published");
            assert_eq!(one.dataset.messages.len(), 1, "{kind:?}: the other kind is absent");
            assert_eq!(one.dataset.epochs, both.dataset.epochs);
            assert_eq!(one.imu, both.imu);
        }
    }
}
