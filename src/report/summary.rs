//! Run summaries (`swarmtrace summarise RUN_DIR --out FILE.parquet`): one row per
//! generation of one run, the numbers a replication keeps once the run directory itself is
//! gone (schema: `schemas/run-summary.json`).
//!
//! Each row holds the population's best and mean fitness, the post-evaluated harmonic and
//! arithmetic means of the generation's best, the population's novelty (min, mean, max;
//! null for fitness-only), the archive size after the generation's update (null for
//! fitness-only, which has no archive), the species count, and for state-count treatments
//! the statistics of the paper's Figure 3 (null otherwise), read with the report's own
//! readers ([`crate::report::load`]).
//!
//! The file metadata key [`META_KEY`] holds the run's provenance as JSON: task, treatment,
//! run, experiment, the blake3 of the run's `manifest.json`, the pipeline hash of
//! `run.json`, the software that wrote the summary and the one that ran the run, and the
//! golden digest set ([`golden_digest_set`]) the software was built with.
//!
//! **The digest set is embedded at compile time** (`include_bytes!` of every
//! `data/golden/*.b3`): a summary says which golden digests the *binary that computed it*
//! was checked against, whatever the working tree holds when it runs, and the binary needs
//! no repository beside it. Cargo rebuilds when a digest file changes; `tests/summary.rs`
//! checks that [`GOLDEN_FILES`] names every `data/golden/*.b3` file, in name order.
//!
//! The same run directory gives the same bytes (pinned `created_by`, no timestamps). A run
//! with a missing generation is refused ([`SummaryError::Incomplete`], naming the first
//! missing one) unless `partial` is asked for, when generations up to the first missing one
//! are summarised and the metadata says `"complete": false`.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;
use serde::{Deserialize, Serialize};

use crate::characterise::Measure;
use crate::evolve::generation_dir;
use crate::evolve::spec::RunSpec;
use crate::report::load::{
    EvolutionRow, generations_present, read_batches, read_population, read_post,
    state_count_generation, u32s,
};
use crate::store::layout::RunJson;
use crate::trace::{AtomicFile, created_by};

/// Key of the file metadata entry holding the summary's provenance (JSON).
pub const META_KEY: &str = "swarmtrace.summary";

/// Format tag of the metadata.
pub const FORMAT: &str = "swarmtrace-run-summary/1";

/// The golden digest files (`data/golden/*.b3`, name order), embedded at compile time.
pub const GOLDEN_FILES: &[(&str, &[u8])] = &[
    (
        "simulate.b3",
        include_bytes!("../../data/golden/simulate.b3"),
    ),
    (
        "smoke-paper.b3",
        include_bytes!("../../data/golden/smoke-paper.b3"),
    ),
    ("smoke.b3", include_bytes!("../../data/golden/smoke.b3")),
];

/// The golden digest set: blake3 of the concatenation of [`GOLDEN_FILES`] in name order,
/// and each file's blake3 (hex).
pub fn golden_digest_set() -> GoldenDigestSet {
    let mut all = blake3::Hasher::new();
    let mut files = BTreeMap::new();
    for (name, bytes) in GOLDEN_FILES {
        all.update(bytes);
        files.insert(
            (*name).to_string(),
            blake3::hash(bytes).to_hex().to_string(),
        );
    }
    GoldenDigestSet {
        blake3: all.finalize().to_hex().to_string(),
        files,
        source: "data/golden/*.b3 embedded at compile time".into(),
    }
}

/// A golden digest set, as a summary's metadata records it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GoldenDigestSet {
    /// blake3 of the digest files concatenated in name order (hex).
    pub blake3: String,
    /// Each digest file's blake3, by name.
    pub files: BTreeMap<String, String>,
    /// Where the digests came from.
    pub source: String,
}

