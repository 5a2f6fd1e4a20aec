//! The command line: plain `Args` structs of what the user typed (clap), each turned into
//! a validated stage configuration before any work starts.
//!
//! Face: the only module (with [`crate::bench`]) that uses clap and anyhow; nothing imports
//! it.

pub mod audit;
pub mod characterise;
pub mod compare;
pub mod distance;
pub mod evolve;
pub mod explore;
pub mod genome;
pub mod mcap;
pub mod recharacterise;
pub mod report;
pub mod run;
pub mod slurm;
pub mod summarise;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};

use crate::controller::genome::Genome;
use crate::model::task::Task;
use crate::sim::simulate::{self, SimulateConfig};

/// Set by `-q/--quiet`: [`note!`] and [`say!`] print nothing.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Whether `-q/--quiet` was given.
pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// An informational line on stderr (what was written, how long it took), not printed under
/// `-q`.
macro_rules! note {
    ($($t:tt)*) => {
        if !$crate::cli::quiet() {
            $crate::errln!($($t)*);
        }
    };
}

/// A line of a command's human-readable report on stdout, not printed under `-q` (a
/// `--json` report and an export written to stdout are printed regardless).
macro_rules! say {
    ($($t:tt)*) => {
        if !$crate::cli::quiet() {
            $crate::outln!($($t)*);
        }
    };
}

pub(crate) use {note, say};

/// How a command ended when it did not fail: exit status 0, or 1 for a check (`audit`,
/// `verify`) that found problems.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Done; nothing wrong found (exit status 0).
    Clean,
    /// A check ran to the end and found problems, listed on stderr (exit status 1).
    Problems,
}

/// The `--task` values (from [`Task::ALL`]), listed by `--help` and in the error for a
/// bad one.
pub fn task_parser() -> impl TypedValueParser<Value = Task> {
    PossibleValuesParser::new(Task::ALL.map(|t| PossibleValue::new(t.name())))
        .map(|s| Task::from_name(&s).expect("a listed task name"))
}

const ABOUT_LONG: &str = "\
swarmtrace: evolutionary swarm robotics over recorded sensor-effector traces.

A reimplementation of Gomes & Christensen (GECCO 2013): simulate controllers, characterise
their recorded traces, evolve with novelty search, and run, check and report whole
experiments. The commands are listed in pipeline order.";

const AFTER_LONG: &str = "\
Exit status: 0 success; 1 a check (audit, verify) that ran and found problems; 2 an error
(bad arguments, unreadable input, a failed stage).

Old command names, kept for this release (they print a note): bench-characterise,
bench-evolve, bench-audit (now `bench characterise|evolve|audit`), `bench` without a
subcommand (now `bench sim`), export-mcap (now `export mcap`), `genome export` (now
`export genome`).

Example:
  swarmtrace -j 2 run pipelines/smoke.toml --out /tmp/smoke";

