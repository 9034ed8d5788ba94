//! # sim — the dgnss synthetic world
//!
//! Generates, epoch by epoch, base and rover GNSS observations, broadcast navigation messages,
//! IMU samples and the truth behind every error term. The truth differs from what the
//! estimator knows exactly where it does in the real world: true orbits and clocks are the
//! broadcast ones plus slowly varying errors, the true ionosphere is not Klobuchar, multipath
//! is unknown to the receiver.
#![warn(missing_docs)]

pub mod channel;
pub mod constellation;
pub mod errors;
pub mod faults;
pub mod imu;
pub mod rng;
pub mod scenario;
pub mod trajectory;
pub mod validation;

pub mod outliers;
pub mod receiver;
pub mod world;
