//! `swarmtrace distances`: the command line of the distance stage
//! ([`crate::distance::batch`]).

use crate::cli::note;
use crate::distance::batch::*;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `swarmtrace distances`.
#[derive(Debug, clap::Args)]
pub struct DistancesArgs {
    /// Characterisation file (the matrix rows, and the first columns).
    #[arg(long)]
    pub chars: PathBuf,
    /// A second characterisation file of the same measure (further columns, e.g. an
    /// archive).
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Output Parquet file.
    #[arg(long)]
    pub out: PathBuf,
}

/// `swarmtrace distances`: run and print a summary.
pub fn cli(a: DistancesArgs) -> Result<()> {
    let t = std::time::Instant::now();
    let r = run(&a.chars, a.against.as_deref(), &a.out)?;
    note!(
        "{} distances: {} × {} matrix in {:.3} s; wrote {} ({} bytes)",
        r.distance.name(),
        r.rows,
        r.cols,
        t.elapsed().as_secs_f64(),
        a.out.display(),
        r.bytes
    );
    Ok(())
}
