//! A GPS L1 C/A receiver of the simulated world: its clock, its antenna environment
//! (multipath, elevation mask, street-canyon obstruction) and its tracking loops (thermal
//! noise), with one independent random stream per source.
//!
//! Observables formed from the truth (seed eq. (1), (3); RINEX 3.05 sign conventions, see
//! `estimator::types::observation`), with R the true geometric range (light time and Sagnac, true
//! orbit), b the receiver clock bias, dt^s the true satellite clock (incl. relativistic term and
//! −T_GD), I, T the true slant delays, M code multipath, η noise:
//!
//! - pseudorange  ρ = R + c(b − dt^s) + I + T + M + η_ρ;
//! - carrier      Φ = (R + c(b − dt^s) − I + T + M_φ + η_φ)/λ + N, N an integer drawn
//!   when the track starts (the phase grows with range, as the pseudorange, RINEX §5.2);
//!   the first observation of every track carries `loss_of_lock` (LLI bit 0, RINEX 3.05
//!   Table A3), since its ambiguity is new; within a track the PLL slips by half cycles and
//!   carries a half-cycle ambiguity after every (re)acquisition and slip
//!   ([`crate::errors::slips`], [`Receiver::carrier_events`]);
//! - Doppler      D = −(Ṙ + c(ḃ − ḋt^s))/λ + η_D (positive when the satellite approaches).
//!
//! The time tag is the receiver-clock reading t_rx; the signal is received at GPS time
//! t_rx − b.
//!
//! Limitations: no loss-of-lock hysteresis, no inter-channel biases; Doppler
//! omits the ionospheric and tropospheric rates (≲ 1 cm/s).

use crate::errors::clock::{ClockConfig, ClockRaw, ReceiverClock};
use crate::errors::merged;
use crate::errors::multipath::{Multipath, MultipathConfig};
use crate::errors::noise::{ThermalNoise, TrackingConfig, TrackingRaw};
use crate::errors::{non_negative, ParamError};
use crate::rng::stream;
use crate::validation::FieldError;
use estimator::types::observation::ReceiverRole;
use estimator::types::sat::{Constellation, SatId};
use estimator::types::time::GpsTime;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Configuration of one receiver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReceiverConfig {
    /// Oscillator.
    pub clock: ClockConfig,
    /// Antenna environment.
    pub multipath: MultipathConfig,
    /// Signal levels and tracking loops.
    pub tracking: TrackingConfig,
    /// Elevation mask, deg.
    pub elevation_mask_deg: f64,
}

impl ReceiverConfig {
    /// Survey-grade base station: OCXO, geodetic antenna, narrow correlator, 10° mask.
    pub fn base() -> Self {
        Self {
            clock: ClockConfig::ocxo(),
            multipath: MultipathConfig::base(),
            tracking: TrackingConfig::survey(),
            elevation_mask_deg: 10.0,
        }
    }

    /// u-blox M8T-class rover on a car: TCXO, patch antenna, 10° mask.
    pub fn rover() -> Self {
        Self {
            clock: ClockConfig::tcxo(),
            multipath: MultipathConfig::rover(),
            tracking: TrackingConfig::consumer(),
            elevation_mask_deg: 10.0,
        }
    }

    /// Check every field (names as in the scenario file).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.clock.validate()?;
        self.multipath.validate()?;
        self.tracking.validate()?;
        let m = non_negative("elevation_mask_deg", self.elevation_mask_deg)?;
        if m >= 90.0 {
            return Err(ParamError { field: "elevation_mask_deg", value: m, requirement: "< 90" });
        }
        Ok(())
    }
}

/// Street-canyon obstruction of the rover's sky: buildings on both sides of the street,
/// parallel to the vehicle's heading. A satellite at relative azimuth α from the heading is
/// blocked below el_min(α) = atan(tan θ · |sin α|), θ the elevation of the building tops
/// seen perpendicular to the street (a canyon of height H and width W has tan θ = 2H/W).
/// Along the street the view is open down to the elevation mask.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstructionConfig {
    /// Building-top elevation perpendicular to the street, deg (0 = open sky).
    pub canyon_elevation_deg: f64,
}

impl Default for ObstructionConfig {
    /// Open sky (the seed's street has low buildings and trees; a canyon is opt-in).
    fn default() -> Self {
        Self { canyon_elevation_deg: 0.0 }
    }
}

impl ObstructionConfig {
    /// Check every field (names as in the scenario file).
    pub fn validate(&self) -> Result<(), ParamError> {
        let v = non_negative("canyon_elevation_deg", self.canyon_elevation_deg)?;
        if v >= 90.0 {
            return Err(ParamError { field: "canyon_elevation_deg", value: v, requirement: "< 90" });
        }
        Ok(())
    }

