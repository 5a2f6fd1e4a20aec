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
//! `--replay`'s simulations (not `evolve`: `tests/layers.rs` refuses it). Must not write
//! any file.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Instant;

use arrow_array::{Array, BooleanArray, Float32Array, RecordBatch, StringArray, UInt32Array};
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use serde::Serialize;

use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::model::geometry::{direction, norm2, point_f32, rotation};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::model::world::{
    ARENA, CHARGE_RATE, DRAIN_MOVE, DRAIN_REST, DT, ENERGY_MAX, MAX_SPEED, RADIUS, STATION,
};
use crate::sim::simulate::FITNESS_KEY;
use crate::trace::{META_KEY, TraceBatch, TraceReader, schema};

/// Errors of the audit that stop it before any finding can be made (a missing path, an
/// unreadable file); each names the file, row group or key at fault. Everything found in a
/// readable trace is a [`Finding`] instead.
#[derive(Debug, thiserror::Error)]
pub enum AuditError {
    /// The path to audit does not exist.
    #[error("{path}: no such file or directory")]
    NotFound {
        /// The path given.
        path: PathBuf,
    },
    /// The path exists but is neither a regular file nor a directory (a FIFO, a device, a
    /// socket).
    #[error("{path}: is {what}, expected a trace file or a directory of them")]
    NotRegular {
        /// The path given.
        path: PathBuf,
        /// What it is.
        what: &'static str,
    },
    /// A directory walk failed (it could not be listed, or it is too deep).
    #[error("{0}")]
    Walk(String),
    /// A directory holds no trace files.
    #[error("{path}: holds no trace files (traces.parquet, post-evaluation-traces.parquet)")]
    NoTraces {
        /// The directory.
        path: PathBuf,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A file is not Parquet, or its metadata cannot be read.
    #[error("{path}: not Parquet: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        source: parquet::errors::ParquetError,
    },
    /// A row group cannot be decoded.
    #[error("{path}: row group {row_group}: {source}")]
    RowGroup {
        /// The file.
        path: PathBuf,
        /// The row group.
        row_group: usize,
        /// The reader's error.
        source: parquet::errors::ParquetError,
    },
    /// A row group decodes as several record batches.
    #[error("{path}: row group {row_group}: read as {batches} batches, expected one")]
    Batches {
        /// The file.
        path: PathBuf,
        /// The row group.
        row_group: usize,
        /// Batches read.
        batches: usize,
    },
    /// A file metadata entry is missing.
    #[error("{path}: no `{key}` file metadata")]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// A file metadata entry is malformed.
    #[error("{path}: file metadata `{key}`: not a list of numbers: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A column is missing or of another type.
    #[error("{path}: no `{column}` column of the expected type")]
    Column {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
}

type Result<T, E = AuditError> = std::result::Result<T, E>;

/// The error of an I/O operation on `path`.
fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AuditError + '_ {
    move |source| AuditError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The error of a Parquet reader on `path`.
fn parquet_err(path: &Path) -> impl FnOnce(parquet::errors::ParquetError) -> AuditError + '_ {
    move |source| AuditError::Parquet {
        path: path.to_path_buf(),
        source,
    }
}

/// Tolerance on positions and distances for f32 storage, m.
pub const POSITION_TOLERANCE: f64 = 1e-4;
/// Tolerance on energy changes for f32 storage, energy units.
pub const ENERGY_TOLERANCE: f64 = 1e-3;

/// One problem found, located as precisely as it can be.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Finding {
    /// The file at fault.
    pub file: String,
    /// Row group (simulation) of the trace, when the problem is in one.
    pub row_group: Option<usize>,
    /// Row within the row group (or within `file` when there is no row group).
    pub row: Option<usize>,
    /// Row within the whole trace file.
    pub file_row: Option<u64>,
    /// Column at fault.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if let Some(g) = self.row_group {
            parts.push(format!("row group {g}"));
        }
        if let Some(r) = self.row {
            parts.push(match self.file_row {
                Some(fr) => format!("row {r} (file row {fr})"),
                None => format!("row {r}"),
            });
        }
        if let Some(c) = &self.column {
            parts.push(format!("column `{c}`"));
        }
        write!(f, "{}: ", self.file)?;
        if !parts.is_empty() {
            write!(f, "{}: ", parts.join(", "))?;
        }
        f.write_str(&self.message)
    }
}

/// What was audited in one trace file.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FileReport {
    /// The trace file.
    pub file: String,
    /// Its task, when the file could be opened as a trace.
    pub task: Option<String>,
    /// Row groups (simulations) checked.
    pub row_groups: usize,
    /// Rows (robot-steps) checked.
    pub robot_steps: u64,
    /// Row groups re-simulated (`--replay`).
    pub replayed: usize,
    /// Problems found (at most the cap of [`AuditOptions::max_findings`]).
    pub findings: Vec<Finding>,
    /// Problems found beyond the cap (not listed).
    pub more_findings: usize,
}

impl FileReport {
    /// Whether the file passed every check.
    pub fn ok(&self) -> bool {
        self.findings.is_empty() && self.more_findings == 0
    }
}

/// The whole audit.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AuditReport {
    /// One report per trace file, in path order.
    pub files: Vec<FileReport>,
    /// Rows checked in all files.
    pub robot_steps: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Whether every file passed.
    pub ok: bool,
}

/// Options of an audit.
#[derive(Clone, Copy, Debug)]
pub struct AuditOptions {
    /// Re-simulate every row group and compare bit for bit.
    pub replay: bool,
    /// Findings listed per file; more are counted only.
    pub max_findings: usize,
}

impl Default for AuditOptions {
    fn default() -> Self {
        AuditOptions {
            replay: false,
            max_findings: 20,
        }
    }
}

/// Collector of findings for one file, with the cap.
struct Sink<'a> {
    report: &'a mut FileReport,
    cap: usize,
}

impl Sink<'_> {
    fn push(&mut self, f: Finding) {
        if self.report.findings.len() < self.cap {
            self.report.findings.push(f);
        } else {
            self.report.more_findings += 1;
        }
    }

    fn full(&self) -> bool {
        self.report.findings.len() >= self.cap
    }
}

