//! `swarmtrace export mcap`: a trace as MCAP for Foxglove ([`crate::export::mcap`]).

use crate::cli::note;
use crate::export::mcap::*;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// Arguments of `swarmtrace export mcap`.
#[derive(Debug, clap::Args)]
pub struct ExportMcapArgs {
    /// The trace file.
    pub trace: PathBuf,
    /// The individual (its id in the trace's `individual` column; 0 for `simulate` traces).
    #[arg(long, default_value_t = 0)]
    pub individual: u32,
    /// The simulation index.
    #[arg(long, default_value_t = 0)]
    pub sim: u32,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `swarmtrace export mcap`.
pub fn cli(a: ExportMcapArgs) -> Result<()> {
    let out: &Path = &a.out;
    if out.is_dir() {
        bail!(
            "--out {}: is a directory, expected a .mcap file path",
            out.display()
        );
    }
    crate::store::check_output_file(out, &[&a.trace])?;
    let r = export(&ExportConfig {
        trace: a.trace.clone(),
        individual: a.individual,
        sim: a.sim,
        out: a.out.clone(),
    })?;
    note!(
        "wrote {} ({} steps, {} messages, {} bytes)",
        a.out.display(),
        r.steps,
        r.messages,
        r.bytes
    );
    Ok(())
}
