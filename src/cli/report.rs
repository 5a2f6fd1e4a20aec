//! `swarmtrace report DIR`: the report of an experiment directory, or of a replication
//! directory of run summaries ([`crate::report`]).

use crate::cli::{note, say};
use crate::report::*;
use std::path::PathBuf;

/// Arguments of `swarmtrace report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Experiment directory (made by `swarmtrace run`), or a replication directory of run
    /// summaries (one holding `replication.toml`, such as `data/replication`), or a sweep
    /// directory (made by `recharacterise --sweep`, holding `sweep.json`): its sensitivity
    /// section.
    pub dir: PathBuf,
    /// Report directory (default: DIR/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `swarmtrace report`.
pub fn cli(a: ReportArgs) -> anyhow::Result<()> {
    if replication::is_replication(&a.dir) {
        let out = a.out.clone().unwrap_or_else(|| default_out(&a.dir));
        let r = replication::write_replication_report(&a.dir, &out)?;
        say!(
            "wrote {} files into {} ({} of {} runs complete){}",
            r.files.len(),
            out.display(),
            r.runs.0,
            r.runs.1,
            r.doc
                .as_ref()
                .map(|d| format!("; filled the tables of {}", d.display()))
                .unwrap_or_default()
        );
        for c in &r.claims {
            say!("({}) {}", c.id, c.verdict.words());
        }
        return Ok(());
    }
    if sensitivity::is_sweep(&a.dir) {
        let out = a.out.clone().unwrap_or_else(|| default_out(&a.dir));
        let r = sensitivity::write_sensitivity_report(&a.dir, &out)?;
        say!(
            "wrote {} files of the sensitivity section into {} ({} settings, {} kept generations)",
            r.files.len(),
            out.display(),
            r.settings,
            r.generations
        );
        return Ok(());
    }
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.dir));
    let s = write_report(&a.dir, &out)?;
    for (run, what) in &s.incomplete {
        note!("incomplete run {run}: {what}");
    }
    say!(
        "wrote {} and {} CSV files ({} runs, {} incomplete)",
        s.index.display(),
        s.csv.len(),
        s.runs,
        s.incomplete.len()
    );
    Ok(())
}