/// swarmtrace: evolutionary swarm robotics over recorded sensor-effector traces.
#[derive(Debug, Parser)]
#[command(
    name = "swarmtrace",
    version,
    about,
    long_about = ABOUT_LONG,
    after_long_help = AFTER_LONG,
    after_help = "Exit status: 0 success, 1 a check found problems (audit, verify), 2 an error.",
)]
pub struct Args {
    /// Worker threads for simulation, characterisation and distances (default: every core,
    /// or RAYON_NUM_THREADS). Results are byte-identical for any count. At most 1024.
    #[arg(short = 'j', long, global = true, value_name = "N", help_heading = "Global options",
          value_parser = clap::value_parser!(u32).range(1..=crate::model::bounds::MAX_THREADS as i64))]
    pub threads: Option<u32>,
    /// Print nothing but errors and the problems a check found: no progress, no summaries,
    /// no report text (a --json report, and an export to standard output, still print).
    #[arg(short, long, global = true, help_heading = "Global options")]
    pub quiet: bool,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands, in pipeline order.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate one genome on a task and write the trace to Parquet.
    #[command(after_long_help = "Example:
  swarmtrace simulate --task aggregation --genome random:1 --sims 10 --seed 7 --out /tmp/agg.parquet")]
    Simulate(SimulateArgs),
    /// Characterise every individual of a trace: state-count, smoothed-state-count,
    /// average-state, domain, hamming, or a pipeline's treatment (an external measure).
    #[command(
        override_usage = "swarmtrace characterise --traces <TRACES> --measure <MEASURE> [FLAGS] --out <OUT>
       swarmtrace characterise --traces <TRACES> --pipeline <FILE> --treatment <NAME> --out <OUT>",
        after_long_help = "Examples:
  swarmtrace characterise --traces /tmp/agg.parquet --measure state-count --k 3 --filter 0.01 --out /tmp/sc.parquet
  swarmtrace characterise --traces /tmp/agg.parquet --pipeline pipelines/measures.toml --treatment GRID --out /tmp/grid.parquet"
    )]
    Characterise(crate::cli::characterise::CharacteriseCommand),
    /// Distance matrix between characterisations (and a second file, e.g. an archive).
    #[command(after_long_help = "Example:
  swarmtrace distances --chars /tmp/sc.parquet --out /tmp/sc-dist.parquet")]
    Distances(crate::cli::distance::DistancesArgs),
    /// Compare distance matrices of the same individuals: Spearman, Mantel, kNN, novelty.
    ///
    /// For every pair of matrices written by `distances` over the same individuals: the
    /// Spearman correlation of their cells (each row's own cell left out), a rank Mantel
    /// test of it (p-value from seeded permutations of the individuals), the mean agreement
    /// of each row's k nearest neighbours, and the Spearman correlation of the novelty
    /// scores each matrix gives the rows (what evolution would see). A table on standard
    /// output, --json, --csv FILE. Same seed, same output, whatever -j.
    #[command(after_long_help = "Example:
  swarmtrace compare /tmp/d-sc-k2.parquet /tmp/d-sc-k3.parquet /tmp/d-as-w10.parquet --csv /tmp/cmp.csv")]
    Compare(crate::cli::compare::CompareArgs),
    /// Evolve one run of one treatment of a pipeline (NEAT with novelty search).
    #[command(after_long_help = "Example:
  swarmtrace evolve --pipeline pipelines/smoke.toml --task aggregation --treatment SC --run 0 --out /tmp/run")]
    Evolve(crate::cli::evolve::EvolveArgs),
    /// Run every (task, treatment, run) of a pipeline into an experiment directory.
    #[command(after_long_help = "Example:
  swarmtrace run pipelines/demo.toml --out out/demo --only treatment=SC,run=0")]
    Run(crate::cli::run::RunArgs),
    /// Write (with --submit, submit) a Slurm job array running a pipeline on a cluster.
    #[command(after_long_help = "Example:
  swarmtrace slurm pipelines/paper/resource-sharing.toml --out /shared/rs --cpus 4 --submit")]
    Slurm(crate::cli::slurm::SlurmArgs),
    /// Recompute characterisations and distances of a run's kept traces (no simulation).
    #[command(after_long_help = "Example:
  swarmtrace recharacterise out/demo/aggregation/SC/run-0 --measure state-count --k 2 --out /tmp/sc-k2")]
    Recharacterise(crate::cli::recharacterise::RecharacteriseArgs),
    /// Check trace files: schema, ranges, physics, energy, fitness (exit 1 on problems).
    ///
    /// Checks a trace file or every trace of a run or experiment directory: schema, ranges,
    /// ids, physics, energy, fitness, and (--replay) re-simulation bit for bit. Exit status
    /// 1 when it finds problems, 2 when it cannot run (no such path).
    #[command(after_long_help = "Example:
  swarmtrace audit out/demo --replay --json")]
    Audit(crate::cli::audit::AuditArgs),
    /// Re-hash an experiment's artefacts, optionally replay simulations (exit 1 on a mismatch).
    ///
    /// Re-hashes every artefact of the experiment manifest; --replay N also re-simulates N
    /// sampled (individual, simulation) pairs bit for bit. Exit status 1 when an artefact or
    /// a replay does not match, 2 when it cannot run (no manifest).
    #[command(after_long_help = "Example:
  swarmtrace verify out/demo --replay 5")]
    Verify(crate::cli::run::VerifyArgs),
    /// Summarise one run directory as Parquet: one row per generation, with provenance.
    ///
    /// One row per generation (fitness, post-evaluation, novelty, archive, species, state
    /// counts) with the run's provenance.
    #[command(after_long_help = "Example:
  swarmtrace summarise out/demo/aggregation/SC/run-0 --out /tmp/sc-run-0.parquet")]
    Summarise(crate::cli::summarise::SummariseArgs),
    /// Write the report of an experiment, or of a replication from its run summaries.
    ///
    /// An experiment's report is index.html with figures, tests and tables, and CSV files;
    /// a replication's (from its run summaries) is SVG, CSV and Markdown tables.
    #[command(after_long_help = "Examples:
  swarmtrace report out/demo
  swarmtrace report data/replication --out docs/replication/")]
    Report(crate::cli::report::ReportArgs),
    /// Write the explorer of a run: its behaviour space, generation by generation, in a page.
    ///
    /// A self-contained index.html (opens from file:// with no network): each generation's
    /// population and archive mapped by classical MDS of the run's stored distances,
    /// aligned between generations by Procrustes, coloured by fitness, novelty or
    /// generation of entry; hover for a point's numbers, click for its robots' paths
    /// (recorded, or re-simulated where the traces were not kept). With --experiment,
    /// every treatment's run of one index side by side and the measures compared.
    #[command(after_long_help = "Examples:
  swarmtrace explore out/demo/aggregation/SC/run-0 --out /tmp/explore-sc
  swarmtrace explore --experiment out/demo --task aggregation --run 0")]
    Explore(crate::cli::explore::ExploreArgs),
    /// Export an artefact for other tools: a trace as MCAP, a genome as JSON or Graphviz.
    #[command(
        subcommand,
        after_long_help = "Examples:
  swarmtrace export mcap /tmp/agg.parquet --sim 3 --out /tmp/agg-3.mcap
  swarmtrace export genome gen-0039/champion.json --format dot --out champion.dot"
    )]
    Export(ExportCommand),
    /// Benchmarks: print figures and their conditions.
    Bench(BenchGroup),

    // Old names, kept for one release (hidden from --help).
    /// Old name of `bench characterise`.
    #[command(hide = true)]
    BenchCharacterise(crate::bench::characterise::BenchCharacteriseArgs),
    /// Old name of `bench evolve`.
    #[command(hide = true)]
    BenchEvolve(crate::bench::evolve::BenchEvolveArgs),
    /// Old name of `bench audit`.
    #[command(hide = true)]
    BenchAudit(crate::bench::audit::BenchAuditArgs),
    /// Old name of `export mcap`.
    #[command(hide = true)]
    ExportMcap(crate::cli::mcap::ExportMcapArgs),
    /// Old name of `export genome` (`genome export FILE`).
    #[command(hide = true)]
    Genome(crate::cli::genome::GenomeArgs),
}

