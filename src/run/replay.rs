//! The chain behind every run, on simulated and recorded data alike: base publications go
//! through the run's channel, the rover corrector and receiver form each GNSS epoch, every
//! filter processes it, and each solution is scored against the truth where there is one.

use super::dataset::klobuchar_model;
use super::{AntennaTruth, Dataset, EpochRecord, Fix, RunError, RunRecords, RunSpec, Scorer};
use estimator::models::atmosphere::KlobucharParams;
use estimator::models::ephemeris::{BroadcastEphemeris, EphemerisStore};
use estimator::navigation::corrections::{
    CorrectionConfig, CorrectionMessage, DropCounts, RoverCorrector, RoverReceiver,
};
use estimator::navigation::double_difference::GnssEpoch;
use estimator::navigation::filter::{FilterError, RoverFilter};
use estimator::types::frames::Ecef;
use estimator::types::observation::ObservationEpoch;
use estimator::types::time::GpsTime;
use sim::channel::Channel;

/// One rover epoch as the chain consumes it, from the simulator or from recorded files.
#[derive(Debug, Clone, Copy)]
pub struct RoverInput<'a> {
    /// What the rover receiver logged.
    pub obs: &'a ObservationEpoch,
    /// Navigation records first received with this epoch.
    pub nav: &'a [BroadcastEphemeris],
    /// The antenna's truth, where known.
    pub truth: Option<AntennaTruth>,
}

/// What the chain keeps besides the truth comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReplayOptions {
    /// Keep every solution ([`Fix`]) per filter (for solution files; costs memory).
    pub keep_fixes: bool,
}

/// The output of [`replay`]: the truth comparison, and the solutions when asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct Replayed {
    /// Per-filter truth comparison (empty where there is no truth).
    pub records: RunRecords,
    /// `fixes[f]`: filter f's solutions, when [`ReplayOptions::keep_fixes`].
    pub fixes: Vec<Vec<Fix>>,
}

/// The source-independent part of every run: what the rover knows before its first epoch.
#[derive(Debug, Clone, Copy)]
pub struct ReplaySetup<'a> {
    /// Origin of elapsed time (`t_s` of the records).
    pub start: GpsTime,
    /// Broadcast ionosphere coefficients.
    pub klobuchar: KlobucharParams,
    /// The correction configuration the base used (the rover's extrapolation limit).
    pub corrections: &'a CorrectionConfig,
}

/// Replay `data` through the channel of `spec` into every filter; records per filter.
pub fn run_rover(
    data: &Dataset,
    spec: &RunSpec,
    filters: &mut [Box<dyn RoverFilter + Send>],
) -> Result<RunRecords, RunError> {
    Ok(run_rover_with(data, spec, filters, ReplayOptions::default())?.records)
}

/// [`run_rover`] with the solutions kept when `options` ask for them.
pub fn run_rover_with(
    data: &Dataset,
    spec: &RunSpec,
    filters: &mut [Box<dyn RoverFilter + Send>],
    options: ReplayOptions,
) -> Result<Replayed, RunError> {
    let msgs = data.messages.get(&spec.kind).ok_or(RunError::MissingCorrections(spec.kind))?;
    let publications =
        data.epochs.iter().zip(msgs).filter(|(_, m)| !m.is_empty()).map(|(ep, m)| (ep.t, m.as_slice()));
    // Solutions are antenna positions; the world's `rover_truth` is the IMU reference point,
    // so the comparison is with the antenna truth.
    let inputs = data.epochs.iter().map(|ep| RoverInput {
        obs: &ep.rover,
        nav: &ep.nav,
        truth: Some(AntennaTruth { pos_m: ep.rover_antenna_pos_m, vel_m_s: Some(ep.rover_antenna_vel_m_s) }),
    });
    let setup = ReplaySetup { start: data.start, klobuchar: data.klobuchar, corrections: &data.corrections };
    replay(&setup, inputs, publications, spec, filters, options)
}

