//! Reference frames, WGS-84 and normal gravity.
//!
//! Frames are told apart by type: [`Ecef`] (WGS-84 Earth-centred Earth-fixed), [`Ned`] (local
//! north-east-down at a stated origin), [`Body`] (vehicle forward-right-down). Each wraps a
//! `nalgebra::Vector3<f64>` in SI units; the quantity (position, velocity, specific force) is in
//! the variable name (`pos_m`, `vel_m_s`). [`Geodetic`] holds latitude/longitude in radians and
//! ellipsoidal height in metres.
//!
//! Models: WGS-84 defining parameters (NIMA TR8350.2, 3rd ed., Table 3.1); ECEF↔geodetic by
//! Bowring-start fixed-point iteration (Farrell, *Aided Navigation*, §2.3); NED rotation
//! (Farrell §2.3.4); Somigliana normal gravity with second-order height correction
//! (Groves, *Principles of GNSS, Inertial and Multisensor Integrated Navigation*, eq. 2.134/2.139);
//! J2 gravitation in ECEF (Groves eq. 2.142).
//!
//! Limitations: no geoid, no gravity anomalies or deflection of the vertical (the simulator
//! and the estimator both use normal gravity; on a 1800 s car run the effect is well below the
//! GNSS error budget).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::{Deref, DerefMut};

/// WGS-84 constants.
pub mod wgs84 {
    /// Semi-major axis, m.
    pub const A_M: f64 = 6_378_137.0;
    /// Flattening.
    pub const F: f64 = 1.0 / 298.257_223_563;
    /// Semi-minor axis, m.
    pub const B_M: f64 = A_M * (1.0 - F);
    /// First eccentricity squared.
    pub const E2: f64 = F * (2.0 - F);
    /// Earth rotation rate, rad/s (IS-GPS-200 Table 20-IV value, identical to WGS-84).
    pub const OMEGA_E_RAD_S: f64 = 7.292_115_146_7e-5;
    /// Earth gravitational constant as used by GPS broadcast ephemerides, m³/s² (IS-GPS-200).
    pub const GM_M3_S2: f64 = 3.986_005e14;
    /// Second zonal harmonic J2 (NIMA TR8350.2).
    pub const J2: f64 = 1.082_629_821_313_8e-3;
    /// Normal gravity at the equator, m/s² (Somigliana).
    pub const GAMMA_E_M_S2: f64 = 9.780_325_335_9;
    /// Somigliana constant k = (b·γ_p)/(a·γ_e) − 1.
    pub const SOMIGLIANA_K: f64 = 0.001_931_852_652_41;
}

/// Speed of light in vacuum, m/s (IS-GPS-200).
pub const SPEED_OF_LIGHT_M_S: f64 = 299_792_458.0;
/// GPS L1 carrier frequency, Hz.
pub const GPS_L1_HZ: f64 = 1_575.42e6;
/// GPS L1 wavelength, m.
pub const GPS_L1_WAVELENGTH_M: f64 = SPEED_OF_LIGHT_M_S / GPS_L1_HZ;

macro_rules! frame_vector {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
        pub struct $name(pub Vector3<f64>);
        impl $name {
            /// From components.
            pub fn new(x: f64, y: f64, z: f64) -> Self { Self(Vector3::new(x, y, z)) }
            /// The zero vector.
            pub fn zeros() -> Self { Self(Vector3::zeros()) }
        }
        impl Deref for $name {
            type Target = Vector3<f64>;
            fn deref(&self) -> &Vector3<f64> { &self.0 }
        }
        impl DerefMut for $name {
            fn deref_mut(&mut self) -> &mut Vector3<f64> { &mut self.0 }
        }
        impl From<Vector3<f64>> for $name {
            fn from(v: Vector3<f64>) -> Self { Self(v) }
        }
    };
}

frame_vector!(
    /// A vector in the WGS-84 ECEF frame (x to the Greenwich meridian on the equator, z to
    /// the pole). SI units; the quantity is in the variable's name.
    Ecef
);
frame_vector!(
    /// A vector in a local north-east-down frame (origin stated by context).
    Ned
);
frame_vector!(
    /// A vector in the vehicle body frame: x forward, y right, z down.
    Body
);

/// Geodetic coordinates on the WGS-84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    /// Geodetic latitude, rad.
    pub lat_rad: f64,
    /// Longitude, rad (east positive).
    pub lon_rad: f64,
    /// Height above the ellipsoid, m.
    pub h_m: f64,
}

impl Geodetic {
    /// From degrees and metres.
    pub fn from_deg(lat_deg: f64, lon_deg: f64, h_m: f64) -> Self {
        Self { lat_rad: lat_deg.to_radians(), lon_rad: lon_deg.to_radians(), h_m }
    }