    /// Lowest visible elevation at azimuth `az_rad` for a vehicle heading `heading_rad`, rad.
    pub fn min_elevation_rad(&self, az_rad: f64, heading_rad: f64) -> f64 {
        let t = self.canyon_elevation_deg.to_radians().tan();
        (t * (az_rad - heading_rad).sin().abs()).atan()
    }
}

crate::errors::raw_config!(
    /// `[obstruction]` as written (every key optional).
    ObstructionRaw for ObstructionConfig {
        /// Building-top elevation perpendicular to the street, deg.
        canyon_elevation_deg: f64,
    }
);

impl TryFrom<ObstructionRaw> for ObstructionConfig {
    type Error = FieldError;
    fn try_from(raw: ObstructionRaw) -> Result<Self, FieldError> {
        let c = raw.merge(Self::default());
        c.validate()?;
        Ok(c)
    }
}

/// `[noise]` as written: `[noise.base]`, `[noise.rover]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseRaw {
    /// Base receiver tracking (defaults: [`TrackingConfig::survey`]).
    pub base: Option<TrackingRaw>,
    /// Rover receiver tracking (defaults: [`TrackingConfig::consumer`]).
    pub rover: Option<TrackingRaw>,
}

/// Validated `[noise]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSection {
    /// Base receiver.
    pub base: TrackingConfig,
    /// Rover receiver.
    pub rover: TrackingConfig,
}

impl Default for NoiseSection {
    fn default() -> Self {
        Self { base: TrackingConfig::survey(), rover: TrackingConfig::consumer() }
    }
}

impl TryFrom<NoiseRaw> for NoiseSection {
    type Error = FieldError;
    fn try_from(raw: NoiseRaw) -> Result<Self, FieldError> {
        let d = Self::default();
        Ok(Self {
            base: merged(raw.base, d.base, "base", |r, d| r.merge(d), |c| c.validate())?,
            rover: merged(raw.rover, d.rover, "rover", |r, d| r.merge(d), |c| c.validate())?,
        })
    }
}

/// `[clocks]` as written: `[clocks.base]`, `[clocks.rover]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClocksRaw {
    /// Base oscillator (defaults: [`ClockConfig::ocxo`]).
    pub base: Option<ClockRaw>,
    /// Rover oscillator (defaults: [`ClockConfig::tcxo`]).
    pub rover: Option<ClockRaw>,
}

/// Validated `[clocks]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClocksSection {
    /// Base receiver.
    pub base: ClockConfig,
    /// Rover receiver.
    pub rover: ClockConfig,
}

impl Default for ClocksSection {
    fn default() -> Self {
        Self { base: ClockConfig::ocxo(), rover: ClockConfig::tcxo() }
    }
}

impl TryFrom<ClocksRaw> for ClocksSection {
    type Error = FieldError;
    fn try_from(raw: ClocksRaw) -> Result<Self, FieldError> {
        let d = Self::default();
        Ok(Self {
            base: merged(raw.base, d.base, "base", |r, d| r.merge(d), |c| c.validate())?,
            rover: merged(raw.rover, d.rover, "rover", |r, d| r.merge(d), |c| c.validate())?,
        })
    }
}

/// Per receiver–satellite random state.
#[derive(Debug, Clone)]
pub(crate) struct PairState {
    pub(crate) multipath: Multipath,
    mp_rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
    amb_rng: ChaCha8Rng,
    slip_rng: ChaCha8Rng,
    /// Integer ambiguity of the current track, if tracked at the previous epoch.
    pub(crate) ambiguity_cycles: Option<i64>,
    /// The carrier of the current track carries an extra half cycle (Costas 180° ambiguity).
    half_cycle: bool,
    /// While the half cycle is unresolved: the time of the telemetry preamble that resolves it.
    half_cycle_resolved_at: Option<GpsTime>,
}

/// What happened to one satellite's carrier at one epoch ([`Receiver::carrier_events`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CarrierEvents {
    /// Integer ambiguity, cycles.
    pub ambiguity_cycles: i64,
    /// The carrier carries an extra half cycle: Φ = … + N + ½.
    pub half_cycle: bool,
    /// Change of the carrier's offset since the previous observation of the track, half
    /// cycles (slips and half-cycle removals; 0 on a new track).
    pub slip_half_cycles: i64,
    /// LLI bit 0: a new track, a slip or a half-cycle removal.
    pub loss_of_lock: bool,
    /// LLI bit 1: the half cycle is not yet resolved.
    pub half_cycle_ambiguous: bool,
}

/// Stable lowercase name of a receiver role for stream ids and files.
pub fn role_name(role: ReceiverRole) -> &'static str {
    match role {
        ReceiverRole::Base => "base",
        ReceiverRole::Rover => "rover",
    }
}

