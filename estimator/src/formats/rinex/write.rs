//! RINEX writers: GPS observation files in RINEX 2.11 (C1 L1 D1 S1, [`write_obs`]) and
//! RINEX 3.04 (C1C L1C D1C S1C, [`write_obs_v3`]), and GPS navigation files in RINEX 2.11
//! ([`write_nav`]) and 3.04 ([`write_nav_v3`]), so a simulated run can be processed by any
//! other GNSS software (RTKLIB, gLAB, teqc) beside this testbed's estimator, and the readers of
//! [`super`] can be checked on a round trip.
//!
//! RINEX 2.11 (Gurtner & Estey, IGS/RTCM 2012): observation records
//! `F14.3, I1 (LLI), I1 (signal strength)`, five per line (Table A1, A2); the epoch line
//! `1X,I2.2,4(1X,I2),F11.7,2X,I1,I3,12(A1,I2)` with continuation lines for more than 12
//! satellites; navigation records `I2,1X,I2.2,4(1X,I2),F5.1,3D19.12` and `3X,4D19.12`
//! (Table A4).
//!
//! RINEX 3.04 (IGS/RTCM-SC104, 2018; the same in 3.05): the header records it requires for a
//! GPS file (Table A1: `RINEX VERSION / TYPE`, `PGM / RUN BY / DATE`, `MARKER NAME`,
//! `MARKER TYPE`, `OBSERVER / AGENCY`, `REC # / TYPE / VERS`, `ANT # / TYPE`,
//! `APPROX POSITION XYZ`, `ANTENNA: DELTA H/E/N`, `SYS / # / OBS TYPES`, `TIME OF FIRST OBS`,
//! `SYS / PHASE SHIFT` — required since 3.01 — and `END OF HEADER`; the GLONASS records
//! `GLONASS SLOT / FRQ #` and `GLONASS COD/PHS/BIS` are required only for files with GLONASS
//! and are not written) plus the optional `SIGNAL STRENGTH UNIT` (`DBHZ`: S1C is C/N0) and
//! `INTERVAL`. `SYS / PHASE SHIFT` says `G L1C  0.00000`: L1C is GPS's reference signal, no
//! shift applied. Epoch records `>,1X,I4,4(1X,I2.2),F11.7,2X,I1,I3` (no receiver clock
//! offset, so no `RCV CLOCK OFFS APPL`), then one line per satellite `A1,I2.2,m(F14.3,I1,I1)`
//! (Table A3). Navigation records `A1,I2.2,1X,I4,5(1X,I2.2),3D19.12` and `4X,4D19.12`
//! (Table A6), header `IONOSPHERIC CORR` `GPSA`/`GPSB` (`A4,1X,4D12.4`).
//!
//! Both observation versions write LLI bit 0 (`1`) on the L1 carrier of an observation with
//! [`crate::types::observation::Observation::loss_of_lock`] set and bit 1 (`2`) with
//! [`crate::types::observation::Observation::half_cycle_ambiguous`], the signal-strength digit from C/N0,
//! and epoch flag 0. Every value is checked against its field width: a value that does not fit
//! is an error naming the field, never a silently shifted column.

use crate::models::atmosphere::KlobucharParams;
use crate::models::ephemeris::BroadcastEphemeris;
use crate::types::frames::Ecef;
use crate::types::observation::{Observation, ObservationEpoch};
use crate::types::time::GpsTime;
use std::fmt::Write as _;

/// Why a RINEX file could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WriteError {
    /// A value is not finite or does not fit its fixed-width field.
    #[error("{what}: value {value} does not fit RINEX field {format}")]
    DoesNotFit {
        /// Which value (e.g. "G07 pseudorange at 2019-06-13T18:00:00").
        what: String,
        /// The value.
        value: f64,
        /// The Fortran format of the field.
        format: &'static str,
    },
    /// A header text field is longer than its columns or not ASCII.
    #[error("header field {field}: {text:?} is not ASCII of at most {max} characters")]
    HeaderText {
        /// Header label.
        field: &'static str,
        /// The text.
        text: String,
        /// Columns available.
        max: usize,
    },
    /// No epochs to write.
    #[error("no observation epochs to write")]
    Empty,
}

