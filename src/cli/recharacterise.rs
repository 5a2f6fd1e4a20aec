//! `swarmtrace recharacterise`: new characterisations and distances over a run's kept
//! traces ([`crate::experiment::recharacterise`]).

use crate::cli::characterise::{CharacteriseArgs, FilterStageName, MeasureName};
use crate::cli::{note, say};
use crate::experiment::recharacterise::*;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `swarmtrace recharacterise`.
#[derive(Debug, clap::Args)]
pub struct RecharacteriseArgs {
    /// A run directory (as written by `evolve` or `run`) with kept traces.
    pub run_dir: PathBuf,
    /// The measure.
    #[arg(long, value_enum)]
    pub measure: MeasureName,
    /// State count: discretisation levels K, 2..=255 [default: 3].
    #[arg(long)]
    pub k: Option<u32>,
    /// State count: filter threshold T in [0, 1) [default: 0.01].
    #[arg(long)]
    pub filter: Option<f64>,
    /// State count: where the filter applies [default: merged].
    #[arg(long, value_enum)]
    pub filter_stage: Option<FilterStageName>,
    /// Average state: number of time windows W, dividing the steps [default: 10].
    #[arg(long)]
    pub windows: Option<u32>,
    /// Output directory (one gen-NNNN/ per generation with kept traces).
    #[arg(long)]
    pub out: PathBuf,
}

/// `swarmtrace recharacterise`.
pub fn cli(a: RecharacteriseArgs) -> Result<()> {
    let cfg = CharacteriseArgs {
        traces: a.run_dir.join("unused"),
        measure: a.measure,
        k: a.k,
        filter: a.filter,
        filter_stage: a.filter_stage,
        windows: a.windows,
        out: std::env::temp_dir().join("swarmtrace-recharacterise.parquet"),
    }
    .config()?;
    let recs = recharacterise(&a.run_dir, &cfg.measure, &a.out)?;
    for r in &recs {
        say!("{:<12} {:<8} {}", r.stage, r.action, r.output);
    }
    let ran = recs.iter().filter(|r| r.action == "ran").count();
    note!(
        "{}: {ran} output(s) computed, {} current; no simulation run",
        a.out.display(),
        recs.len() - ran
    );
    Ok(())
}