/// The trace files to audit under `path`: the file itself, or every
/// `traces.parquet` / `post-evaluation-traces.parquet` below a directory, sorted.
pub fn trace_files(path: &Path) -> Result<Vec<PathBuf>> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(AuditError::NotFound {
                path: path.to_path_buf(),
            });
        }
        Err(source) => {
            return Err(AuditError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
        Ok(m) if m.is_file() => return Ok(vec![path.to_path_buf()]),
        Ok(m) if !m.is_dir() => {
            return Err(AuditError::NotRegular {
                path: path.to_path_buf(),
                what: crate::store::input::kind_of(&m.file_type()),
            });
        }
        Ok(_) => {}
    }
    // Links are followed once each and the depth is bounded (`store::walk`).
    let out = crate::store::walk::files(
        path,
        |d| {
            !d.file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".partial"))
        },
        |p| {
            matches!(
                p.file_name().and_then(|n| n.to_str()),
                Some("traces.parquet" | "post-evaluation-traces.parquet")
            )
        },
    )
    .map_err(|e| AuditError::Walk(e.to_string()))?;
    if out.is_empty() {
        return Err(AuditError::NoTraces {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// Keeps freed memory in the process (glibc): reading a row group allocates and frees
/// the same buffers again and again, and returning them to the kernel each time costs
/// more in page faults than the checks themselves. Process-wide; called by the `audit`
/// and `bench-audit` commands.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tuning parameters.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
    }
}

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

/// Where the genomes of a trace come from.
enum Genomes {
    /// Per individual index: the genome (or why it is unavailable).
    Known(Vec<Option<Genome>>),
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
    let whole = |message: String| Finding {
        file: file_name.clone(),
        row_group: None,
        row: None,
        file_row: None,
        column: None,
        message,
    };
    let reader = match TraceReader::open_unchecked_counts(path) {
        Ok(r) => r,
        Err(e) => {
            let message = e.to_string();
            let message = message
                .strip_prefix(&format!("{file_name}: "))
                .unwrap_or(&message)
                .to_string();
            sink.push(whole(message));
            return report;
        }
    };
    let task = reader.task();
    sink.report.task = Some(task.name().to_string());
    let file = match crate::store::open_input(path) {
        Ok(f) => f,
        Err(e) => {
            sink.push(whole(e.to_string()));
            return report;
        }
    };
    let meta = match ArrowReaderMetadata::load(&file, ArrowReaderOptions::new()) {
        Ok(m) => m,
        Err(e) => {
            sink.push(whole(format!("Parquet: {e}")));
            return report;
        }
    };
    if !check_schema(&meta, task, &file_name, &mut sink) {
        return report;
    }
    let Some(plan) = check_metadata(&reader, &meta, path, &mut sink) else {
        return report;
    };
    let genomes = if plan.genomes_needed(opts, path) {
        Some(load_genomes(&reader, &plan, path, &mut sink))
    } else {
        None
    };
    let ranges: Vec<(f32, f32)> = value_names(task)
        .map(|n| {
            let (lo, hi) = reader.ranges()[n];
            (lo as f32, hi as f32)
        })
        .collect();
    let mut file_row = 0u64;
    let mut scratch = TraceBatch::with_capacity(task, 0);
    let mut recompute = Recompute::new(task, &plan.setting);
    for rg in 0..meta.metadata().num_row_groups() {
        let rows = meta.metadata().row_group(rg).num_rows() as usize;
        let batch = match read_row_group(path, &file, &meta, rg, rows) {
            Ok(b) => b,
            Err(e) => {
                // The finding names the file and row group: the message gives the cause.
                let cause = match &e {
                    AuditError::RowGroup { source, .. } => source.to_string(),
                    AuditError::Io { source, .. } => source.to_string(),
                    AuditError::Batches { batches, .. } => {
                        format!("read as {batches} batches, expected one")
                    }
                    e => e.to_string(),
                };
                sink.push(Finding {
                    row_group: Some(rg),
                    ..whole(format!("cannot be read: {cause}"))
                });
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
        let structured = check_ids(&cols, &plan, &ctx, &mut sink);
        check_values(&cols, &ranges, &ctx, &mut sink);
        if structured {
            check_physics(&cols, task, &plan.setting, &ctx, &mut sink);
            check_sensors(&cols, &mut recompute, &ctx, &mut sink);
            if let Some(seed) = plan.condition_seed(rg) {
                check_initial_poses(&cols, task, &plan.setting, seed, &ctx, &mut sink);
            }
            if let Some(recorded) = plan.fitness.get(rg) {
                scratch.clear();
                scratch.step.extend_from_slice(cols.step);
                scratch.x.extend_from_slice(cols.x);
                scratch.y.extend_from_slice(cols.y);
                scratch.alive.extend_from_slice(&cols.alive);
                if let Some(e) = cols.energy {
                    scratch.energy.extend_from_slice(e);
                }
                let f = crate::sim::fitness::fitness(task, &scratch);
                if f.to_bits() != recorded.to_bits() {
                    sink.push(Finding {
                        file: file_name.clone(),
                        row_group: Some(rg),
                        row: None,
                        file_row: None,
                        column: Some(FITNESS_KEY.to_string()),
                        message: format!(
                            "recorded fitness {recorded:?} differs from the fitness {f:?} recomputed from the rows"
                        ),
                    });
                }
            }
            // Only a row group of the claimed shape is replayed: a claimed `steps` that
            // the rows contradict (reported above) would size the simulation.
            if opts.replay
                && structured
                && let Some(Genomes::Known(gs)) = &genomes
            {
                let i = rg / plan.sims;
                match gs.get(i).and_then(Option::as_ref) {
                    Some(g) => {
                        replay_row_group(&cols, task, g, &plan, rg, &ctx, &mut sink);
                        sink.report.replayed += 1;
                    }
                    None => sink.push(Finding {
                        row_group: Some(rg),
                        ..whole(format!(
                            "cannot replay: no stored genome for individual {}",
                            plan.individuals.get(i).copied().unwrap_or(0)
                        ))
                    }),
                }
            }
        }
        file_row += rows as u64;
        sink.report.row_groups += 1;
        sink.report.robot_steps += rows as u64;
    }
    report
}

/// Names of the sensor and effector columns, in schema order.
fn value_names(task: Task) -> impl Iterator<Item = &'static str> {
    task.sensor_names().iter().copied().chain(EFFECTOR_NAMES)
}

/// Checks the file's Arrow schema against the trace schema of its task, field by field
/// (names, order, types, nullability, `role`/`min`/`max` metadata).
fn check_schema(meta: &ArrowReaderMetadata, task: Task, file: &str, sink: &mut Sink) -> bool {
    let found = meta.schema();
    let expected = schema(task);
    let mut ok = true;
    let mut bad = |column: &str, message: String| {
        ok = false;
        sink.push(Finding {
            file: file.to_string(),
            row_group: None,
            row: None,
            file_row: None,
            column: Some(column.to_string()),
            message,
        });
    };
    if found.fields().len() != expected.fields().len() {
        let extra: Vec<&str> = found
            .fields()
            .iter()
            .map(|f| f.name().as_str())
            .filter(|n| expected.field_with_name(n).is_err())
            .collect();
        bad(
            extra.first().copied().unwrap_or("?"),
            format!(
                "the file has {} columns, the {} trace schema {} (unexpected: {extra:?})",
                found.fields().len(),
                task.name(),
                expected.fields().len()
            ),
        );
        return false;
    }
    for (g, f) in found.fields().iter().zip(expected.fields()) {
        if g.name() != f.name() {
            bad(
                g.name(),
                format!("column `{}` where the schema has `{}`", g.name(), f.name()),
            );
            continue;
        }
        if g.data_type() != f.data_type() || g.is_nullable() != f.is_nullable() {
            bad(
                g.name(),
                format!(
                    "type {} (nullable {}), expected {} (nullable {})",
                    g.data_type(),
                    g.is_nullable(),
                    f.data_type(),
                    f.is_nullable()
                ),
            );
        }
        for key in ["role", "min", "max"] {
            let (want, got) = (f.metadata().get(key), g.metadata().get(key));
            let same = match (want, got) {
                (Some(a), Some(b)) if key == "role" => a == b,
                (Some(a), Some(b)) => a.parse::<f64>().ok() == b.parse::<f64>().ok(),
                (None, None) => true,
                _ => false,
            };
            if !same {
                bad(
                    g.name(),
                    format!("field metadata `{key}` is {got:?}, the schema says {want:?}"),
                );
            }
        }
    }
    ok
}

/// What the file metadata says the row groups must hold.
struct Plan {
    sims: usize,
    steps: usize,
    robots: usize,
    individuals: Vec<u32>,
    condition_seeds: Vec<u64>,
    /// Whether `condition_seeds` holds one seed per row group (per-individual
    /// conditions) rather than one per simulation index.
    per_individual: bool,
    genome_hashes: Vec<String>,
    fitness: Vec<f64>,
    /// `simulate` traces carry their genomes in the file metadata.
    inline_genomes: bool,
    /// The simulation setting recorded in the metadata.
    setting: crate::model::setting::Setting,
}

impl Plan {
    /// The condition seed of row group `rg`.
    fn condition_seed(&self, rg: usize) -> Option<u64> {
        crate::trace::row_group_seed(&self.condition_seeds, self.per_individual, rg, self.sims)
    }

    fn genomes_needed(&self, opts: &AuditOptions, path: &Path) -> bool {
        // The genome hashes are always checked where the genomes are at hand.
        opts.replay
            || self.inline_genomes
            || path
                .parent()
                .is_some_and(|d| d.join("genomes.parquet").exists())
    }
}

fn check_metadata(
    reader: &TraceReader,
    meta: &ArrowReaderMetadata,
    path: &Path,
    sink: &mut Sink,
) -> Option<Plan> {
    let md = reader.metadata();
    let task = reader.task();
    let file = path.display().to_string();
    let mut ok = true;
    let mut bad = |key: &str, message: String| {
        ok = false;
        sink.push(Finding {
            file: file.clone(),
            row_group: None,
            row: None,
            file_row: None,
            column: Some(format!("{META_KEY}.{key}")),
            message,
        });
    };
    let uint = |key: &str| md.get(key).and_then(serde_json::Value::as_u64);
    let sims = uint("sims").unwrap_or(0) as usize;
    let steps = uint("steps").unwrap_or(0) as usize;
    let robots = uint("robots").unwrap_or(0) as usize;
    if sims == 0 {
        bad("sims", "missing or zero".into());
    }
    if steps == 0 {
        bad("steps", "missing or zero".into());
    }
    if robots != task.robots() {
        bad(
            "robots",
            format!("{robots}, the {} task has {}", task.name(), task.robots()),
        );
    }
    let individuals: Vec<u32> = match md.get("individuals") {
        None => vec![0],
        Some(v) => match serde_json::from_value(v.clone()) {
            Ok(v) => v,
            Err(e) => {
                bad("individuals", format!("not a list of ids: {e}"));
                Vec::new()
            }
        },
    };
    let condition_seeds: Vec<u64> = serde_json::from_value(md["condition_seeds"].clone())
        .unwrap_or_else(|e| {
            bad("condition_seeds", format!("missing or malformed: {e}"));
            Vec::new()
        });
    let per_individual = match md.get("conditions") {
        None => false,
        Some(v) if v.as_str() == Some(crate::trace::PER_INDIVIDUAL) => true,
        Some(v) => {
            bad(
                "conditions",
                format!(
                    "{v}: expected \"{}\" or no key",
                    crate::trace::PER_INDIVIDUAL
                ),
            );
            false
        }
    };
    if per_individual {
        if condition_seeds.len() != sims * individuals.len() {
            bad(
                "condition_seeds",
                format!(
                    "{} seeds for {} individuals × {sims} simulations of their own",
                    condition_seeds.len(),
                    individuals.len()
                ),
            );
        }
    } else if condition_seeds.len() != sims {
        bad(
            "condition_seeds",
            format!("{} seeds for {sims} simulations", condition_seeds.len()),
        );
    }
    // The condition seeds follow from the seed.
    if let Some(seed) = uint("seed") {
        let what = md["what"].as_str();
        for (j, &s) in condition_seeds.iter().enumerate() {
            // Per-individual seeds are listed by row group: individual j / sims,
            // simulation j % sims.
            let k = if per_individual { j % sims.max(1) } else { j };
            let expected = match what {
                None => Some(crate::sim::simulate::condition_seed(seed, k as u32)),
                Some("population") => match (uint("run"), uint("generation")) {
                    (Some(r), Some(g)) if per_individual => {
                        individuals.get(j / sims.max(1)).map(|&id| {
                            crate::model::conditions::individual_condition(
                                seed, task, r as u32, g as u32, k as u32, id,
                            )
                        })
                    }
                    (Some(r), Some(g)) => Some(crate::model::conditions::generation_condition(
                        seed, task, r as u32, g as u32, k as u32,
                    )),
                    _ => None,
                },
                Some("post-evaluation") => Some(crate::model::conditions::post_condition(
                    seed, task, k as u32,
                )),
                Some(_) => None,
            };
            if let Some(e) = expected
                && e != s
            {
                bad(
                    "condition_seeds",
                    format!("seed {j} is {s}, the seed {seed} gives {e}"),
                );
                break;
            }
        }
    }
    let setting = crate::model::setting::Setting::from_metadata(md).unwrap_or_else(|e| {
        bad("params", e);
        crate::model::setting::Setting::default()
    });
    let genome_hashes: Vec<String> = serde_json::from_value(md["genome_hashes"].clone())
        .unwrap_or_else(|e| {
            bad("genome_hashes", format!("missing or malformed: {e}"));
            Vec::new()
        });
    if genome_hashes.len() != individuals.len() {
        bad(
            "genome_hashes",
            format!(
                "{} hashes for {} individuals",
                genome_hashes.len(),
                individuals.len()
            ),
        );
    }
    let n_rg = meta.metadata().num_row_groups();
    if n_rg != individuals.len() * sims {
        bad(
            "sims",
            format!(
                "the file has {n_rg} row groups, {} individuals × {sims} simulations expected",
                individuals.len()
            ),
        );
    }
    let kv = meta.metadata().file_metadata().key_value_metadata();
    let fitness: Vec<f64> = match kv
        .and_then(|kv| kv.iter().find(|k| k.key == FITNESS_KEY))
        .and_then(|k| k.value.as_deref())
    {
        None => {
            ok = false;
            sink.push(Finding {
                file: file.clone(),
                row_group: None,
                row: None,
                file_row: None,
                column: Some(FITNESS_KEY.into()),
                message: "missing file metadata entry".into(),
            });
            Vec::new()
        }
        Some(text) => match serde_json::from_str::<Vec<f64>>(text) {
            Ok(v) if v.len() == n_rg => v,
            Ok(v) => {
                ok = false;
                sink.push(Finding {
                    file: file.clone(),
                    row_group: None,
                    row: None,
                    file_row: None,
                    column: Some(FITNESS_KEY.into()),
                    message: format!("{} values for {n_rg} row groups", v.len()),
                });
                Vec::new()
            }
            Err(e) => {
                ok = false;
                sink.push(Finding {
                    file: file.clone(),
                    row_group: None,
                    row: None,
                    file_row: None,
                    column: Some(FITNESS_KEY.into()),
                    message: format!("not a list of numbers: {e}"),
                });
                Vec::new()
            }
        },
    };
    let plan = Plan {
        setting,
        sims,
        steps,
        robots: task.robots(),
        individuals,
        condition_seeds,
        per_individual,
        genome_hashes,
        fitness,
        inline_genomes: md.get("genomes").is_some(),
    };
    // Structural problems leave nothing to check rows against.
    (ok || (sims > 0 && steps > 0 && robots == task.robots())).then_some(plan)
}

/// The genomes of the trace's individuals, checked against the recorded genome hashes:
/// from the file metadata (`simulate` traces) or from `genomes.parquet` and
/// `champion.json` of the generation directory (run traces).
fn load_genomes(reader: &TraceReader, plan: &Plan, path: &Path, sink: &mut Sink) -> Genomes {
    let file = path.display().to_string();
    let n = plan.individuals.len();
    let mut out: Vec<Option<Genome>> = vec![None; n];
    let hash_finding = |file: String, row: Option<usize>, column: &str, message: String| Finding {
        file,
        row_group: None,
        row,
        file_row: None,
        column: Some(column.to_string()),
        message,
    };
    if plan.inline_genomes {
        let list = reader.metadata()["genomes"].as_array().cloned();
        let list = list.unwrap_or_default();
        for (i, slot) in out.iter_mut().enumerate() {
            let column = format!("{META_KEY}.genomes[{i}]");
            match list
                .get(i)
                .map(|v| serde_json::from_value::<Genome>(v.clone()))
            {
                Some(Ok(g)) => {
                    let h = g.hash();
                    match plan.genome_hashes.get(i) {
                        Some(want) if *want == h => *slot = Some(g),
                        want => sink.push(hash_finding(
                            file.clone(),
                            None,
                            &column,
                            format!(
                                "genome hashes to {h}, the trace's genome_hashes[{i}] is {want:?}"
                            ),
                        )),
                    }
                }
                Some(Err(e)) => sink.push(hash_finding(
                    file.clone(),
                    None,
                    &column,
                    format!("not a genome: {e}"),
                )),
                None => sink.push(hash_finding(file.clone(), None, &column, "missing".into())),
            }
        }
        return Genomes::Known(out);
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let gp = dir.join("genomes.parquet");
    let gfile = gp.display().to_string();
    let table = match read_genomes(&gp) {
        Ok(t) => t,
        Err(e) => {
            sink.push(hash_finding(
                gfile,
                None,
                "genome",
                format!("the genomes of the trace cannot be read: {e}"),
            ));
            return Genomes::Known(out);
        }
    };
    for (i, id) in plan.individuals.iter().enumerate() {
        let Some((row, text)) = table.get(id) else {
            sink.push(hash_finding(
                gfile.clone(),
                None,
                "genome_id",
                format!("no genome {id} (individual {i} of the trace)"),
            ));
            continue;
        };
        match Genome::from_json(text, &gfile) {
            Ok(g) => {
                let h = g.hash();
                match plan.genome_hashes.get(i) {
                    Some(want) if *want == h => out[i] = Some(g),
                    want => sink.push(hash_finding(
                        gfile.clone(),
                        Some(*row),
                        "genome",
                        format!(
                            "genome {id} hashes to {h}, the trace {} records {want:?} (genome_hashes[{i}])",
                            path.display()
                        ),
                    )),
                }
            }
            Err(e) => sink.push(hash_finding(
                gfile.clone(),
                Some(*row),
                "genome",
                format!("genome {id} is not a genome: {e}"),
            )),
        }
    }
    // The post-evaluated champion is also stored as champion.json.
    let is_post = reader.metadata()["what"].as_str() == Some("post-evaluation");
    let champion = dir.join("champion.json");
    if is_post && champion.exists() {
        match Genome::read(&champion) {
            Ok(g) => {
                if plan.genome_hashes.first() != Some(&g.hash()) {
                    sink.push(hash_finding(
                        champion.display().to_string(),
                        None,
                        "genome",
                        format!(
                            "champion hashes to {}, the post-evaluation trace records {:?}",
                            g.hash(),
                            plan.genome_hashes.first()
                        ),
                    ));
                }
            }
            Err(e) => sink.push(hash_finding(
                champion.display().to_string(),
                None,
                "genome",
                e.to_string(),
            )),
        }
    }
    Genomes::Known(out)
}

/// The per-row-group fitness recorded in a trace's `swarmtrace.fitness` file metadata.
pub fn recorded_fitness(path: &Path) -> Result<Vec<f64>> {
    let f = crate::store::open_input(path).map_err(io_err(path))?;
    let meta =
        ArrowReaderMetadata::load(&f, ArrowReaderOptions::new()).map_err(parquet_err(path))?;
    let kv = meta.metadata().file_metadata().key_value_metadata();
    let text = kv
        .and_then(|kv| kv.iter().find(|k| k.key == FITNESS_KEY))
        .and_then(|k| k.value.as_deref())
        .ok_or_else(|| AuditError::MissingKey {
            path: path.to_path_buf(),
            key: FITNESS_KEY,
        })?;
    serde_json::from_str(text).map_err(|source| AuditError::Json {
        path: path.to_path_buf(),
        key: FITNESS_KEY,
        source,
    })
}

/// `genome_id → (row, genome JSON)` of a `genomes.parquet` file.
fn read_genomes(path: &Path) -> Result<HashMap<u32, (usize, String)>> {
    let f = crate::store::open_input(path).map_err(io_err(path))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.build())
        .map_err(parquet_err(path))?;
    let mut out = HashMap::new();
    let mut row = 0;
    let column = |column: &'static str| AuditError::Column {
        path: path.to_path_buf(),
        column,
    };
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path)(e.into()))?;
        let ids = rb
            .column_by_name("genome_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt32Array>())
            .ok_or_else(|| column("genome_id"))?;
        let gs = rb
            .column_by_name("genome")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
            .ok_or_else(|| column("genome"))?;
        for i in 0..rb.num_rows() {
            out.insert(ids.value(i), (row, gs.value(i).to_string()));
            row += 1;
        }
    }
    Ok(out)
}