/// Header facts of an observation file.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsHeader {
    /// `MARKER NAME` (≤ 60 characters).
    pub marker_name: String,
    /// `MARKER TYPE` of RINEX 3 (≤ 20 characters; RINEX 3.04 §5.3 keywords, e.g. `GEODETIC`
    /// for a surveyed base, `GROUND_CRAFT` for a vehicle); not written in RINEX 2.
    pub marker_type: String,
    /// `APPROX POSITION XYZ`, ECEF, m.
    pub approx_position_m: Ecef,
    /// `INTERVAL`, s.
    pub interval_s: f64,
    /// `PGM / RUN BY / DATE` program name (≤ 20 characters).
    pub program: String,
    /// `COMMENT` lines (each ≤ 60 characters).
    pub comments: Vec<String>,
}

/// One header line: text padded to 60 columns, label in 61–80.
fn header_line(out: &mut String, text: &str, label: &str) {
    let _ = writeln!(out, "{text:<60}{label:<20}");
}

fn checked_text(field: &'static str, text: &str, max: usize) -> Result<String, WriteError> {
    if text.is_ascii() && text.len() <= max && !text.contains('\n') {
        Ok(text.to_string())
    } else {
        Err(WriteError::HeaderText { field, text: text.to_string(), max })
    }
}

/// Fortran `Fw.d` (`format` names it in the error): the value in `width` columns with
/// `decimals` decimals, or an error when it is not finite or needs more columns.
fn fortran_f(
    what: impl FnOnce() -> String,
    v: f64,
    width: usize,
    decimals: usize,
    format: &'static str,
) -> Result<String, WriteError> {
    let s = format!("{v:width$.decimals$}");
    if v.is_finite() && s.len() == width {
        Ok(s)
    } else {
        Err(WriteError::DoesNotFit { what: what(), value: v, format })
    }
}

/// `F14.3`, the observation field: |value| < 10¹⁰ (one column for the sign).
fn f14_3(what: impl FnOnce() -> String, v: f64) -> Result<String, WriteError> {
    fortran_f(what, v, 14, 3, "F14.3")
}

/// RINEX 2.11 signal strength indicator from C/N0 (RINEX 3.05 Table 7 mapping, the one RINEX
/// 2 receivers use in practice): 1 for < 12 dB-Hz, then one step per 6 dB, 9 for ≥ 54 dB-Hz.
pub fn signal_strength_indicator(cn0_dbhz: f64) -> u8 {
    if !cn0_dbhz.is_finite() {
        return 0;
    }
    (((cn0_dbhz - 12.0) / 6.0).floor() + 2.0).clamp(1.0, 9.0) as u8
}

/// The LLI digit of the carrier (RINEX 2.11 Table A2, 3.05 Table A3): bit 0 loss of lock,
/// bit 1 half-cycle ambiguity. Also the `lli` column of `dgnss simulate`'s CSV.
pub fn carrier_lli(o: &Observation) -> u8 {
    u8::from(o.loss_of_lock) | u8::from(o.half_cycle_ambiguous) << 1
}

/// The four observation fields (`F14.3,I1,I1` each) of one satellite in the order
/// pseudorange, carrier, Doppler, C/N0, trailing blanks kept (the caller trims the line).
fn observation_fields(o: &Observation, t: GpsTime, names: [&str; 4]) -> Result<String, WriteError> {
    let what = |name: &str| format!("{} {name} at {t}", o.sat);
    let ssi = o.cn0_dbhz.map_or(0, signal_strength_indicator);
    let digit = |d: u8| if d > 0 { char::from(b'0' + d) } else { ' ' };
    let field = |v: Option<f64>, name: &str, lli: u8| -> Result<String, WriteError> {
        match v {
            Some(x) => Ok(format!("{}{}{}", f14_3(|| what(name), x)?, digit(lli), digit(ssi))),
            None => Ok(format!("{:16}", "")),
        }
    };
    Ok([
        field(Some(o.pseudorange_m), names[0], 0)?,
        field(o.carrier_cycles, names[1], carrier_lli(o))?,
        field(o.doppler_hz, names[2], 0)?,
        match o.cn0_dbhz {
            Some(c) => format!("{}  ", f14_3(|| what(names[3]), c)?),
            None => format!("{:16}", ""),
        },
    ]
    .concat())
}

