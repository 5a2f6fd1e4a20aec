//! `swarmtrace evolve`: one run of one treatment of a pipeline.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};

use super::{GenerationSummary, Progress};
use crate::pipeline::{Pipeline, RunSpec};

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
    #[arg(long)]
    pub task: Option<String>,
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

/// Progress on stderr: a bar on a terminal, one plain line per generation otherwise.
pub struct ConsoleProgress {
    bar: Option<indicatif::ProgressBar>,
    start: Instant,
    done: u32,
    best: f64,
}

impl ConsoleProgress {
    /// Progress for a run of `total` generations, `done` of them already complete.
    pub fn new(spec: &RunSpec, done: u32) -> Self {
        let total = spec.generations as u64;
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] gen {pos}/{len} {msg} (eta {eta})",
                )
                .expect("template")
                .progress_chars("=> "),
            );
            b.set_prefix(format!(
                "{} {} run {}",
                spec.task, spec.treatment.name, spec.run
            ));
            b.set_position(done as u64);
            b
        });
        ConsoleProgress {
            bar,
            start: Instant::now(),
            done: 0,
            best: f64::NEG_INFINITY,
        }
    }
}

impl Progress for ConsoleProgress {
    fn generation(&mut self, spec: &RunSpec, s: &GenerationSummary) {
        self.done += 1;
        self.best = self.best.max(s.post_fitness);
        let left = spec.generations.saturating_sub(s.generation + 1);
        let eta = self.start.elapsed().as_secs_f64() / self.done as f64 * left as f64;
        let msg = format!(
            "best fitness {:.4} post {:.4} (best so far {:.4}) archive {} species {}",
            s.best_fitness, s.post_fitness, self.best, s.archive, s.species
        );
        match &self.bar {
            Some(b) => {
                b.set_message(msg);
                b.set_position(s.generation as u64 + 1);
            }
            None => eprintln!(
                "{} {} run {}: gen {}/{} {msg} ({:.1} s, eta {:.0} s)",
                spec.task,
                spec.treatment.name,
                spec.run,
                s.generation + 1,
                spec.generations,
                self.start.elapsed().as_secs_f64(),
                eta
            ),
        }
    }
}

impl Drop for ConsoleProgress {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}

/// The run spec named by `--pipeline`, `--task`, `--treatment`, `--run`.
pub fn resolve(
    pipeline: &Pipeline,
    task: Option<&str>,
    treatment: &str,
    run: u32,
) -> Result<RunSpec> {
    let task = match task {
        Some(t) => crate::cli::parse_task(t)?,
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
    let spec = resolve(&pipeline, a.task.as_deref(), &a.treatment, a.run)?;
    let mut progress = ConsoleProgress::new(&spec, 0);
    let summaries = super::run_until(&spec, &a.out, a.resume, &mut progress, a.stop_at_post)
        .with_context(|| format!("evolve {} run {}", spec.treatment.name, spec.run))?;
    drop(progress);
    eprintln!(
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