/// The provenance of a run summary, stored as JSON under [`META_KEY`] (keys sorted, as
/// [`crate::store::layout::sorted`] writes them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryMetadata {
    /// Whether the summary covers every generation of the run.
    pub complete: bool,
    /// Generations the run has.
    pub expected_generations: u32,
    /// The experiment (pipeline) name.
    pub experiment: String,
    /// [`FORMAT`].
    pub format: String,
    /// Generations summarised (rows).
    pub generations: u32,
    /// The golden digest set of the software that summarised the run.
    pub golden: GoldenDigestSet,
    /// blake3 of the run's `manifest.json`.
    pub manifest_blake3: String,
    /// The treatment's measure, `external` for an external one (`None` for fitness-only).
    pub measure: Option<String>,
    /// The pipeline file's hash.
    pub pipeline_hash: String,
    /// The run index.
    pub run: u32,
    /// The software the run was computed with.
    pub run_software: String,
    /// The run's spec hash.
    pub run_spec_hash: String,
    /// The run's seed.
    pub seed: u64,
    /// The software that wrote the summary.
    pub software: String,
    /// The task's name.
    pub task: String,
    /// The treatment's name.
    pub treatment: String,
}

/// Errors of `summarise`.
#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// The directory is not a run directory.
    #[error("{dir}: not a run directory: {what}")]
    NotARun {
        /// The directory given.
        dir: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The run is incomplete and `--partial` was not given.
    #[error(
        "{dir}: incomplete run: {missing} is missing ({present} of {expected} generations complete); pass --partial to summarise generations before it"
    )]
    Incomplete {
        /// The run directory.
        dir: PathBuf,
        /// The first missing generation's directory name (`gen-NNNN`).
        missing: String,
        /// Complete generations before it.
        present: u32,
        /// Generations the run's spec asks for.
        expected: u32,
    },
    /// A file is unreadable or malformed (the message names the column at fault).
    #[error("{path}: {what}")]
    Read {
        /// File at fault.
        path: PathBuf,
        /// What is wrong (column and value where it applies).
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
    /// Writing the summary failed.
    #[error("{path}: cannot write the summary: {what}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// What failed.
        what: String,
    },
}

/// One generation of a run summary (one row of the file).
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    /// Generation index.
    pub generation: u32,
    /// Highest fitness (harmonic mean over its simulations) in the population.
    pub best_fitness: f64,
    /// Mean fitness of the population.
    pub mean_fitness: f64,
    /// Genome id of the generation's best, the post-evaluated individual.
    pub best_genome_id: u32,
    /// Harmonic mean of its post-evaluation fitnesses.
    pub post_harmonic_mean: f64,
    /// Arithmetic mean of its post-evaluation fitnesses.
    pub post_arithmetic_mean: f64,
    /// Lowest novelty in the population (`None` for fitness-only).
    pub novelty_min: Option<f64>,
    /// Mean novelty of the population (`None` for fitness-only).
    pub novelty_mean: Option<f64>,
    /// Highest novelty in the population (`None` for fitness-only).
    pub novelty_max: Option<f64>,
    /// Archive size after the generation's update (`None` for fitness-only).
    pub archive_size: Option<u32>,
    /// Distinct species of the population.
    pub species: u32,
    /// Mean number of states per individual (state count only).
    pub sc_states: Option<f64>,
    /// Mean number of an individual's states another individual also visits (state count
    /// only).
    pub sc_shared_population: Option<f64>,
    /// Mean number of an individual's states an archive member (the archive at the start
    /// of the generation) visits (state count only).
    pub sc_shared_archive: Option<f64>,
}

/// A run summary: its rows and its provenance.
#[derive(Clone, Debug)]
pub struct Summary {
    /// One row per generation, from 0.
    pub rows: Vec<SummaryRow>,
    /// The metadata stored under [`META_KEY`].
    pub metadata: SummaryMetadata,
}

/// Schema of a run summary file (`schemas/run-summary.json`).
pub fn summary_schema() -> Schema {
    let f = |name: &str, ty: DataType, nullable: bool| Field::new(name, ty, nullable);
    Schema::new(vec![
        f("generation", DataType::UInt32, false),
        f("best_fitness", DataType::Float64, false),
        f("mean_fitness", DataType::Float64, false),
        f("best_genome_id", DataType::UInt32, false),
        f("post_harmonic_mean", DataType::Float64, false),
        f("post_arithmetic_mean", DataType::Float64, false),
        f("novelty_min", DataType::Float64, true),
        f("novelty_mean", DataType::Float64, true),
        f("novelty_max", DataType::Float64, true),
        f("archive_size", DataType::UInt32, true),
        f("species", DataType::UInt32, false),
        f("sc_states", DataType::Float64, true),
        f("sc_shared_population", DataType::Float64, true),
        f("sc_shared_archive", DataType::Float64, true),
    ])
}

