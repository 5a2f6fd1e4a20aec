//! Experiments: every (task, treatment, run) of a pipeline, run into one output directory,
//! resumable and cached, with an experiment-wide manifest and its verification.
//!
//! Layout of an experiment directory:
//!
//! ```text
//! DIR/experiment.json            pipeline (resolved), its hash, software version
//! DIR/pipeline.toml              the pipeline file as given
//! DIR/<task>/<treatment>/run-<i>/ one run directory (see crate::evolve)
//! DIR/manifest.json              every artefact: path, kind, stage, blake3, bytes, run, generation
//! DIR/stage-log.jsonl            what each `run` did (ran, resumed or skipped), not hashed
//! ```
//!
//! Stage layer: imports [`crate::evolve`] and below. Must not write reports (the `run`
//! command in [`crate::cli`] does).

pub use crate::pipeline;
pub use crate::pipeline::{RunRef, runs};
pub mod recharacterise;
pub mod slurm;
pub use crate::pipeline::sweep;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::evolve::spec::{EvaluationParams, KeepTraces, RunSpec, Treatment};
use crate::evolve::{self, EvolveError};
use crate::model::task::Task;
use crate::pipeline::Pipeline;
pub use crate::store::layout::ExperimentArtefact;
use crate::store::layout::{ExperimentJson, ExperimentManifest, RunJson, RunManifest};
use crate::trace::{TraceError, created_by};

/// Errors of running, verifying and replaying an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// A `--only` filter is malformed or names nothing of the pipeline.
    #[error("--only{0}")]
    Only(String),
    /// A directory or file cannot be used as asked, or is malformed.
    #[error("{path}: {what}")]
    Refused {
        /// Path at fault.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A JSON file is not valid JSON or lacks a field.
    #[error("{path}: not valid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A Parquet file cannot be read.
    #[error("{path}: not Parquet: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        source: parquet::errors::ParquetError,
    },
    /// A run failed.
    #[error("run {run}: {source}")]
    Run {
        /// The run directory, relative.
        run: String,
        /// What failed.
        source: EvolveError,
    },
    /// A trace cannot be read.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// A stored genome cannot be read.
    #[error(transparent)]
    Genome(#[from] crate::controller::genome::GenomeError),
}

type Result<T, E = ExperimentError> = std::result::Result<T, E>;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ExperimentError + '_ {
    move |source| ExperimentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn json_err(path: &Path) -> impl FnOnce(serde_json::Error) -> ExperimentError + '_ {
    move |source| ExperimentError::Json {
        path: path.to_path_buf(),
        source,
    }
}

fn refused(path: &Path, what: impl Into<String>) -> ExperimentError {
    ExperimentError::Refused {
        path: path.to_path_buf(),
        what: what.into(),
    }
}

/// Reads and parses a JSON file into `T`.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = crate::store::read_text(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(json_err(path))
}

/// Pretty JSON with a final newline, as every JSON file of an experiment is written
/// (through [`crate::store::layout::sorted`], so every object's keys are sorted).
fn pretty(value: &impl Serialize) -> String {
    serde_json::to_string_pretty(&crate::store::layout::sorted(value)).expect("serialises") + "\n"
}

/// A `--only` filter: `treatment=NAME[,run=I][,task=T]`.
#[derive(Clone, Debug, Default)]
pub struct Only {
    treatment: Option<String>,
    run: Option<u32>,
    task: Option<Task>,
}

impl Only {
    /// Parses the filter.
    pub fn parse(s: &str) -> Result<Only> {
        let bad = |what: String| Err(ExperimentError::Only(what));
        let mut o = Only::default();
        let mut seen: Vec<&str> = Vec::new();
        for part in s.split(',') {
            let Some((k, v)) = part.split_once('=') else {
                return bad(format!(" `{s}`: expected treatment=NAME[,run=I][,task=T]"));
            };
            if seen.contains(&k) {
                return bad(format!(" `{s}`: `{k}` is given twice; give each key once"));
            }
            seen.push(k);
            match k {
                "treatment" => o.treatment = Some(v.to_string()),
                "run" => match v.parse() {
                    Ok(r) => o.run = Some(r),
                    Err(e) => return bad(format!(": run `{v}` is not a number: {e}")),
                },
                "task" => match v.parse::<Task>() {
                    Ok(t) => o.task = Some(t),
                    Err(e) => return bad(format!(": {e}")),
                },
                _ => {
                    return bad(format!(
                        " `{s}`: unknown key `{k}` (expected treatment, run, task)"
                    ));
                }
            }
        }
        Ok(o)
    }

