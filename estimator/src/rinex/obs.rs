//! RINEX 2.10/2.11 observation reader (GPS L1 C/A observables), plain or gzip.
//!
//! Reads the header's `# / TYPES OF OBSERV` list and `APPROX POSITION XYZ`, then every epoch
//! (RINEX 2.11 Table A1): the epoch line `yy mm dd hh mm ss.sssssss flag n sats…` (satellite
//! list continued on following lines after 12 satellites), then per satellite the observations
//! in the header's order, five `F14.3 + LLI + SSI` fields (16 columns) per line. Each epoch
//! becomes an [`ObservationEpoch`] with, per GPS satellite:
//! `C1` → pseudorange (m; `P1` when `C1` is absent), `L1` → carrier (cycles), `D1` → Doppler (Hz,
//! RINEX sign: positive approaching, the convention of [`crate::observation`]), `S1` → C/N0
//! (dB-Hz). A blank or zero observable is `None` (RINEX: "missing observations are written
//! as 0.0 or blanks"). Satellites without a pseudorange are dropped from the epoch and counted.
//!
//! Event flags (RINEX 2.11 §5.2): 0 (OK) and 1 (power failure since the previous epoch) are
//! data epochs; 2–5 are followed by `n` header/comment lines, which are skipped; 6 (cycle-slip
//! records) is skipped with its observation lines. Epoch times are receiver time tags in the
//! GPS time scale (`TIME OF FIRST OBS` time system GPS or blank).
//!
//! Limitations: RINEX 2 only (RINEX 3 observation files are not read); GPS only (other
//! systems in a mixed file are skipped); LLI/SSI flags and the optional receiver clock offset
//! are not returned. The project is single-frequency L1: L2 carrier phase is kept apart, in
//! [`ObsFile::l2_carrier_cycles`], only so that real dual-frequency files can measure the
//! ionosphere the L1 models must cope with (the geometry-free combination,
//! [`crate::atmosphere::geometry_free_l1_iono_m`]); P2/C2 are ignored.

use super::{col, header_label, int, lines, read_maybe_gzip, real, FieldProblem};
use crate::frames::Ecef;
use crate::observation::{Observation, ObservationEpoch, ReceiverRole};
use crate::sat::SatId;
use crate::time::GpsTime;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A parsed observation file.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsFile {
    /// RINEX version (2.10, 2.11).
    pub version: f64,
    /// Marker name from the header, if given.
    pub marker_name: Option<String>,
    /// `APPROX POSITION XYZ` (ECEF, m), if given and non-zero.
    pub approx_position_m: Option<Ecef>,
    /// Observation types in file order (`L1`, `C1`, …).
    pub obs_types: Vec<String>,
    /// Data epochs in file order.
    pub epochs: Vec<ObservationEpoch>,
    /// Satellite observations dropped: other constellations, or GPS without a pseudorange.
    pub skipped_observations: usize,
    /// L2 carrier phase (cycles, RINEX sign) per data epoch, in the order of `epochs`, for the
    /// satellites of that epoch that have one; empty maps for a file without `L2`.
    pub l2_carrier_cycles: Vec<BTreeMap<SatId, f64>>,
}

/// Errors reading an observation file; content errors carry the 1-based line.
#[derive(Debug, thiserror::Error)]
pub enum ObsError {
    /// The file could not be read or decompressed.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A gzip stream that does not decompress.
    #[error("corrupt gzip stream: {0}")]
    Gzip(std::io::Error),
    /// Not a RINEX 2 observation file.
    #[error("line {line}: not a RINEX 2 observation file ({found:?})")]
    NotRinex2Obs {
        /// Line.
        line: usize,
        /// What the first line says.
        found: String,
    },
    /// The header never ends.
    #[error("no 'END OF HEADER' line")]
    NoHeaderEnd,
    /// No `# / TYPES OF OBSERV` before the data.
    #[error("no '# / TYPES OF OBSERV' header line")]
    NoObsTypes,
    /// A field is blank where required, or not a number.
    #[error("line {line}: invalid {field}: {text:?}")]
    InvalidField {
        /// Line.
        line: usize,
        /// Field.
        field: &'static str,
        /// The text found.
        text: String,
    },
    /// An epoch ends before all its lines are read.
    #[error("line {line}: epoch starting at line {start} is truncated")]
    Truncated {
        /// Line where more data was expected.
        line: usize,
        /// The epoch line.
        start: usize,
    },
    /// A time system other than GPS.
    #[error("line {line}: unsupported time system {system:?} (GPS required)")]
    UnsupportedTimeSystem {
        /// Line.
        line: usize,
        /// Time system found.
        system: String,
    },
}