fn read_err(path: PathBuf) -> impl Fn(String) -> SummaryError {
    move |what| SummaryError::Read {
        path: path.clone(),
        what,
    }
}

/// The `run.json` of the run directory `dir`: an error when `dir` is no directory, or
/// has no `run.json` (saying whether it is an experiment directory instead).
fn run_json_path(dir: &Path) -> Result<PathBuf, SummaryError> {
    let not_run = |what: String| SummaryError::NotARun {
        dir: dir.to_path_buf(),
        what,
    };
    if !dir.is_dir() {
        return Err(not_run(if dir.exists() {
            "is not a directory".into()
        } else {
            "does not exist".into()
        }));
    }
    let rj = dir.join("run.json");
    if !rj.exists() {
        return Err(not_run(if dir.join("experiment.json").exists() {
            "it is an experiment directory (no run.json); a run directory is \
             DIR/<task>/<treatment>/run-<i>"
                .into()
        } else {
            "it has no run.json (run directories are made by `swarmtrace run` or \
             `swarmtrace evolve`)"
                .into()
        }));
    }
    Ok(rj)
}

/// The run's spec and spec hash, from its `run.json` at `rj`.
fn read_run_json(rj: &Path) -> Result<(RunSpec, String), SummaryError> {
    let text = crate::store::read_text(rj).map_err(|source| SummaryError::Io {
        path: rj.to_path_buf(),
        source,
    })?;
    let rj_err = read_err(rj.to_path_buf());
    let v: RunJson<serde_json::Value> =
        serde_json::from_str(&text).map_err(|e| rj_err(format!("not valid JSON: {e}")))?;
    let spec: RunSpec = serde_json::from_value(v.spec)
        .map_err(|e| rj_err(format!("field `spec` is not a run spec: {e}")))?;
    Ok((spec, v.spec_hash))
}

/// How many generations of the run in `dir` are complete (those before the first missing
/// one), and whether that is all of them. An incomplete run is refused unless `partial`;
/// a run without any complete generation always is.
fn complete_generations(
    dir: &Path,
    spec: &RunSpec,
    partial: bool,
) -> Result<(u32, bool), SummaryError> {
    let present = generations_present(dir);
    let count = (0..spec.generations)
        .find(|g| !present.contains(g))
        .unwrap_or(spec.generations);
    let complete = count == spec.generations;
    if !complete && !partial {
        return Err(SummaryError::Incomplete {
            dir: dir.to_path_buf(),
            missing: generation_dir(count),
            present: count,
            expected: spec.generations,
        });
    }
    if count == 0 {
        return Err(SummaryError::NotARun {
            dir: dir.to_path_buf(),
            what: format!(
                "it has no complete generation ({} is missing), nothing to summarise",
                generation_dir(0)
            ),
        });
    }
    Ok((count, complete))
}

/// The summary row of generation `g` of the run in `dir` of `treatment`: the population's
/// statistics, its best's post-evaluation (which must be the population's best), the
/// archive size (a treatment that characterises: a built-in or an external measure), and
/// the state-count statistics (`archive_states`: the archive's states so far, updated).
fn summary_row(
    dir: &Path,
    g: u32,
    treatment: &crate::evolve::spec::Treatment,
    archive_states: &mut BTreeMap<u32, Vec<u32>>,
) -> Result<SummaryRow, SummaryError> {
    let state_count = matches!(treatment.measure, Some(Measure::StateCount(_)));
    let characterises = treatment.characterises();
    let gd = dir.join(generation_dir(g));
    let pp = gd.join("post-evaluation.parquet");
    let post = read_post(&pp, g).map_err(read_err(pp.clone()))?;
    let popp = gd.join("population.parquet");
    let pop = read_population(&popp, g, characterises).map_err(read_err(popp.clone()))?;
    let n = pop.fitness.len();
    let best = (0..n).fold(0, |b, i| {
        if pop.fitness[i] > pop.fitness[b] {
            i
        } else {
            b
        }
    });
    if pop.genome_ids[best] != post.genome_id {
        return Err(read_err(pp)(format!(
            "column `genome_id` is {}, but the population's best (population.parquet) is {}",
            post.genome_id, pop.genome_ids[best]
        )));
    }
    let archive_size = if characterises {
        let ap = gd.join("archive.parquet");
        let b = read_batches(&ap).map_err(read_err(ap.clone()))?;
        Some(u32s(&b, "genome_id").map_err(read_err(ap))?.len() as u32)
    } else {
        None
    };
    let sc = if state_count {
        Some(
            state_count_generation(&gd, g, archive_states)
                .map_err(|what| read_err(gd.clone())(what))?,
        )
    } else {
        None
    };
    let ev = EvolutionRow::new(pop.novelty.as_deref(), archive_size, pop.species);
    Ok(SummaryRow {
        generation: g,
        best_fitness: pop.fitness[best],
        mean_fitness: pop.fitness.iter().sum::<f64>() / n as f64,
        best_genome_id: post.genome_id,
        post_harmonic_mean: post.harmonic_mean,
        post_arithmetic_mean: post.arithmetic_mean,
        novelty_min: ev.novelty_min,
        novelty_mean: ev.novelty_mean,
        novelty_max: ev.novelty_max,
        archive_size: ev.archive_size,
        species: ev.species,
        sc_states: sc.map(|s| s.states),
        sc_shared_population: sc.map(|s| s.shared_population),
        sc_shared_archive: sc.map(|s| s.shared_archive),
    })
}

