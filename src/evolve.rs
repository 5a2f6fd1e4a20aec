//! The evolution stage: one run of one treatment, one generation at a time, through the
//! simulate → characterise → distances → novelty/score → NEAT passes (DESIGN sections 7–10).
//!
//! A run directory holds `run.json` (the run's spec), one `gen-NNNN/` directory per
//! complete generation (written as `gen-NNNN.partial/` and renamed into place),
//! `state.json` (what the next generation needs: population, NEAT state, archive) and
//! `manifest.json` (every artefact with its kind, path and blake3 hash). A run killed at
//! any moment resumes from `state.json`; everything is derived from seeded streams, so
//! the resumed run's files are byte-identical to an uninterrupted run's.
//!
//! Stage layer: imports the simulator, characterisations and distances. Must not know about
//! pipelines, experiments or reports.

pub mod neat;
pub mod novelty;
pub mod progress;
pub mod spec;

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow_array::builder::{Float64Builder, ListBuilder};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt32Array};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::characterise::hamming::{hex_decode, hex_encode};
use crate::characterise::io::{CharMeta, CharWriter, SourceInfo};
use crate::characterise::{
    BitSeq, Canonical, Characterisation, Measure, SimPartial, StateCounts, merge_partials,
    sim_partials,
};
use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::distance::{self, DistanceKind};
use crate::evolve::neat::{GenomeId, Individual, NeatState, Origin, SpeciesId};
use crate::evolve::novelty::Archive;
use crate::evolve::spec::{Conditions, RunSpec};
use crate::model::task::{Task, harmonic_mean};
use crate::rng::{Purpose, stream};
use crate::sim::{WorldParams, simulate_networks};
use crate::store::layout::{RunJson, RunManifest, sorted};
use crate::trace::{AtomicFile, TraceBatch, TraceWriter, created_by};

/// Errors of the evolution stage.
#[derive(Debug, thiserror::Error)]
pub enum EvolveError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// A file or directory operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The run directory cannot be used as asked.
    #[error("{path}: {what}")]
    RunDir {
        /// The run directory.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// Another stage failed.
    #[error("{0}")]
    Stage(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> EvolveError + '_ {
    move |source| EvolveError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn stage<E: std::fmt::Display>(e: E) -> EvolveError {
    EvolveError::Stage(e.to_string())
}

/// A characterisation as stored in the run state (the archive).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StoredChar {
    /// A state-count map, sorted by state.
    States(Vec<(u32, f64)>),
    /// A vector.
    Vector(Vec<f64>),
    /// A Hamming bit sequence: its length in bits and its packed bytes
    /// ([`BitSeq::to_bytes`]) compressed with ZSTD (level 3, deterministic for the
    /// pinned library) and written as lower-case hex. Behaviour repeats, so an archive
    /// of 500 sequences of 28–44 KB each (stride 10) or 281–438 KB (stride 1) shrinks many
    /// times over in `state.json`, which is rewritten every generation.
    Bits {
        /// Number of bits.
        len: u64,
        /// The ZSTD-compressed packed bytes, lower-case hex.
        zstd: String,
    },
}

/// ZSTD level of the archive's bit sequences in `state.json`.
const BITS_ZSTD_LEVEL: i32 = 3;

impl From<&Characterisation> for StoredChar {
    fn from(c: &Characterisation) -> Self {
        match c {
            Characterisation::StateCounts(s) => StoredChar::States(s.states.clone()),
            Characterisation::Vector(v) => StoredChar::Vector(v.clone()),
            Characterisation::Bits(b) => StoredChar::Bits {
                len: b.len,
                zstd: hex_encode(
                    &zstd::bulk::compress(&b.to_bytes(), BITS_ZSTD_LEVEL)
                        .expect("ZSTD compresses a byte buffer in memory"),
                ),
            },
        }
    }
}

impl StoredChar {
    /// The characterisation; a malformed stored bit sequence is an error naming what is
    /// wrong.
    fn try_to_char(&self) -> Result<Characterisation, EvolveError> {
        Ok(match self {
            StoredChar::States(s) => {
                Characterisation::StateCounts(StateCounts { states: s.clone() })
            }
            StoredChar::Vector(v) => Characterisation::Vector(v.clone()),
            StoredChar::Bits { len, zstd } => {
                let bad = |e: String| EvolveError::Stage(format!("state.json archive bits: {e}"));
                let packed = hex_decode(zstd).map_err(bad)?;
                let expected = len.div_ceil(8) as usize;
                let bytes = zstd::bulk::decompress(&packed, expected)
                    .map_err(|e| bad(format!("ZSTD: {e}")))?;
                Characterisation::Bits(BitSeq::from_bytes(&bytes, *len).map_err(bad)?)
            }
        })
    }
}

/// One member of the population about to be evaluated, with its lineage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// Run-wide id.
    pub id: GenomeId,
    /// The genome.
    pub genome: Genome,
    /// How it was made (`None` in the initial population).
    pub origin: Option<Origin>,
    /// Its parent.
    pub parent: Option<GenomeId>,
    /// Its crossover mate.
    pub mate: Option<GenomeId>,
}

pub use crate::store::layout::ManifestEntry;

/// What the next generation needs; saved after every complete generation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    /// The spec hash of the run.
    pub spec_hash: String,
    /// The generation to evaluate next.
    pub next_generation: u32,
    /// The population to evaluate next.
    pub population: Vec<Member>,
    /// NEAT's state.
    pub neat: NeatState,
    /// The novelty archive (empty for fitness-only).
    pub archive: Archive<StoredChar>,
    /// Artefacts written so far, sorted by path.
    pub manifest: Vec<ManifestEntry>,
}