/// A receiver's evolving state: clock and per-satellite processes.
#[derive(Debug, Clone)]
pub struct Receiver {
    role: ReceiverRole,
    cfg: ReceiverConfig,
    seed: u64,
    clock: ReceiverClock,
    clock_rng: ChaCha8Rng,
    /// Every satellite's processes, in the order they were made ([`Self::ensure_pair`]).
    pairs: Vec<PairState>,
    /// Index into `pairs` by PRN ([`pair_key`]): the world looks a satellite's state up four
    /// times per observation, where a `BTreeMap` search was ≈ 14 M instructions of a run.
    pair_index: Vec<Option<usize>>,
}

/// A satellite's place in [`Receiver`]'s PRN index (one constellation: the PRN itself).
fn pair_key(sat: SatId) -> usize {
    match sat.constellation {
        Constellation::Gps => usize::from(sat.prn),
    }
}

impl Receiver {
    /// A receiver with its clock at the configured initial state.
    pub fn new(role: ReceiverRole, cfg: ReceiverConfig, seed: u64) -> Result<Self, ParamError> {
        cfg.validate()?;
        Ok(Self {
            role,
            cfg,
            seed,
            clock: ReceiverClock::new(cfg.clock)?,
            clock_rng: stream(seed, &format!("clock/{}", role_name(role))),
            pairs: Vec::new(),
            pair_index: Vec::new(),
        })
    }

    /// Role.
    pub fn role(&self) -> ReceiverRole {
        self.role
    }

    /// Configuration.
    pub fn config(&self) -> &ReceiverConfig {
        &self.cfg
    }

    /// Clock state.
    pub fn clock(&self) -> &ReceiverClock {
        &self.clock
    }

    /// Step the clock bias by `jump_s` (a clock-steering event, `crate::faults`).
    pub(crate) fn jump_clock(&mut self, jump_s: f64) {
        self.clock.jump(jump_s);
    }

    /// Create the processes of `sat` if new (stationary start) — each from its own stream.
    pub(crate) fn ensure_pair(&mut self, sat: SatId) -> Result<(), ParamError> {
        if self.pair(sat).is_some() {
            return Ok(());
        }
        let r = role_name(self.role);
        let mut mp_rng = stream(self.seed, &format!("multipath/{r}/{sat}"));
        let multipath = Multipath::new(self.cfg.multipath, &mut mp_rng)?;
        let key = pair_key(sat);
        if self.pair_index.len() <= key {
            self.pair_index.resize(key + 1, None);
        }
        self.pair_index[key] = Some(self.pairs.len());
        self.pairs.push(PairState {
            multipath,
            mp_rng,
            noise_rng: stream(self.seed, &format!("noise/{r}/{sat}")),
            amb_rng: stream(self.seed, &format!("ambiguity/{r}/{sat}")),
            slip_rng: stream(self.seed, &format!("slips/{r}/{sat}")),
            ambiguity_cycles: None,
            half_cycle: false,
            half_cycle_resolved_at: None,
        });
        Ok(())
    }

    /// Advance the clock and every satellite's multipath by `dt_s`.
    pub(crate) fn step(&mut self, dt_s: f64) {
        self.clock.step(dt_s, &mut self.clock_rng);
        // Each pair draws from its own stream: the order of the pairs is not the data's.
        for p in &mut self.pairs {
            p.multipath.step(dt_s, &mut p.mp_rng);
        }
    }

    /// This epoch's thermal noise for `sat` at elevation `el_rad` (drawn for every satellite
    /// every epoch, tracked or not, so the streams stay aligned).
    pub(crate) fn draw_noise(&mut self, sat: SatId, el_rad: f64, enabled: bool) -> Option<ThermalNoise> {
        let tracking = self.cfg.tracking;
        self.pair_mut(sat).map(|p| ThermalNoise::draw(&tracking, el_rad, enabled, &mut p.noise_rng))
    }

    /// Advance `sat`'s noise stream past this epoch's draws ([`Self::draw_noise`]'s), for a
    /// satellite not observed this epoch: the same stream position, no noise made.
    pub(crate) fn skip_noise(&mut self, sat: SatId) {
        if let Some(p) = self.pair_mut(sat) {
            ThermalNoise::skip(&mut p.noise_rng);
        }
    }

    /// The pair state of `sat`.
    pub(crate) fn pair_mut(&mut self, sat: SatId) -> Option<&mut PairState> {
        let i = self.pair(sat)?;
        self.pairs.get_mut(i)
    }

    /// The index of `sat`'s pair state, if made.
    fn pair(&self, sat: SatId) -> Option<usize> {
        self.pair_index.get(pair_key(sat)).copied().flatten()
    }