/// Reads one row group as one record batch.
fn read_row_group(
    path: &Path,
    file: &File,
    meta: &ArrowReaderMetadata,
    rg: usize,
    rows: usize,
) -> Result<RecordBatch> {
    let bad = |source: parquet::errors::ParquetError| AuditError::RowGroup {
        path: path.to_path_buf(),
        row_group: rg,
        source,
    };
    let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(
        file.try_clone().map_err(io_err(path))?,
        meta.clone(),
    )
    .with_row_groups(vec![rg])
    .with_batch_size(rows.max(1))
    .build()
    .map_err(bad)?;
    let mut batches: Vec<RecordBatch> = reader
        .collect::<Result<_, _>>()
        .map_err(|e| bad(e.into()))?;
    match batches.len() {
        0 => Ok(RecordBatch::new_empty(meta.schema().clone())),
        1 => Ok(batches.pop().expect("one batch")),
        n => Err(AuditError::Batches {
            path: path.to_path_buf(),
            row_group: rg,
            batches: n,
        }),
    }
}

/// The columns of one row group, as slices (schema already checked).
struct Cols<'a> {
    individual: &'a [u32],
    sim: &'a [u32],
    step: &'a [u32],
    robot: &'a [u32],
    x: &'a [f32],
    y: &'a [f32],
    heading: &'a [f32],
    energy: Option<&'a [f32]>,
    alive: Vec<bool>,
    /// Sensors then effectors, in schema order.
    values: Vec<(&'static str, &'a [f32])>,
    /// Index in `values` of the first effector.
    first_effector: usize,
}

