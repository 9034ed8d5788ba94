//! The `dgnss` binary end to end: `check`, `sky`, `run`, `process`, `simulate`, the
//! experiment commands, their files, and one-line errors with exit code 2.
//!
//! One test binary per group (issue 17); run one module with
//! `cargo test --release --test cli cli_run::`.

#[path = "../common/mod.rs"]
mod common;

mod bad_input;
mod bin;
mod cli;
mod cli_run;
mod experiments_cli;
mod hostile;
mod pva_cli;
mod world_cli;
mod world_output;
