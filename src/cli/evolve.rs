//! `swarmtrace evolve`: one run of one treatment of a pipeline.

use crate::cli::note;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::evolve::progress::ConsoleProgress;
use crate::evolve::spec::RunSpec;
use crate::model::task::Task;
use crate::pipeline::Pipeline;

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
    /// After the run, print on stderr where its wall time went: each stage summed over the
    /// generations run, and the rest (start-up, progress) as "other".
    #[arg(long)]
    pub profile: bool,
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
    let start = std::time::Instant::now();
    let summaries =
        crate::evolve::run_until(&spec, &a.out, a.resume, progress.as_mut(), a.stop_at_post)
            .with_context(|| format!("evolve {} run {}", spec.treatment.name, spec.run))?;
    let wall = start.elapsed();
    drop(progress);
    if a.profile {
        print_profile(&summaries, wall, &spec);
    }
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

/// The stage table of `--profile`: each stage's time summed over the generations run, its
/// share of the wall time, and what no stage accounts for.
fn print_profile(
    summaries: &[crate::evolve::GenerationSummary],
    wall: std::time::Duration,
    spec: &RunSpec,
) {
    let mut total = crate::evolve::StageTimes::default();
    for s in summaries {
        total.add(&s.times);
    }
    let w = wall.as_secs_f64().max(1e-9);
    crate::errln!(
        "profile: {} {} run {}, {} generation(s) in {:.1} s wall on {} thread(s)",
        spec.task.name(),
        spec.treatment.name,
        spec.run,
        summaries.len(),
        w,
        rayon::current_num_threads()
    );
    let stages = total.stages();
    let mut accounted = 0.0;
    for (name, d) in &stages[..7] {
        let x = d.as_secs_f64();
        accounted += x;
        crate::errln!("  {name:<44} {x:>9.2} s  {:>5.1} %", 100.0 * x / w);
    }
    crate::errln!(
        "  {:<44} {:>9.2} s  {:>5.1} %",
        "other (start-up, progress, between stages)",
        w - accounted,
        100.0 * (w - accounted) / w
    );
    let (name, d) = stages[7];
    crate::errln!("  {name:<44} {:>9.2} s  (inside evaluate)", d.as_secs_f64());
}