/// The header records common to both versions from `PGM / RUN BY / DATE` to
/// `ANTENNA: DELTA H/E/N` (`MARKER TYPE` only in RINEX 3).
fn obs_header_common(out: &mut String, header: &ObsHeader, v3: bool) -> Result<(), WriteError> {
    let program = checked_text("PGM / RUN BY / DATE", &header.program, 20)?;
    header_line(out, &format!("{program:<20}{:<20}{:<20}", "", ""), "PGM / RUN BY / DATE");
    for c in &header.comments {
        header_line(out, &checked_text("COMMENT", c, 60)?, "COMMENT");
    }
    header_line(out, &checked_text("MARKER NAME", &header.marker_name, 60)?, "MARKER NAME");
    if v3 {
        header_line(out, &checked_text("MARKER TYPE", &header.marker_type, 20)?, "MARKER TYPE");
    }
    header_line(out, "", "OBSERVER / AGENCY");
    header_line(out, &format!("{:<20}{:<20}{:<20}", "SIMULATED", "DGNSS", ""), "REC # / TYPE / VERS");
    header_line(out, &format!("{:<20}{:<20}", "SIMULATED", ""), "ANT # / TYPE");
    let p = header.approx_position_m;
    let mut pos = String::new();
    for (k, v) in [p.x, p.y, p.z].into_iter().enumerate() {
        pos += &fortran_f(|| format!("APPROX POSITION XYZ component {k}"), v, 14, 4, "F14.4")?;
    }
    header_line(out, &pos, "APPROX POSITION XYZ");
    header_line(out, &format!("{:14.4}{:14.4}{:14.4}", 0.0, 0.0, 0.0), "ANTENNA: DELTA H/E/N");
    Ok(())
}

/// `INTERVAL` (if positive) and `TIME OF FIRST OBS`.
fn obs_header_times(out: &mut String, header: &ObsHeader, first: GpsTime) {
    if header.interval_s.is_finite() && header.interval_s > 0.0 {
        header_line(out, &format!("{:10.3}", header.interval_s), "INTERVAL");
    }
    let (y, mo, d, h, mi, s) = first.to_calendar();
    header_line(
        out,
        &format!("{y:6}{mo:6}{d:6}{h:6}{mi:6}{s:13.7}{:5}{:<3}", "", "GPS"),
        "TIME OF FIRST OBS",
    );
}

/// Write a RINEX 2.11 GPS observation file of `epochs` (observation types C1, L1, D1, S1;
/// epoch flag 0; LLI bits 0 and 1 on L1 from `loss_of_lock` and `half_cycle_ambiguous`; SSI
/// from C/N0).
pub fn write_obs(header: &ObsHeader, epochs: &[ObservationEpoch]) -> Result<String, WriteError> {
    let first = epochs.first().ok_or(WriteError::Empty)?;
    let mut out = String::with_capacity(epochs.len() * 64 * 12);
    header_line(
        &mut out,
        &format!("{:>9.2}{:11}{:<20}{:<20}", 2.11, "", "OBSERVATION DATA", "G (GPS)"),
        "RINEX VERSION / TYPE",
    );
    obs_header_common(&mut out, header, false)?;
    header_line(&mut out, &format!("{:6}{:6}", 1, 0), "WAVELENGTH FACT L1/2");
    header_line(
        &mut out,
        &format!("{:6}{:>6}{:>6}{:>6}{:>6}", 4, "C1", "L1", "D1", "S1"),
        "# / TYPES OF OBSERV",
    );
    obs_header_times(&mut out, header, first.t);
    header_line(&mut out, "", "END OF HEADER");

    for ep in epochs {
        let (y, mo, d, h, mi, s) = ep.t.to_calendar();
        let _ = write!(out, " {:02}{mo:3}{d:3}{h:3}{mi:3}{s:11.7}  0{:3}", y.rem_euclid(100), ep.obs.len());
        for (k, o) in ep.obs.iter().enumerate() {
            if k > 0 && k % 12 == 0 {
                let _ = write!(out, "\n{:32}", "");
            }
            let _ = write!(out, "{}", o.sat);
        }
        out.push('\n');
        for o in &ep.obs {
            let line = observation_fields(o, ep.t, ["C1", "L1", "D1", "S1"])?;
            let _ = writeln!(out, "{}", line.trim_end());
        }
    }
    Ok(out)
}