impl<'a> Cols<'a> {
    fn new(rb: &'a RecordBatch, task: Task) -> Cols<'a> {
        let u = |i: usize| -> &'a [u32] {
            let a = rb.column(i).as_any().downcast_ref::<UInt32Array>();
            a.expect("schema checked").values()
        };
        let f = |i: usize| -> &'a [f32] {
            let a = rb.column(i).as_any().downcast_ref::<Float32Array>();
            a.expect("schema checked").values()
        };
        let e = task.has_energy() as usize;
        let alive = rb.column(7 + e).as_any().downcast_ref::<BooleanArray>();
        let alive = alive.expect("schema checked").values().iter().collect();
        let values: Vec<(&'static str, &'a [f32])> = value_names(task)
            .enumerate()
            .map(|(k, n)| (n, f(8 + e + k)))
            .collect();
        Cols {
            individual: u(0),
            sim: u(1),
            step: u(2),
            robot: u(3),
            x: f(4),
            y: f(5),
            heading: f(6),
            energy: task.has_energy().then(|| f(7)),
            alive,
            first_effector: values.len() - EFFECTOR_NAMES.len(),
            values,
        }
    }

    fn len(&self) -> usize {
        self.step.len()
    }

    fn value(&self, name: &str) -> &'a [f32] {
        self.values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
            .expect("column of the task")
    }
}

/// Location of a row group for findings.
struct RgCtx<'a> {
    file: &'a str,
    rg: usize,
    first_row: u64,
}

impl RgCtx<'_> {
    fn at(&self, row: Option<usize>, column: &str, message: String) -> Finding {
        Finding {
            file: self.file.to_string(),
            row_group: Some(self.rg),
            row,
            file_row: row.map(|r| self.first_row + r as u64),
            column: Some(column.to_string()),
            message,
        }
    }
}