    /// Prime-vertical radius of curvature R_N, m (Farrell eq. 2.7).
    pub fn prime_vertical_radius_m(&self) -> f64 {
        let s = self.lat_rad.sin();
        wgs84::A_M / (1.0 - wgs84::E2 * s * s).sqrt()
    }

    /// Meridian radius of curvature R_M, m (Farrell eq. 2.6).
    pub fn meridian_radius_m(&self) -> f64 {
        let s = self.lat_rad.sin();
        wgs84::A_M * (1.0 - wgs84::E2) / (1.0 - wgs84::E2 * s * s).powf(1.5)
    }

    /// ECEF position, m (Farrell eq. 2.9).
    pub fn to_ecef(&self) -> Ecef {
        let n = self.prime_vertical_radius_m();
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        Ecef::new((n + self.h_m) * cl * co, (n + self.h_m) * cl * so, (n * (1.0 - wgs84::E2) + self.h_m) * sl)
    }

    /// Rotation matrix from ECEF to the local NED frame at this point (Farrell eq. 2.30).
    pub fn rot_ned_from_ecef(&self) -> Matrix3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        Matrix3::new(-sl * co, -sl * so, cl, -so, co, 0.0, -cl * co, -cl * so, -sl)
    }

    /// Express an ECEF vector in this point's NED frame.
    pub fn ned_from_ecef_vector(&self, v: &Ecef) -> Ned {
        Ned(self.rot_ned_from_ecef() * v.0)
    }

    /// Express a NED vector at this point in ECEF.
    pub fn ecef_from_ned_vector(&self, v: &Ned) -> Ecef {
        Ecef(self.rot_ned_from_ecef().transpose() * v.0)
    }
}

impl Ecef {
    /// Geodetic coordinates of this ECEF position (m). Fixed-point iteration on latitude
    /// started from Bowring's formula; converges to < 1e-12 rad in a few steps for any
    /// height from the Earth's centre region to beyond GPS orbit. Near the poles the height
    /// is taken from the z formula to stay well conditioned.
    pub fn to_geodetic(&self) -> Geodetic {
        let (x, y, z) = (self.x, self.y, self.z);
        let p = (x * x + y * y).sqrt();
        let lon = y.atan2(x);
        if p < 1e-9 {
            // On the polar axis.
            let lat = if z >= 0.0 { std::f64::consts::FRAC_PI_2 } else { -std::f64::consts::FRAC_PI_2 };
            return Geodetic { lat_rad: lat, lon_rad: 0.0, h_m: z.abs() - wgs84::B_M };
        }
        let ep2 = wgs84::E2 / (1.0 - wgs84::E2);
        let theta = (z * wgs84::A_M).atan2(p * wgs84::B_M);
        let (st, ct) = theta.sin_cos();
        let mut lat = (z + ep2 * wgs84::B_M * st.powi(3)).atan2(p - wgs84::E2 * wgs84::A_M * ct.powi(3));
        for _ in 0..10 {
            let s = lat.sin();
            let n = wgs84::A_M / (1.0 - wgs84::E2 * s * s).sqrt();
            let h = if lat.cos().abs() > 1e-3 { p / lat.cos() - n } else { z / s - n * (1.0 - wgs84::E2) };
            let new_lat = (z / p / (1.0 - wgs84::E2 * n / (n + h))).atan();
            let done = (new_lat - lat).abs() < 1e-14;
            lat = new_lat;
            if done {
                break;
            }
        }
        let s = lat.sin();
        let n = wgs84::A_M / (1.0 - wgs84::E2 * s * s).sqrt();
        let h = if lat.cos().abs() > 1e-3 { p / lat.cos() - n } else { z / s - n * (1.0 - wgs84::E2) };
        Geodetic { lat_rad: lat, lon_rad: lon, h_m: h }
    }
}

/// Azimuth (rad, clockwise from north, in [0, 2π)) and elevation (rad) of `target_ecef` seen
/// from `site`.
pub fn azimuth_elevation(site: &Geodetic, site_ecef: &Ecef, target_ecef: &Ecef) -> (f64, f64) {
    azimuth_elevation_in(&site.rot_ned_from_ecef(), site_ecef, target_ecef)
}

/// [`azimuth_elevation`] with the site's [`Geodetic::rot_ned_from_ecef`] made once for many
/// targets (the same operations on the same operands).
pub fn azimuth_elevation_in(
    rot_ned_from_ecef: &Matrix3<f64>,
    site_ecef: &Ecef,
    target_ecef: &Ecef,
) -> (f64, f64) {
    let los = Ecef(target_ecef.0 - site_ecef.0);
    let ned = Ned(rot_ned_from_ecef * los.0);
    let horiz = (ned.x * ned.x + ned.y * ned.y).sqrt();
    let el = (-ned.z).atan2(horiz);
    let az = ned.y.atan2(ned.x).rem_euclid(std::f64::consts::TAU);
    (az, el)
}