/// Summarises the run in `dir`. An incomplete run is refused unless `partial`.
pub fn summarise(dir: &Path, partial: bool) -> Result<Summary, SummaryError> {
    let rj = run_json_path(dir)?;
    let (spec, spec_hash) = read_run_json(&rj)?;
    let (count, complete) = complete_generations(dir, &spec, partial)?;
    let manifest = dir.join("manifest.json");
    let manifest_bytes =
        crate::store::read_input(&manifest, crate::store::TEXT_LIMIT).map_err(|source| {
            SummaryError::Io {
                path: manifest.clone(),
                source,
            }
        })?;

    let mut archive_states: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let mut rows = Vec::with_capacity(count as usize);
    for g in 0..count {
        rows.push(summary_row(dir, g, &spec.treatment, &mut archive_states)?);
    }
    let measure = match (&spec.treatment.measure, &spec.treatment.external) {
        (Some(m), _) => Some(m.name().to_string()),
        (None, Some(_)) => Some(crate::characterise::ExternalMeasure::NAME.to_string()),
        (None, None) => None,
    };
    let metadata = SummaryMetadata {
        complete,
        expected_generations: spec.generations,
        experiment: spec.experiment.clone(),
        format: FORMAT.into(),
        generations: count,
        golden: golden_digest_set(),
        manifest_blake3: blake3::hash(&manifest_bytes).to_hex().to_string(),
        measure,
        pipeline_hash: spec.pipeline_hash.clone(),
        run: spec.run,
        run_software: spec.software.clone(),
        run_spec_hash: spec_hash,
        seed: spec.seed,
        software: created_by(),
        task: spec.task.name().to_string(),
        treatment: spec.treatment.name.clone(),
    };
    Ok(Summary { rows, metadata })
}

/// Writes `summary` to `out` atomically: a temporary file with a per-process unique name
/// beside `out`, renamed into place (removed on failure). Creates `out`'s directory.
pub fn write(summary: &Summary, out: &Path) -> Result<(), SummaryError> {
    let werr = |what: String| SummaryError::Write {
        path: out.to_path_buf(),
        what,
    };
    if out.is_dir() {
        return Err(werr("is a directory".into()));
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| SummaryError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    let r = &summary.rows;
    let u32c = |f: fn(&SummaryRow) -> u32| -> ArrayRef {
        Arc::new(UInt32Array::from(r.iter().map(f).collect::<Vec<_>>()))
    };
    let u32o = |f: fn(&SummaryRow) -> Option<u32>| -> ArrayRef {
        Arc::new(UInt32Array::from(r.iter().map(f).collect::<Vec<_>>()))
    };
    let f64c = |f: fn(&SummaryRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(r.iter().map(f).collect::<Vec<_>>()))
    };
    let f64o = |f: fn(&SummaryRow) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from(r.iter().map(f).collect::<Vec<_>>()))
    };
    let cols = vec![
        u32c(|x| x.generation),
        f64c(|x| x.best_fitness),
        f64c(|x| x.mean_fitness),
        u32c(|x| x.best_genome_id),
        f64c(|x| x.post_harmonic_mean),
        f64c(|x| x.post_arithmetic_mean),
        f64o(|x| x.novelty_min),
        f64o(|x| x.novelty_mean),
        f64o(|x| x.novelty_max),
        u32o(|x| x.archive_size),
        u32c(|x| x.species),
        f64o(|x| x.sc_states),
        f64o(|x| x.sc_shared_population),
        f64o(|x| x.sc_shared_archive),
    ];
    let schema = Arc::new(summary_schema());
    let rb = RecordBatch::try_new(schema.clone(), cols).map_err(|e| werr(e.to_string()))?;
    let (file, handle) = AtomicFile::create(out).map_err(|e| werr(e.to_string()))?;
    let kv = vec![KeyValue::new(
        META_KEY.to_string(),
        crate::store::layout::sorted(&summary.metadata).to_string(),
    )];
    let mut w = ArrowWriter::try_new(handle, schema, Some(crate::evolve::props(kv)))
        .map_err(|e| werr(e.to_string()))?;
    w.write(&rb).map_err(|e| werr(e.to_string()))?;
    let handle: File = w.into_inner().map_err(|e| werr(e.to_string()))?;
    handle.sync_all().map_err(|source| SummaryError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    drop(handle);
    file.commit().map_err(|e| werr(e.to_string()))
}