/// The `export` commands.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// One simulation of a trace as MCAP for Foxglove (3D scene and plots).
    #[command(after_long_help = "Example:
  swarmtrace export mcap /tmp/agg.parquet --individual 0 --sim 3 --out /tmp/agg-3.mcap")]
    Mcap(crate::cli::mcap::ExportMcapArgs),
    /// A genome as portable JSON or as a Graphviz graph of its network.
    #[command(after_long_help = "Example:
  swarmtrace export genome out/demo/aggregation/SC/run-0/gen-0039/champion.json --format dot")]
    Genome(crate::cli::genome::ExportArgs),
}

/// Arguments of `swarmtrace bench`: a benchmark, or (the old form, kept for one release)
/// the simulator benchmark's flags without `sim`.
#[derive(Debug, clap::Args)]
#[command(
    args_conflicts_with_subcommands = true,
    after_long_help = "Without a subcommand, `bench [FLAGS]` runs `bench sim [FLAGS]` (the old \
form, kept for this release).

Example:
  swarmtrace bench sim --sims 200 --repeat 3 --no-parquet --genome initial --task aggregation"
)]
pub struct BenchGroup {
    /// The benchmark.
    #[command(subcommand)]
    pub command: Option<BenchCommand>,
    /// The flags of `bench sim`, for the old form `bench [FLAGS]`.
    #[command(
        flatten,
        next_help_heading = "Old form `bench [FLAGS]` (= `bench sim [FLAGS]`)"
    )]
    pub sim: crate::bench::sim::BenchArgs,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Simulator and trace-writer throughput, robot-steps per second.
    #[command(after_long_help = "Example:
  swarmtrace bench sim --sims 16 --encodings --task aggregation")]
    Sim(crate::bench::sim::BenchArgs),
    /// Characterisation and distance throughput.
    #[command(after_long_help = "Example:
  swarmtrace bench characterise --reps 5")]
    Characterise(crate::bench::characterise::BenchCharacteriseArgs),
    /// One paper-scale evolution generation, timed by stage.
    #[command(after_long_help = "Example:
  swarmtrace -j 2 bench evolve --population 200")]
    Evolve(crate::bench::evolve::BenchEvolveArgs),
    /// Audit throughput (robot-steps per second on one core, reading included).
    #[command(after_long_help = "Example:
  swarmtrace bench audit --sims 40 --repeat 5")]
    Audit(crate::bench::audit::BenchAuditArgs),
    /// The explorer of a run, timed by stage (read, maps, paths, page).
    #[command(after_long_help = "Example:
  swarmtrace -j 2 bench explore out/paper/resource-sharing/SC/run-0")]
    Explore(crate::bench::explore::BenchExploreArgs),
}

