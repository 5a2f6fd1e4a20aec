//! `swarmtrace explore RUN_DIR --out DIR` (or `--experiment EXP --task T --run I`): the
//! explorer page of a run, or of every treatment's run of one index ([`crate::explore`]).

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::cli::{say, task_parser};
use crate::explore::{Resimulate, explore_experiment, explore_run};
use crate::model::task::Task;

/// Arguments of `swarmtrace explore`.
#[derive(Debug, clap::Args)]
pub struct ExploreArgs {
    /// The run directory (`DIR/<task>/<treatment>/run-<i>` of `swarmtrace run`, or the
    /// `--out` of `swarmtrace evolve`); not with --experiment.
    pub run_dir: Option<PathBuf>,
    /// An experiment directory (made by `swarmtrace run`): every treatment's run --run of
    /// --task side by side, and the measures compared on the populations with kept traces.
    #[arg(long, value_name = "EXP_DIR", requires_all = ["task", "run"], conflicts_with = "run_dir")]
    pub experiment: Option<PathBuf>,
    /// The task (with --experiment).
    #[arg(long, value_parser = task_parser())]
    pub task: Option<Task>,
    /// The run index (with --experiment).
    #[arg(long, value_name = "I")]
    pub run: Option<u32>,
    /// Output directory: index.html (self-contained) and explore.json. Required with
    /// RUN_DIR; with --experiment, default EXP_DIR/explore/<task>/run-<i> (which the
    /// experiment report links).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where a generation's traces were not kept: re-simulate its N fittest and N most
    /// novel individuals (from their genomes and the generation's condition seeds), or
    /// `all` of them (as slow as the run's own simulations), or 0 for none.
    #[arg(long, value_name = "N|all", default_value = "1", value_parser = resimulate_parser)]
    pub resimulate: Resimulate,
}

fn resimulate_parser(s: &str) -> Result<Resimulate, String> {
    if s == "all" {
        return Ok(Resimulate::All);
    }
    s.parse::<u32>()
        .map(Resimulate::Top)
        .map_err(|_| format!("`{s}` is not a count of individuals or `all`"))
}

/// `swarmtrace explore`.
pub fn cli(a: ExploreArgs) -> Result<()> {
    let r = match (&a.run_dir, &a.experiment) {
        (Some(dir), None) => {
            let Some(out) = &a.out else {
                bail!(
                    "explore {}: --out DIR is required with a run directory",
                    dir.display()
                );
            };
            explore_run(dir, out, a.resimulate)?
        }
        (None, Some(exp)) => {
            let (Some(task), Some(run)) = (a.task, a.run) else {
                bail!("explore --experiment needs --task and --run");
            };
            let out = a
                .out
                .clone()
                .unwrap_or_else(|| crate::explore::default_experiment_out(exp, task, run));
            explore_experiment(exp, task, run, &out, a.resimulate)?
        }
        _ => bail!("explore: give a run directory, or --experiment EXP_DIR --task T --run I"),
    };
    say!(
        "wrote {} ({:.1} MB): {} generation map(s), paths of {} individuals recorded and {} re-simulated",
        r.index.display(),
        r.bytes as f64 / 1e6,
        r.generations,
        r.recorded,
        r.resimulated
    );
    Ok(())
}
