//! The `audit` command: checks that a recorded trace is what the simulator would have
//! written (issue 7).
//!
//! On a trace file, or on every trace file under a directory (`traces.parquet`,
//! `post-evaluation-traces.parquet`, or any `.parquet` file given directly), it checks:
//! the schema and the field metadata; every value finite and within its range (`min`/`max`
//! field metadata for sensors and effectors, the arena for positions); every (individual,
//! sim, step, robot) present once and in order, one simulation per row group; robots never
//! overlapping nor leaving the arena; dead rows as the model writes them; for resource
//! sharing, energy changing step to step as the model says (drain from the recorded
//! effectors, charge for at most one eligible robot, death at zero); the provenance
//! (condition seeds from the seed, genome hashes against the stored genomes); the recorded
//! fitness (`swarmtrace.fitness`) bit-equal to the fitness recomputed from the rows; the
//! poses of step 0 from the condition seed, every later pose from the previous one, the
//! recorded effectors and the collision rule; every sensor recomputed from the recorded
//! poses with the simulator's own sensor model ([`crate::sim::sensors`], issue 16,
//! `docs/audit.md`); and,
//! with `--replay`, the rows re-simulated from the stored genome and condition seed equal
//! bit for bit.
//!
//! The checks are single passes over the column slices of each row group, so that
//! auditing runs at several million robot-steps per second on one core, reading included
//! (`swarmtrace bench-audit`).
//!
//! Stage layer: imports the simulator, and [`crate::model::conditions`] for the seeds of
//! the simulations it checks and replays (not `evolve`: `tests/layers.rs` refuses it).
//! Must not write any file.
//!
//! One file per family of checks, which [`audit_file`] runs row group by row group:
//!
//! - `load.rs`: the trace files under a path, each opened as a trace and as Parquet, its
//!   row groups read one record batch each and viewed as column slices.
//! - `metadata.rs`: the schema and field metadata, and the provenance metadata gathered
//!   into the plan the rows are checked against.
//! - `genomes.rs`: the stored genomes, checked against the recorded genome hashes.
//! - `ids.rs`: the row ids, one simulation per row group, rows in (step, robot) order.
//! - `values.rs`: every value finite and within its range.
//! - `kinematics.rs`: overlaps, the poses of step 0, and every later pose from the
//!   previous one and the recorded effectors.
//! - `energy.rs`: the dead rows, and resource sharing's energy, charging station and their
//!   sensors.
//! - `sensors.rs`: every sensor recomputed from the recorded poses.
//! - `fitness.rs`: the recorded fitness against the one recomputed from the rows.
//! - `replay.rs`: `--replay`, the rows re-simulated and compared bit for bit.
//! - `report.rs`: the findings, the per-file and whole reports (the `--json` output) and
//!   the options.
//! - `error.rs`: the errors that stop the audit before any finding.

mod energy;
mod error;
mod fitness;
mod genomes;
mod ids;
mod kinematics;
mod load;
mod metadata;
mod replay;
mod report;
mod sensors;
mod values;

use std::path::Path;
use std::time::Instant;

pub use energy::ENERGY_TOLERANCE;
pub use error::AuditError;
pub use fitness::recorded_fitness;
pub use kinematics::POSITION_TOLERANCE;
pub use load::{keep_freed_memory, trace_files};
pub use report::{AuditOptions, AuditReport, FileReport, Finding};
pub use sensors::{SENSOR_SLACK_HEADING, SENSOR_SLACK_POSITION, SENSOR_TOLERANCE};

use crate::model::task::Task;
use crate::trace::TraceBatch;
use error::Result;
use genomes::load_genomes;
use load::{Cols, Opened};
use report::{RgCtx, Sink};

/// Audits every trace file under `path` (see [`trace_files`]).
pub fn audit_path(path: &Path, opts: &AuditOptions) -> Result<AuditReport> {
    let t0 = Instant::now();
    let files = trace_files(path)?;
    let mut report = AuditReport::default();
    for f in files {
        let r = audit_file(&f, opts);
        report.robot_steps += r.robot_steps;
        report.files.push(r);
    }
    report.seconds = t0.elapsed().as_secs_f64();
    report.ok = report.files.iter().all(FileReport::ok);
    Ok(report)
}