    /// Integer ambiguity for a tracked satellite: kept along a continuous track, drawn anew
    /// (uniform in ±10⁶ cycles) when a track starts; cleared when not tracked. The flag is
    /// `true` when this epoch starts a new track (a new ambiguity): the carrier is not
    /// continuous with any earlier observation of the satellite.
    pub(crate) fn ambiguity(&mut self, sat: SatId, tracked: bool) -> (i64, bool) {
        let Some(p) = self.pair_mut(sat) else { return (0, false) };
        if !tracked {
            p.ambiguity_cycles = None;
            return (0, false);
        }
        let new_track = p.ambiguity_cycles.is_none();
        (*p.ambiguity_cycles.get_or_insert_with(|| p.amb_rng.random_range(-1_000_000..=1_000_000)), new_track)
    }

    /// The carrier events of tracked `sat` at `t` ([`crate::errors::slips`]), after
    /// [`Self::ambiguity`] returned `new_track`: a new track acquired after the scenario start
    /// (`acquired_in_run`) is half-cycle ambiguous, off by half a cycle with probability ½,
    /// until the next telemetry preamble (uniform within `subframe_s`), whose removal of the
    /// half cycle is a flagged phase jump; a continuing track slips with probability `p_slip`
    /// by ±1 or ±2 half cycles (equally likely), flagged, and is half-cycle ambiguous again
    /// until the next preamble. Three uniform draws from the pair's own stream per tracked
    /// epoch, whatever happens. With `p_slip` `None` (slips switched off) the carrier is
    /// continuous within a track.
    pub(crate) fn carrier_events(
        &mut self,
        sat: SatId,
        t: GpsTime,
        new_track: bool,
        acquired_in_run: bool,
        p_slip: Option<f64>,
        subframe_s: f64,
    ) -> CarrierEvents {
        let enabled = p_slip.is_some();
        let p_slip = p_slip.unwrap_or(0.0);
        let Some(p) = self.pair_mut(sat) else {
            return CarrierEvents {
                ambiguity_cycles: 0,
                half_cycle: false,
                slip_half_cycles: 0,
                loss_of_lock: new_track,
                half_cycle_ambiguous: false,
            };
        };
        let u: [f64; 3] = std::array::from_fn(|_| p.slip_rng.random::<f64>());
        let mut total_half = 2 * p.ambiguity_cycles.unwrap_or(0) + i64::from(p.half_cycle);
        let (mut slip, mut lost) = (0i64, new_track);
        if new_track {
            p.half_cycle = false;
            p.half_cycle_resolved_at = None;
            total_half = 2 * p.ambiguity_cycles.unwrap_or(0);
            if enabled && acquired_in_run {
                p.half_cycle = u[1] < 0.5;
                total_half += i64::from(p.half_cycle);
                p.half_cycle_resolved_at = Some(t.add_seconds(u[2] * subframe_s));
            }
        } else if enabled {
            if p.half_cycle_resolved_at.is_some_and(|r| t >= r) {
                p.half_cycle_resolved_at = None;
                if total_half.rem_euclid(2) == 1 {
                    total_half -= 1;
                    slip -= 1;
                    lost = true;
                }
            }
            if u[0] < p_slip {
                let m = [-2, -1, 1, 2][((u[1] * 4.0) as usize).min(3)];
                total_half += m;
                slip += m;
                lost = true;
                p.half_cycle_resolved_at = Some(t.add_seconds(u[2] * subframe_s));
            }
        }
        let amb = total_half.div_euclid(2);
        p.ambiguity_cycles = Some(amb);
        p.half_cycle = total_half.rem_euclid(2) == 1;
        CarrierEvents {
            ambiguity_cycles: amb,
            half_cycle: p.half_cycle,
            slip_half_cycles: slip,
            loss_of_lock: lost,
            half_cycle_ambiguous: p.half_cycle_resolved_at.is_some(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canyon_blocks_across_but_not_along_the_street() {
        let o = ObstructionConfig { canyon_elevation_deg: 45.0 };
        let heading = 0.3;
        assert!(o.min_elevation_rad(heading, heading).abs() < 1e-12);
        assert!(o.min_elevation_rad(heading + std::f64::consts::PI, heading).abs() < 1e-9);
        let across = o.min_elevation_rad(heading + std::f64::consts::FRAC_PI_2, heading);
        assert!((across - 45f64.to_radians()).abs() < 1e-12);
        assert_eq!(
            ObstructionConfig { canyon_elevation_deg: 95.0 }.validate().unwrap_err().field,
            "canyon_elevation_deg"
        );
    }

    #[test]
    fn receiver_rejects_a_mask_of_ninety_degrees() {
        let c = ReceiverConfig { elevation_mask_deg: 90.0, ..ReceiverConfig::rover() };
        assert_eq!(Receiver::new(ReceiverRole::Rover, c, 1).unwrap_err().field, "elevation_mask_deg");
    }
}