/// Write a RINEX 3.04 GPS observation file of `epochs` (observation types C1C, L1C, D1C,
/// S1C; see the module documentation for the header records).
pub fn write_obs_v3(header: &ObsHeader, epochs: &[ObservationEpoch]) -> Result<String, WriteError> {
    let first = epochs.first().ok_or(WriteError::Empty)?;
    let mut out = String::with_capacity(epochs.len() * 70 * 12);
    header_line(
        &mut out,
        &format!("{:>9.2}{:11}{:<20}{:<20}", 3.04, "", "OBSERVATION DATA", "G: GPS"),
        "RINEX VERSION / TYPE",
    );
    obs_header_common(&mut out, header, true)?;
    header_line(
        &mut out,
        &format!("G{:5} {} {} {} {}", 4, "C1C", "L1C", "D1C", "S1C"),
        "SYS / # / OBS TYPES",
    );
    header_line(&mut out, "DBHZ", "SIGNAL STRENGTH UNIT");
    obs_header_times(&mut out, header, first.t);
    header_line(&mut out, &format!("G L1C {:8.5}", 0.0), "SYS / PHASE SHIFT");
    header_line(&mut out, "", "END OF HEADER");
    for ep in epochs {
        let (y, mo, d, h, mi, s) = ep.t.to_calendar();
        let _ = writeln!(out, "> {y:4} {mo:02} {d:02} {h:02} {mi:02}{s:11.7}  0{:3}", ep.obs.len());
        for o in &ep.obs {
            let line = observation_fields(o, ep.t, ["C1C", "L1C", "D1C", "S1C"])?;
            let _ = writeln!(out, "{}{}", o.sat, line.trim_end());
        }
    }
    Ok(out)
}

/// Fortran `Dw.d`: a mantissa of `digits` digits in [0.1, 1) and a two-digit exponent,
/// right-aligned in `width` columns, e.g. `D19.12` → ` 0.123456789012D-04`.
fn fortran_d(
    what: impl FnOnce() -> String,
    v: f64,
    width: usize,
    digits: usize,
    format: &'static str,
) -> Result<String, WriteError> {
    let misfit = |what: String| WriteError::DoesNotFit { what, value: v, format };
    if !v.is_finite() {
        return Err(misfit(what()));
    }
    let body = if v == 0.0 {
        format!("0.{}D+00", "0".repeat(digits))
    } else {
        // `{:.(d−1)e}` rounds to d significant digits: m.mmme±x = 0.mmmm × 10^(x+1).
        let s = format!("{:.*e}", digits - 1, v.abs());
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let exp: i32 = exp.parse().unwrap_or(0) + 1;
        if exp.abs() > 99 {
            return Err(misfit(what()));
        }
        let m: String = mant.chars().filter(char::is_ascii_digit).collect();
        format!("{}0.{m}D{}{:02}", if v < 0.0 { "-" } else { "" }, if exp < 0 { '-' } else { '+' }, exp.abs())
    };
    Ok(format!("{body:>width$}"))
}

fn d19_12(what: impl FnOnce() -> String, v: f64) -> Result<String, WriteError> {
    fortran_d(what, v, 19, 12, "D19.12")
}

/// Write a RINEX 2.11 GPS navigation file: `ION ALPHA`/`ION BETA` from `klobuchar` and one
/// record per set. The GPS week written is t_oe's continuous week; the transmission time is
/// seconds of that week (0.9 × 10⁹ = unknown, Table A4 note); the fit interval in hours.
pub fn write_nav(
    klobuchar: Option<&KlobucharParams>,
    ephemerides: &[BroadcastEphemeris],
    program: &str,
    comments: &[String],
) -> Result<String, WriteError> {
    write_nav_version(klobuchar, ephemerides, program, comments, false)
}