/// Ids: one simulation per row group, in (individual, sim) order of the metadata, rows
/// in (step, robot) order, every pair once. Returns whether the row group has the shape
/// the physical checks need.
fn check_ids(c: &Cols, plan: &Plan, ctx: &RgCtx, sink: &mut Sink) -> bool {
    let n = plan.robots;
    let rg = ctx.rg;
    let (i, k) = (rg / plan.sims.max(1), rg % plan.sims.max(1));
    let mut ok = true;
    if let Some(&want) = plan.individuals.get(i)
        && let Some(r) = c.individual.iter().position(|&v| v != want)
    {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "individual",
            format!(
                "{}, expected {want} (row group {rg} is simulation {k} of individual {want} in the metadata's order)",
                c.individual[r]
            ),
        ));
    }
    if let Some(r) = c.sim.iter().position(|&v| v != k as u32) {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "sim",
            format!(
                "{}, expected {k} (row group {rg} is simulation {k} of its individual)",
                c.sim[r]
            ),
        ));
    }
    // Step and robot of row j are j / n and j % n.
    let mut bad_step = None;
    let mut bad_robot = None;
    for (t, (steps, robots)) in c.step.chunks(n).zip(c.robot.chunks(n)).enumerate() {
        if bad_step.is_none()
            && let Some(j) = steps.iter().position(|&s| s != t as u32)
        {
            bad_step = Some(t * n + j);
        }
        if bad_robot.is_none()
            && let Some(j) = robots.iter().enumerate().position(|(r, &v)| v != r as u32)
        {
            bad_robot = Some(t * n + j);
        }
        if bad_step.is_some() && bad_robot.is_some() {
            break;
        }
    }
    if let Some(r) = bad_step {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "step",
            format!(
                "{}, expected {} (rows in step order, {n} robots per step; a row missing, repeated or out of order)",
                c.step[r],
                r / n
            ),
        ));
    }
    if let Some(r) = bad_robot {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "robot",
            format!(
                "{}, expected {} (robots 0..{n} once per step; a row missing, repeated or out of order)",
                c.robot[r],
                r % n
            ),
        ));
    }
    let want_rows = plan.steps * n;
    if c.len() != want_rows {
        ok = false;
        let r = c.len().min(want_rows);
        sink.push(ctx.at(
            Some(r),
            "step",
            format!(
                "the row group has {} rows, {} steps × {n} robots = {want_rows} expected",
                c.len(),
                plan.steps
            ),
        ));
    }
    ok
}

/// Every f32 column finite and within its range: one branch-free pass per column, and a
/// second pass only to locate a failure.
fn check_values(c: &Cols, ranges: &[(f32, f32)], ctx: &RgCtx, sink: &mut Sink) {
    let lo_pos = (RADIUS - POSITION_TOLERANCE) as f32;
    let hi_pos = (ARENA - RADIUS + POSITION_TOLERANCE) as f32;
    let mut cols: Vec<(&str, &[f32], f32, f32)> = vec![
        ("x", c.x, lo_pos, hi_pos),
        ("y", c.y, lo_pos, hi_pos),
        ("heading", c.heading, 0.0, std::f64::consts::TAU as f32),
    ];
    if let Some(e) = c.energy {
        cols.push(("energy", e, 0.0, ENERGY_MAX as f32));
    }
    for ((name, v), &(lo, hi)) in c.values.iter().zip(ranges) {
        cols.push((name, v, lo, hi));
    }
    for (name, v, lo, hi) in cols {
        if in_range(v, lo, hi) {
            continue;
        }
        let r = v
            .iter()
            .position(|&x| !(x >= lo && x <= hi))
            .expect("a value out of range");
        let bad = v.iter().filter(|&&x| !(x >= lo && x <= hi)).count();
        let what = if v[r].is_nan() {
            "is NaN".to_string()
        } else if v[r].is_infinite() {
            format!("is {}", v[r])
        } else {
            format!("{} is outside [{lo}, {hi}]", v[r])
        };
        let what = if name == "x" || name == "y" {
            format!("{what}: the robot leaves the arena")
        } else {
            what
        };
        sink.push(ctx.at(
            Some(r),
            name,
            format!("{what} ({bad} such row(s) in the row group)"),
        ));
    }
}

/// Whether every value is in [lo, hi] (NaN is not): a branch-free fold the compiler
/// vectorises.
#[inline]
fn in_range(v: &[f32], lo: f32, hi: f32) -> bool {
    let (chunks, rest) = v.as_chunks::<16>();
    let mut ok = true;
    for ch in chunks {
        let mut m = true;
        for &x in ch {
            m &= (x >= lo) & (x <= hi);
        }
        ok &= m;
    }
    for &x in rest {
        ok &= (x >= lo) & (x <= hi);
    }
    ok
}