    fn matches(&self, r: &RunRef) -> bool {
        self.treatment
            .as_ref()
            .is_none_or(|t| *t == r.spec.treatment.name)
            && self.run.is_none_or(|i| i == r.spec.run)
            && self.task.is_none_or(|t| t == r.spec.task)
    }

    fn check(&self, p: &Pipeline) -> Result<()> {
        if let Some(t) = &self.treatment
            && p.treatment(t).is_none()
        {
            return Err(ExperimentError::Only(format!(
                ": pipeline `{}` has no treatment `{t}`",
                p.name
            )));
        }
        if let Some(r) = self.run
            && r >= p.runs
        {
            return Err(ExperimentError::Only(format!(
                ": run {r} is out of range 0..{}",
                p.runs
            )));
        }
        Ok(())
    }
}

/// What `run` did for one run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageLogEntry {
    /// The run directory, relative.
    pub run: String,
    /// `skipped` (current), `ran` (from scratch) or `resumed`.
    pub action: String,
    /// Generations computed by this invocation.
    pub generations: u32,
}

fn experiment_json(p: &Pipeline) -> ExperimentJson<&Pipeline> {
    ExperimentJson {
        experiment: p.name.clone(),
        pipeline: p,
        pipeline_hash: p.hash(),
        software: created_by(),
    }
}

/// Checks (or creates) the experiment directory for `p`: a directory holding another
/// pipeline's runs is refused, nothing in it touched.
///
/// Safe when several processes open the same directory at once (the tasks of a Slurm job
/// array): `experiment.json` is created first and never replaced (a hard link of a
/// complete temporary file, so exactly one creator wins and the others check its hash), a
/// directory holding only another creator's temporary files counts as empty, and
/// `pipeline.toml` is created when missing.
pub fn open_experiment(p: &Pipeline, source: &Path, dir: &Path) -> Result<()> {
    let ej = dir.join("experiment.json");
    if !ej.exists() {
        // Checked on the resolved path (links and `..` seen through). Another creator's
        // experiment.json may appear while the directory is listed: it is looked for after
        // the listing found something, and the store's leftovers (a creator's temporary
        // files) do not count.
        crate::store::check_output_dir(
            dir,
            &[source],
            None,
            &[],
            "an experiment directory (experiment.json)",
            |d| d.join("experiment.json").exists(),
        )?;
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        create_new_atomic(&ej, pretty(&experiment_json(p)).as_bytes())?;
    }
    let found: ExperimentJson = read_json(&ej)?;
    if found.pipeline_hash != p.hash() {
        return Err(refused(
            dir,
            format!(
                "holds the runs of another pipeline (experiment `{}`, pipeline hash {}); refusing to write into it. Use another --out.",
                found.experiment, found.pipeline_hash
            ),
        ));
    }
    let pt = dir.join("pipeline.toml");
    if !pt.exists() {
        let text =
            crate::store::read_input(source, crate::store::TEXT_LIMIT).map_err(io_err(source))?;
        create_new_atomic(&pt, &text)?;
    }
    Ok(())
}

/// Writes `text` to `path` atomically ([`crate::store::write_atomic`]).
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    write_atomic_bytes(path, text.as_bytes())
}

fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::store::write_atomic(path, bytes).map_err(io_err(path))
}

/// Creates `path` with `bytes` unless it exists (then leaves it alone): complete or absent
/// for every reader, and exactly one of several concurrent creators writes it
/// ([`crate::store::create_new`]).
fn create_new_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::store::create_new(path, bytes)
        .map(|_| ())
        .map_err(io_err(path))
}

/// What [`run_experiment`] reports as it goes (the `run` command's progress bars or lines).
pub trait RunsProgress {
    /// Run `k` (from 0) of the `n` selected runs starts, in `status`; returns the progress
    /// of its generations (not called for a complete run, which is skipped).
    fn run_started(
        &mut self,
        k: usize,
        n: usize,
        run: &RunRef,
        status: RunStatus,
    ) -> &mut dyn evolve::Progress;
    /// Run `k` of `n` is done (or skipped as complete): what was done.
    fn run_done(&mut self, k: usize, n: usize, entry: &StageLogEntry);
}

