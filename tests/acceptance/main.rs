//! Acceptance tests against the simulator's truth: the product's claims, error-free data,
//! the estimators end to end on the default street route, the corrections, scenario files.
//!
//! One test binary per group (issue 17): every binary links the whole workspace, so the
//! former one-binary-per-file layout spent most of the build linking. Run one module with
//! `cargo test --release --test acceptance claims::`.

#[path = "../pva_support/mod.rs"]
mod pva_support;
#[path = "../support/mod.rs"]
mod support;

mod claims;
mod corrections_world;
mod cycle_slips;
mod error_free;
mod experiments_scenarios;
mod faults;
mod free_inertial;
mod ins_street;
mod outlier_starts;
mod pipeline_smoke;
mod pva_e2e;
mod scenario_errors;
mod scenario_route;
mod street_route;