/// Time spent per stage (for the benchmark and the progress line; never written to an
/// artefact).
#[derive(Clone, Copy, Debug, Default)]
pub struct StageTimes {
    /// Simulation, summed over worker threads.
    pub simulate: Duration,
    /// Characterisation, summed over worker threads.
    pub characterise: Duration,
    /// Wall time of the whole evaluation (simulate + characterise in parallel).
    pub evaluate_wall: Duration,
    /// Distance matrix, wall.
    pub distances: Duration,
    /// Novelty, score, archive and NEAT reproduction, wall.
    pub reproduce: Duration,
    /// Post-evaluation, wall.
    pub post_evaluate: Duration,
    /// Writing artefacts, wall (the generation's files and its directory's rename).
    pub write: Duration,
    /// The checkpoint (`state.json`: population, NEAT state and archive), wall.
    pub checkpoint: Duration,
    /// The run manifest (`manifest.json`, every artefact so far), wall.
    pub manifest: Duration,
}

impl StageTimes {
    /// The stages, named as `evolve --profile` prints them, with their times. Simulation
    /// and characterisation are summed over threads; the rest are wall times.
    pub fn stages(&self) -> [(&'static str, Duration); 8] {
        [
            (
                "evaluate (simulate + characterise, wall)",
                self.evaluate_wall,
            ),
            ("distances against population and archive", self.distances),
            ("novelty, archive, reproduce", self.reproduce),
            ("post-evaluate", self.post_evaluate),
            ("write the generation's artefacts", self.write),
            ("checkpoint (state.json)", self.checkpoint),
            ("run manifest (manifest.json)", self.manifest),
            ("simulate (summed over threads)", self.simulate),
        ]
    }

    /// Adds `o`'s times to these.
    pub fn add(&mut self, o: &StageTimes) {
        self.simulate += o.simulate;
        self.characterise += o.characterise;
        self.evaluate_wall += o.evaluate_wall;
        self.distances += o.distances;
        self.reproduce += o.reproduce;
        self.post_evaluate += o.post_evaluate;
        self.write += o.write;
        self.checkpoint += o.checkpoint;
        self.manifest += o.manifest;
    }
}

/// The summary of one generation, for progress and tests.
#[derive(Clone, Debug)]
pub struct GenerationSummary {
    /// Generation index.
    pub generation: u32,
    /// Highest fitness of the population.
    pub best_fitness: f64,
    /// Mean fitness of the population.
    pub mean_fitness: f64,
    /// Post-evaluated harmonic-mean fitness of the best.
    pub post_fitness: f64,
    /// Archive size after the update.
    pub archive: usize,
    /// Number of species.
    pub species: usize,
    /// Stage times.
    pub times: StageTimes,
}

/// The condition seed of simulation `k` of generation `g` of run `run` (shared by every
/// treatment: a paired design).
pub fn generation_condition(seed: u64, task: Task, run: u32, g: u32, k: u32) -> u64 {
    stream(
        seed,
        Purpose::Conditions,
        &[task as u64, run as u64, g as u64, k as u64],
    )
    .next_u64()
}

/// The condition seed of simulation `k` of the individual with genome id `id` in
/// generation `g` of run `run`, under `conditions = "per-individual"` (one more index than
/// [`generation_condition`], so the two families never collide).
pub fn individual_condition(seed: u64, task: Task, run: u32, g: u32, k: u32, id: u32) -> u64 {
    stream(
        seed,
        Purpose::Conditions,
        &[task as u64, run as u64, g as u64, k as u64, id as u64],
    )
    .next_u64()
}

/// The condition seeds of every individual of generation `g`, one list of `sims` per
/// genome in population order: the generation's shared list for each under
/// [`Conditions::Shared`], each its own under [`Conditions::PerIndividual`].
pub fn generation_conditions(
    spec: &RunSpec,
    g: u32,
    ids: impl Iterator<Item = GenomeId>,
) -> Vec<Vec<u64>> {
    let (seed, task, run, sims) = (spec.seed, spec.task, spec.run, spec.evaluation.sims);
    match spec.evaluation.conditions {
        Conditions::Shared => {
            let shared: Vec<u64> = (0..sims)
                .map(|k| generation_condition(seed, task, run, g, k))
                .collect();
            ids.map(|_| shared.clone()).collect()
        }
        Conditions::PerIndividual => ids
            .map(|id| {
                (0..sims)
                    .map(|k| individual_condition(seed, task, run, g, k, id.0))
                    .collect()
            })
            .collect(),
    }
}

/// The condition seed of post-evaluation simulation `k` (the same for every generation,
/// run and treatment).
pub fn post_condition(seed: u64, task: Task, k: u32) -> u64 {
    stream(seed, Purpose::PostEvaluation, &[task as u64, k as u64]).next_u64()
}

/// The outcome of evaluating a population.
struct Evaluation {
    /// Per individual, per simulation fitness.
    fitness_sims: Vec<Vec<f64>>,
    /// Per individual, its characterisation (when the treatment has a measure).
    chars: Vec<Option<Characterisation>>,
    simulate: Duration,
    characterise: Duration,
}

/// Simulations of one individual run together (one parallel unit): the paper's 10
/// evaluations; the 50 post-evaluations of a champion are 5 units, so they use every
/// thread. Results do not depend on it.
const SIM_GROUP: usize = 10;

/// Individuals evaluated per parallel chunk when traces are written (bounds memory).
const TRACE_CHUNK: usize = 4;

/// Simulates every (individual, simulation) in parallel, characterises each simulation
/// as soon as it is done, and merges per individual; streams traces to `traces` when
/// given (one row group per simulation, in order).
fn evaluate(
    task: Task,
    setting: &crate::model::setting::Setting,
    genomes: &[(GenomeId, &Genome)],
    conditions: &[Vec<u64>],
    steps: u32,
    measure: Option<&Measure>,
    mut traces: Option<&mut TraceWriter>,
) -> Result<Evaluation, EvolveError> {
    let canon = Canonical::for_task(task);
    let nets: Vec<Network> = genomes.iter().map(|(_, g)| Network::new(g)).collect();
    assert_eq!(
        conditions.len(),
        genomes.len(),
        "one condition list per genome"
    );
    let sims = conditions.first().map_or(0, Vec::len);
    assert!(
        conditions.iter().all(|c| c.len() == sims),
        "every genome has the same number of simulations"
    );
    let keep = traces.is_some();
    let chunk = if keep {
        TRACE_CHUNK
    } else {
        genomes.len().max(1)
    };
    let mut out = Evaluation {
        fitness_sims: Vec::with_capacity(genomes.len()),
        chars: Vec::with_capacity(genomes.len()),
        simulate: Duration::ZERO,
        characterise: Duration::ZERO,
    };
    type Unit = (
        f64,
        Option<SimPartial>,
        Option<TraceBatch>,
        Duration,
        Duration,
    );
    let simulate_chunk = |start: usize, end: usize| {
        // One unit per individual and group of up to SIM_GROUP of its simulations: they
        // run together (their robots share the network's evaluation,
        // `simulate_networks`), each then characterised. Each worker reuses its trace
        // batches when they are not kept (cleared, not freed).
        let groups: Vec<(usize, usize, usize)> = (start..end)
            .flat_map(|i| {
                (0..sims)
                    .step_by(SIM_GROUP)
                    .map(move |a| (i, a, (a + SIM_GROUP).min(sims)))
            })
            .collect();
        let units: Vec<Result<Vec<Unit>, EvolveError>> = groups
            .into_par_iter()
            .map_init(Vec::new, |spare: &mut Vec<TraceBatch>, (i, a, z)| {
                let t0 = Instant::now();
                let mut batches: Vec<TraceBatch> = (a..z)
                    .map(|_| match spare.pop() {
                        Some(mut b) => {
                            b.clear();
                            b
                        }
                        None => TraceBatch::with_capacity(task, steps as usize * task.robots()),
                    })
                    .collect();
                let ids: Vec<(u32, u32)> = (a..z).map(|k| (genomes[i].0.0, k as u32)).collect();
                simulate_networks(
                    task,
                    setting,
                    &nets[i],
                    &conditions[i][a..z],
                    steps,
                    &ids,
                    &mut batches,
                );
                let sim_time = t0.elapsed() / (z - a).max(1) as u32;
                let mut done = Vec::with_capacity(z - a);
                for b in batches {
                    let t1 = Instant::now();
                    let f = crate::sim::fitness::fitness(task, &b);
                    let partial = match measure {
                        Some(m) => Some(
                            sim_partials(&b, &canon, m)
                                .map_err(stage)?
                                .pop()
                                .expect("one simulation gives one partial"),
                        ),
                        None => None,
                    };
                    let tc = t1.elapsed();
                    let kept = if keep {
                        Some(b)
                    } else {
                        spare.push(b);
                        None
                    };
                    done.push((f, partial, kept, sim_time, tc));
                }
                Ok(done)
            })
            .collect();
        units
            .into_iter()
            .flat_map(|u| match u {
                Ok(v) => v.into_iter().map(Ok).collect::<Vec<_>>(),
                Err(e) => vec![Err(e)],
            })
            .collect::<Vec<Result<Unit, EvolveError>>>()
    };
    // While one chunk's traces are written (in order), the next chunk simulates.
    let mut pending: Vec<TraceBatch> = Vec::new();
    let starts: Vec<usize> = (0..genomes.len()).step_by(chunk).collect();
    for &start in starts.iter().chain(std::iter::once(&genomes.len())) {
        let end = (start + chunk).min(genomes.len());
        let to_write = std::mem::take(&mut pending);
        let writer = traces.as_deref_mut();
        let (written, units) = rayon::join(
            move || -> Result<(), EvolveError> {
                if let Some(w) = writer {
                    for b in to_write {
                        w.write(b).map_err(stage)?;
                    }
                }
                Ok(())
            },
            || simulate_chunk(start, end),
        );
        written?;
        let mut fitness = Vec::new();
        let mut partials = Vec::new();
        for u in units {
            let (f, p, b, ts, tc) = u?;
            out.simulate += ts;
            out.characterise += tc;
            fitness.push(f);
            partials.push(p);
            pending.extend(b);
        }
        for i in 0..end - start {
            out.fitness_sims
                .push(fitness[i * sims..(i + 1) * sims].to_vec());
            out.chars.push(match measure {
                Some(m) => {
                    let ps: Vec<SimPartial> = partials[i * sims..(i + 1) * sims]
                        .iter()
                        .map(|p| p.clone().expect("partial present with a measure"))
                        .collect();
                    Some(merge_partials(&ps, task, m))
                }
                None => None,
            });
        }
    }
    Ok(out)
}

/// The distance matrix of `pop` against `pop ∪ archive`, by the measure's distance.
pub fn distance_matrix(
    kind: DistanceKind,
    pop: &[Characterisation],
    archive: &[Characterisation],
) -> Vec<f64> {
    match kind {
        DistanceKind::BrayCurtis => {
            let maps = |cs: &[Characterisation]| -> Vec<StateCounts> {
                cs.iter()
                    .map(|c| match c {
                        Characterisation::StateCounts(s) => s.clone(),
                        _ => StateCounts::default(),
                    })
                    .collect()
            };
            distance::state_count_matrix(&maps(pop), &maps(archive))
        }
        DistanceKind::Hamming => {
            fn seqs(cs: &[Characterisation]) -> Vec<&BitSeq> {
                const EMPTY: &BitSeq = &BitSeq {
                    len: 0,
                    words: Vec::new(),
                };
                cs.iter()
                    .map(|c| match c {
                        Characterisation::Bits(b) => b,
                        _ => EMPTY,
                    })
                    .collect()
            }
            distance::bits_matrix(&seqs(pop), &seqs(archive))
                .expect("sequences of one measure and evaluation have one length")
        }
        _ => {
            let vecs = |cs: &[Characterisation]| -> Vec<Vec<f64>> {
                cs.iter()
                    .map(|c| match c {
                        Characterisation::Vector(v) => v.clone(),
                        _ => Vec::new(),
                    })
                    .collect()
            };
            distance::vector_matrix(kind, &vecs(pop), &vecs(archive))
                .expect("vectors of one measure have one length")
        }
    }
}

/// Writer properties of run artefacts other than traces.
pub(crate) fn props(kv: Vec<KeyValue>) -> WriterProperties {
    WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).expect("zstd level"),
        ))
        .set_key_value_metadata(Some(kv))
        .build()
}