/// No progress output.
impl RunsProgress for evolve::Quiet {
    fn run_started(
        &mut self,
        _: usize,
        _: usize,
        _: &RunRef,
        _: RunStatus,
    ) -> &mut dyn evolve::Progress {
        self
    }
    fn run_done(&mut self, _: usize, _: usize, _: &StageLogEntry) {}
}

/// Runs every selected (task, treatment, run) not yet complete, resuming partial ones,
/// then writes the experiment manifest. Returns what was done per run.
pub fn run_experiment(
    p: &Pipeline,
    source: &Path,
    dir: &Path,
    only: &Only,
    progress: &mut dyn RunsProgress,
) -> Result<Vec<StageLogEntry>> {
    only.check(p)?;
    open_experiment(p, source, dir)?;
    let mut log = Vec::new();
    let selected: Vec<RunRef> = runs(p).into_iter().filter(|r| only.matches(r)).collect();
    let n = selected.len();
    for (k, r) in selected.into_iter().enumerate() {
        let rd = dir.join(&r.rel);
        let status = run_status(&r.spec, &rd)?;
        let action = match status {
            RunStatus::Complete => {
                log.push(StageLogEntry {
                    run: r.rel.clone(),
                    action: "skipped".into(),
                    generations: 0,
                });
                progress.run_done(k, n, log.last().expect("just pushed"));
                continue;
            }
            RunStatus::Partial => "resumed",
            RunStatus::Absent => "ran",
        };
        let pr = progress.run_started(k, n, &r, status);
        let summaries =
            evolve::run(&r.spec, &rd, status == RunStatus::Partial, pr).map_err(|source| {
                ExperimentError::Run {
                    run: r.rel.clone(),
                    source,
                }
            })?;
        log.push(StageLogEntry {
            run: r.rel.clone(),
            action: action.into(),
            generations: summaries.len() as u32,
        });
        progress.run_done(k, n, log.last().expect("just pushed"));
    }
    append_log(dir, &log)?;
    write_manifest(p, dir)?;
    Ok(log)
}

fn append_log(dir: &Path, entries: &[StageLogEntry]) -> Result<()> {
    use std::io::Write;
    let path = dir.join("stage-log.jsonl");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(io_err(&path))?;
    // One write per invocation, so that lines of concurrent `run`s do not interleave.
    let mut text = String::new();
    for e in entries {
        text += &(serde_json::to_string(e).expect("serialises") + "\n");
    }
    f.write_all(text.as_bytes()).map_err(io_err(&path))
}

/// The state of one run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// No run there yet.
    Absent,
    /// Started, not finished.
    Partial,
    /// Every generation complete, for this spec.
    Complete,
}

/// Reads a run directory's status (refusing one of another spec).
pub fn run_status(spec: &RunSpec, rd: &Path) -> Result<RunStatus> {
    let rj = rd.join("run.json");
    if !rj.exists() {
        return Ok(RunStatus::Absent);
    }
    let found: RunJson = read_json(&rj)?;
    if found.spec_hash != spec.hash() {
        return Err(refused(rd, "holds a run of another pipeline or parameters"));
    }
    let m = rd.join("manifest.json");
    if m.exists() {
        let mj: RunManifest = read_json(&m)?;
        if mj.generations_complete == spec.generations {
            // Complete only with every generation present.
            if let Some(g) =
                (0..spec.generations).find(|&g| !rd.join(crate::evolve::generation_dir(g)).is_dir())
            {
                return Err(refused(
                    rd,
                    format!(
                        "its manifest.json says all {} generations are complete, yet {} is missing; the run is damaged (restore the generation, or move the run directory away to run it again)",
                        spec.generations,
                        crate::evolve::generation_dir(g)
                    ),
                ));
            }
            return Ok(RunStatus::Complete);
        }
    }
    Ok(RunStatus::Partial)
}

/// The stage that produces an artefact kind.
pub fn stage_of(kind: &str) -> &'static str {
    match kind {
        "traces" | "post-evaluation-traces" => "simulate",
        "characterisations" => "characterise",
        "distances" => "distances",
        "post-evaluation" => "post-evaluate",
        _ => "evolve",
    }
}