/// The provenance under [`META_KEY`] of the summary file at `path`: present, JSON, of
/// format [`FORMAT`], and a [`SummaryMetadata`].
fn read_metadata(
    path: &Path,
    md: &parquet::file::metadata::FileMetaData,
) -> Result<SummaryMetadata, SummaryError> {
    let err = read_err(path.to_path_buf());
    let metadata = md
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == META_KEY))
        .and_then(|k| k.value.clone())
        .ok_or_else(|| {
            err(format!(
                "no `{META_KEY}` metadata: not a run summary (made by `swarmtrace summarise`)"
            ))
        })?;
    let metadata: serde_json::Value = serde_json::from_str(&metadata)
        .map_err(|e| err(format!("metadata `{META_KEY}` is not valid JSON: {e}")))?;
    if metadata["format"] != FORMAT {
        return Err(err(format!(
            "metadata `{META_KEY}`: format is {}, expected \"{FORMAT}\"",
            metadata["format"]
        )));
    }
    serde_json::from_value(metadata).map_err(|e| err(format!("metadata `{META_KEY}`: {e}")))
}

/// Refuses a schema `have` (of the file at `path`) that is not [`summary_schema`]: the
/// first column that differs in name, type or nullability, or the column count.
fn check_schema(path: &Path, have: &Schema) -> Result<(), SummaryError> {
    let err = read_err(path.to_path_buf());
    let want = summary_schema();
    for (i, w) in want.fields().iter().enumerate() {
        match have.fields().get(i) {
            Some(h)
                if h.name() == w.name()
                    && h.data_type() == w.data_type()
                    && (w.is_nullable() || !h.is_nullable()) => {}
            Some(h) => {
                return Err(err(format!(
                    "column {i} is `{}` ({}), expected `{}` ({}{})",
                    h.name(),
                    h.data_type(),
                    w.name(),
                    w.data_type(),
                    if w.is_nullable() { "" } else { ", not null" }
                )));
            }
            None => return Err(err(format!("no column `{}`", w.name()))),
        }
    }
    if have.fields().len() != want.fields().len() {
        return Err(err(format!(
            "{} columns, expected {}",
            have.fields().len(),
            want.fields().len()
        )));
    }
    Ok(())
}

/// The record batches of a summary file, read column by column.
struct Columns<'a> {
    /// The batches.
    batches: &'a [RecordBatch],
    /// The file's errors.
    err: &'a dyn Fn(String) -> SummaryError,
}

