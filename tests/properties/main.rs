//! Properties over random inputs and seeds: frame conversions, simulator determinism and
//! stream independence, filter invariants and consistency, Allan-deviation recovery of the
//! IMU error model.
//!
//! One test binary per group (issue 17); run one module with
//! `cargo test --release --test properties prop_consistency::`.

#[path = "../common/mod.rs"]
mod common;
#[path = "../support/mod.rs"]
mod support;

mod fuzz;
mod imu_allan;
mod prop_allan;
mod prop_consistency;
mod prop_frames;
mod prop_invariants;
mod prop_sim;