/// The chain behind every run, on simulated and recorded data alike: base publications
/// (time-ordered, stamped with their publication time) go through the channel of `spec`; at
/// each rover epoch the rover corrector takes what has arrived, the rover receiver forms its
/// GNSS epoch (with the run's §IX-A outliers, if any), and every filter processes it.
pub fn replay<'a>(
    setup: &ReplaySetup<'_>,
    inputs: impl IntoIterator<Item = RoverInput<'a>>,
    publications: impl IntoIterator<Item = (GpsTime, &'a [CorrectionMessage])>,
    spec: &RunSpec,
    filters: &mut [Box<dyn RoverFilter + Send>],
    options: ReplayOptions,
) -> Result<Replayed, RunError> {
    let mut publications = publications.into_iter().peekable();
    let mut front = RoverFront::new(setup, spec);
    let mut back = RoverBack::new(setup.start, filters.len(), options);
    for input in inputs {
        if let Some(gnss) = front.epoch(input.obs, input.nav, &mut publications) {
            back.epoch(filters, input.obs.t, input.truth, &gnss)?;
        }
    }
    Ok(back.finish(filters, front.counts()))
}

/// The rover's half of [`replay`] up to its GNSS epoch: the run's channel, the rover
/// corrector and the receiver. It never sees a filter, so it may run on a thread of its own
/// ahead of [`RoverBack`] (`dgnss process` does: the two halves cost about the same).
#[derive(Debug)]
pub struct RoverFront<'s> {
    spec: &'s RunSpec,
    klobuchar: KlobucharParams,
    channel: Channel<CorrectionMessage>,
    corrector: RoverCorrector,
    outlier_rng: rand_chacha::ChaCha8Rng,
    ephs: EphemerisStore,
    receiver: RoverReceiver,
}

impl<'s> RoverFront<'s> {
    /// The rover before its first epoch.
    pub fn new(setup: &ReplaySetup<'_>, spec: &'s RunSpec) -> Self {
        Self {
            spec,
            klobuchar: setup.klobuchar,
            channel: Channel::new(spec.channel.clone(), setup.start, spec.seed),
            corrector: RoverCorrector::new(spec.max_age_s)
                .with_max_extrapolation_ratio(setup.corrections.max_extrapolation_ratio())
                .with_rates_of(setup.corrections),
            outlier_rng: sim::rng::stream(spec.seed, "outliers/rover"),
            ephs: EphemerisStore::new(),
            receiver: RoverReceiver::new(),
        }
    }

    /// One rover epoch: the publications stamped up to its time tag go into the channel
    /// (taken from `publications`, time ordered), what has arrived goes to the corrector,
    /// `nav` to the ephemeris store; the receiver's GNSS epoch, if it forms one.
    pub fn epoch<M: AsRef<[CorrectionMessage]>>(
        &mut self,
        obs: &ObservationEpoch,
        nav: &[BroadcastEphemeris],
        publications: &mut std::iter::Peekable<impl Iterator<Item = (GpsTime, M)>>,
    ) -> Option<GnssEpoch> {
        let t = obs.t;
        while let Some((t_pub, msgs)) = publications.next_if(|(t_pub, _)| *t_pub <= t) {
            self.channel.send(t_pub, msgs.as_ref());
        }
        for m in self.channel.deliver_until(t) {
            self.corrector.receive(m);
        }
        for n in nav {
            self.ephs.insert(n.clone());
        }
        let mut drawn;
        let obs = match &self.spec.outliers {
            Some(model) => {
                drawn = obs.clone();
                let tracked: Vec<_> = drawn.obs.iter().map(|o| o.sat).collect();
                for (sat, v) in model.draw(&mut self.outlier_rng, &tracked) {
                    if let Some(o) = drawn.obs.iter_mut().find(|o| o.sat == sat) {
                        o.pseudorange_m += v;
                    }
                }
                &drawn
            }
            None => obs,
        };
        let iono = klobuchar_model(self.klobuchar);
        self.receiver.epoch(obs, &mut self.corrector, &self.ephs, &iono, &self.spec.noise)
    }

    /// The corrector's used and dropped corrections so far.
    pub fn counts(&self) -> DropCounts {
        self.corrector.counts()
    }
}

/// The filters' half of [`replay`]: every filter processes each GNSS epoch of
/// [`RoverFront`], each solution is scored against the truth where there is one.
#[derive(Debug)]
pub struct RoverBack {
    start: GpsTime,
    options: ReplayOptions,
    /// Scores against the first epoch's truth.
    scorer: Option<Scorer>,
    records: Vec<Vec<EpochRecord>>,
    fixes: Vec<Vec<Fix>>,
    skipped: Vec<usize>,
}