impl Columns<'_> {
    /// Float column `name` (nulls as `None`); a non-finite value is an error.
    fn f64(&self, name: &str) -> Result<Vec<Option<f64>>, SummaryError> {
        let err = self.err;
        let mut out = Vec::new();
        for rb in self.batches {
            let a = rb
                .column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<Float64Array>())
                .ok_or_else(|| err(format!("no float64 column `{name}`")))?;
            for i in 0..a.len() {
                out.push(a.is_valid(i).then(|| a.value(i)));
            }
        }
        if let Some((row, v)) = out
            .iter()
            .enumerate()
            .find_map(|(r, v)| v.filter(|x| !x.is_finite()).map(|x| (r, x)))
        {
            return Err(err(format!("column `{name}` holds {v} (row {row})")));
        }
        Ok(out)
    }

    /// Unsigned column `name` (nulls as `None`).
    fn u32(&self, name: &str) -> Result<Vec<Option<u32>>, SummaryError> {
        let err = self.err;
        let mut out = Vec::new();
        for rb in self.batches {
            let a = rb
                .column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<UInt32Array>())
                .ok_or_else(|| err(format!("no uint32 column `{name}`")))?;
            for i in 0..a.len() {
                out.push(a.is_valid(i).then(|| a.value(i)));
            }
        }
        Ok(out)
    }

    /// Float column `name`, which may hold no null.
    fn required_f64(&self, name: &str) -> Result<Vec<f64>, SummaryError> {
        self.required(name, self.f64(name)?)
    }

    /// Unsigned column `name`, which may hold no null.
    fn required_u32(&self, name: &str) -> Result<Vec<u32>, SummaryError> {
        self.required(name, self.u32(name)?)
    }

    /// The values `v` of column `name`; a null is an error naming its row.
    fn required<T: Copy>(&self, name: &str, v: Vec<Option<T>>) -> Result<Vec<T>, SummaryError> {
        v.iter()
            .enumerate()
            .map(|(r, x)| {
                x.ok_or_else(|| (self.err)(format!("column `{name}` is null in row {r}")))
            })
            .collect()
    }
}

/// The rows of a summary file's batches: every column read and checked (generations from
/// 0 in order, required columns without nulls, floats finite).
fn read_rows(c: &Columns) -> Result<Vec<SummaryRow>, SummaryError> {
    let generation = c.required_u32("generation")?;
    if let Some((r, g)) = generation
        .iter()
        .enumerate()
        .find(|&(r, &g)| g as usize != r)
    {
        return Err((c.err)(format!(
            "column `generation` holds {g} in row {r}, expected {r} (generations from 0, in order)"
        )));
    }
    let best_fitness = c.required_f64("best_fitness")?;
    let mean_fitness = c.required_f64("mean_fitness")?;
    let best_genome_id = c.required_u32("best_genome_id")?;
    let post_h = c.required_f64("post_harmonic_mean")?;
    let post_a = c.required_f64("post_arithmetic_mean")?;
    let (nmin, nmean, nmax) = (
        c.f64("novelty_min")?,
        c.f64("novelty_mean")?,
        c.f64("novelty_max")?,
    );
    let archive = c.u32("archive_size")?;
    let species = c.required_u32("species")?;
    let (sc, scp, sca) = (
        c.f64("sc_states")?,
        c.f64("sc_shared_population")?,
        c.f64("sc_shared_archive")?,
    );
    Ok((0..generation.len())
        .map(|i| SummaryRow {
            generation: generation[i],
            best_fitness: best_fitness[i],
            mean_fitness: mean_fitness[i],
            best_genome_id: best_genome_id[i],
            post_harmonic_mean: post_h[i],
            post_arithmetic_mean: post_a[i],
            novelty_min: nmin[i],
            novelty_mean: nmean[i],
            novelty_max: nmax[i],
            archive_size: archive[i],
            species: species[i],
            sc_states: sc[i],
            sc_shared_population: scp[i],
            sc_shared_archive: sca[i],
        })
        .collect())
}

/// Reads a run summary written by [`write`]: the schema must be [`summary_schema`]
/// (names, types and nullability, in order), the metadata must hold [`META_KEY`] with
/// `"format": FORMAT`, generations must run 0, 1, … without a gap, and every float must be
/// finite. Errors name the file, and the column and row at fault.
pub fn read(path: &Path) -> Result<Summary, SummaryError> {
    let err = read_err(path.to_path_buf());
    let f = crate::store::open_input(path).map_err(|source| SummaryError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| err(format!("not readable Parquet: {e}")))?;
    let metadata = read_metadata(path, builder.metadata().file_metadata())?;
    check_schema(path, builder.schema())?;
    let batches: Vec<RecordBatch> = builder
        .build()
        .and_then(|r| r.collect::<Result<Vec<_>, _>>().map_err(Into::into))
        .map_err(|e| err(format!("not readable Parquet: {e}")))?;
    let rows = read_rows(&Columns {
        batches: &batches,
        err: &err,
    })?;
    Ok(Summary { rows, metadata })
}
