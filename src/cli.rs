//! The command line: plain `Args` structs of what the user typed (clap), each turned into
//! a validated stage configuration before any work starts.
//!
//! Face: the only module (with [`crate::bench`]) that uses clap and anyhow; nothing imports
//! it.

pub mod audit;
pub mod characterise;
pub mod distance;
pub mod evolve;
pub mod genome;
pub mod mcap;
pub mod recharacterise;
pub mod report;
pub mod run;
pub mod slurm;
pub mod summarise;

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use crate::controller::genome::Genome;
use crate::model::task::Task;
use crate::sim::simulate::{self, SimulateConfig};

/// swarmtrace: evolutionary swarm robotics over recorded sensor-effector traces.
#[derive(Debug, Parser)]
#[command(name = "swarmtrace", version, about)]
pub struct Args {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate one genome on a task and write the trace to Parquet.
    Simulate(SimulateArgs),
    /// Run every (task, treatment, run) of a pipeline into an experiment directory.
    Run(crate::cli::run::RunArgs),
    /// Recompute characterisations and distances over a run's kept traces (no simulation).
    Recharacterise(crate::cli::recharacterise::RecharacteriseArgs),
    /// Re-hash every artefact of an experiment (and optionally replay simulations).
    Verify(crate::cli::run::VerifyArgs),
    /// Write (and with --submit, submit) a Slurm job array running a pipeline on a cluster.
    Slurm(crate::cli::slurm::SlurmArgs),
    /// Write an experiment's report (index.html with figures, tests, tables; CSV files), or a
    /// replication's from its run summaries (SVG, CSV, Markdown tables).
    Report(crate::cli::report::ReportArgs),
    /// Summarise one run directory: one row per generation (fitness, post-evaluation,
    /// novelty, archive, species, state counts) with its provenance, as Parquet.
    Summarise(crate::cli::summarise::SummariseArgs),
    /// Genome tools: `genome export FILE --format json|dot`.
    Genome(crate::cli::genome::GenomeArgs),
    /// Evolve one run of one treatment of a pipeline (NEAT with novelty search).
    Evolve(crate::cli::evolve::EvolveArgs),
    /// Time one paper-scale evolution generation by stage.
    BenchEvolve(crate::bench::evolve::BenchEvolveArgs),
    /// Measure simulator and trace-writer throughput (prints figures and conditions).
    Bench(crate::bench::sim::BenchArgs),
    /// Characterise every individual of a trace: state-count, average-state or domain.
    Characterise(crate::cli::characterise::CharacteriseArgs),
    /// Distance matrix between characterisations (and a second file, e.g. an archive).
    Distances(crate::cli::distance::DistancesArgs),
    /// Measure characterisation and distance throughput (prints figures and conditions).
    BenchCharacterise(crate::bench::characterise::BenchCharacteriseArgs),
    /// Check a trace file or every trace of a run directory: schema, ranges, ids, physics,
    /// energy, fitness, and (--replay) re-simulation bit for bit.
    Audit(crate::cli::audit::AuditArgs),
    /// Measure audit throughput (robot-steps per second on one core, reading included).
    BenchAudit(crate::bench::audit::BenchAuditArgs),
    /// Export one simulation of a trace as MCAP for Foxglove (3D scene and plots).
    ExportMcap(crate::cli::mcap::ExportMcapArgs),
}

/// Arguments of `swarmtrace simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Task: aggregation or resource-sharing.
    #[arg(long)]
    pub task: String,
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
}

/// Parses a task name, with an error listing the known ones.
pub fn parse_task(name: &str) -> Result<Task> {
    name.parse().map_err(anyhow::Error::msg)
}

fn simulate_cmd(a: SimulateArgs) -> Result<()> {
    let task = parse_task(&a.task)?;
    let genome = Genome::load(&a.genome, task)?;
    let cfg = SimulateConfig {
        task,
        genome,
        genome_spec: a.genome.clone(),
        sims: a.sims,
        seed: a.seed,
        steps: a.steps,
        setting: match &a.setting {
            Some(p) => crate::experiment::pipeline::Pipeline::read(p)?.setting,
            None => crate::model::setting::Setting::default(),
        },
    };
    cfg.validate()?;
    let out = simulate::check_output_path(&a.out)?;
    let report = simulate::run(&cfg, &out)?;
    for (k, f) in report.fitness.iter().enumerate() {
        println!("sim {k}\tfitness {f:.6}");
    }
    println!("harmonic mean fitness {:.6}", report.harmonic_mean);
    eprintln!(
        "wrote {} ({} rows, {} bytes, {:.1} bytes/row)",
        out.display(),
        report.rows,
        report.bytes,
        report.bytes as f64 / report.rows.max(1) as f64
    );
    if let Some(kb) = crate::bench::peak_rss_kb() {
        eprintln!("peak RSS {:.1} MB", kb as f64 / 1024.0);
    }
    Ok(())
}

/// Runs the command line; errors are returned for `main` to print.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Simulate(a) => simulate_cmd(a),
        Command::Evolve(a) => crate::cli::evolve::cli(a),
        Command::Run(a) => crate::cli::run::run_cli(a),
        Command::Recharacterise(a) => crate::cli::recharacterise::cli(a),
        Command::Verify(a) => crate::cli::run::verify_cli(a),
        Command::Slurm(a) => crate::cli::slurm::cli(a),
        Command::Report(a) => crate::cli::report::cli(a),
        Command::Summarise(a) => crate::cli::summarise::cli(a),
        Command::Genome(a) => crate::cli::genome::cli(a),
        Command::BenchEvolve(a) => crate::bench::evolve::run(a),
        Command::Bench(a) => crate::bench::sim::run(a),
        Command::Characterise(a) => crate::cli::characterise::cli(a),
        Command::Distances(a) => crate::cli::distance::cli(a),
        Command::BenchCharacterise(a) => crate::bench::characterise::run(a),
        Command::Audit(a) => crate::cli::audit::cli(a),
        Command::BenchAudit(a) => crate::bench::audit::bench_cli(a),
        Command::ExportMcap(a) => crate::cli::mcap::cli(a),
    }
}

/// Entry point of the binary: parse, run, print errors, and exit non-zero on failure.
pub fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
