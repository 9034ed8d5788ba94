//! Test fixture shared by the unit tests of the least-squares fix and the GNSS/INS: satellites
//! at fixed azimuths and elevations around a site, 20 200 km away along each line of sight
//! (the GPS orbit's distance scale; these tests need the geometry, not an orbit).

use crate::types::frames::{Ecef, Geodetic};
use crate::types::sat::SatId;
use nalgebra::Vector3;

/// Eight satellites spread in azimuth, 20–80° elevation, degrees.
pub(crate) const AZEL_DEG: [(f64, f64); 8] = [
    (0.0, 80.0),
    (40.0, 35.0),
    (100.0, 50.0),
    (160.0, 25.0),
    (210.0, 60.0),
    (260.0, 30.0),
    (310.0, 45.0),
    (350.0, 20.0),
];

/// G01, G02, … at `azel_deg` (degrees) around `site`: (satellite, ECEF position, elevation rad).
pub(crate) fn satellites_around(site: &Geodetic, azel_deg: &[(f64, f64)]) -> Vec<(SatId, Ecef, f64)> {
    let c_en = site.rot_ned_from_ecef().transpose();
    let p0 = site.to_ecef();
    azel_deg
        .iter()
        .enumerate()
        .map(|(i, &(az, el))| {
            let (a, e) = (az.to_radians(), el.to_radians());
            let u = Vector3::new(a.cos() * e.cos(), a.sin() * e.cos(), -e.sin());
            (SatId::gps(i as u8 + 1).unwrap(), Ecef(p0.0 + c_en * u * 2.02e7), e)
        })
        .collect()
}
