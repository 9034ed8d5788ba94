//! Validation against independent references: the real RINEX data in `../shared/data`
//! (GEONET, Spirent, IGS precise orbits) and RTKLIB's atmosphere models.
//!
//! Absent reference data are a printed skip, a failure under `DGNSS_REQUIRE_SHARED_DATA`
//! (`common`). One test binary per group (issue 17); run one module with
//! `cargo test --release --test validation iono_real::`.

#[path = "../common/mod.rs"]
mod common;

mod corrections_real;
mod iono_real;
mod rinex_nav_real;
mod rinex_obs_real;
mod val_atmosphere;
mod val_broadcast_vs_sp3;