/// One run's entry in the experiment manifest: its parameters, seeds and progress.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestRun {
    /// How individuals are evaluated.
    pub evaluation: EvaluationParams,
    /// Generations of the run.
    pub generations: u32,
    /// Generations complete when the manifest was written.
    pub generations_complete: u32,
    /// NEAT's parameters.
    pub neat: crate::evolve::neat::NeatParams,
    /// Novelty search's parameters.
    pub novelty: crate::evolve::novelty::NoveltyParams,
    /// The run index.
    pub run: u32,
    /// The run's seed.
    pub seed: u64,
    /// The software the run was specified with.
    pub software: String,
    /// The run's spec hash.
    pub spec_hash: String,
    /// The task's name.
    pub task: String,
    /// Which traces are kept.
    pub traces: KeepTraces,
    /// The treatment.
    pub treatment: Treatment,
}

/// Writes `DIR/manifest.json` from the run manifests: every artefact with its producing
/// stage, and per run its parameters, seeds and software version.
pub fn write_manifest(p: &Pipeline, dir: &Path) -> Result<()> {
    let mut artefacts = Vec::new();
    let mut run_table = std::collections::BTreeMap::new();
    for name in ["experiment.json", "pipeline.toml"] {
        let path = dir.join(name);
        let bytes =
            crate::store::read_input(&path, crate::store::TEXT_LIMIT).map_err(io_err(&path))?;
        artefacts.push(ExperimentArtefact {
            path: name.into(),
            kind: name
                .trim_end_matches(".json")
                .trim_end_matches(".toml")
                .into(),
            stage: "pipeline".into(),
            blake3: blake3::hash(&bytes).to_hex().to_string(),
            bytes: bytes.len() as u64,
            run: None,
            generation: None,
        });
    }
    for r in runs(p) {
        let m = dir.join(&r.rel).join("manifest.json");
        let complete = if m.exists() {
            let mj: RunManifest = read_json(&m)?;
            for e in mj.artefacts {
                artefacts.push(ExperimentArtefact {
                    path: format!("{}/{}", r.rel, e.path),
                    stage: stage_of(&e.kind).into(),
                    kind: e.kind,
                    blake3: e.blake3,
                    bytes: e.bytes,
                    run: Some(r.rel.clone()),
                    generation: e.generation,
                });
            }
            mj.generations_complete
        } else {
            0
        };
        run_table.insert(
            r.rel.clone(),
            ManifestRun {
                evaluation: r.spec.evaluation,
                generations: r.spec.generations,
                generations_complete: complete,
                neat: r.spec.neat,
                novelty: r.spec.novelty,
                run: r.spec.run,
                seed: r.spec.seed,
                software: r.spec.software.clone(),
                spec_hash: r.spec.hash(),
                task: r.spec.task.name().to_string(),
                traces: r.spec.traces,
                treatment: r.spec.treatment.clone(),
            },
        );
    }
    artefacts.sort_by(|a, b| a.path.cmp(&b.path));
    let manifest = ExperimentManifest {
        artefacts,
        experiment: p.name.clone(),
        pipeline_hash: p.hash(),
        runs: run_table,
        software: created_by(),
    };
    write_atomic(&dir.join("manifest.json"), &pretty(&manifest))
}

/// A problem found by [`verify`].
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// Artefact path, relative.
    pub path: String,
    /// What is wrong.
    pub what: String,
}

/// Re-hashes every artefact of the experiment manifest (and the run manifests against
/// it); returns the mismatches.
pub fn verify(dir: &Path) -> Result<(usize, Vec<Mismatch>)> {
    if dir.join("run.json").is_file() && !dir.join("experiment.json").is_file() {
        return Err(refused(
            dir,
            "is a run directory, not an experiment directory: pass the experiment directory \
             (run directories sit at DIR/<task>/<treatment>/run-<i>); `audit` checks a run's \
             traces on their own",
        ));
    }
    let mpath = dir.join("manifest.json");
    let text = crate::store::read_text(&mpath)
        .map_err(|e| refused(&mpath, format!("no experiment manifest: {e}")))?;
    let m: ExperimentManifest = serde_json::from_str(&text).map_err(json_err(&mpath))?;
    let arts = m.artefacts;
    let mut bad = Vec::new();
    for a in &arts {
        let Some(path) = artefact_path(dir, &a.path) else {
            bad.push(Mismatch {
                path: a.path.clone(),
                what: "is not a relative path inside the experiment directory".into(),
            });
            continue;
        };
        if let Some(what) = leaves_tree(dir, &path) {
            bad.push(Mismatch {
                path: a.path.clone(),
                what,
            });
            continue;
        }
        // Hashed in a stream: an artefact is never read whole into memory.
        match crate::store::hash_file(&path) {
            Err(e) => bad.push(Mismatch {
                path: a.path.clone(),
                what: format!("cannot be read: {e}"),
            }),
            Ok((h, len)) => {
                if h != a.blake3 || len != a.bytes {
                    bad.push(Mismatch {
                        path: a.path.clone(),
                        what: format!(
                            "blake3 {h} ({len} bytes), manifest says {} ({} bytes)",
                            a.blake3, a.bytes
                        ),
                    });
                }
            }
        }
    }
    Ok((arts.len(), bad))
}