/// Robots never overlap; dead rows hold the dead values and the dead stay dead; for
/// resource sharing, the energy model step to step.
fn check_physics(
    c: &Cols,
    task: Task,
    setting: &crate::model::setting::Setting,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let n = task.robots();
    let steps = c.len() / n;
    let min_d = 2.0 * RADIUS - POSITION_TOLERANCE;
    let min2 = min_d * min_d;
    // Overlaps.
    'overlap: for t in 0..steps {
        let b = t * n;
        for i in 0..n {
            let pi = point_f32(c.x[b + i], c.y[b + i]);
            for j in i + 1..n {
                let d2 = norm2(&(point_f32(c.x[b + j], c.y[b + j]) - pi));
                if d2 < min2 {
                    sink.push(ctx.at(
                        Some(b + j),
                        "x",
                        format!(
                            "robots {i} and {j} overlap at step {t}: centres {:.6} m apart, at least {min_d} expected",
                            d2.sqrt()
                        ),
                    ));
                    if sink.full() {
                        break 'overlap;
                    }
                }
            }
        }
    }
    check_kinematics(c, n, ctx, sink);
    // Dead rows and the dead staying dead.
    if c.alive.iter().all(|&a| a) {
        if task.has_energy() {
            check_energy(c, setting, ctx, sink);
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
    for (r, _) in c.alive.iter().enumerate().filter(|(_, a)| !**a) {
        let mut wrong: Option<(&str, f32, f32)> = None;
        for (k, (name, v)) in c.values.iter().enumerate() {
            let want = match k.checked_sub(c.first_effector) {
                None => 0.0,
                Some(0) | Some(1) => 0.5,
                Some(_) => 1.0,
            };
            if v[r] != want {
                wrong = Some((name, v[r], want));
                break;
            }
        }
        if let Some(e) = c.energy
            && wrong.is_none()
            && e[r] != 0.0
        {
            wrong = Some(("energy", e[r], 0.0));
        }
        if let Some((name, got, want)) = wrong {
            sink.push(ctx.at(
                Some(r),
                name,
                format!("{got} in the row of a dead robot, which holds {want}"),
            ));
            if sink.full() {
                return;
            }
        }
        if r + n < c.len() && c.alive[r + n] {
            sink.push(ctx.at(
                Some(r + n),
                "alive",
                format!("robot {} comes back to life", r % n),
            ));
        }
    }
    check_energy(c, setting, ctx, sink);
}

/// Motion from step t to t + 1 as the model says: the heading turns by
/// (vr − vl)/0.053·dt, then the robot translates by v·(cos θ, sin θ)·dt at the new heading
/// θ, or stays where it is when that translation would overlap a wall or a robot (the
/// collision rule, [`may_be_blocked`]); speeds from the recorded effectors (zero when
/// halted); dead robots do not move.
fn check_kinematics(c: &Cols, n: usize, ctx: &RgCtx, sink: &mut Sink) {
    use crate::model::world::WHEEL_SEPARATION;
    use std::f64::consts::TAU;
    const HEADING_TOL: f64 = 1e-4;
    const MOVE_TOL: f64 = 1e-5;
    let (left, right, halt) = (c.value("e_left"), c.value("e_right"), c.value("e_halt"));
    let steps = c.len() / n;
    for r in 0..steps.saturating_sub(1) * n {
        let s = r + n;
        let (x0, y0, h0) = (c.x[r], c.y[r], c.heading[r]);
        let (x1, y1, h1) = (c.x[s], c.y[s], c.heading[s]);
        let still = x0 == x1 && y0 == y1;
        if !c.alive[r] {
            if !still || h0 != h1 {
                sink.push(ctx.at(
                    Some(s),
                    if still { "heading" } else { "x" },
                    format!("dead robot {} moves", r % n),
                ));
                if sink.full() {
                    return;
                }
            }
            continue;
        }
        let halted_cases: &[bool] = if halt[r] == 0.5 {
            &[false, true]
        } else if halt[r] > 0.5 {
            &[true]
        } else {
            &[false]
        };
        let mut ok = false;
        let mut turn_ok = false;
        for &halted in halted_cases {
            let (vl, vr) = if halted {
                (0.0, 0.0)
            } else {
                (
                    (2.0 * left[r] as f64 - 1.0) * MAX_SPEED,
                    (2.0 * right[r] as f64 - 1.0) * MAX_SPEED,
                )
            };
            let want_h = h0 as f64 + (vr - vl) / WHEEL_SEPARATION * DT;
            let dh = (h1 as f64 - want_h).rem_euclid(TAU);
            if dh.min(TAU - dh) > HEADING_TOL {
                continue;
            }
            turn_ok = true;
            let v = 0.5 * (vl + vr);
            let want = point_f32(x0, y0) + direction(&rotation(h1 as f64)) * v * DT;
            if still {
                // Standing still: no translation, or a cancelled one (the collision rule).
                if (v * DT).abs() <= MOVE_TOL || may_be_blocked(c, n, r, want, MOVE_TOL) {
                    ok = true;
                    break;
                }
                continue;
            }
            let miss = point_f32(x1, y1) - want;
            if miss.x.abs() <= MOVE_TOL && miss.y.abs() <= MOVE_TOL {
                ok = true;
                break;
            }
        }
        if !ok {
            let (column, what) = if turn_ok && still {
                (
                    "x",
                    format!(
                        "robot {} stays at ({x0}, {y0}) after step {}, but its recorded effectors move it to a free place (no wall or robot in the way)",
                        r % n,
                        r / n
                    ),
                )
            } else if turn_ok {
                (
                    "x",
                    format!(
                        "robot {} moves from ({x0}, {y0}) at step {} to ({x1}, {y1}), neither the translation of its recorded effectors nor a cancelled one",
                        r % n,
                        r / n
                    ),
                )
            } else {
                (
                    "heading",
                    format!(
                        "robot {} turns from {h0} at step {} to {h1}, not as its recorded effectors say",
                        r % n,
                        r / n
                    ),
                )
            };
            sink.push(ctx.at(Some(s), column, what));
            if sink.full() {
                return;
            }
        }
    }
}

/// The poses of step 0 are the initial poses of the row group's condition seed and the
/// setting's placement ([`crate::sim::initial_poses_with`]), bit for bit.
fn check_initial_poses(
    c: &Cols,
    task: Task,
    setting: &crate::model::setting::Setting,
    seed: u64,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let poses = crate::sim::initial_poses_with(task, seed, &setting.placement);
    for (i, p) in poses.iter().enumerate().take(c.len()) {
        let want = [
            ("x", p.position.x as f32, c.x[i]),
            ("y", p.position.y as f32, c.y[i]),
            ("heading", p.heading as f32, c.heading[i]),
        ];
        for (name, want, got) in want {
            if want.to_bits() != got.to_bits() {
                sink.push(ctx.at(
                    Some(i),
                    name,
                    format!(
                        "recorded {got} at step 0, the initial pose of condition seed {seed} has {want} (robot {i})"
                    ),
                ));
            }
        }
    }
}

/// Whether the translation of the robot of row `r` to `q` may have been cancelled: `q`
/// overlapping, or within `tol` of overlapping, a wall, or a robot at its position of the moment (the
/// robots move in index order: those before it at the next step's pose, the others at this
/// step's), as [`crate::sim::World`]'s collision rule says.
fn may_be_blocked(
    c: &Cols,
    n: usize,
    r: usize,
    q: crate::model::geometry::Point,
    tol: f64,
) -> bool {
    let (i, b) = (r % n, r - r % n);
    let lo = RADIUS + tol;
    let hi = ARENA - RADIUS - tol;
    if q.x < lo || q.y < lo || q.x > hi || q.y > hi {
        return true;
    }
    let min = 2.0 * RADIUS + tol;
    (0..n).filter(|&j| j != i).any(|j| {
        let row = if j < i { b + n + j } else { b + j };
        norm2(&(point_f32(c.x[row], c.y[row]) - q)) < min * min
    })
}

/// Resource sharing: energy from step t to t + 1 is the drain of the recorded effectors
/// (zero speed when halted), plus the charge for at most one robot on the station and
/// halted (whenever one is), capped at the maximum; a robot dies when it reaches zero.
/// Also the `s_energy` and `s_on_station` sensors against the energy and position at the
/// last sensor refresh (every step at 10 Hz). Under the authors' charging rule
/// (`station.rule = "authors"`) `s_on_station` is the charging flag (0 or 1), a charge
/// needs a halted robot within the charge distance, and the delay makes a missing charge
/// legitimate.
fn check_energy(c: &Cols, setting: &crate::model::setting::Setting, ctx: &RgCtx, sink: &mut Sink) {
    let authors = setting.station.rule == crate::model::setting::ChargeRule::Authors;
    let period = setting.sensor_period() as usize;
    let n = Task::ResourceSharing.robots();
    if c.len() < n {
        return;
    }
    let energy = c.energy.expect("resource sharing");
    let (left, right, halt) = (c.value("e_left"), c.value("e_right"), c.value("e_halt"));
    let on_station = c.value("s_on_station");
    let s_energy = c.value("s_energy");
    let steps = c.len() / n;
    for (i, (&e0, &a0)) in energy[..n].iter().zip(&c.alive[..n]).enumerate() {
        if e0 != ENERGY_MAX as f32 || !a0 {
            sink.push(ctx.at(
                Some(i),
                "energy",
                format!(
                    "robot {i} starts with energy {} (alive {}), the model starts at {ENERGY_MAX}, alive",
                    e0, a0
                ),
            ));
        }
    }
    let cd = setting.station.charge_distance;
    let r2 = cd * cd;
    let tol2 = 2.0 * cd * POSITION_TOLERANCE;
    for t in 0..steps {
        let b = t * n;
        let mut charged: Option<usize> = None;
        let mut eligible: Option<usize> = None;
        let mut ambiguous = false;
        for i in 0..n {
            let r = b + i;
            if !c.alive[r] {
                continue;
            }
            // Sensors of the energy and the station, as of the last refresh.
            let rr = (t - t % period) * n + i;
            let want_s = (energy[rr] as f64 / ENERGY_MAX) as f32;
            if (s_energy[r] - want_s).abs() > 1e-6 {
                sink.push(ctx.at(
                    Some(r),
                    "s_energy",
                    format!(
                        "{} while the energy is {} (energy / {ENERGY_MAX} expected)",
                        s_energy[r], energy[rr]
                    ),
                ));
            }
            let dist2 = |row: usize| norm2(&(point_f32(c.x[row], c.y[row]) - STATION));
            let d2 = dist2(rr);
            let flag = on_station[r] == 1.0;
            // 1 on the station, 0 off it (either within the f32 tolerance of its edge); the
            // authors' charging flag is 0 or 1.
            let wrong = if authors {
                !(flag || on_station[r] == 0.0)
            } else if flag {
                d2 > r2 + tol2
            } else {
                on_station[r] != 0.0 || d2 < r2 - tol2
            };
            if wrong {
                sink.push(ctx.at(
                    Some(r),
                    "s_on_station",
                    format!(
                        "{} while the robot centre is {:.6} m from the station (on it below {cd})",
                        on_station[r],
                        d2.sqrt()
                    ),
                ));
            }
            // Whether the robot may charge at this step. The authors' rule gives the station
            // to a moving robot too, which keeps it once halted: it may have moved one step
            // (≤ MAX_SPEED·DT) since it took it within the charge distance.
            let on = if authors {
                dist2(r).sqrt() <= cd + MAX_SPEED * DT + POSITION_TOLERANCE
            } else {
                flag
            };
            let halted = halt[r] > 0.5;
            if on && (halted || halt[r] == 0.5) {
                eligible = Some(i);
            }
            if t + 1 == steps {
                continue;
            }
            // Drain from the applied wheel speeds (zero when halted).
            let drain_of = |halted: bool| {
                let (vl, vr) = if halted {
                    (0.0, 0.0)
                } else {
                    (
                        (2.0 * left[r] as f64 - 1.0) * MAX_SPEED,
                        (2.0 * right[r] as f64 - 1.0) * MAX_SPEED,
                    )
                };
                (DRAIN_REST + DRAIN_MOVE * (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED)) * DT
            };
            let e = energy[r] as f64;
            let next = energy[r + n] as f64;
            let next_alive = c.alive[r + n];
            let halt_cases: &[bool] = if halt[r] == 0.5 {
                &[false, true]
            } else {
                std::slice::from_ref(&halted)
            };
            let mut plain = false;
            let mut charge = false;
            for &h in halt_cases {
                let base = e - drain_of(h);
                let matches = |v: f64| {
                    let v = v.min(ENERGY_MAX);
                    if v <= ENERGY_TOLERANCE {
                        // Death at zero (or within the tolerance of it).
                        (!next_alive && next == 0.0)
                            || (next_alive && (next - v).abs() <= ENERGY_TOLERANCE)
                    } else {
                        next_alive && (next - v).abs() <= ENERGY_TOLERANCE
                    }
                };
                plain |= matches(base);
                charge |= h && on && matches(base + CHARGE_RATE * DT);
            }
            if charge && plain {
                ambiguous = true;
            } else if charge {
                if let Some(other) = charged {
                    sink.push(ctx.at(
                        Some(r),
                        "energy",
                        format!(
                            "robots {other} and {i} both charge at step {t} (one robot at a time)"
                        ),
                    ));
                }
                charged = Some(i);
            } else if !plain {
                let base = (e - drain_of(halted)).min(ENERGY_MAX);
                sink.push(ctx.at(
                    Some(r + n),
                    "energy",
                    format!(
                        "robot {i} goes from {e} at step {t} to {next} (alive {next_alive}) at step {}; the model gives {base:.4}{} from the recorded effectors",
                        t + 1,
                        if on && halted {
                            format!(", or {:.4} charging", (base + CHARGE_RATE * DT).min(ENERGY_MAX))
                        } else {
                            String::new()
                        }
                    ),
                ));
                if sink.full() {
                    return;
                }
            }
        }
        if t + 1 < steps
            && !authors
            && charged.is_none()
            && !ambiguous
            && let Some(i) = eligible
            && halt[b + i] > 0.5
        {
            sink.push(ctx.at(
                Some(b + n + i),
                "energy",
                format!(
                    "no robot charges at step {t} while robot {i} is on the station and halted"
                ),
            ));
            if sink.full() {
                return;
            }
        }
    }
}

/// Tolerance on a sensor value recomputed from the recorded poses: the recorded f32 pose is
/// within half an f32 ulp (1.2e-7 m, 2.4e-7 rad) of the simulator's f64 pose, and every
/// proximity is continuous in the poses with a slope of at most 1/0.1 m (the wall range)
/// away from its discontinuities, so a recomputed value moves by at most 4e-6 there.
pub const SENSOR_TOLERANCE: f32 = 1e-5;
/// Perturbation of a robot's recorded position, m, under which a sensor value that differs
/// from the one recomputed at the recorded pose is accepted: more than the 2.4e-7 m by which
/// two robots' rounded positions can move relative to each other (per axis).
pub const SENSOR_SLACK_POSITION: f64 = 1e-6;
/// Perturbation of a robot's recorded heading, rad, likewise: more than the 2.4e-7 rad of
/// the heading's rounding plus the 4.3e-6 rad by which the direction of a touching robot
/// (0.08 m apart) can turn from the rounding of both positions.
pub const SENSOR_SLACK_HEADING: f64 = 1e-5;

/// Scratch of the sensor recomputation: the simulator's sensor model of the trace's
/// setting and one step's scene.
struct Recompute {
    sensors: crate::sim::sensors::Sensors,
    task: Task,
    period: usize,
    authors: bool,
    position: Vec<crate::model::geometry::Point>,
    rotation: Vec<crate::model::geometry::Rotation>,
    alive: Vec<bool>,
    energy: Vec<f64>,
    /// Sensors at the recorded poses, sensor `k` of robot `i` at `k·n + i`.
    inp: Vec<f64>,
    /// Sensors at a perturbed pose.
    alt: Vec<f64>,
    /// Per sensor of the robot being examined: whether a perturbation accepts its value.
    accepted: Vec<bool>,
}

impl Recompute {
    fn new(task: Task, setting: &crate::model::setting::Setting) -> Recompute {
        let n = task.robots();
        Recompute {
            sensors: crate::sim::sensors::Sensors::new(task, setting),
            task,
            period: setting.sensor_period() as usize,
            authors: setting.station.rule == crate::model::setting::ChargeRule::Authors,
            position: Vec::with_capacity(n),
            rotation: Vec::with_capacity(n),
            alive: Vec::with_capacity(n),
            energy: Vec::with_capacity(n),
            inp: vec![0.0; task.n_inputs() * n],
            alt: vec![0.0; task.n_inputs() * n],
            accepted: vec![false; task.n_inputs()],
        }
    }

    fn scene(&self, charger: Option<usize>) -> crate::sim::sensors::Scene<'_> {
        crate::sim::sensors::Scene {
            position: &self.position,
            rotation: &self.rotation,
            alive: &self.alive,
            energy: &self.energy,
            charger,
        }
    }
}