fn bad(line: usize, field: &'static str, l: &[u8], a: usize, b: usize) -> ObsError {
    ObsError::InvalidField { line, field, text: col(l, a, b).unwrap_or("").trim().to_string() }
}

impl ObsFile {
    /// Read a RINEX 2 observation file (gzip detected by magic bytes); epochs are tagged with
    /// `receiver`.
    pub fn read(path: &Path, receiver: ReceiverRole) -> Result<ObsFile, ObsError> {
        let b = read_maybe_gzip(path).map_err(|source| ObsError::Io { path: path.to_path_buf(), source })?;
        Self::parse_decompressed(&b, receiver)
    }

    /// Parse the contents of a RINEX 2 observation file (plain or gzip).
    pub fn parse(bytes: &[u8], receiver: ReceiverRole) -> Result<ObsFile, ObsError> {
        let b = super::decompress_if_gzip(bytes.to_vec()).map_err(ObsError::Gzip)?;
        Self::parse_decompressed(&b, receiver)
    }

    fn parse_decompressed(bytes: &[u8], receiver: ReceiverRole) -> Result<ObsFile, ObsError> {
        let all: Vec<(usize, &[u8])> = lines(bytes).collect();
        let mut i = 0;
        let Some(&(l1, first)) = all.first() else { return Err(ObsError::NoHeaderEnd) };
        let version = real(first, 0, 9).unwrap_or(0.0);
        let ftype = col(first, 20, 21).unwrap_or("");
        if header_label(first) != "RINEX VERSION / TYPE" || version.floor() != 2.0 || ftype != "O" {
            return Err(ObsError::NotRinex2Obs {
                line: l1,
                found: String::from_utf8_lossy(first).trim().to_string(),
            });
        }
        let (mut marker_name, mut approx_position_m) = (None, None);
        let mut obs_types: Vec<String> = Vec::new();
        let mut n_types = 0usize;
        let mut header_done = false;
        while i < all.len() {
            let (ln, l) = all[i];
            i += 1;
            match header_label(l) {
                "END OF HEADER" => {
                    header_done = true;
                    break;
                }
                "MARKER NAME" => {
                    marker_name = col(l, 0, 60).map(|s| s.trim().to_string()).filter(|s| !s.is_empty());
                }
                "APPROX POSITION XYZ" => {
                    let mut p = [0.0; 3];
                    for (k, (a, b)) in [(0, 14), (14, 28), (28, 42)].into_iter().enumerate() {
                        p[k] = real(l, a, b).map_err(|_| bad(ln, "APPROX POSITION XYZ", l, a, b))?;
                    }
                    approx_position_m = (p != [0.0; 3]).then(|| Ecef::new(p[0], p[1], p[2]));
                }
                "# / TYPES OF OBSERV" => {
                    if obs_types.is_empty() {
                        let n = int(l, 0, 6).map_err(|_| bad(ln, "number of observation types", l, 0, 6))?;
                        n_types = usize::try_from(n)
                            .ok()
                            .filter(|&n| n <= 99)
                            .ok_or_else(|| bad(ln, "number of observation types", l, 0, 6))?;
                    }
                    for k in 0..9 {
                        let t = col(l, 10 + 6 * k, 12 + 6 * k).unwrap_or("").trim();
                        if !t.is_empty() && obs_types.len() < n_types {
                            obs_types.push(t.to_string());
                        }
                    }
                }
                "TIME OF FIRST OBS" => {
                    let ts = col(l, 48, 51).unwrap_or("").trim();
                    if !(ts.is_empty() || ts == "GPS") {
                        return Err(ObsError::UnsupportedTimeSystem { line: ln, system: ts.to_string() });
                    }
                }
                _ => {}
            }
        }
        if !header_done {
            return Err(ObsError::NoHeaderEnd);
        }
        if obs_types.is_empty() || obs_types.len() != n_types {
            return Err(ObsError::NoObsTypes);
        }
        let idx = |name: &str| obs_types.iter().position(|t| t == name);
        let (i_c1, i_p1, i_l1, i_d1, i_s1) = (idx("C1"), idx("P1"), idx("L1"), idx("D1"), idx("S1"));
        let i_l2 = idx("L2");
        let lines_per_sat = n_types.div_ceil(5);

        let mut epochs = Vec::new();
        let mut l2_carrier_cycles = Vec::new();
        let mut skipped_observations = 0;
        while i < all.len() {
            let (ln, l) = all[i];
            i += 1;
            if l.iter().all(|&b| b == b' ') {
                continue;
            }
            let flag = int(l, 28, 29).map_err(|_| bad(ln, "epoch flag", l, 28, 29))?;
            let n = int(l, 29, 32).map_err(|_| bad(ln, "number of satellites", l, 29, 32))?;
            let n = usize::try_from(n).map_err(|_| bad(ln, "number of satellites", l, 29, 32))?;
            if (2..=5).contains(&flag) {
                // n special records (header lines) follow.
                if i + n > all.len() {
                    return Err(ObsError::Truncated { line: all.last().map_or(ln, |x| x.0) + 1, start: ln });
                }
                i += n;
                continue;
            }
            if !(0..=6).contains(&flag) {
                return Err(bad(ln, "epoch flag", l, 28, 29));
            }
            let gi =
                |name: &'static str, a: usize, b: usize| int(l, a, b).map_err(|_| bad(ln, name, l, a, b));
            let yy = gi("year", 0, 3)?;
            let (mo, d, h, mi) =
                (gi("month", 3, 6)?, gi("day", 6, 9)?, gi("hour", 9, 12)?, gi("minute", 12, 15)?);
            let s = real(l, 15, 26).map_err(|_| bad(ln, "second", l, 15, 26))?;
            let year = if yy < 80 {
                2000 + yy
            } else if yy < 100 {
                1900 + yy
            } else {
                yy
            };
            let ok = (1..=12).contains(&mo)
                && (1..=31).contains(&d)
                && (0..=23).contains(&h)
                && (0..=59).contains(&mi)
                && (0.0..61.0).contains(&s);
            if !ok {
                return Err(bad(ln, "epoch", l, 0, 26));
            }
            let t = GpsTime::from_calendar(year as i32, mo as u32, d as u32, h as u32, mi as u32, s);
            // Satellite list: 12 per line from column 33, continued on following lines.
            let mut sats: Vec<(String, usize)> = Vec::with_capacity(n);
            let mut sl = (ln, l);
            for k in 0..n {
                if k > 0 && k % 12 == 0 {
                    let Some(&next) = all.get(i) else {
                        return Err(ObsError::Truncated { line: ln + 1, start: ln });
                    };
                    sl = next;
                    i += 1;
                }
                let a = 32 + 3 * (k % 12);
                let id = col(sl.1, a, a + 3).unwrap_or("");
                if id.trim().is_empty() {
                    return Err(bad(sl.0, "satellite list", sl.1, 32, 68));
                }
                sats.push((id.to_string(), sl.0));
            }
            let mut obs = Vec::with_capacity(n);
            let mut l2 = BTreeMap::new();
            for (id, id_line) in sats {
                // This satellite's observation lines.
                let mut vals: Vec<Option<f64>> = vec![None; n_types];
                for j in 0..lines_per_sat {
                    let Some(&(ol, o)) = all.get(i) else {
                        return Err(ObsError::Truncated {
                            line: all.last().map_or(ln, |x| x.0) + 1,
                            start: ln,
                        });
                    };
                    i += 1;
                    for k in 0..5 {
                        let ti = 5 * j + k;
                        if ti >= n_types {
                            break;
                        }
                        vals[ti] = match real(o, 16 * k, 16 * k + 14) {
                            Ok(v) if v != 0.0 => Some(v),
                            Ok(_) | Err(FieldProblem::Missing) => None,
                            Err(FieldProblem::NotANumber) => {
                                return Err(bad(ol, "observation", o, 16 * k, 16 * k + 14))
                            }
                        };
                    }
                }
                if flag == 6 {
                    continue;
                }
                let first = id.as_bytes().first().copied().unwrap_or(b' ');
                if !(first == b'G' || first == b' ') {
                    skipped_observations += 1;
                    continue;
                }
                let sat: SatId = id.parse().map_err(|_| ObsError::InvalidField {
                    line: id_line,
                    field: "satellite",
                    text: id.clone(),
                })?;
                let get = |ix: Option<usize>| ix.and_then(|k| vals[k]);
                let Some(pseudorange_m) = get(i_c1).or(get(i_p1)) else {
                    skipped_observations += 1;
                    continue;
                };
                if let Some(v) = get(i_l2) {
                    l2.insert(sat, v);
                }
                obs.push(Observation {
                    sat,
                    pseudorange_m,
                    doppler_hz: get(i_d1),
                    carrier_cycles: get(i_l1),
                    cn0_dbhz: get(i_s1),
                });
            }
            if flag == 6 {
                continue;
            }
            obs.sort_by_key(|o| o.sat);
            epochs.push(ObservationEpoch { receiver, t, obs });
            l2_carrier_cycles.push(l2);
        }
        Ok(ObsFile {
            version,
            marker_name,
            approx_position_m,
            obs_types,
            epochs,
            skipped_observations,
            l2_carrier_cycles,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "     2.10           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE
0759                                                        MARKER NAME
 -3976219.5082  3382372.5671  3652512.9849                  APPROX POSITION XYZ
     6    L1    C1    L2    P2    D1    S1                  # / TYPES OF OBSERV
  2005     4     2     0     0    0.0000000     GPS         TIME OF FIRST OBS
                                                            END OF HEADER
 05  4  2  0  0  0.0000000  0  2G 3R07
  55923622.160    24767686.375    43647388.2424   24767684.8224     -1234.567
        45.000
  11111111.111    22222222.222
        40.000
 05  4  2  0  0 30.0000000  4  1
COMMENT LINE                                                COMMENT
 05  4  2  0  1  0.0000000  0  1G 7
                  24361933.475

";

    #[test]
    fn parses_epochs_types_and_skips() {
        let f = ObsFile::parse(SAMPLE.as_bytes(), ReceiverRole::Rover).unwrap();
        assert_eq!(f.obs_types, ["L1", "C1", "L2", "P2", "D1", "S1"]);
        assert_eq!(f.marker_name.as_deref(), Some("0759"));
        assert_eq!(f.epochs.len(), 2);
        assert_eq!(f.skipped_observations, 1); // the GLONASS satellite
        let e0 = &f.epochs[0];
        assert_eq!(e0.t, GpsTime::from_calendar(2005, 4, 2, 0, 0, 0.0));
        assert_eq!(e0.obs.len(), 1);
        let o = e0.obs[0];
        assert_eq!(o.sat, SatId::gps(3).unwrap());
        assert_eq!(o.pseudorange_m, 24_767_686.375);
        assert_eq!(o.carrier_cycles, Some(55_923_622.160));
        assert_eq!(o.cn0_dbhz, Some(45.0));
        assert_eq!(o.doppler_hz, Some(-1234.567));
        assert_eq!(f.l2_carrier_cycles.len(), 2);
        assert_eq!(f.l2_carrier_cycles[0].get(&o.sat), Some(&43_647_388.242));
        assert!(f.l2_carrier_cycles[1].is_empty());
        let e1 = &f.epochs[1];
        assert_eq!(e1.obs[0].sat, SatId::gps(7).unwrap());
        assert_eq!(e1.obs[0].carrier_cycles, None);
        assert_eq!(e1.obs[0].cn0_dbhz, None); // its second line is blank: all missing
    }

    #[test]
    fn truncated_and_garbage_are_errors() {
        for cut in 0..SAMPLE.len() {
            let _ = ObsFile::parse(&SAMPLE.as_bytes()[..cut], ReceiverRole::Base);
        }
        let cut = SAMPLE.find("        45.000").unwrap();
        assert!(matches!(
            ObsFile::parse(&SAMPLE.as_bytes()[..cut], ReceiverRole::Base),
            Err(ObsError::Truncated { start: 7, .. })
        ));
        let bad = SAMPLE.replace("24767686.375", "2476x686.375");
        assert!(matches!(
            ObsFile::parse(bad.as_bytes(), ReceiverRole::Base),
            Err(ObsError::InvalidField { line: 8, field: "observation", .. })
        ));
    }
}