/// `dir/rel` when `rel`, a path from a manifest, names something inside `dir` (relative,
/// without `..`), so that a manifest cannot make `verify` or `replay` read other files.
fn artefact_path(dir: &Path, rel: &str) -> Option<PathBuf> {
    use std::path::Component;
    let rel = Path::new(rel);
    (!rel.as_os_str().is_empty()
        && rel
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir)))
    .then(|| dir.join(rel))
}

/// Why `path` (inside `dir` by name) is not verified: a symbolic link in it, between `dir`
/// and the file, whose target lies outside `dir` (`verify` does not follow a link out of
/// the tree it verifies). `None` when every link on the way stays inside.
fn leaves_tree(dir: &Path, path: &Path) -> Option<String> {
    let root = std::fs::canonicalize(dir).ok()?;
    let rel = path.strip_prefix(dir).ok()?;
    let mut cur = dir.to_path_buf();
    for c in rel.components() {
        cur.push(c);
        let Ok(m) = std::fs::symlink_metadata(&cur) else {
            return None; // missing: `cannot be read` says so
        };
        if m.file_type().is_symlink() {
            match std::fs::canonicalize(&cur) {
                Ok(t) if t.starts_with(&root) => {}
                Ok(t) => {
                    return Some(format!(
                        "is reached through the symbolic link {}, which leads out of the experiment directory (to {}); not followed",
                        cur.display(),
                        t.display()
                    ));
                }
                Err(e) => return Some(format!("{}: a broken symbolic link: {e}", cur.display())),
            }
        }
    }
    None
}

/// Default experiment directory of a pipeline: `out/<name>`.
pub fn default_out(p: &Pipeline) -> PathBuf {
    PathBuf::from("out").join(&p.name)
}

/// The genome `id` of a generation directory: from `genomes.parquet`, or `champion.json`.
fn genome_of(gen_dir: &Path, id: u32) -> Result<crate::controller::genome::Genome> {
    use arrow_array::{Array, StringArray, UInt32Array};
    let path = gen_dir.join("genomes.parquet");
    let f = crate::store::open_input(&path).map_err(io_err(&path))?;
    let parquet_err = |source| ExperimentError::Parquet {
        path: path.clone(),
        source,
    };
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.build())
        .map_err(parquet_err)?;
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(e.into()))?;
        let ids = rb
            .column_by_name("genome_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt32Array>().cloned())
            .ok_or_else(|| refused(&path, "no genome_id column"))?;
        let gs = rb
            .column_by_name("genome")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| refused(&path, "no genome column"))?;
        for i in 0..ids.len() {
            if ids.value(i) == id {
                return Ok(crate::controller::genome::Genome::from_json(
                    gs.value(i),
                    &path.display().to_string(),
                )?);
            }
        }
    }
    Err(refused(&path, format!("no genome {id}")))
}

/// One replayed (individual, simulation) pair.
#[derive(Clone, Debug)]
pub struct Replay {
    /// Trace file, relative.
    pub path: String,
    /// Row group (simulation) replayed.
    pub row_group: usize,
    /// Genome id.
    pub individual: u32,
    /// Simulation index.
    pub sim: u32,
    /// `None` when rows and fitness match bit for bit; else what differs.
    pub problem: Option<String>,
}