/// Whether a recorded sensor value is the recomputed one at the precision of the trace.
#[inline]
fn sensor_matches(recorded: f32, recomputed: f64) -> bool {
    (recorded - recomputed as f32).abs() <= SENSOR_TOLERANCE
}

/// Every sensor of every alive robot recomputed from the recorded poses of all robots at
/// its step, with the simulator's own sensor model ([`crate::sim::sensors::Sensors`]) of
/// the trace's setting, and compared with the recorded value within
/// [`SENSOR_TOLERANCE`]. A value that differs is accepted when the sensors of its robot
/// with its pose perturbed by [`SENSOR_SLACK_POSITION`] along ±x or ±y, or by
/// [`SENSOR_SLACK_HEADING`], give it: near a discontinuity (a sector boundary, the `near`
/// or charge distance, a ray's 1 cm sample) the f64 pose the simulator read may lie on
/// either side. Between sensor refreshes (`sensors.update_hz` below 10) a value must be
/// the one recorded at the last refresh, bit for bit. Under the authors' charging rule
/// the charger the sensors read is the robot whose recorded `s_on_station` flag is set.
/// Dead rows are left to the dead-row check.
fn check_sensors(c: &Cols, rc: &mut Recompute, ctx: &RgCtx, sink: &mut Sink) {
    let task = rc.task;
    let n = task.robots();
    let ns = c.first_effector;
    let steps = c.len() / n;
    let on_col = (task == Task::ResourceSharing && rc.authors)
        .then(|| {
            c.values
                .iter()
                .position(|(name, _)| *name == "s_on_station")
        })
        .flatten();
    let report = |sink: &mut Sink, r: usize, k: usize, what: String| {
        sink.push(ctx.at(Some(r), c.values[k].0, what));
    };
    for t in 0..steps {
        let b = t * n;
        let last = t - t % rc.period;
        if last != t {
            // Held readings: the values of the last refresh.
            let lb = last * n;
            for (k, (_, col)) in c.values[..ns].iter().enumerate() {
                for i in 0..n {
                    if c.alive[b + i] && col[b + i].to_bits() != col[lb + i].to_bits() {
                        report(
                            sink,
                            b + i,
                            k,
                            format!(
                                "recorded {}, but the sensors of robot {i} were last read at step {last} (every {} steps), which recorded {}",
                                col[b + i],
                                rc.period,
                                col[lb + i]
                            ),
                        );
                        if sink.full() {
                            return;
                        }
                    }
                }
            }
            continue;
        }
        rc.position.clear();
        rc.rotation.clear();
        rc.alive.clear();
        rc.energy.clear();
        for i in b..b + n {
            rc.position.push(point_f32(c.x[i], c.y[i]));
            rc.rotation.push(rotation(c.heading[i] as f64));
            rc.alive.push(c.alive[i]);
            rc.energy.push(c.energy.map_or(ENERGY_MAX, |e| e[i] as f64));
        }
        let charger =
            on_col.and_then(|k| (0..n).find(|&i| c.alive[b + i] && c.values[k].1[b + i] == 1.0));
        let mut inp = std::mem::take(&mut rc.inp);
        rc.sensors.sense(&rc.scene(charger), &mut inp, n);
        // One branch-free pass over the step's sensors; the robots are examined only when
        // a value differs.
        let mut bad = false;
        let alive = &c.alive[b..b + n];
        for ((_, col), want) in c.values[..ns].iter().zip(inp.chunks_exact(n)) {
            for ((&a, &got), &want) in alive.iter().zip(&col[b..b + n]).zip(want) {
                bad |= a & !sensor_matches(got, want);
            }
        }
        if bad {
            for i in (0..n).filter(|&i| c.alive[b + i]) {
                let wrong = |k: usize| !sensor_matches(c.values[k].1[b + i], inp[k * n + i]);
                if !(0..ns).any(wrong) {
                    continue;
                }
                perturbed(rc, i, charger, b, c);
                for k in (0..ns).filter(|&k| wrong(k) && !rc.accepted[k]) {
                    report(
                        sink,
                        b + i,
                        k,
                        format!(
                            "recorded {}, recomputed {} from the recorded poses of step {t} (robot {i})",
                            c.values[k].1[b + i],
                            inp[k * n + i] as f32
                        ),
                    );
                    if sink.full() {
                        rc.inp = inp;
                        return;
                    }
                }
            }
        }
        rc.inp = inp;
    }
}

