//! `swarmtrace run PIPELINE` and `swarmtrace verify DIR`: an experiment run into its
//! directory, its report written after, and its manifest checked ([`crate::experiment`]).

use crate::experiment::pipeline::Pipeline;
use crate::experiment::*;
use anyhow::{Result, bail};
use std::path::PathBuf;

/// Arguments of `swarmtrace run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Experiment directory (default: out/<pipeline name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only these runs: treatment=NAME[,run=I][,task=T].
    #[arg(long)]
    pub only: Option<String>,
}

/// Arguments of `swarmtrace verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Experiment directory.
    pub dir: PathBuf,
    /// Also re-simulate this many sampled (individual, simulation) pairs.
    #[arg(long)]
    pub replay: Option<usize>,
}

/// `swarmtrace run`.
pub fn run_cli(a: RunArgs) -> Result<()> {
    let p = Pipeline::read(&a.pipeline)?;
    let only = match &a.only {
        Some(s) => Only::parse(s)?,
        None => Only::default(),
    };
    let dir = a.out.clone().unwrap_or_else(|| default_out(&p));
    let log = run_experiment(&p, &a.pipeline, &dir, &only, true)?;
    let ran = log.iter().filter(|e| e.action != "skipped").count();
    eprintln!(
        "{}: {} run(s) computed, {} already current; manifest {}",
        dir.display(),
        ran,
        log.len() - ran,
        dir.join("manifest.json").display()
    );
    let report = crate::report::write_report(&dir, &crate::report::default_out(&dir))?;
    for (run, what) in &report.incomplete {
        eprintln!("incomplete run {run}: {what}");
    }
    eprintln!("report: {}", report.index.display());
    Ok(())
}

/// `swarmtrace verify`.
pub fn verify_cli(a: VerifyArgs) -> Result<()> {
    let (n, bad) = verify(&a.dir)?;
    for b in &bad {
        eprintln!("MISMATCH {}: {}", b.path, b.what);
    }
    let mut failed = !bad.is_empty();
    println!(
        "{}: {n} artefacts checked, {} mismatch(es)",
        a.dir.display(),
        bad.len()
    );
    if let Some(k) = a.replay {
        let reps = replay(&a.dir, k)?;
        for r in &reps {
            match &r.problem {
                None => println!(
                    "replay {} row group {} (individual {}, sim {}): identical",
                    r.path, r.row_group, r.individual, r.sim
                ),
                Some(p) => {
                    failed = true;
                    eprintln!(
                        "REPLAY MISMATCH {} row group {} (individual {}, sim {}): {p}",
                        r.path, r.row_group, r.individual, r.sim
                    );
                }
            }
        }
    }
    if failed {
        bail!("verification failed");
    }
    Ok(())
}