/// Re-simulates `n` (individual, simulation) pairs sampled from the experiment's traces
/// (population and post-evaluation traces) from the stored genomes and condition seeds,
/// and compares rows and fitness bit for bit.
pub fn replay(dir: &Path, n: usize) -> Result<Vec<Replay>> {
    use crate::rng::{Purpose, stream};
    let m: ExperimentManifest = read_json(&dir.join("manifest.json"))?;
    let traces: Vec<&ExperimentArtefact> = m
        .artefacts
        .iter()
        .filter(|a| a.stage == "simulate")
        .collect();
    if traces.is_empty() {
        return Err(refused(dir, "the manifest lists no traces to replay"));
    }
    // The sampling seed: the pipeline hash's first 16 hex digits (0 when it has none).
    let hash = m.pipeline_hash.as_str();
    let seed = hash
        .get(..16.min(hash.len()))
        .and_then(|h| u64::from_str_radix(h, 16).ok())
        .unwrap_or(0);
    let mut rng = stream(seed, Purpose::Replay, &[]);
    let mut out = Vec::new();
    for _ in 0..n {
        let a = traces[rng.below(traces.len() as u64) as usize];
        let path = artefact_path(dir, &a.path).ok_or_else(|| {
            refused(
                dir,
                format!(
                    "artefact `{}` is not a relative path inside the experiment directory",
                    a.path
                ),
            )
        })?;
        let reader = crate::trace::TraceReader::open(&path)?;
        let rg = rng.below(reader.num_row_groups().max(1) as u64) as usize;
        let md = reader.metadata().clone();
        let task = reader.task();
        let meta = reader.meta()?;
        let no = |what: &str| refused(&path, format!("trace metadata has no {what}"));
        let sims = meta
            .sims
            .filter(|&s| s > 0)
            .and_then(|s| usize::try_from(s).ok())
            .ok_or_else(|| no("sims"))?;
        let steps = meta
            .steps
            .and_then(|s| u32::try_from(s).ok())
            .ok_or_else(|| no("steps"))?;
        // Re-simulating allocates the steps' rows: a trace from elsewhere is held to the
        // bound of a pipeline's steps.
        crate::model::bounds::check_steps("trace metadata `steps`", steps as u64)
            .map_err(|e| refused(&path, e.to_string()))?;
        let (i, k) = (rg / sims, rg % sims);
        let ind = meta
            .individuals
            .as_ref()
            .and_then(|v| v.get(i).copied())
            .ok_or_else(|| no("individuals"))?;
        let cond = meta
            .condition_seed(rg, sims)
            .ok_or_else(|| no("condition seeds"))?;
        let gen_dir = path.parent().expect("trace in a generation directory");
        let genome = genome_of(gen_dir, ind)?;
        let recorded = reader.read_row_group(rg)?;
        let mut fresh = crate::trace::TraceBatch::with_capacity(task, 0);
        let setting =
            crate::model::setting::Setting::from_metadata(&md).map_err(|e| refused(&path, e))?;
        crate::sim::simulate_network(
            task,
            &setting,
            &crate::controller::network::Network::new(&genome),
            cond,
            steps,
            (ind, k as u32),
            &mut fresh,
        );
        let stored_fitness: Option<Vec<f64>> = parquet_fitness(&path)?;
        let f = crate::sim::fitness::fitness(task, &fresh);
        let problem = if fresh != recorded {
            Some("re-simulated rows differ from the recorded rows".to_string())
        } else if stored_fitness
            .as_ref()
            .and_then(|v| v.get(rg))
            .map(|x| x.to_bits())
            != Some(f.to_bits())
        {
            Some(format!(
                "fitness {f} differs from the recorded {:?}",
                stored_fitness.and_then(|v| v.get(rg).copied())
            ))
        } else {
            None
        };
        out.push(Replay {
            path: a.path.clone(),
            row_group: rg,
            individual: ind,
            sim: k as u32,
            problem,
        });
    }
    Ok(out)
}

fn parquet_fitness(path: &Path) -> Result<Option<Vec<f64>>> {
    let f = crate::store::open_input(path).map_err(io_err(path))?;
    let r = parquet::file::reader::SerializedFileReader::new(f).map_err(|source| {
        ExperimentError::Parquet {
            path: path.to_path_buf(),
            source,
        }
    })?;
    use parquet::file::reader::FileReader;
    let kv = r.metadata().file_metadata().key_value_metadata();
    Ok(kv
        .and_then(|kv| {
            kv.iter()
                .find(|k| k.key == crate::sim::simulate::FITNESS_KEY)
                .and_then(|k| k.value.clone())
        })
        .and_then(|v| serde_json::from_str(&v).ok()))
}