/// Sets `rc.accepted[k]` for each sensor `k` of robot `i` (rows from `b`) whose recorded
/// value the sensors give with the robot's pose perturbed by the slack (±x, ±y, ±heading).
fn perturbed(rc: &mut Recompute, i: usize, charger: Option<usize>, b: usize, c: &Cols) {
    use crate::model::geometry::Vector;
    rc.accepted.fill(false);
    let (p, h) = (rc.position[i], c.heading[b + i] as f64);
    let (dp, dh) = (SENSOR_SLACK_POSITION, SENSOR_SLACK_HEADING);
    let moves = [
        (Vector::new(dp, 0.0), 0.0),
        (Vector::new(-dp, 0.0), 0.0),
        (Vector::new(0.0, dp), 0.0),
        (Vector::new(0.0, -dp), 0.0),
        (Vector::zeros(), dh),
        (Vector::zeros(), -dh),
    ];
    let n = rc.position.len();
    let mut alt = std::mem::take(&mut rc.alt);
    for (dpos, dhead) in moves {
        rc.position[i] = p + dpos;
        rc.rotation[i] = rotation(h + dhead);
        rc.sensors.sense(&rc.scene(charger), &mut alt, n);
        for (k, ok) in rc.accepted.iter_mut().enumerate() {
            *ok |= sensor_matches(c.values[k].1[b + i], alt[k * n + i]);
        }
    }
    rc.position[i] = p;
    rc.rotation[i] = rotation(h);
    rc.alt = alt;
}

/// Re-simulates the row group from the genome and its condition seed and compares
/// every column bit for bit, naming the first differing row of each column.
fn replay_row_group(
    c: &Cols,
    task: Task,
    genome: &Genome,
    plan: &Plan,
    rg: usize,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let (i, k) = (rg / plan.sims, rg % plan.sims);
    let ind = plan.individuals[i];
    let Some(seed) = plan.condition_seed(rg) else {
        return;
    };
    // A capacity hint only: the steps are the trace's claim, which may be a lie the audit
    // reports elsewhere, so it never sizes a buffer beyond a million rows up front.
    let mut fresh = TraceBatch::with_capacity(task, (plan.steps * plan.robots).min(1 << 20));
    crate::sim::simulate_network(
        task,
        &plan.setting,
        &Network::new(genome),
        seed,
        plan.steps as u32,
        (ind, k as u32),
        &mut fresh,
    );
    let report = |name: &str, r: usize, got: String, want: String, sink: &mut Sink| {
        sink.push(ctx.at(
            Some(r),
            name,
            format!(
                "recorded {got}, re-simulated {want} (individual {ind}, sim {k}, condition seed {seed})"
            ),
        ));
    };
    let u32s: [(&str, &[u32], &[u32]); 4] = [
        ("individual", c.individual, &fresh.individual),
        ("sim", c.sim, &fresh.sim),
        ("step", c.step, &fresh.step),
        ("robot", c.robot, &fresh.robot),
    ];
    for (name, a, b) in u32s {
        if let Some(r) = first_diff(a, b, |x, y| x == y) {
            report(name, r, fmt_opt(a.get(r)), fmt_opt(b.get(r)), sink);
        }
    }
    let mut f32s: Vec<(&str, &[f32], &[f32])> = vec![
        ("x", c.x, &fresh.x),
        ("y", c.y, &fresh.y),
        ("heading", c.heading, &fresh.heading),
    ];
    if let Some(e) = c.energy {
        f32s.push(("energy", e, &fresh.energy));
    }
    for (k, (name, v)) in c.values.iter().enumerate() {
        let src: &[f32] = if k < c.first_effector {
            &fresh.sensors[k]
        } else {
            &fresh.effectors[k - c.first_effector]
        };
        f32s.push((name, v, src));
    }
    for (name, a, b) in f32s {
        if let Some(r) = first_diff(a, b, |x, y| x.to_bits() == y.to_bits()) {
            report(name, r, fmt_opt(a.get(r)), fmt_opt(b.get(r)), sink);
        }
    }
    if let Some(r) = first_diff(&c.alive, &fresh.alive, |x, y| x == y) {
        report(
            "alive",
            r,
            fmt_opt(c.alive.get(r)),
            fmt_opt(fresh.alive.get(r)),
            sink,
        );
    }
}

fn fmt_opt<T: std::fmt::Debug>(v: Option<&T>) -> String {
    match v {
        Some(v) => format!("{v:?}"),
        None => "no row".into(),
    }
}

/// First index where the slices differ (or where one ends).
fn first_diff<T: Copy>(a: &[T], b: &[T], eq: impl Fn(T, T) -> bool) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(&x, &y)| !eq(x, y))
        .or_else(|| (a.len() != b.len()).then(|| a.len().min(b.len())))
}