/// Arguments of `swarmtrace simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// The task.
    #[arg(long, value_parser = task_parser())]
    pub task: Task,
    /// Controller: a genome JSON file, or random:SEED for an initial-population genome.
    #[arg(long)]
    pub genome: String,
    /// Number of simulations (≥ 1).
    #[arg(long, default_value_t = 10)]
    pub sims: u32,
    /// Seed of the simulations' initial conditions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output Parquet file.
    #[arg(long)]
    pub out: PathBuf,
    /// Control steps per simulation (0.1 s each).
    #[arg(long, default_value_t = crate::model::world::DEFAULT_STEPS)]
    pub steps: u32,
    /// Simulate in the setting of this pipeline file (its `[sensors]`, `[network]`,
    /// `[station]` and `[placement]` tables); default: swarmtrace's original setting.
    #[arg(long, value_name = "PIPELINE.toml")]
    pub setting: Option<PathBuf>,
    /// Print the report as JSON on standard output (task, genome, seed, steps, the output
    /// file, each simulation's fitness, their harmonic mean, rows and bytes).
    #[arg(long)]
    pub json: bool,
}

fn simulate_cmd(a: SimulateArgs) -> Result<()> {
    let task = a.task;
    let genome = Genome::load(&a.genome, task)?;
    let cfg = SimulateConfig {
        task,
        genome,
        genome_spec: a.genome.clone(),
        sims: a.sims,
        seed: a.seed,
        steps: a.steps,
        setting: match &a.setting {
            Some(p) => crate::pipeline::Pipeline::read(p)?.setting,
            None => crate::model::setting::Setting::default(),
        },
    };
    cfg.validate()?;
    crate::model::bounds::check_sims("--sims", a.sims as u64)?;
    crate::model::bounds::check_steps("--steps", a.steps as u64)?;
    let out = simulate::check_output_path(&a.out)?;
    // The genome file and the setting's pipeline are inputs (`random:SEED` names no file).
    let mut inputs = vec![std::path::Path::new(&a.genome)];
    inputs.extend(a.setting.as_deref());
    crate::store::check_output_file(&out, &inputs)?;
    let replaced = out.is_file();
    let report = simulate::run(&cfg, &out)?;
    if a.json {
        let j = serde_json::json!({
            "task": task.name(),
            "genome": a.genome,
            "sims": a.sims,
            "seed": a.seed,
            "steps": a.steps,
            "out": out.display().to_string(),
            "fitness": report.fitness,
            "harmonic_mean": report.harmonic_mean,
            "rows": report.rows,
            "bytes": report.bytes,
        });
        crate::outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        for (k, f) in report.fitness.iter().enumerate() {
            say!("sim {k}\tfitness {f:.6}");
        }
        say!("harmonic mean fitness {:.6}", report.harmonic_mean);
    }
    note!(
        "wrote {} ({} rows, {} bytes, {:.1} bytes/row)",
        out.display(),
        report.rows,
        report.bytes,
        report.bytes as f64 / report.rows.max(1) as f64
    );
    if replaced {
        note!(
            "note: replaced the trace that was at {}: characterisations or distances made from it no longer match it",
            out.display()
        );
    }
    if let Some(kb) = crate::bench::peak_rss_kb() {
        note!("peak RSS {:.1} MB", kb as f64 / 1024.0);
    }
    Ok(())
}

