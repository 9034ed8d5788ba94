//! The RINEX navigation reader on the real files in `../shared/data/rinex`: every file
//! parses, header values are read, and the known-corrupt PRN01 record of 2010-07-02 is
//! rejected while every other PRN01 record of that day is kept.

use crate::common;

use estimator::ephemeris::EphemerisStore;
use estimator::rinex::nav::{NavFile, RejectReason};
use estimator::sat::SatId;
use estimator::time::GpsTime;

#[test]
fn corrupt_prn01_record_of_brdc1830_is_rejected_and_others_kept() {
    let test = "corrupt_prn01_record_of_brdc1830_is_rejected_and_others_kept";
    let Some(path) = common::data_file(test, "rinex/brdc1830.10n") else { return };
    let nav = NavFile::read(&path).unwrap();
    let g01 = SatId::gps(1).unwrap();
    let bad_toc = GpsTime::from_calendar(2010, 7, 2, 6, 0, 0.0);
    for r in &nav.rejected {
        println!("rejected line {} {} {}: {}", r.line, r.sat, r.toc, r.reason);
    }
    // Exactly one record is rejected: PRN01 at 06:00:00, first line 905, by the neighbour check.
    assert_eq!(nav.rejected.len(), 1, "{:?}", nav.rejected);
    let r = &nav.rejected[0];
    assert_eq!((r.sat, r.toc, r.line), (g01, bad_toc, 905));
    assert!((r.ephemeris.af0_s - 0.364717096090e-03).abs() < 1e-15);
    match &r.reason {
        RejectReason::InconsistentWithNeighbours { position_diff_m, clock_diff_m, .. } => {
            // The issue describes it as ~31 000 km off in orbit and 0.36 ms (≈ 150 km) off in clock.
            assert!(position_diff_m.iter().all(|&d| d > 1e6), "{position_diff_m:?}");
            assert!(clock_diff_m.iter().all(|&d| d > 1e5), "{clock_diff_m:?}");
        }
        other => panic!("wrong reason {other:?}"),
    }
    // The other 13 PRN01 records (file lines listed by `grep -n '^ 1 10' brdc1830.10n`) are kept.
    let kept: Vec<GpsTime> = nav.ephemerides.iter().filter(|e| e.sat == g01).map(|e| e.toc).collect();
    assert_eq!(kept.len(), 13, "{kept:?}");
    assert!(!kept.contains(&bad_toc));
    // PRN01 (SVN49) is flagged unhealthy (63) in every other record of the day: the corrupt
    // record was the only one a receiver would have selected. After screening, none is.
    let store: EphemerisStore = nav.to_store();
    assert!(store.select(g01, GpsTime::from_calendar(2010, 7, 2, 6, 30, 0.0)).is_err());
    assert!(nav.ephemerides.iter().filter(|e| e.sat == g01).all(|e| !e.is_healthy()));
}

#[test]
fn all_shared_nav_files_parse() {
    let test = "all_shared_nav_files_parse";
    // (file, version, expected GPS records, header has Klobuchar parameters)
    let cases = [
        ("rinex/brdc1820.10n", 2.0, 421, true),
        ("rinex/brdc1830.10n", 2.0, 0, true),
        ("rinex/brdc1180.21n", 2.0, 0, true),
        ("rinex/07590920.05n", 2.1, 0, true),
        ("rinex/30400920.05n", 2.1, 0, true),
        ("rinex/ESBC00DNK_R_20201770000_01D_MN.rnx.gz", 3.05, 257, true),
    ];
    for (rel, version, n, iono) in cases {
        let Some(path) = common::data_file(test, rel) else { return };
        let nav = NavFile::read(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        println!(
            "{rel}: version {} · {} GPS ephemerides · {} rejected · {} other-system records skipped · iono {:?}",
            nav.version,
            nav.ephemerides.len(),
            nav.rejected.len(),
            nav.skipped_records,
            nav.iono
        );
        assert!((nav.version - version).abs() < 1e-9, "{rel}: version {}", nav.version);
        if n > 0 {
            assert_eq!(nav.ephemerides.len() + nav.rejected.len(), n, "{rel}");
        }
        assert!(!nav.ephemerides.is_empty());
        assert_eq!(nav.iono.is_some(), iono, "{rel}");
        for e in &nav.ephemerides {
            // t_oe within the 4 h fit of t_oc is what every real upload shows.
            assert!(e.toe.seconds_since(e.toc).abs() <= 7200.0, "{rel} {} {}", e.sat, e.toc);
            assert!(e.transmit_time.is_none_or(|t| t.seconds_since(e.toe).abs() < 302_400.0));
        }
    }
}

#[test]
fn rinex3_header_klobuchar_values() {
    let test = "rinex3_header_klobuchar_values";
    let Some(path) = common::data_file(test, "rinex/ESBC00DNK_R_20201770000_01D_MN.rnx.gz") else { return };
    let io = NavFile::read(&path).unwrap().iono.unwrap();
    assert_eq!(io.alpha, [4.6566e-09, 1.4901e-08, -5.9605e-08, -1.1921e-07]);
    assert_eq!(io.beta, [8.1920e+04, 9.8304e+04, -6.5536e+04, -5.2429e+05]);
}
