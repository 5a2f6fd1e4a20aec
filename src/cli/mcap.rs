//! `swarmtrace export mcap`: a trace as MCAP for Foxglove ([`crate::export::mcap`]).

use crate::cli::note;
use crate::export::mcap::*;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// Arguments of `swarmtrace export mcap`.
#[derive(Debug, clap::Args)]
pub struct ExportMcapArgs {
    /// The trace file (or give --champion instead).
    #[arg(required_unless_present = "champion")]
    pub trace: Option<PathBuf>,
    /// The individual (its id in the trace's `individual` column; 0 for `simulate` traces).
    #[arg(long, conflicts_with = "champion")]
    pub individual: Option<u32>,
    /// A generation directory (`RUN/gen-NNNN`): export its post-evaluated champion, from
    /// its `post-evaluation-traces.parquet`, without looking up the champion's id.
    #[arg(long, value_name = "GEN_DIR", conflicts_with = "trace")]
    pub champion: Option<PathBuf>,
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
    let (trace, individual) = match (&a.trace, &a.champion) {
        (Some(t), None) => (t.clone(), a.individual.unwrap_or(0)),
        (None, Some(g)) => champion(g)?,
        _ => bail!("give a TRACE or --champion GEN_DIR"),
    };
    crate::store::check_output_file(out, &[&trace])?;
    let r = export(&ExportConfig {
        trace: trace.clone(),
        individual,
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

/// The post-evaluation trace of generation directory `gen` and the one individual in it
/// (the generation's champion).
fn champion(gen_dir: &Path) -> Result<(PathBuf, u32)> {
    let trace = gen_dir.join("post-evaluation-traces.parquet");
    if !trace.is_file() {
        bail!(
            "--champion {}: no post-evaluation-traces.parquet there (give a generation directory, RUN/gen-NNNN)",
            gen_dir.display()
        );
    }
    let meta = crate::trace::TraceReader::open(&trace)?.meta()?;
    match meta.individuals.as_deref() {
        Some([id]) => Ok((trace, *id)),
        _ => bail!(
            "{}: expected the one champion in its metadata `individuals`",
            trace.display()
        ),
    }
}