/// A note on stderr that an old command name was used (not under `-q`).
fn renamed(old: &str, new: &str) {
    note!(
        "note: `swarmtrace {old}` is now `swarmtrace {new}`; the old name goes in the next release"
    );
}

/// Runs the command line; errors are returned for `main` to print.
pub fn run(args: Args) -> Result<Outcome> {
    let clean = |r: Result<()>| r.map(|()| Outcome::Clean);
    match args.command {
        Command::Simulate(a) => clean(simulate_cmd(a)),
        Command::Characterise(a) => clean(crate::cli::characterise::cli(a)),
        Command::Distances(a) => clean(crate::cli::distance::cli(a)),
        Command::Compare(a) => clean(crate::cli::compare::cli(a)),
        Command::Evolve(a) => clean(crate::cli::evolve::cli(a)),
        Command::Run(a) => clean(crate::cli::run::run_cli(a)),
        Command::Slurm(a) => clean(crate::cli::slurm::cli(a)),
        Command::Recharacterise(a) => clean(crate::cli::recharacterise::cli(a)),
        Command::Audit(a) => crate::cli::audit::cli(a),
        Command::Verify(a) => crate::cli::run::verify_cli(a),
        Command::Summarise(a) => clean(crate::cli::summarise::cli(a)),
        Command::Report(a) => clean(crate::cli::report::cli(a)),
        Command::Explore(a) => clean(crate::cli::explore::cli(a)),
        Command::Export(ExportCommand::Mcap(a)) => clean(crate::cli::mcap::cli(a)),
        Command::Export(ExportCommand::Genome(a)) => clean(crate::cli::genome::cli(a)),
        Command::Bench(b) => clean(match b.command {
            Some(BenchCommand::Sim(a)) => crate::bench::sim::run(a),
            Some(BenchCommand::Characterise(a)) => crate::bench::characterise::run(a),
            Some(BenchCommand::Evolve(a)) => crate::bench::evolve::run(a),
            Some(BenchCommand::Audit(a)) => crate::bench::audit::bench_cli(a),
            Some(BenchCommand::Explore(a)) => crate::bench::explore::run(a),
            None => {
                renamed("bench [FLAGS]", "bench sim [FLAGS]");
                crate::bench::sim::run(b.sim)
            }
        }),
        Command::BenchCharacterise(a) => {
            renamed("bench-characterise", "bench characterise");
            clean(crate::bench::characterise::run(a))
        }
        Command::BenchEvolve(a) => {
            renamed("bench-evolve", "bench evolve");
            clean(crate::bench::evolve::run(a))
        }
        Command::BenchAudit(a) => {
            renamed("bench-audit", "bench audit");
            clean(crate::bench::audit::bench_cli(a))
        }
        Command::ExportMcap(a) => {
            renamed("export-mcap", "export mcap");
            clean(crate::cli::mcap::cli(a))
        }
        Command::Genome(a) => {
            renamed("genome export", "export genome");
            let crate::cli::genome::GenomeCommand::Export(a) = a.command;
            clean(crate::cli::genome::cli(a))
        }
    }
}

