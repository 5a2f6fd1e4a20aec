//! The `simulate` command: run one genome in N simulations and stream the trace to Parquet.
//!
//! Simulations run in parallel (rayon) in chunks; while one chunk is encoded and written,
//! the next is simulated. Each simulation is one row group, written in simulation order,
//! so the file does not depend on the thread count, and memory is bounded by a chunk.

use std::path::PathBuf;

use rayon::prelude::*;
use serde_json::json;

use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::model::task::{Task, harmonic_mean};
use crate::rng::{Purpose, stream};
use crate::sim::{WorldParams, simulate_networks};
use crate::trace::{TraceBatch, TraceError, TraceWriter, created_by};

/// File metadata key holding the per-simulation fitness (JSON array).
pub const FITNESS_KEY: &str = "swarmtrace.fitness";

/// Errors of the `simulate` stage.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// A parameter is out of range.
    #[error("{0}")]
    Param(String),
    /// Writing the trace failed.
    #[error(transparent)]
    Trace(#[from] TraceError),
}

/// What to simulate.
#[derive(Clone, Debug)]
pub struct SimulateConfig {
    /// The task.
    pub task: Task,
    /// The controller (already validated against the task).
    pub genome: Genome,
    /// How the genome was given (`FILE.json` or `random:SEED`), for provenance.
    pub genome_spec: String,
    /// Number of simulations, ≥ 1.
    pub sims: u32,
    /// Seed of the simulations' initial conditions.
    pub seed: u64,
    /// Control steps per simulation, ≥ 1.
    pub steps: u32,
    /// The simulation setting.
    pub setting: crate::model::setting::Setting,
}

/// What a simulate run produced.
#[derive(Clone, Debug)]
pub struct SimulateReport {
    /// Fitness of each simulation, in order.
    pub fitness: Vec<f64>,
    /// Harmonic mean of the fitnesses (each floored at 1e−4).
    pub harmonic_mean: f64,
    /// Rows written.
    pub rows: u64,
    /// Bytes of the written file.
    pub bytes: u64,
}

/// The condition seed of simulation `sim` of a `simulate --seed seed` command.
pub fn condition_seed(seed: u64, sim: u32) -> u64 {
    stream(seed, Purpose::Conditions, &[sim as u64]).next_u64()
}

impl SimulateConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), SimulateError> {
        if self.sims == 0 {
            return Err(SimulateError::Param(
                "--sims must be at least 1 (got 0)".into(),
            ));
        }
        if self.steps == 0 {
            return Err(SimulateError::Param(
                "--steps must be at least 1 (got 0)".into(),
            ));
        }
        Ok(())
    }

    /// The provenance stored in the trace's file metadata.
    pub fn metadata(&self) -> serde_json::Value {
        let seeds: Vec<u64> = (0..self.sims)
            .map(|k| condition_seed(self.seed, k))
            .collect();
        json!({
            "task": self.task.name(),
            "software": created_by(),
            "seed": self.seed,
            "sims": self.sims,
            "steps": self.steps,
            "robots": self.task.robots(),
            "condition_seeds": seeds,
            "genome_spec": self.genome_spec,
            "genome_hashes": [self.genome.hash()],
            "genomes": [serde_json::to_value(&self.genome).expect("genome serialises")],
            "params": serde_json::to_value(WorldParams::with_setting(&self.setting)).expect("params serialise"),
        })
    }

    /// Simulations `a..b`, in lock step in groups (one network batch for the robots of a
    /// group, as evolution runs an individual's simulations), the groups in parallel:
    /// each simulation's batch and fitness, in order. The rows do not depend on the
    /// grouping (`tests/physics.rs`), so neither does the file.
    fn run_range(&self, net: &Network, a: u32, b: u32) -> Vec<(TraceBatch, f64)> {
        let rows = self.steps as usize * self.task.robots();
        let len = (b - a) as usize;
        // Small enough groups that the cores stay busy beside the writer.
        let size = len
            .div_ceil(2 * rayon::current_num_threads().max(1))
            .clamp(1, GROUP as usize);
        let groups: Vec<(u32, u32)> = (a..b)
            .step_by(size)
            .map(|s| (s, (s + size as u32).min(b)))
            .collect();
        groups
            .into_par_iter()
            .flat_map_iter(|(s, e)| {
                let mut batches: Vec<TraceBatch> = (s..e)
                    .map(|_| TraceBatch::with_capacity(self.task, rows))
                    .collect();
                let seeds: Vec<u64> = (s..e).map(|k| condition_seed(self.seed, k)).collect();
                let ids: Vec<(u32, u32)> = (s..e).map(|k| (0, k)).collect();
                simulate_networks(
                    self.task,
                    &self.setting,
                    net,
                    &seeds,
                    self.steps,
                    &ids,
                    &mut batches,
                );
                batches.into_iter().map(|b| {
                    let f = crate::sim::fitness::fitness(self.task, &b);
                    (b, f)
                })
            })
            .collect()
    }
}

/// Simulations per parallel chunk (fixed, so memory stays bounded; output does not
/// depend on it).
const CHUNK: u32 = 20;

/// At most this many simulations run in lock step in one group (groups of 5 and 10
/// simulate equally fast; 5 keeps the cores busy beside the writer).
const GROUP: u32 = 5;

/// Runs the simulations and streams the trace to `out`. The file appears only when
/// complete (written to a temporary name, then renamed).
pub fn run(cfg: &SimulateConfig, out: &std::path::Path) -> Result<SimulateReport, SimulateError> {
    cfg.validate()?;
    let net = Network::new(&cfg.genome);
    let mut writer = TraceWriter::create(out, cfg.task, &cfg.metadata())?;
    let mut fitness = Vec::with_capacity(cfg.sims as usize);
    let mut pending: Vec<TraceBatch> = Vec::new();
    let chunks: Vec<(u32, u32)> = (0..cfg.sims)
        .step_by(CHUNK as usize)
        .map(|s| (s, (s + CHUNK).min(cfg.sims)))
        .collect();
    for &(a, b) in chunks.iter().chain(std::iter::once(&(cfg.sims, cfg.sims))) {
        let to_write = std::mem::take(&mut pending);
        let (written, produced) = rayon::join(
            || -> Result<(), TraceError> {
                for batch in to_write {
                    writer.write(batch)?;
                }
                Ok(())
            },
            || cfg.run_range(&net, a, b),
        );
        written?;
        for (batch, f) in produced {
            fitness.push(f);
            pending.push(batch);
        }
    }
    writer.append_metadata(
        FITNESS_KEY,
        serde_json::to_string(&fitness).expect("floats"),
    );
    let rows = writer.rows();
    let bytes = writer.finish()?;
    Ok(SimulateReport {
        harmonic_mean: harmonic_mean(&fitness),
        fitness,
        rows,
        bytes,
    })
}

/// Output path helper: refuses a directory or a path whose parent does not exist, with a
/// message naming it.
pub fn check_output_path(out: &std::path::Path) -> Result<PathBuf, SimulateError> {
    if out.is_dir() {
        return Err(SimulateError::Param(format!(
            "--out {}: is a directory, expected a .parquet file path",
            out.display()
        )));
    }
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(p) = parent
        && !p.is_dir()
    {
        let what = if p.exists() {
            "is not a directory"
        } else {
            "does not exist"
        };
        return Err(SimulateError::Param(format!(
            "--out {}: {} {what}",
            out.display(),
            p.display()
        )));
    }
    Ok(out.to_path_buf())
}