/// Audits one trace file. Never fails: every problem, I/O included, is a finding.
pub fn audit_file(path: &Path, opts: &AuditOptions) -> FileReport {
    let mut report = FileReport {
        file: path.display().to_string(),
        ..FileReport::default()
    };
    let mut sink = Sink {
        report: &mut report,
        cap: opts.max_findings.max(1),
    };
    let file_name = path.display().to_string();
    let Some(Opened { reader, file, meta }) = load::open_trace(path, &mut sink) else {
        return report;
    };
    let task = reader.task();
    if !metadata::check_schema(&meta, task, &file_name, &mut sink) {
        return report;
    }
    let Some(plan) = metadata::check_metadata(&reader, &meta, path, &mut sink) else {
        return report;
    };
    let genomes = if plan.genomes_needed(opts, path) {
        Some(load_genomes(&reader, &plan, path, &mut sink))
    } else {
        None
    };
    let ranges: Vec<(f32, f32)> = load::value_names(task)
        .map(|n| {
            let (lo, hi) = reader.ranges()[n];
            (lo as f32, hi as f32)
        })
        .collect();
    let mut file_row = 0u64;
    let mut scratch = TraceBatch::with_capacity(task, 0);
    let mut recompute = sensors::Recompute::new(task, &plan.setting);
    for rg in 0..meta.metadata().num_row_groups() {
        let rows = meta.metadata().row_group(rg).num_rows() as usize;
        let batch = match load::read_row_group(path, &file, &meta, rg, rows) {
            Ok(b) => b,
            Err(e) => {
                sink.push(load::unreadable(&file_name, rg, &e));
                file_row += rows as u64;
                continue;
            }
        };
        let cols = Cols::new(&batch, task);
        let ctx = RgCtx {
            file: &file_name,
            rg,
            first_row: file_row,
        };
        let structured = ids::check_ids(&cols, &plan, &ctx, &mut sink);
        values::check_values(&cols, &ranges, &ctx, &mut sink);
        if structured {
            check_physics(&cols, task, &plan.setting, &ctx, &mut sink);
            sensors::check_sensors(&cols, &mut recompute, &ctx, &mut sink);
            if let Some(seed) = plan.condition_seed(rg) {
                kinematics::check_initial_poses(&cols, task, &plan.setting, seed, &ctx, &mut sink);
            }
            if let Some(&recorded) = plan.fitness.get(rg) {
                fitness::check_fitness(&cols, task, recorded, &mut scratch, &ctx, &mut sink);
            }
            // Only a row group of the claimed shape is replayed: a claimed `steps` that
            // the rows contradict (reported above) would size the simulation.
            if opts.replay
                && structured
                && let Some(gs) = &genomes
            {
                replay::replay(&cols, task, gs, &plan, &ctx, &mut sink);
            }
        }
        file_row += rows as u64;
        sink.report.row_groups += 1;
        sink.report.robot_steps += rows as u64;
    }
    report
}

/// Robots never overlap and move as the model says; dead rows hold the dead values and
/// the dead stay dead; for resource sharing, the energy model step to step.
fn check_physics(
    c: &Cols,
    task: Task,
    setting: &crate::model::setting::Setting,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let n = task.robots();
    kinematics::check_overlaps(c, n, ctx, sink);
    kinematics::check_kinematics(c, n, ctx, sink);
    // Dead rows and the dead staying dead.
    if c.alive.iter().all(|&a| a) {
        if task.has_energy() {
            energy::check_energy(c, setting, ctx, sink);
        }
        return;
    }
    if !task.has_energy() {
        let r = c.alive.iter().position(|&a| !a).expect("a dead row");
        sink.push(ctx.at(
            Some(r),
            "alive",
            "false in an aggregation trace (robots never die there)".into(),
        ));
        return;
    }
    if energy::check_dead_rows(c, n, ctx, sink) {
        energy::check_energy(c, setting, ctx, sink);
    }
}
