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

pub mod artefacts;
pub mod combine;
mod evaluate;
mod generation;
pub mod neat;
pub mod novelty;
pub mod progress;
pub mod spec;

/// The seeds of the evaluation conditions, a property of the pipeline's seed: in
/// [`crate::model::conditions`], below every stage that needs them.
pub use crate::model::conditions::{generation_condition, individual_condition, post_condition};
pub(crate) use artefacts::props;
pub use artefacts::{
    archive_schema, genomes_schema, population_schema, population_schema_for, post_schema,
};
pub(crate) use generation::generation;

use std::path::{Path, PathBuf};
use std::time::Duration;

use arrow_array::Float64Array;
use serde::{Deserialize, Serialize};

use crate::characterise::hamming::{hex_decode, hex_encode};
use crate::characterise::{BitSeq, Characterisation, StateCounts};
use crate::controller::genome::Genome;
use crate::distance::{self, DistanceKind};
use crate::evolve::neat::{GenomeId, NeatState, Origin};
use crate::evolve::novelty::Archive;
use crate::evolve::spec::{Conditions, RunSpec};
use crate::store::layout::{RunJson, RunManifest, sorted};
use crate::trace::AtomicFile;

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
    /// What the treatment's combination carries between generations (not written when
    /// empty: the blend's checkpoints keep their bytes).
    #[serde(default, skip_serializing_if = "combine::CombineState::is_empty")]
    pub combine: combine::CombineState,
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
    /// Of `reproduce`: the combination of novelty and fitness into scores (and NSGA-II's
    /// selection), wall.
    pub combine: Duration,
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

    /// Records the evaluation's times: simulation and characterisation summed over
    /// threads, and its wall time.
    pub fn evaluated(&mut self, simulate: Duration, characterise: Duration, wall: Duration) {
        (self.simulate, self.characterise, self.evaluate_wall) = (simulate, characterise, wall);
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
    open_run_json(spec, dir, &run_json, &spec_hash, resume)?;
    let state_path = dir.join("state.json");
    let state = if state_path.exists() {
        read_state(spec, dir, &state_path, &spec_hash)?
    } else {
        initial_state(spec, &run_json, spec_hash)?
    };
    clear_interrupted(dir, &state, &state_path)?;
    Ok(state)
}

/// The error of run directory `dir`.
fn run_dir_err(dir: &Path, what: String) -> EvolveError {
    EvolveError::RunDir {
        path: dir.to_path_buf(),
        what,
    }
}

/// Checks `dir/run.json`: when present it must be this run's (and `resume` given); when
/// absent the directory must hold nothing to resume, and `run.json` is written.
fn open_run_json(
    spec: &RunSpec,
    dir: &Path,
    run_json: &Path,
    spec_hash: &str,
    resume: bool,
) -> Result<(), EvolveError> {
    let bad = |what: String| run_dir_err(dir, what);
    if run_json.exists() {
        let text = crate::store::read_text(run_json).map_err(io_err(run_json))?;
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
            run_json,
            &sorted(&RunJson {
                spec,
                spec_hash: spec_hash.to_string(),
            }),
        )?;
    }
    Ok(())
}

/// The checkpoint `state_path` of run `spec`: this run's, every genome of its population
/// a network of the task (it is evaluated next).
fn read_state(
    spec: &RunSpec,
    dir: &Path,
    state_path: &Path,
    spec_hash: &str,
) -> Result<RunState, EvolveError> {
    let bad = |what: String| run_dir_err(dir, what);
    let text = crate::store::read_text(state_path).map_err(io_err(state_path))?;
    let s: RunState =
        serde_json::from_str(&text).map_err(|e| bad(format!("state.json is unreadable: {e}")))?;
    if s.spec_hash != spec_hash {
        return Err(bad("state.json belongs to another run".into()));
    }
    // The population is evaluated next: each genome must make a network of the task.
    for m in &s.population {
        m.genome
            .validate(spec.task, &format!("state.json population member {}", m.id))
            .map_err(|e| bad(format!("state.json is unreadable: {e}")))?;
    }
    // NSGA-II's parents are bred next: the same holds for them.
    for p in &s.combine.parents {
        p.genome
            .validate(spec.task, &format!("state.json parent {}", p.id))
            .map_err(|e| bad(format!("state.json is unreadable: {e}")))?;
    }
    Ok(s)
}

/// The state of a new run: its initial population, an empty archive, and `run.json` in the
/// manifest.
fn initial_state(
    spec: &RunSpec,
    run_json: &Path,
    spec_hash: String,
) -> Result<RunState, EvolveError> {
    let initial = neat::initial_population(spec.task, &spec.neat, spec.seed, spec.run as u64);
    let (h, n) = hash_file(run_json)?;
    Ok(RunState {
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
        combine: combine::CombineState::default(),
        manifest: vec![ManifestEntry {
            path: "run.json".into(),
            kind: "run-spec".into(),
            blake3: h,
            bytes: n,
            generation: None,
        }],
    })
}

/// Refuses a directory holding a complete generation beyond the state's next one
/// (its checkpoint `state_path` missing or older), then deletes what an interrupted
/// generation left (recomputed identically).
fn clear_interrupted(dir: &Path, state: &RunState, state_path: &Path) -> Result<(), EvolveError> {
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
        return Err(run_dir_err(
            dir,
            format!(
                "holds complete generations up to {} but {what}; refusing to resume and delete them (restore state.json, or move the run directory away to start it again)",
                generation_dir(last),
            ),
        ));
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
    Ok(())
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
