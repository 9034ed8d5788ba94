//! `dgnss merge DIR... [--out DIR]`: combine the shard directories of one sweep into exactly
//! what an unsharded run writes (same files, byte for byte).

use super::CliError;
use std::path::PathBuf;

/// Arguments of `dgnss merge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Shard output directories (each written with --shard K/N of the same sweep).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the merged sweep (default: the first DIR); written whole or not at all
    /// (dgnss::output::OutputSet).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run the command.
pub fn run(a: Args) -> Result<(), CliError> {
    let out = a.out.clone().unwrap_or_else(|| a.dirs[0].clone());
    // Staged and published whole: a failed or killed merge leaves --out as it was.
    let set = dgnss::output::OutputSet::begin(&out, super::SWEEP_FAMILY).map_err(CliError::msg)?;
    dgnss::experiments::merge(&a.dirs, set.dir()).map_err(CliError::msg)?;
    set.commit().map_err(CliError::msg)?;
    println!(
        "merged {} director{} into {}",
        a.dirs.len(),
        if a.dirs.len() == 1 { "y" } else { "ies" },
        out.display()
    );
    Ok(())
}