impl RoverBack {
    /// Before the first epoch of `n_filters` filters; `start` is the origin of `t_s`.
    pub fn new(start: GpsTime, n_filters: usize, options: ReplayOptions) -> Self {
        Self {
            start,
            options,
            scorer: None,
            records: vec![Vec::new(); n_filters],
            fixes: vec![Vec::new(); n_filters],
            skipped: vec![0; n_filters],
        }
    }

    /// Every filter on `gnss`, formed at the rover epoch tagged `t`; `truth` is the
    /// antenna's at this epoch, where known.
    pub fn epoch(
        &mut self,
        filters: &mut [Box<dyn RoverFilter + Send>],
        t: GpsTime,
        truth: Option<AntennaTruth>,
        gnss: &GnssEpoch,
    ) -> Result<(), RunError> {
        if self.scorer.is_none() {
            self.scorer = truth.map(|tr| Scorer::new(&tr.pos_m.to_geodetic()));
        }
        let t_s = t.seconds_since(self.start);
        let scored_truth = truth.zip(self.scorer.as_ref()).map(|(tr, scorer)| scorer.at(&tr));
        for (f, filter) in filters.iter_mut().enumerate() {
            match filter.process_gnss(gnss) {
                Ok(sol) => {
                    let fix = Fix {
                        t: sol.t,
                        pos_m: sol.pos_m,
                        vel_m_s: sol.vel_m_s,
                        cov_pos_vel: sol.cov_pos_vel,
                        counts: sol.counts,
                        sats_used: sol.counts.sats_usable,
                        correction_age_s: oldest_correction_s(gnss),
                        hdop: if self.options.keep_fixes { hdop(gnss, &sol.pos_m) } else { None },
                        nis: sol.nis.map(|n| (n, sol.innovations.len())),
                        reinit: sol.reinit.is_some(),
                    };
                    if let Some(truth) = &scored_truth {
                        self.records[f].push(truth.score(&fix, t_s));
                    }
                    if self.options.keep_fixes {
                        self.fixes[f].push(fix);
                    }
                }
                Err(e) if epoch_skippable(&e) => self.skipped[f] += 1,
                Err(e) => return Err(RunError::Filter { filter: filter.name(), t, source: e }),
            }
        }
        Ok(())
    }

    /// The run's records, with the corrector's `counts` from [`RoverFront::counts`].
    pub fn finish(self, filters: &[Box<dyn RoverFilter + Send>], counts: DropCounts) -> Replayed {
        let records = RunRecords {
            filters: filters.iter().map(|f| f.name().to_string()).collect(),
            records: self.records,
            corrections_dropped: counts.dropped(),
            corrections_used: counts.used,
            skipped_epochs: self.skipped,
            fault_spans_s: Vec::new(),
        };
        Replayed { records, fixes: self.fixes }
    }
}

/// HDOP = √(Q_NN + Q_EE), Q = (GᵀG)⁻¹ with rows [−uᵀ_NED, 1] per satellite of `gnss`
/// (Misra & Enge, *Global Positioning System*, 2nd ed., §6.1.2).
fn hdop(gnss: &GnssEpoch, pos_m: &Ecef) -> Option<f64> {
    let site = pos_m.to_geodetic();
    let mut gtg = nalgebra::Matrix4::<f64>::zeros();
    for m in &gnss.meas {
        let los = site.ned_from_ecef_vector(&Ecef(m.sat_pos_m.0 - pos_m.0));
        let u = los.0 / los.0.norm();
        let row = nalgebra::Vector4::new(-u.x, -u.y, -u.z, 1.0);
        gtg += row * row.transpose();
    }
    let q = gtg.try_inverse()?;
    let h = (q[(0, 0)] + q[(1, 1)]).sqrt();
    h.is_finite().then_some(h)
}

/// Age of the oldest correction applied in `gnss`, s.
fn oldest_correction_s(gnss: &GnssEpoch) -> Option<f64> {
    gnss.meas.iter().filter_map(|m| m.correction_age_s).reduce(f64::max)
}

/// Errors after which a filter simply has no solution at this epoch (too few satellites to
/// initialize, a divergence it could not recover from yet); anything else is a bug or bad
/// configuration and stops the run.
fn epoch_skippable(e: &FilterError) -> bool {
    matches!(
        e,
        FilterError::Initialization { .. }
            | FilterError::InitializationPending { .. }
            | FilterError::Aligning { .. }
            | FilterError::Diverged { .. }
            | FilterError::InitializationDiverged { .. }
            | FilterError::DoubleDifference(_)
    )
}
