//! Running the `dgnss` binary from the package root, and its output as text: the one helper
//! every module of this test binary calls.

use std::process::{Command, Output};

/// `dgnss ARGS` run in the package root (relative scenario paths resolve there).
pub fn dgnss(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dgnss"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

/// The standard output, lossily decoded.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The standard error, lossily decoded.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
