//! `swarmtrace evolve`: one run of one treatment of a pipeline.

use crate::cli::note;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::evolve::progress::ConsoleProgress;
use crate::evolve::spec::RunSpec;
use crate::experiment::pipeline::Pipeline;
use crate::model::task::Task;

/// Arguments of `swarmtrace evolve`.
#[derive(Debug, clap::Args)]
pub struct EvolveArgs {
    /// The pipeline file (TOML).
    #[arg(long)]
    pub pipeline: PathBuf,
    /// Treatment name, as in the pipeline's `[treatments.NAME]`.
    #[arg(long)]
    pub treatment: String,
    /// Run index, 0..runs.
    #[arg(long)]
    pub run: u32,
    /// Task (needed when the pipeline has more than one).
    #[arg(long, value_parser = crate::cli::task_parser())]
    pub task: Option<Task>,
    /// The run directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue an interrupted run from its last complete generation.
    #[arg(long)]
    pub resume: bool,
    /// Stop after the first generation whose champion's post-evaluated harmonic mean
    /// reaches this value (for studies that only ask whether a run escapes a local
    /// maximum); the run stays resumable to its full length.
    #[arg(long, value_name = "FITNESS")]
    pub stop_at_post: Option<f64>,
}

/// The run spec named by `--pipeline`, `--task`, `--treatment`, `--run`.
pub fn resolve(
    pipeline: &Pipeline,
    task: Option<Task>,
    treatment: &str,
    run: u32,
) -> Result<RunSpec> {
    let task = match task {
        Some(t) => t,
        None if pipeline.tasks.len() == 1 => pipeline.tasks[0].task,
        None => anyhow::bail!(
            "pipeline `{}` has several tasks ({}): pass --task",
            pipeline.name,
            pipeline
                .tasks
                .iter()
                .map(|t| t.task.name())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    pipeline
        .run_spec(task, treatment, run)
        .map_err(anyhow::Error::msg)
}

/// Runs the command.
pub fn cli(a: EvolveArgs) -> Result<()> {
    let pipeline = Pipeline::read(&a.pipeline)?;
    let spec = resolve(&pipeline, a.task, &a.treatment, a.run)?;
    let mut progress: Box<dyn crate::evolve::Progress> = if crate::cli::quiet() {
        Box::new(crate::evolve::Quiet)
    } else {
        Box::new(ConsoleProgress::new(&spec, 0))
    };
    let summaries =
        crate::evolve::run_until(&spec, &a.out, a.resume, progress.as_mut(), a.stop_at_post)
            .with_context(|| format!("evolve {} run {}", spec.treatment.name, spec.run))?;
    drop(progress);
    note!(
        "{}: {} generation(s) run, {} of {} complete",
        a.out.display(),
        summaries.len(),
        summaries
            .last()
            .map_or(0, |s| s.generation + 1)
            .max(if summaries.is_empty() {
                spec.generations
            } else {
                0
            }),
        spec.generations
    );
    Ok(())
}