/// Write a RINEX 3.04 GPS navigation file: `IONOSPHERIC CORR` `GPSA`/`GPSB` from `klobuchar`
/// and one record per set, with the same field contents as [`write_nav`] (RINEX 3.04
/// Table A6 keeps the RINEX 2 orbit lines; only the epoch line and the indentation change).
pub fn write_nav_v3(
    klobuchar: Option<&KlobucharParams>,
    ephemerides: &[BroadcastEphemeris],
    program: &str,
    comments: &[String],
) -> Result<String, WriteError> {
    write_nav_version(klobuchar, ephemerides, program, comments, true)
}

fn write_nav_version(
    klobuchar: Option<&KlobucharParams>,
    ephemerides: &[BroadcastEphemeris],
    program: &str,
    comments: &[String],
    v3: bool,
) -> Result<String, WriteError> {
    let mut out = String::with_capacity(ephemerides.len() * 8 * 80 + 1000);
    let first = if v3 {
        format!("{:>9.2}{:11}{:<20}{:<20}", 3.04, "", "N: GNSS NAV DATA", "G: GPS")
    } else {
        format!("{:>9.2}{:11}{:<20}{:<20}", 2.11, "", "N: GPS NAV DATA", "")
    };
    header_line(&mut out, &first, "RINEX VERSION / TYPE");
    let program = checked_text("PGM / RUN BY / DATE", program, 20)?;
    header_line(&mut out, &format!("{program:<20}{:<20}{:<20}", "", ""), "PGM / RUN BY / DATE");
    for c in comments {
        header_line(&mut out, &checked_text("COMMENT", c, 60)?, "COMMENT");
    }
    if let Some(k) = klobuchar {
        // RINEX 2: 2X,4D12.4 with labels ION ALPHA / ION BETA; RINEX 3: A4,1X,4D12.4.
        let d12 = |v: f64| fortran_d(|| "ION ALPHA/BETA".to_string(), v, 12, 4, "D12.4");
        let (mut a, mut b) =
            if v3 { ("GPSA ".to_string(), "GPSB ".to_string()) } else { ("  ".into(), "  ".into()) };
        for i in 0..4 {
            a += &d12(k.alpha[i])?;
            b += &d12(k.beta[i])?;
        }
        if v3 {
            header_line(&mut out, &a, "IONOSPHERIC CORR");
            header_line(&mut out, &b, "IONOSPHERIC CORR");
        } else {
            header_line(&mut out, &a, "ION ALPHA");
            header_line(&mut out, &b, "ION BETA");
        }
    }
    header_line(&mut out, "", "END OF HEADER");
    let indent = if v3 { "    " } else { "   " };
    for e in ephemerides {
        let what = |f: &'static str| move || format!("{} IODE {} {f}", e.sat, e.iode);
        let (y, mo, d, h, mi, s) = e.toc.to_calendar();
        let week = e.toe.week();
        let ttr = e.transmit_time.map_or(0.9e9, |t| t.seconds_since(GpsTime::from_week_tow(week, 0.0)));
        let rows: [[f64; 4]; 7] = [
            [e.iode as f64, e.crs_m, e.delta_n_rad_s, e.m0_rad],
            [e.cuc_rad, e.e, e.cus_rad, e.sqrt_a_sqrt_m],
            [e.toe.tow_s(), e.cic_rad, e.omega0_rad, e.cis_rad],
            [e.i0_rad, e.crc_m, e.omega_rad, e.omega_dot_rad_s],
            [e.idot_rad_s, 1.0, week as f64, 0.0],
            [e.ura_m, e.health as f64, e.tgd_s, e.iodc as f64],
            [ttr, e.fit_interval_s / 3600.0, 0.0, 0.0],
        ];
        if v3 {
            // Integer seconds (I2.2): broadcast t_oc are whole seconds (IS-GPS-200 scale 16 s).
            let _ = write!(out, "{} {y:4} {mo:02} {d:02} {h:02} {mi:02} {:02}", e.sat, s.round() as u32);
        } else {
            let _ = write!(out, "{:2} {:02}{mo:3}{d:3}{h:3}{mi:3}{s:5.1}", e.sat.prn, y.rem_euclid(100));
        }
        for (v, f) in [(e.af0_s, "af0"), (e.af1_s_s, "af1"), (e.af2_s_s2, "af2")] {
            out += &d19_12(what(f), v)?;
        }
        out.push('\n');
        for row in rows {
            out += indent;
            for v in row {
                out += &d19_12(what("orbit field"), v)?;
            }
            out.push('\n');
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d19_12_formats_like_fortran() {
        let f = |v| d19_12(|| "x".into(), v).unwrap();
        assert_eq!(f(0.0), " 0.000000000000D+00");
        assert_eq!(f(1.0), " 0.100000000000D+01");
        assert_eq!(f(-1.2345678901234e-5), "-0.123456789012D-04");
        assert_eq!(f(5153.65531921), " 0.515365531921D+04");
        // Rounding that carries into a new decade.
        assert_eq!(f(9.9999999999999), " 0.100000000000D+02");
        for v in [1.0, -3.7e-9, 2.6e7, 0.123456789012345] {
            assert_eq!(f(v).len(), 19);
            let back: f64 = f(v).replace('D', "E").trim().parse().unwrap();
            // 12 significant digits: half a unit in the 12th digit of a mantissa ≥ 0.1.
            assert!((back - v).abs() <= 5e-12 * v.abs(), "{v} -> {back}");
        }
        assert!(d19_12(|| "x".into(), f64::NAN).is_err());
        assert!(d19_12(|| "x".into(), 1e120).is_err());
        assert_eq!(fortran_d(|| "x".into(), 0.1118e-7, 12, 4, "D12.4").unwrap(), "  0.1118D-07");
        assert_eq!(fortran_d(|| "x".into(), -0.5961e-7, 12, 4, "D12.4").unwrap(), " -0.5961D-07");
    }

    #[test]
    fn f14_3_rejects_what_does_not_fit() {
        assert_eq!(f14_3(|| "x".into(), 20_123_456.789).unwrap(), "  20123456.789");
        assert!(f14_3(|| "x".into(), 1e10).is_err());
        assert!(f14_3(|| "x".into(), f64::INFINITY).is_err());
        assert_eq!(f14_3(|| "x".into(), -999_999_999.999).unwrap(), "-999999999.999");
    }

    #[test]
    fn signal_strength_indicator_steps() {
        assert_eq!(signal_strength_indicator(5.0), 1);
        assert_eq!(signal_strength_indicator(12.0), 2);
        assert_eq!(signal_strength_indicator(45.0), 7);
        assert_eq!(signal_strength_indicator(48.0), 8);
        assert_eq!(signal_strength_indicator(60.0), 9);
    }

    fn sample_epochs() -> (ObsHeader, Vec<ObservationEpoch>) {
        use crate::types::observation::ReceiverRole;
        use crate::types::sat::SatId;
        let t = GpsTime::from_calendar(2019, 6, 13, 18, 0, 1.0);
        let obs: Vec<Observation> = (1..=14u8)
            .map(|prn| Observation {
                sat: SatId::gps(prn).unwrap(),
                pseudorange_m: 2.0e7 + prn as f64 * 1_234.567_891,
                doppler_hz: (prn % 3 != 0).then_some(-1000.0 + prn as f64 * 1.0001),
                carrier_cycles: (prn % 4 != 0).then_some(1.1e8 + prn as f64 * 0.1253),
                cn0_dbhz: (prn % 5 != 0).then_some(30.0 + prn as f64 * 1.07),
                loss_of_lock: prn % 6 == 1,
                half_cycle_ambiguous: prn % 7 == 2,
            })
            .collect();
        let ep = ObservationEpoch { receiver: ReceiverRole::Rover, t, obs };
        let header = ObsHeader {
            marker_name: "TEST".into(),
            marker_type: "GROUND_CRAFT".into(),
            approx_position_m: Ecef::new(-2.43e6, -4.70e6, 3.54e6),
            interval_s: 1.0,
            program: "dgnss".into(),
            comments: vec!["a comment".into()],
        };
        let mut later = ep.clone();
        later.t = t.add_seconds(1.5);
        later.obs.truncate(5);
        (header, vec![ep, later])
    }

    /// Writer → reader reproduces every epoch exactly to the format's precision (F14.3:
    /// values rounded to 10⁻³; F11.7 time tags), LLI included, in both versions, and the
    /// two versions read back identically.
    #[test]
    fn epochs_round_trip_exactly_in_rinex_2_and_3() {
        use crate::formats::rinex::obs::ObsFile;
        use crate::types::observation::ReceiverRole;
        let (header, epochs) = sample_epochs();
        let q = |x: f64| format!("{x:.3}").parse::<f64>().unwrap();
        let mut read_back = Vec::new();
        for (text, version) in
            [(write_obs(&header, &epochs).unwrap(), 2.11), (write_obs_v3(&header, &epochs).unwrap(), 3.04)]
        {
            let f = ObsFile::parse(text.as_bytes(), ReceiverRole::Rover).unwrap();
            assert_eq!(f.version, version);
            assert_eq!(f.approx_position_m, Some(header.approx_position_m));
            assert_eq!(f.interval_s, Some(1.0));
            assert_eq!(f.epochs.len(), epochs.len());
            for (a, b) in epochs.iter().zip(&f.epochs) {
                assert_eq!(a.t, b.t);
                assert_eq!(a.obs.len(), b.obs.len());
                for (x, y) in a.obs.iter().zip(&b.obs) {
                    let expect = Observation {
                        sat: x.sat,
                        pseudorange_m: q(x.pseudorange_m),
                        doppler_hz: x.doppler_hz.map(q),
                        carrier_cycles: x.carrier_cycles.map(q),
                        cn0_dbhz: x.cn0_dbhz.map(q),
                        // LLI lives on the carrier field: without a carrier it is not written.
                        loss_of_lock: x.loss_of_lock && x.carrier_cycles.is_some(),
                        half_cycle_ambiguous: x.half_cycle_ambiguous && x.carrier_cycles.is_some(),
                    };
                    assert_eq!(*y, expect, "version {version}");
                }
            }
            assert!(f.epochs[0].obs.iter().any(|o| o.loss_of_lock));
            assert!(f.epochs[0].obs.iter().any(|o| o.half_cycle_ambiguous && !o.loss_of_lock));
            read_back.push(f.epochs);
        }
        assert_eq!(read_back[0], read_back[1]);
    }

    #[test]
    fn rinex3_header_has_the_required_records() {
        let (header, epochs) = sample_epochs();
        let text = write_obs_v3(&header, &epochs).unwrap();
        let labels: Vec<&str> = text.lines().map(|l| l.get(60..).unwrap_or("").trim()).collect();
        for required in [
            "RINEX VERSION / TYPE",
            "PGM / RUN BY / DATE",
            "MARKER NAME",
            "MARKER TYPE",
            "OBSERVER / AGENCY",
            "REC # / TYPE / VERS",
            "ANT # / TYPE",
            "APPROX POSITION XYZ",
            "ANTENNA: DELTA H/E/N",
            "SYS / # / OBS TYPES",
            "TIME OF FIRST OBS",
            "SYS / PHASE SHIFT",
            "END OF HEADER",
        ] {
            assert!(labels.contains(&required), "{required}");
        }
        assert!(text.contains("G    4 C1C L1C D1C S1C"));
        assert!(text.contains("\n> 2019 06 13 18 00  1.0000000  0 14\n"));
        // LLI on the carrier only; SSI 5 for 31 dB-Hz.
        assert!(text.contains("\nG01  20001234.568 5 110000000.12515"), "{text}");
        assert!(text.lines().all(|l| l.len() <= 80 || l.starts_with('G')));
    }

    #[test]
    fn header_text_and_empty_input_are_errors() {
        let (header, epochs) = sample_epochs();
        let bad = ObsHeader { marker_name: "X".repeat(61), ..header.clone() };
        assert!(matches!(write_obs(&bad, &epochs), Err(WriteError::HeaderText { .. })));
        assert!(matches!(write_obs_v3(&bad, &epochs), Err(WriteError::HeaderText { .. })));
        let bad = ObsHeader { marker_type: "X".repeat(21), ..header.clone() };
        assert!(matches!(write_obs_v3(&bad, &epochs), Err(WriteError::HeaderText { .. })));
        assert_eq!(write_obs(&header, &[]), Err(WriteError::Empty));
        assert_eq!(write_obs_v3(&header, &[]), Err(WriteError::Empty));
    }
}
