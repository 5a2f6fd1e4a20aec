//! `swarmtrace summarise RUN_DIR --out FILE`: a run's summary ([`crate::report::summary`]).

use crate::cli::note;
use crate::report::summary::*;
use std::path::PathBuf;

/// Arguments of `swarmtrace summarise`.
#[derive(Debug, clap::Args)]
pub struct SummariseArgs {
    /// The run directory (`DIR/<task>/<treatment>/run-<i>` of `swarmtrace run`, or the
    /// `--out` of `swarmtrace evolve`).
    pub run_dir: PathBuf,
    /// Output Parquet file (its directory is created).
    #[arg(long)]
    pub out: PathBuf,
    /// Summarise an incomplete run up to its first missing generation instead of refusing.
    #[arg(long)]
    pub partial: bool,
}

/// `swarmtrace summarise`.
pub fn cli(a: SummariseArgs) -> anyhow::Result<()> {
    crate::store::check_output_file(&a.out, &[&a.run_dir])?;
    let s = summarise(&a.run_dir, a.partial)?;
    write(&s, &a.out)?;
    note!(
        "{}: {} generation(s) of {} {}/{} run {}{}",
        a.out.display(),
        s.rows.len(),
        s.metadata.experiment,
        s.metadata.task,
        s.metadata.treatment,
        s.metadata.run,
        if s.metadata.complete {
            ""
        } else {
            " (partial)"
        }
    );
    Ok(())
}
