//! `swarmtrace slurm PIPELINE`: the job-array scripts of an experiment, and their
//! submission ([`crate::experiment::slurm`]).

use crate::cli::{note, say};
use crate::experiment::default_out;
use crate::experiment::slurm::*;
use crate::pipeline::Pipeline;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `swarmtrace slurm`.
#[derive(Debug, clap::Args)]
pub struct SlurmArgs {
    /// The pipeline file. With external measures, the jobs run in the current directory
    /// (where their relative paths resolve), with each program's PATH directory first.
    pub pipeline: PathBuf,
    /// Experiment directory, on storage every node sees (default: out/<pipeline name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Slurm partition (default: the cluster's default partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each job, e.g. HH:MM:SS or D-HH:MM:SS (default: the partition's).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per array task (and the rayon threads of each run).
    #[arg(long, default_value_t = 1)]
    pub cpus: u32,
    /// Submit the array and the dependent report job with sbatch, and print their job ids.
    #[arg(long)]
    pub submit: bool,
}

/// `swarmtrace slurm`.
pub fn cli(a: SlurmArgs) -> Result<()> {
    let p = Pipeline::read(&a.pipeline)?;
    let dir = a.out.clone().unwrap_or_else(|| default_out(&p));
    let opts = SlurmOptions {
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus: a.cpus,
    };
    let binary = std::env::current_exe().context("locating the swarmtrace binary")?;
    let s = write_scripts(&p, &a.pipeline, &dir, &binary, &opts)?;
    let (array, report) = (s.array.to_string_lossy(), s.report.to_string_lossy());
    note!(
        "wrote {array} ({} array tasks, one per (task, treatment, run); the RUNS table in it maps index to run) and {report}",
        s.tasks.len()
    );
    if !a.submit {
        note!(
            "submit: JOB=$(sbatch --parsable {array}) && sbatch --dependency=afterok:$JOB {report}"
        );
    } else {
        let job = sbatch(&[&array])?;
        let dep = format!("--dependency=afterok:{job}");
        let rjob = sbatch(&[&dep, &report])?;
        say!("array job {job}");
        say!("report job {rjob}");
        note!(
            "submitted array job {job} ({} tasks) and report job {rjob} (afterok:{job}); logs in {}",
            s.tasks.len(),
            s.array.with_file_name("logs").display()
        );
    }
    note!(
        "failed tasks K,L,... resume when resubmitted alone: JOB=$(sbatch --parsable --array=K,L {array}) && sbatch --dependency=afterok:$JOB {report}"
    );
    Ok(())
}