/// Writes one record batch as a Parquet file (atomically), with `metadata` under
/// `swarmtrace.<kind>`.
fn write_table(
    path: &Path,
    kind: &str,
    schema: SchemaRef,
    cols: Vec<ArrayRef>,
    metadata: serde_json::Value,
) -> Result<(), EvolveError> {
    let (file, handle) = AtomicFile::create(path).map_err(stage)?;
    let kv = vec![KeyValue::new(
        format!("swarmtrace.{kind}"),
        metadata.to_string(),
    )];
    let rb = RecordBatch::try_new(schema.clone(), cols).map_err(stage)?;
    let mut w = ArrowWriter::try_new(handle, schema, Some(props(kv))).map_err(stage)?;
    w.write(&rb).map_err(stage)?;
    let handle: File = w.into_inner().map_err(stage)?;
    handle.sync_all().map_err(io_err(path))?;
    drop(handle);
    file.commit().map_err(stage)
}

fn list_f64(values: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
        "item",
        DataType::Float64,
        false,
    )));
    for v in values {
        b.values().append_slice(v);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// Schema of `population.parquet`.
pub fn population_schema() -> Schema {
    Schema::new(vec![
        Field::new("generation", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("origin", DataType::Utf8, true),
        Field::new("parent", DataType::UInt32, true),
        Field::new("mate", DataType::UInt32, true),
        Field::new("species", DataType::UInt32, false),
        Field::new(
            "fitness_sims",
            DataType::List(Arc::new(Field::new("item", DataType::Float64, false))),
            false,
        ),
        Field::new("fitness", DataType::Float64, false),
        Field::new("novelty", DataType::Float64, true),
        Field::new("score", DataType::Float64, false),
    ])
}

/// Schema of `genomes.parquet`.
pub fn genomes_schema() -> Schema {
    Schema::new(vec![
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("genome", DataType::Utf8, false),
    ])
}

/// Schema of `archive.parquet`.
pub fn archive_schema() -> Schema {
    Schema::new(vec![
        Field::new("position", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("joined", DataType::UInt32, false),
    ])
}

/// Schema of `post-evaluation.parquet`.
pub fn post_schema() -> Schema {
    Schema::new(vec![
        Field::new("generation", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new(
            "fitness_sims",
            DataType::List(Arc::new(Field::new("item", DataType::Float64, false))),
            false,
        ),
        Field::new("harmonic_mean", DataType::Float64, false),
        Field::new("arithmetic_mean", DataType::Float64, false),
    ])
}

/// An exclusive lock on a run directory (its `.lock`, [`crate::store::DirLock`]), released
/// when dropped or when the process dies.
pub struct RunLock {
    _lock: crate::store::DirLock,
}

impl RunLock {
    /// Takes the lock or says who holds it.
    pub fn take(dir: &Path) -> Result<RunLock, EvolveError> {
        match crate::store::DirLock::try_take(dir) {
            Ok(Some(lock)) => Ok(RunLock { _lock: lock }),
            Ok(None) => Err(EvolveError::RunDir {
                path: dir.to_path_buf(),
                what: "another swarmtrace process is writing this run directory (lock held)".into(),
            }),
            Err(e) => Err(io_err(&dir.join(".lock"))(e)),
        }
    }
}

/// How `run` reports progress.
pub trait Progress {
    /// Called after each complete generation.
    fn generation(&mut self, spec: &RunSpec, s: &GenerationSummary);
    /// Called once when a run resumes with `done` generations already complete, with the
    /// best post-evaluated fitness among them (`None` when it cannot be read back), so
    /// that "best so far" covers the whole run.
    fn resumed(&mut self, _spec: &RunSpec, _done: u32, _best_post: Option<f64>) {}
}

/// The best post-evaluated harmonic mean of generations `0..done` of the run in `dir`,
/// read from their `post-evaluation.parquet`; `None` when one cannot be read.
fn best_post_of(dir: &Path, done: u32) -> Option<f64> {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let mut best = f64::NEG_INFINITY;
    for g in 0..done {
        let path = dir.join(generation_dir(g)).join("post-evaluation.parquet");
        let reader =
            ParquetRecordBatchReaderBuilder::try_new(crate::store::open_input(&path).ok()?)
                .ok()?
                .build()
                .ok()?;
        for batch in reader {
            let batch = batch.ok()?;
            let h = batch
                .column_by_name("harmonic_mean")?
                .as_any()
                .downcast_ref::<Float64Array>()?;
            best = h.values().iter().fold(best, |b, &x| b.max(x));
        }
    }
    Some(best)
}

/// No progress output.
pub struct Quiet;
impl Progress for Quiet {
    fn generation(&mut self, _: &RunSpec, _: &GenerationSummary) {}
}

fn hash_file(path: &Path) -> Result<(String, u64), EvolveError> {
    crate::store::hash_file(path).map_err(io_err(path))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), EvolveError> {
    let (file, mut handle) = AtomicFile::create(path).map_err(stage)?;
    use std::io::Write;
    let text = serde_json::to_string_pretty(value).expect("serialises");
    handle.write_all(text.as_bytes()).map_err(io_err(path))?;
    handle.write_all(b"\n").map_err(io_err(path))?;
    handle.sync_all().map_err(io_err(path))?;
    drop(handle);
    file.commit().map_err(stage)
}

/// Writes `manifest.json` from the state's entries.
fn write_manifest(dir: &Path, state: &RunState) -> Result<(), EvolveError> {
    write_json(
        &dir.join("manifest.json"),
        &sorted(&RunManifest {
            artefacts: state.manifest.clone(),
            generations_complete: state.next_generation,
            run_spec_hash: state.spec_hash.clone(),
        }),
    )
}

/// Name of generation `g`'s directory.
pub fn generation_dir(g: u32) -> String {
    format!("gen-{g:04}")
}

/// Opens (or creates) a run directory for `spec` and returns the state to continue from.
pub(crate) fn open_run(spec: &RunSpec, dir: &Path, resume: bool) -> Result<RunState, EvolveError> {
    let run_json = dir.join("run.json");
    let spec_hash = spec.hash();
    let bad = |what: String| EvolveError::RunDir {
        path: dir.to_path_buf(),
        what,
    };
    if run_json.exists() {
        let text = crate::store::read_text(&run_json).map_err(io_err(&run_json))?;
        let found: RunJson = serde_json::from_str(&text)
            .map_err(|e| bad(format!("run.json is not valid JSON: {e}")))?;
        if found.spec_hash != spec_hash {
            return Err(bad(format!(
                "holds another run (experiment `{}`, treatment `{}`, run {}); it belongs to another pipeline or parameters, refusing to touch it",
                found.spec.experiment.as_deref().unwrap_or("?"),
                found.spec.treatment_name().unwrap_or("?"),
                found.spec.run.map_or("null".to_string(), |r| r.to_string()),
            )));
        }
        if !resume {
            return Err(bad(
                "already holds this run; pass --resume to continue it".into()
            ));
        }
    } else {
        // Our own lock and the temporary files of a run killed before its run.json was
        // written do not make the directory someone else's.
        let leftover =
            |name: &str| name == ".lock" || (name.starts_with('.') && name.ends_with(".partial"));
        if resume
            && std::fs::read_dir(dir)
                .map_err(io_err(dir))?
                .any(|e| e.map_or(true, |e| !leftover(&e.file_name().to_string_lossy())))
        {
            return Err(bad(
                "is not a run directory (no run.json); nothing to resume".into(),
            ));
        }
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        write_json(
            &run_json,
            &sorted(&RunJson {
                spec,
                spec_hash: spec_hash.clone(),
            }),
        )?;
    }
    let state_path = dir.join("state.json");
    let state = if state_path.exists() {
        let text = crate::store::read_text(&state_path).map_err(io_err(&state_path))?;
        let s: RunState = serde_json::from_str(&text)
            .map_err(|e| bad(format!("state.json is unreadable: {e}")))?;
        if s.spec_hash != spec_hash {
            return Err(bad("state.json belongs to another run".into()));
        }
        // The population is evaluated next: each genome must make a network of the task.
        for m in &s.population {
            m.genome
                .validate(spec.task, &format!("state.json population member {}", m.id))
                .map_err(|e| bad(format!("state.json is unreadable: {e}")))?;
        }
        s
    } else {
        let initial = neat::initial_population(spec.task, &spec.neat, spec.seed, spec.run as u64);
        let (h, n) = hash_file(&run_json)?;
        RunState {
            spec_hash,
            next_generation: 0,
            neat: NeatState::new(&initial, &spec.neat),
            population: initial
                .into_iter()
                .map(|i| Member {
                    id: i.id,
                    genome: i.genome,
                    origin: None,
                    parent: None,
                    mate: None,
                })
                .collect(),
            archive: Archive::new(),
            manifest: vec![ManifestEntry {
                path: "run.json".into(),
                kind: "run-spec".into(),
                blake3: h,
                bytes: n,
                generation: None,
            }],
        }
    };
    // One listing of the directory serves both checks below.
    let mut names: Vec<String> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        names.push(
            entry
                .map_err(io_err(dir))?
                .file_name()
                .to_string_lossy()
                .into_owned(),
        );
    }
    let generation_of = |n: &str| n.strip_prefix("gen-").and_then(|r| r.parse::<u32>().ok());
    // A complete generation beyond the checkpoint's next one cannot come from an
    // interruption (a generation is renamed into place just before `state.json` is
    // rewritten, so at most generation `next_generation` can be complete without it): the
    // checkpoint is missing or older than the generations. Refused, nothing deleted.
    if let Some(last) = names
        .iter()
        .filter_map(|n| generation_of(n))
        .filter(|&g| g > state.next_generation)
        .max()
    {
        let what = if state_path.exists() {
            format!(
                "state.json continues from generation {}",
                state.next_generation
            )
        } else {
            "there is no state.json (the checkpoint a resume continues from)".to_string()
        };
        return Err(bad(format!(
            "holds complete generations up to {} but {what}; refusing to resume and delete them (restore state.json, or move the run directory away to start it again)",
            generation_dir(last),
        )));
    }
    // Anything from an interrupted generation is recomputed (identically).
    for name in &names {
        let stale = name.ends_with(".partial")
            || generation_of(name).is_some_and(|g| g >= state.next_generation);
        if stale {
            let p = dir.join(name);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).map_err(io_err(&p))?;
            } else {
                std::fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
    }
    Ok(state)
}

/// Runs (or resumes) one run into `dir`. Returns the summaries of the generations run.
pub fn run(
    spec: &RunSpec,
    dir: &Path,
    resume: bool,
    progress: &mut dyn Progress,
) -> Result<Vec<GenerationSummary>, EvolveError> {
    run_until(spec, dir, resume, progress, None)
}

/// [`run`], stopping early after the first generation whose champion's post-evaluated
/// harmonic mean reaches `stop_at_post` (when given). The generations run are exactly
/// those of the full run, so a stopped run resumes to its full length.
pub fn run_until(
    spec: &RunSpec,
    dir: &Path,
    resume: bool,
    progress: &mut dyn Progress,
    stop_at_post: Option<f64>,
) -> Result<Vec<GenerationSummary>, EvolveError> {
    if dir.exists() && !dir.is_dir() {
        return Err(EvolveError::RunDir {
            path: dir.to_path_buf(),
            what: "is not a directory".into(),
        });
    }
    // A directory holding anything but a run (or the store's leftovers) is not touched.
    crate::store::check_output_dir(
        dir,
        &[],
        None,
        &["experiment.json"],
        "a run directory (run.json)",
        |d| d.join("run.json").exists(),
    )?;
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let _lock = RunLock::take(dir)?;
    let mut state = open_run(spec, dir, resume)?;
    if state.next_generation > 0 {
        let done = state.next_generation;
        progress.resumed(spec, done, best_post_of(dir, done));
    }
    let mut summaries = Vec::new();
    while state.next_generation < spec.generations {
        let s = generation(spec, dir, &mut state)?;
        progress.generation(spec, &s);
        let stop = stop_at_post.is_some_and(|x| s.post_fitness >= x);
        summaries.push(s);
        if stop {
            break;
        }
    }
    write_manifest(dir, &state)?;
    Ok(summaries)
}

/// Evaluates, records and reproduces one generation; on return its directory is in place
/// and `state` (also saved) holds the next generation.
pub(crate) fn generation(
    spec: &RunSpec,
    dir: &Path,
    state: &mut RunState,
) -> Result<GenerationSummary, EvolveError> {
    let g = state.next_generation;
    let task = spec.task;
    let ev = spec.evaluation;
    let measure = spec.treatment.measure.as_ref();
    let mut times = StageTimes::default();
    let name = generation_dir(g);
    let tmp = dir.join(format!("{name}.partial"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
    let per_individual = ev.conditions == Conditions::PerIndividual;
    let trace_meta = |what: &str, conditions: &[Vec<u64>], genomes: &[(GenomeId, &Genome)]| {
        // Shared conditions are recorded once (`sims` seeds); per-individual ones as every
        // individual's list in row-group order, marked so (`conditions`).
        let shared = what != "population" || !per_individual;
        let seeds: Vec<u64> = if shared {
            conditions.first().cloned().unwrap_or_default()
        } else {
            conditions.concat()
        };
        let mut md = json!({
            "task": task.name(),
            "software": created_by(),
            "experiment": spec.experiment,
            "treatment": spec.treatment.name,
            "run": spec.run,
            "generation": g,
            "what": what,
            "seed": spec.seed,
            "sims": conditions.first().map_or(0, Vec::len),
            "steps": ev.steps,
            "robots": task.robots(),
            "condition_seeds": seeds,
            "individuals": genomes.iter().map(|(id, _)| id.0).collect::<Vec<_>>(),
            "genome_hashes": genomes.iter().map(|(_, g)| g.hash()).collect::<Vec<_>>(),
            "params": serde_json::to_value(WorldParams::with_setting(&spec.setting)).expect("params serialise"),
        });
        if !shared {
            md["conditions"] = json!(crate::trace::PER_INDIVIDUAL);
        }
        md
    };

    // Evaluate: simulate + characterise.
    let t = Instant::now();
    let genomes: Vec<(GenomeId, &Genome)> =
        state.population.iter().map(|m| (m.id, &m.genome)).collect();
    let conditions = generation_conditions(spec, g, genomes.iter().map(|(id, _)| *id));
    let mut trace_writer = if spec.traces.keeps(g) {
        Some(
            TraceWriter::create(
                &tmp.join("traces.parquet"),
                task,
                &trace_meta("population", &conditions, &genomes),
            )
            .map_err(stage)?,
        )
    } else {
        None
    };
    let eval = evaluate(
        task,
        &spec.setting,
        &genomes,
        &conditions,
        ev.steps,
        measure,
        trace_writer.as_mut(),
    )?;
    if let Some(mut w) = trace_writer {
        w.append_metadata(
            crate::sim::simulate::FITNESS_KEY,
            serde_json::to_string(&eval.fitness_sims.concat()).expect("floats"),
        );
        w.finish().map_err(stage)?;
    }
    times.simulate = eval.simulate;
    times.characterise = eval.characterise;
    times.evaluate_wall = t.elapsed();
    let fitness: Vec<f64> = eval.fitness_sims.iter().map(|f| harmonic_mean(f)).collect();
    let n = fitness.len();

    // Distances and novelty.
    let t = Instant::now();
    let chars: Vec<Characterisation> = eval.chars.iter().flatten().cloned().collect();
    let archive_chars: Vec<Characterisation> = state
        .archive
        .characterisations()
        .map(StoredChar::try_to_char)
        .collect::<Result<_, _>>()?;
    let (matrix, novelty) = match measure {
        Some(m) => {
            let d = distance_matrix(m.distance(), &chars, &archive_chars);
            let cols = n + archive_chars.len();
            let nov = novelty::novelty(&d, n, cols, spec.novelty.k).map_err(stage)?;
            (Some(d), Some(nov))
        }
        None => (None, None),
    };
    times.distances = t.elapsed();

    // Score, archive, reproduction.
    let t = Instant::now();
    let score = match &novelty {
        Some(nov) => novelty::blend(&fitness, nov, spec.novelty.rho).map_err(stage)?,
        None => novelty::fitness_only(&fitness),
    };
    let archive_before: Vec<GenomeId> = state.archive.members().iter().map(|m| m.id).collect();
    if measure.is_some() {
        let ids: Vec<GenomeId> = genomes.iter().map(|(id, _)| *id).collect();
        let stored: Vec<StoredChar> = chars.iter().map(StoredChar::from).collect();
        let mut rng = stream(
            spec.seed,
            Purpose::Archive,
            &[task as u64, spec.run as u64, g as u64],
        );
        state
            .archive
            .update(&ids, &stored, g, &spec.novelty, &mut rng)
            .map_err(stage)?;
    }
    let individuals: Vec<Individual> = state
        .population
        .iter()
        .map(|m| Individual {
            id: m.id,
            genome: m.genome.clone(),
        })
        .collect();
    let mut rng = stream(
        spec.seed,
        Purpose::Reproduction,
        &[task as u64, spec.run as u64, g as u64],
    );
    let mut neat_state = state.neat.clone();
    let repro = neat::reproduce(&individuals, &score, &mut neat_state, &spec.neat, &mut rng)
        .map_err(stage)?;
    times.reproduce = t.elapsed();

    // Post-evaluation of the best (highest fitness, first on ties).
    let t = Instant::now();
    let best = (0..n).fold(0, |b, i| if fitness[i] > fitness[b] { i } else { b });
    let post_conditions: Vec<Vec<u64>> = vec![
        (0..ev.post_sims)
            .map(|k| post_condition(spec.seed, task, k))
            .collect(),
    ];
    let champion = [(genomes[best].0, genomes[best].1)];
    // The last generation's post-evaluation traces are always kept: the run's champion.
    let keep_post = spec.post_traces.keeps(g) || g + 1 >= spec.generations;
    let mut post_writer = if keep_post {
        Some(
            TraceWriter::create(
                &tmp.join("post-evaluation-traces.parquet"),
                task,
                &trace_meta("post-evaluation", &post_conditions, &champion),
            )
            .map_err(stage)?,
        )
    } else {
        None
    };
    let post = evaluate(
        task,
        &spec.setting,
        &champion,
        &post_conditions,
        ev.steps,
        None,
        post_writer.as_mut(),
    )?;
    if let Some(mut w) = post_writer {
        w.append_metadata(
            crate::sim::simulate::FITNESS_KEY,
            serde_json::to_string(&post.fitness_sims[0]).expect("floats"),
        );
        w.finish().map_err(stage)?;
    }
    let post_f = &post.fitness_sims[0];
    let post_h = harmonic_mean(post_f);
    let post_a = post_f.iter().sum::<f64>() / post_f.len() as f64;
    times.post_evaluate = t.elapsed();

    // Artefacts.
    let t = Instant::now();
    let ids = || UInt32Array::from(genomes.iter().map(|(id, _)| id.0).collect::<Vec<_>>());
    let gen_meta = json!({
        "experiment": spec.experiment, "treatment": spec.treatment.name, "run": spec.run,
        "generation": g, "task": task.name(), "software": created_by(),
        "measure": measure.map(|m| m.name()), "params": measure.map(|m| m.params_json()),
    });
    let members = &state.population;
    write_table(
        &tmp.join("population.parquet"),
        "population",
        Arc::new(population_schema()),
        vec![
            Arc::new(UInt32Array::from(vec![g; n])),
            Arc::new(ids()),
            Arc::new(StringArray::from(
                members
                    .iter()
                    .map(|m| m.origin.map(|o| format!("{o:?}").to_lowercase()))
                    .collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                members
                    .iter()
                    .map(|m| m.parent.map(|p| p.0))
                    .collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                members
                    .iter()
                    .map(|m| m.mate.map(|p| p.0))
                    .collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                repro
                    .species
                    .iter()
                    .map(|s: &SpeciesId| s.0)
                    .collect::<Vec<_>>(),
            )),
            list_f64(&eval.fitness_sims),
            Arc::new(Float64Array::from(fitness.clone())),
            Arc::new(Float64Array::from(
                (0..n)
                    .map(|i| novelty.as_ref().map(|v| v[i]))
                    .collect::<Vec<_>>(),
            )),
            Arc::new(Float64Array::from(score.clone())),
        ],
        gen_meta.clone(),
    )?;
    write_table(
        &tmp.join("genomes.parquet"),
        "genomes",
        Arc::new(genomes_schema()),
        vec![
            Arc::new(ids()),
            Arc::new(StringArray::from(
                genomes.iter().map(|(_, g)| g.to_json()).collect::<Vec<_>>(),
            )),
        ],
        gen_meta.clone(),
    )?;
    {
        use std::io::Write;
        let p = tmp.join("champion.json");
        let mut f = File::create(&p).map_err(io_err(&p))?;
        f.write_all(genomes[best].1.to_json().as_bytes())
            .map_err(io_err(&p))?;
        f.write_all(b"\n").map_err(io_err(&p))?;
    }
    write_table(
        &tmp.join("post-evaluation.parquet"),
        "post-evaluation",
        Arc::new(post_schema()),
        vec![
            Arc::new(UInt32Array::from(vec![g])),
            Arc::new(UInt32Array::from(vec![genomes[best].0.0])),
            list_f64(&post.fitness_sims),
            Arc::new(Float64Array::from(vec![post_h])),
            Arc::new(Float64Array::from(vec![post_a])),
        ],
        json!({"generation": g, "condition_seeds": post_conditions[0], "software": created_by()}),
    )?;
    if let (Some(m), Some(d)) = (measure, &matrix) {
        let mut w = CharWriter::create(
            &tmp.join("characterisations.parquet"),
            m,
            m.vector_len(task),
        )
        .map_err(stage)?;
        for ((id, _), c) in genomes.iter().zip(&chars) {
            w.push(id.0, c).map_err(stage)?;
        }
        w.finish(CharMeta {
            measure: *m,
            distance: m.distance(),
            task,
            elements: m
                .element_names(task)
                .iter()
                .map(|s| s.to_string())
                .collect(),
            length: m.vector_len(task),
            bits_per_robot_step: m.bits_per_robot_step(task),
            individuals: Vec::new(),
            software: created_by(),
            source: SourceInfo {
                file: format!("{name}/traces (in memory)"),
                blake3: String::new(),
                metadata: gen_meta.clone(),
            },
        })
        .map_err(stage)?;
        let cols = n + archive_before.len();
        let col_ids: Vec<u32> = genomes
            .iter()
            .map(|(id, _)| id.0)
            .chain(archive_before.iter().map(|id| id.0))
            .collect();
        write_table(
            &tmp.join("distances.parquet"),
            "distances",
            Arc::new(crate::distance::batch::distances_schema()),
            vec![
                Arc::new(UInt32Array::from(
                    (0..n * cols).map(|c| (c / cols) as u32).collect::<Vec<_>>(),
                )),
                Arc::new(UInt32Array::from(
                    (0..n * cols).map(|c| (c % cols) as u32).collect::<Vec<_>>(),
                )),
                Arc::new(Float64Array::from(d.clone())),
            ],
            json!({
                "distance": m.distance().name(), "rows": n, "cols": cols,
                "row_individuals": &col_ids[..n], "col_individuals": col_ids,
                "generation": g, "software": created_by(),
            }),
        )?;
        let am = state.archive.members();
        write_table(
            &tmp.join("archive.parquet"),
            "archive",
            Arc::new(archive_schema()),
            vec![
                Arc::new(UInt32Array::from((0..am.len() as u32).collect::<Vec<_>>())),
                Arc::new(UInt32Array::from(
                    am.iter().map(|m| m.id.0).collect::<Vec<_>>(),
                )),
                Arc::new(UInt32Array::from(
                    am.iter().map(|m| m.generation).collect::<Vec<_>>(),
                )),
            ],
            json!({"generation": g, "after_update": true, "software": created_by()}),
        )?;
    }
    // Manifest entries of this generation, then move it into place.
    let mut files: Vec<PathBuf> = std::fs::read_dir(&tmp)
        .map_err(io_err(&tmp))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .map_err(io_err(&tmp))?;
    files.sort();
    for f in files {
        let file_name = f
            .file_name()
            .expect("file name")
            .to_string_lossy()
            .into_owned();
        let (h, bytes) = hash_file(&f)?;
        state.manifest.push(ManifestEntry {
            path: format!("{name}/{file_name}"),
            kind: file_name
                .trim_end_matches(".parquet")
                .trim_end_matches(".json")
                .to_string(),
            blake3: h,
            bytes,
            generation: Some(g),
        });
    }
    state.manifest.sort();
    let final_dir = dir.join(&name);
    std::fs::rename(&tmp, &final_dir).map_err(io_err(&final_dir))?;

    // Next generation.
    state.neat = neat_state;
    state.population = repro
        .children
        .iter()
        .map(|c| Member {
            id: c.id,
            genome: c.genome.clone(),
            origin: Some(c.origin),
            parent: Some(c.parent),
            mate: c.mate,
        })
        .collect();
    state.next_generation = g + 1;
    times.write = t.elapsed();
    let t = Instant::now();
    write_json(&dir.join("state.json"), state)?;
    times.checkpoint = t.elapsed();
    let t = Instant::now();
    write_manifest(dir, state)?;
    times.manifest = t.elapsed();
    Ok(GenerationSummary {
        generation: g,
        best_fitness: fitness[best],
        mean_fitness: fitness.iter().sum::<f64>() / n as f64,
        post_fitness: post_h,
        archive: state.archive.len(),
        species: repro.summary.len(),
        times,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(len: u64, every: u64) -> BitSeq {
        let mut b = BitSeq::zeros(len);
        for i in (0..len).step_by(every as usize) {
            b.set(i);
        }
        b
    }

    #[test]
    fn archive_bits_round_trip_compressed_and_refuse_damage() {
        for (len, every) in [(0, 1), (1, 1), (13, 3), (90_000, 7), (90_001, 1)] {
            let c = Characterisation::Bits(seq(len, every));
            let stored = StoredChar::from(&c);
            let StoredChar::Bits { len: l, zstd } = &stored else {
                panic!("bits stored as {stored:?}");
            };
            assert_eq!(*l, len);
            if len >= 90_000 {
                // Repeating behaviour compresses: far below the 2 hex digits per 8 bits.
                assert!(zstd.len() < (len / 4 / 20) as usize, "{} hex", zstd.len());
            }
            let json = serde_json::to_string(&stored).unwrap();
            let back: StoredChar = serde_json::from_str(&json).unwrap();
            assert_eq!(back.try_to_char().unwrap(), c, "len {len}");
        }
        let good = StoredChar::from(&Characterisation::Bits(seq(100, 3)));
        let StoredChar::Bits { zstd, .. } = &good else {
            unreachable!()
        };
        for (len, z) in [
            (100, format!("{zstd}0")),                // odd number of digits
            (100, zstd.replacen(&zstd[..1], "G", 1)), // not hex
            (100, "00ff00ff".to_string()),            // not a ZSTD frame
            (5000, zstd.clone()),                     // more bits than the frame holds
            (8, zstd.clone()),                        // fewer bits than the frame holds
        ] {
            let bad = StoredChar::Bits { len, zstd: z };
            let e = bad.try_to_char().unwrap_err().to_string();
            assert!(e.contains("state.json archive bits"), "{e}");
        }
    }
}