/// Magnitude of WGS-84 normal gravity at a geodetic point, m/s²: Somigliana on the ellipsoid
/// with the second-order free-air height correction (Groves eq. 2.134 and 2.139).
pub fn normal_gravity_m_s2(p: &Geodetic) -> f64 {
    let s2 = p.lat_rad.sin().powi(2);
    let g0 = wgs84::GAMMA_E_M_S2 * (1.0 + wgs84::SOMIGLIANA_K * s2) / (1.0 - wgs84::E2 * s2).sqrt();
    let m = wgs84::OMEGA_E_RAD_S.powi(2) * wgs84::A_M.powi(2) * wgs84::B_M / wgs84::GM_M3_S2;
    let h = p.h_m;
    g0 * (1.0 - 2.0 / wgs84::A_M * (1.0 + wgs84::F + m - 2.0 * wgs84::F * s2) * h
        + 3.0 * h * h / (wgs84::A_M * wgs84::A_M))
}

/// Gravitational acceleration (mass attraction only, no centrifugal term) in ECEF, m/s², from
/// the J2 model (Groves eq. 2.142). Used by ECEF strapdown mechanization, where the
/// centrifugal and Coriolis terms are written explicitly.
pub fn gravitation_ecef_m_s2(pos_m: &Ecef) -> Ecef {
    let r2 = pos_m.norm_squared();
    let r = r2.sqrt();
    let z2_r2 = pos_m.z * pos_m.z / r2;
    let k = 1.5 * wgs84::J2 * (wgs84::A_M * wgs84::A_M) / r2;
    let c = -wgs84::GM_M3_S2 / (r2 * r);
    Ecef::new(
        c * pos_m.x * (1.0 + k * (1.0 - 5.0 * z2_r2)),
        c * pos_m.y * (1.0 + k * (1.0 - 5.0 * z2_r2)),
        c * pos_m.z * (1.0 + k * (3.0 - 5.0 * z2_r2)),
    )
}

/// Gravity (gravitation plus centrifugal) in ECEF, m/s²: what a stationary accelerometer
/// feels, negated (Groves eq. 2.133).
pub fn gravity_ecef_m_s2(pos_m: &Ecef) -> Ecef {
    let w = Vector3::new(0.0, 0.0, wgs84::OMEGA_E_RAD_S);
    Ecef(gravitation_ecef_m_s2(pos_m).0 - w.cross(&w.cross(&pos_m.0)))
}

/// Earth rotation vector in ECEF, rad/s.
pub fn earth_rate_ecef_rad_s() -> Ecef {
    Ecef::new(0.0, 0.0, wgs84::OMEGA_E_RAD_S)
}

/// Skew-symmetric cross-product matrix [v×].
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equator_and_pole() {
        let e = Geodetic::from_deg(0.0, 0.0, 0.0).to_ecef();
        assert!((e.x - wgs84::A_M).abs() < 1e-9 && e.y.abs() < 1e-9 && e.z.abs() < 1e-9);
        let p = Geodetic::from_deg(90.0, 0.0, 0.0).to_ecef();
        assert!((p.z - wgs84::B_M).abs() < 1e-6);
    }

    #[test]
    fn geodetic_round_trip_riverside() {
        let g = Geodetic::from_deg(33.97, -117.33, 250.0);
        let back = g.to_ecef().to_geodetic();
        assert!((back.lat_rad - g.lat_rad).abs() < 1e-12);
        assert!((back.lon_rad - g.lon_rad).abs() < 1e-12);
        assert!((back.h_m - g.h_m).abs() < 1e-6);
    }

    #[test]
    fn normal_gravity_reference_values() {
        // Somigliana values: 9.7803253359 at the equator, 9.8321849378 at the pole (WGS-84).
        assert!((normal_gravity_m_s2(&Geodetic::from_deg(0.0, 0.0, 0.0)) - 9.780_325_335_9).abs() < 1e-9);
        assert!((normal_gravity_m_s2(&Geodetic::from_deg(90.0, 0.0, 0.0)) - 9.832_184_937_8).abs() < 1e-8);
        // The J2 + centrifugal model agrees with Somigliana to the J2-truncation level (~1e-5).
        let g = Geodetic::from_deg(34.0, -117.0, 300.0);
        let gv = g.ned_from_ecef_vector(&gravity_ecef_m_s2(&g.to_ecef()));
        assert!((gv.z - normal_gravity_m_s2(&g)).abs() < 2e-4, "{} vs {}", gv.z, normal_gravity_m_s2(&g));
        assert!(gv.x.abs() < 1e-4);
    }

    #[test]
    fn elevation_of_zenith_target() {
        let g = Geodetic::from_deg(34.0, -117.0, 0.0);
        let up = Geodetic { h_m: 20_000e3, ..g }.to_ecef();
        let (_, el) = azimuth_elevation(&g, &g.to_ecef(), &up);
        assert!((el.to_degrees() - 90.0).abs() < 1e-9);
    }
}