/// Entry point of the binary: parse, set the global options, run, print errors; exit
/// status 0 on success, 1 when a check found problems, 2 on an error (clap's own usage
/// errors exit 2 too).
pub fn main() -> std::process::ExitCode {
    let args = Args::parse();
    QUIET.store(args.quiet, Ordering::Relaxed);
    let threads = match args.threads {
        Some(n) => Some(n),
        None => match rayon_threads(std::env::var_os("RAYON_NUM_THREADS")) {
            Ok(n) => n,
            Err(e) => {
                crate::errln!("error: {e}");
                return std::process::ExitCode::from(2);
            }
        },
    };
    if let Some(n) = threads
        && let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
    {
        crate::errln!("error: -j {n}: {e}");
        return std::process::ExitCode::from(2);
    }
    let code = match run(args) {
        Ok(Outcome::Clean) => std::process::ExitCode::SUCCESS,
        Ok(Outcome::Problems) => std::process::ExitCode::from(1),
        Err(e) => {
            crate::errln!("error: {}", message(e.chain()));
            std::process::ExitCode::from(2)
        }
    };
    // A closed stdout pipe ended the output quietly; any other write error is exit 2.
    if let Some(e) = crate::store::stdio::stdout_error() {
        crate::errln!("error: writing to standard output: {e}");
        return std::process::ExitCode::from(2);
    }
    code
}

/// The thread count `RAYON_NUM_THREADS` asks for, under the bound of `-j`
/// ([`crate::model::bounds::MAX_THREADS`]): `None` when unset, empty or 0 (rayon's
/// default, one per core).
fn rayon_threads(v: Option<std::ffi::OsString>) -> Result<Option<u32>, String> {
    let Some(v) = v else { return Ok(None) };
    let text = v.to_string_lossy();
    let t = text.trim();
    if t.is_empty() {
        return Ok(None);
    }
    let max = crate::model::bounds::MAX_THREADS;
    match t.parse::<u64>() {
        Ok(0) => Ok(None),
        Ok(n) if n <= max => Ok(Some(n as u32)),
        Ok(n) => Err(format!(
            "RAYON_NUM_THREADS={n}: at most {max} threads (the bound of -j)"
        )),
        Err(_) => Err(format!(
            "RAYON_NUM_THREADS=`{}`: expected a thread count from 1 to {max}",
            text.escape_debug()
        )),
    }
}

/// An error and its causes joined by `: `, leaving out a cause whose text the message
/// already holds (the typed errors print their source in their own message, as
/// `{path}: {source}`, and also return it as their `source()`).
fn message<'a>(chain: impl Iterator<Item = &'a (dyn std::error::Error + 'static)>) -> String {
    let mut out = String::new();
    for e in chain {
        let text = e.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.contains(&text) {
            out += ": ";
            out += &text;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_the_message_is_printed_once() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let typed = crate::trace::TraceError::Io {
            path: "t.parquet".into(),
            source: io(),
        };
        let e = anyhow::Error::new(typed);
        assert_eq!(message(e.chain()), "t.parquet: no such file");
        // A context above a cause it does not repeat keeps both.
        let e = anyhow::Error::new(io()).context("reading t.parquet");
        assert_eq!(message(e.chain()), "reading t.parquet: no such file");
        assert_eq!(
            message(anyhow::Error::msg("plain").chain()),
            "plain".to_string()
        );
    }
}
