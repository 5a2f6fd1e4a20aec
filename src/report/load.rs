//! Reading an experiment directory for the report: the pipeline (`experiment.json`), and
//! per run the post-evaluation of every generation and, for state-count treatments, the
//! state-count statistics of every generation (from `characterisations.parquet` and
//! `archive.parquet`).
//!
//! A run is read up to its first missing or unreadable generation; what is missing is
//! recorded on the run ([`RunData::missing`]) and the report shows it. Runs of another
//! pipeline in the directory are refused ([`ReportError::OtherPipeline`]), and so is a
//! directory without a single complete generation ([`ReportError::NoRuns`]).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use arrow_array::{Array, Float64Array, RecordBatch, UInt32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use rayon::prelude::*;

use super::ReportError;
use crate::characterise::Measure;
use crate::characterise::io::{Characterisations, read_characterisations};
use crate::evolve::generation_dir;
use crate::model::task::Task;
use crate::pipeline::{Pipeline, RunRef, runs};
use crate::store::layout::{ExperimentJson, RunJson};

/// The provenance fields of a run spec the report shows (each optional, so that a run of
/// another version still loads).
#[derive(serde::Deserialize)]
struct RunProvenance {
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    software: Option<String>,
}

/// An experiment as the report reads it.
#[derive(Clone, Debug)]
pub struct ExperimentData {
    /// Experiment (pipeline) name.
    pub name: String,
    /// The pipeline hash of `experiment.json`.
    pub pipeline_hash: String,
    /// The validated pipeline.
    pub pipeline: Pipeline,
    /// Software that created the experiment (`experiment.json`).
    pub software: String,
    /// blake3 (hex) of `manifest.json`, `None` when the experiment has none yet.
    pub manifest_blake3: Option<String>,
    /// Every run of the pipeline, in pipeline order (task, treatment, run).
    pub runs: Vec<RunData>,
    /// The explorers of the experiment (`swarmtrace explore --experiment`) the report
    /// links: their directories relative to the experiment (`store::layout::explorer_rel`),
    /// those holding an `index.html`. Filled by [`crate::report::write_report`] when the
    /// report is in its default place (so that the relative links hold).
    pub explorers: std::collections::BTreeSet<String>,
}

/// One generation's post-evaluation (DESIGN section 9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostRow {
    /// The post-evaluated individual (the generation's highest fitness).
    pub genome_id: u32,
    /// Harmonic mean of its post-evaluation fitnesses: the report's fitness.
    pub harmonic_mean: f64,
    /// Arithmetic mean of its post-evaluation fitnesses.
    pub arithmetic_mean: f64,
}

/// What evolution recorded of one generation of one run besides fitness: the population's
/// novelty (minimum, mean, maximum), the archive size after the generation's update (both
/// `None` under fitness-only) and the number of species.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvolutionRow {
    /// Smallest novelty in the population.
    pub novelty_min: Option<f64>,
    /// Mean novelty of the population.
    pub novelty_mean: Option<f64>,
    /// Largest novelty in the population.
    pub novelty_max: Option<f64>,
    /// Archive members after the generation's update.
    pub archive_size: Option<u32>,
    /// Distinct species of the population.
    pub species: u32,
}

impl EvolutionRow {
    /// The row of a population with these novelty scores (`None`: fitness-only), archive
    /// size and species count.
    pub fn new(novelty: Option<&[f64]>, archive_size: Option<u32>, species: u32) -> EvolutionRow {
        EvolutionRow {
            novelty_min: novelty.map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)),
            novelty_mean: novelty.map(|v| v.iter().sum::<f64>() / v.len() as f64),
            novelty_max: novelty.map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
            archive_size,
            species,
        }
    }
}

/// The state-count statistics of one generation of one run (the paper's Figure 3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateCountRow {
    /// Individuals characterised.
    pub individuals: u32,
    /// Archive members the generation's novelty was computed against (the archive at the
    /// start of the generation).
    pub archive: u32,
    /// Mean over individuals of the number of states in its map (after filtering).
    pub states: f64,
    /// Mean over individuals of the number of its states that at least one other
    /// individual of the population also visits.
    pub shared_population: f64,
    /// Mean over individuals of the number of its states that at least one archive
    /// member visits.
    pub shared_archive: f64,
}

/// One run as read.
#[derive(Clone, Debug)]
pub struct RunData {
    /// Directory relative to the experiment, `<task>/<treatment>/run-<i>`.
    pub rel: String,
    /// Task.
    pub task: Task,
    /// Treatment name.
    pub treatment: String,
    /// Treatment measure (`None`: fitness-only).
    pub measure: Option<Measure>,
    /// Run index.
    pub run: u32,
    /// Experiment seed recorded in `run.json` (`None` without one).
    pub seed: Option<u64>,
    /// Software recorded in `run.json`.
    pub software: Option<String>,
    /// Generations the pipeline asks for.
    pub expected: u32,
    /// Post-evaluations of generations `0..post.len()` (contiguous).
    pub post: Vec<PostRow>,
    /// State-count statistics of generations `0..state_counts.len()` (state-count
    /// treatments only; empty otherwise).
    pub state_counts: Vec<StateCountRow>,
    /// Novelty, archive and species of generations `0..evolution.len()`.
    pub evolution: Vec<EvolutionRow>,
    /// What is missing or unreadable, one sentence each; empty for a complete run.
    pub missing: Vec<String>,
}

impl RunData {
    /// Whether every generation (and, for state counts, every characterisation) was read.
    pub fn complete(&self) -> bool {
        self.missing.is_empty() && self.post.len() == self.expected as usize
    }

    /// `complete`, `partial` or `absent` (no generation at all).
    pub fn status(&self) -> &'static str {
        if self.complete() {
            "complete"
        } else if self.post.is_empty() {
            "absent"
        } else {
            "partial"
        }
    }
}

/// Reads every run of the experiment in `dir`.
pub fn load(dir: &Path) -> Result<ExperimentData, ReportError> {
    let not_exp = |what: String| ReportError::NotAnExperiment {
        dir: dir.to_path_buf(),
        what,
    };
    if !dir.is_dir() {
        return Err(not_exp(if dir.exists() {
            "is not a directory".into()
        } else {
            "does not exist".into()
        }));
    }
    let ej = dir.join("experiment.json");
    if !ej.exists() {
        return Err(not_exp(if dir.join("run.json").exists() {
            "is a run directory, not an experiment directory: pass the experiment directory \
             (run directories sit at DIR/<task>/<treatment>/run-<i>)"
                .into()
        } else {
            "has no experiment.json, so it is not an experiment directory (one is made by \
             `swarmtrace run PIPELINE --out DIR`)"
                .into()
        }));
    }
    let text = crate::store::read_text(&ej).map_err(|source| ReportError::Io {
        path: ej.clone(),
        source,
    })?;
    let bad_ej = |what: String| ReportError::Read {
        path: ej.clone(),
        what,
    };
    let j: ExperimentJson =
        serde_json::from_str(&text).map_err(|e| bad_ej(format!("not valid JSON: {e}")))?;
    let pipeline_hash = j.pipeline_hash;
    let pipeline: Pipeline = match serde_json::from_value(j.pipeline) {
        Ok(p) => p,
        Err(e) => {
            let toml = dir.join("pipeline.toml");
            Pipeline::read(&toml).map_err(|e2| {
                bad_ej(format!(
                    "field `pipeline` is unreadable ({e}), and so is {} ({e2})",
                    toml.display()
                ))
            })?
        }
    };
    let software = j.software;
    check_one_pipeline(dir, &pipeline, &pipeline_hash)?;
    let refs = runs(&pipeline);
    let data: Vec<RunData> = refs.par_iter().map(|r| load_run(dir, r)).collect();
    if data.iter().all(|r| r.post.is_empty()) {
        let first = refs.first().map(|r| r.rel.clone()).unwrap_or_default();
        return Err(ReportError::NoRuns {
            dir: dir.to_path_buf(),
            pipeline: pipeline.name.clone(),
            expected: refs.len(),
            example: format!("{first}/{}/post-evaluation.parquet", generation_dir(0)),
        });
    }
    let manifest = dir.join("manifest.json");
    let manifest_blake3 = match crate::store::read_input(&manifest, crate::store::TEXT_LIMIT) {
        Ok(bytes) => Some(blake3::hash(&bytes).to_hex().to_string()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(source) => {
            return Err(ReportError::Io {
                path: manifest,
                source,
            });
        }
    };
    Ok(ExperimentData {
        name: j.experiment,
        pipeline_hash,
        pipeline,
        software,
        manifest_blake3,
        runs: data,
        explorers: Default::default(),
    })
}

fn sorted_dirs(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        .collect();
    v.sort();
    v
}

/// Refuses the directory when any `<task>/<treatment>/run-<i>/run.json` in it belongs to
/// another pipeline, or sits where the pipeline puts another run.
fn check_one_pipeline(dir: &Path, p: &Pipeline, hash: &str) -> Result<(), ReportError> {
    let refs = runs(p);
    let expected: BTreeMap<&str, &RunRef> = refs.iter().map(|r| (r.rel.as_str(), r)).collect();
    let mut foreign = Vec::new();
    for (task, tp) in sorted_dirs(dir) {
        for (treatment, trp) in sorted_dirs(&tp) {
            for (run, rp) in sorted_dirs(&trp) {
                let rj = rp.join("run.json");
                if !run.starts_with("run-") || !rj.exists() {
                    continue;
                }
                let rel = format!("{task}/{treatment}/{run}");
                let spec = match crate::store::read_text(&rj)
                    .ok()
                    .and_then(|t| serde_json::from_str::<RunJson>(&t).ok())
                {
                    Some(v) => v.spec,
                    None => {
                        foreign.push(format!("{rel}/run.json is unreadable"));
                        continue;
                    }
                };
                let their = spec.pipeline_hash.as_deref().unwrap_or("?");
                if their != hash {
                    foreign.push(format!(
                        "{rel} is a run of pipeline `{}` (hash {})",
                        spec.experiment.as_deref().unwrap_or("?"),
                        short(their)
                    ));
                    continue;
                }
                let fits = expected.get(rel.as_str()).is_some_and(|r| {
                    spec.task.as_deref() == Some(r.spec.task.name())
                        && spec.treatment_name() == Some(r.spec.treatment.name.as_str())
                        && spec.run == Some(r.spec.run as u64)
                });
                if !fits {
                    foreign.push(format!(
                        "{rel} holds run {} of treatment `{}` on {}, which this pipeline puts elsewhere",
                        spec.run.map_or("null".to_string(), |r| r.to_string()),
                        spec.treatment_name().unwrap_or("?"),
                        spec.task.as_deref().unwrap_or("?")
                    ));
                }
            }
        }
    }
    if foreign.is_empty() {
        Ok(())
    } else {
        Err(ReportError::OtherPipeline {
            dir: dir.to_path_buf(),
            pipeline: p.name.clone(),
            hash: short(hash).to_string(),
            runs: foreign,
        })
    }
}

/// The first 12 hex digits of a hash.
pub fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// The generation directories present in a run directory (`gen-NNNN`, complete ones).
pub(crate) fn generations_present(rd: &Path) -> BTreeSet<u32> {
    sorted_dirs(rd)
        .into_iter()
        .filter_map(|(name, _)| {
            name.strip_prefix("gen-")
                .and_then(|n| n.parse::<u32>().ok())
        })
        .collect()
}

fn load_run(dir: &Path, r: &RunRef) -> RunData {
    let rd = dir.join(&r.rel);
    let mut data = RunData {
        rel: r.rel.clone(),
        task: r.spec.task,
        treatment: r.spec.treatment.name.clone(),
        measure: r.spec.treatment.measure,
        run: r.spec.run,
        seed: None,
        software: None,
        expected: r.spec.generations,
        post: Vec::new(),
        state_counts: Vec::new(),
        evolution: Vec::new(),
        missing: Vec::new(),
    };
    if !rd.is_dir() {
        data.missing
            .push("no run directory: the run has not started".into());
        return data;
    }
    match crate::store::read_text(rd.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<RunJson<RunProvenance>>(&t).ok())
    {
        Some(v) => {
            data.seed = v.spec.seed;
            data.software = v.spec.software;
        }
        None => data
            .missing
            .push("run.json is missing or unreadable".into()),
    }
    let present = generations_present(&rd);
    let g_max = r.spec.generations;
    for g in 0..g_max {
        let name = generation_dir(g);
        if !present.contains(&g) {
            let later: Vec<u32> = present.range(g + 1..g_max).copied().collect();
            data.missing.push(if later.is_empty() {
                let range = if g + 1 == g_max {
                    name.clone()
                } else {
                    format!("{name} to {}", generation_dir(g_max - 1))
                };
                format!("{range} missing: {g} of {g_max} generations present")
            } else {
                format!(
                    "{name} missing while {} later generation(s) are present ({} …): the \
                     run is reported up to {}",
                    later.len(),
                    generation_dir(later[0]),
                    if g == 0 {
                        "nothing".to_string()
                    } else {
                        generation_dir(g - 1)
                    }
                )
            });
            break;
        }
        match read_post(&rd.join(&name).join("post-evaluation.parquet"), g) {
            Ok(row) => data.post.push(row),
            Err(what) => {
                data.missing
                    .push(format!("{name}/post-evaluation.parquet: {what}"));
                break;
            }
        }
    }
    for g in 0..data.post.len() as u32 {
        let characterises = r.spec.treatment.characterises();
        match evolution_row(&rd.join(generation_dir(g)), g, characterises) {
            Ok(row) => data.evolution.push(row),
            Err(what) => {
                data.missing.push(format!(
                    "{}/{what}; the novelty, archive and species curves stop there",
                    generation_dir(g)
                ));
                break;
            }
        }
    }
    if matches!(data.measure, Some(Measure::StateCount(_))) {
        let mut archive: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for g in 0..data.post.len() as u32 {
            match state_count_generation(&rd.join(generation_dir(g)), g, &mut archive) {
                Ok(row) => data.state_counts.push(row),
                Err(what) => {
                    data.missing.push(format!(
                        "{}/{what}; the state-count analysis stops there",
                        generation_dir(g)
                    ));
                    break;
                }
            }
        }
    }
    data
}

/// The population of one generation: fitness, novelty, species.
pub(crate) struct PopStats {
    /// Genome ids, in row order.
    pub(crate) genome_ids: Vec<u32>,
    /// Fitness, in row order.
    pub(crate) fitness: Vec<f64>,
    /// Novelty, in row order (`None` for fitness-only).
    pub(crate) novelty: Option<Vec<f64>>,
    /// Distinct species.
    pub(crate) species: u32,
}

/// The distinct species of a population's rows, its null entries skipped.
fn species_of(b: &[RecordBatch]) -> Result<BTreeSet<u32>, String> {
    Ok(nullable_u32s(b, "species")?.into_iter().flatten().collect())
}

/// Reads `population.parquet` of generation `g` (`novelty`: whether the treatment has a
/// measure, so novelty must be present, else absent).
pub(crate) fn read_population(path: &Path, g: u32, novelty: bool) -> Result<PopStats, String> {
    let err = |w: String| w;
    let b = read_batches(path).map_err(&err)?;
    check_generation(&b, g).map_err(&err)?;
    let genome_ids = u32s(&b, "genome_id").map_err(&err)?;
    let fitness = f64s(&b, "fitness").map_err(&err)?;
    if fitness.is_empty() {
        return Err(err("no rows".into()));
    }
    // NSGA-II leaves `species` null for an individual its selection did not keep.
    let species = species_of(&b).map_err(&err)?;
    let nov = nullable_f64s(&b, "novelty").map_err(&err)?;
    let novelty = if novelty {
        let mut v = Vec::with_capacity(nov.len());
        for (i, x) in nov.iter().enumerate() {
            match x {
                Some(x) if x.is_finite() => v.push(*x),
                Some(x) => return Err(err(format!("column `novelty` holds {x} (row {i})"))),
                None => {
                    return Err(err(format!(
                        "column `novelty` is null in row {i}, but the treatment has a measure"
                    )));
                }
            }
        }
        Some(v)
    } else {
        if let Some(i) = nov.iter().position(Option::is_some) {
            return Err(err(format!(
                "column `novelty` is not null in row {i}, but the treatment is fitness-only"
            )));
        }
        None
    };
    Ok(PopStats {
        genome_ids,
        fitness,
        novelty,
        species: species.len() as u32,
    })
}

/// The [`EvolutionRow`] of the generation directory `gd` (generation `g`; `measure`:
/// whether the treatment has one, so novelty and an archive exist); the error names the
/// file.
pub(crate) fn evolution_row(gd: &Path, g: u32, measure: bool) -> Result<EvolutionRow, String> {
    let pop = read_population(&gd.join("population.parquet"), g, measure)
        .map_err(|w| format!("population.parquet: {w}"))?;
    let archive_size = if measure {
        let b = read_batches(&gd.join("archive.parquet"))
            .map_err(|w| format!("archive.parquet: {w}"))?;
        Some(
            u32s(&b, "genome_id")
                .map_err(|w| format!("archive.parquet: {w}"))?
                .len() as u32,
        )
    } else {
        None
    };
    Ok(EvolutionRow::new(
        pop.novelty.as_deref(),
        archive_size,
        pop.species,
    ))
}

pub(crate) fn read_batches(path: &Path) -> Result<Vec<RecordBatch>, String> {
    let f = crate::store::open_input(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            "missing".to_string()
        } else {
            format!("cannot be read: {e}")
        }
    })?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.build())
        .map_err(|e| format!("not readable Parquet: {e}"))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("not readable Parquet: {e}"))
}

fn column<'a, T: 'static>(rb: &'a RecordBatch, name: &str, ty: &str) -> Result<&'a T, String> {
    let c = rb
        .column_by_name(name)
        .ok_or_else(|| format!("no column `{name}`"))?;
    if c.null_count() > 0 {
        return Err(format!("column `{name}` holds nulls"));
    }
    c.as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| format!("column `{name}` is {}, expected {ty}", c.data_type()))
}

pub(crate) fn u32s(batches: &[RecordBatch], name: &str) -> Result<Vec<u32>, String> {
    let mut out = Vec::new();
    for rb in batches {
        out.extend_from_slice(column::<UInt32Array>(rb, name, "uint32")?.values());
    }
    Ok(out)
}

pub(crate) fn f64s(batches: &[RecordBatch], name: &str) -> Result<Vec<f64>, String> {
    let mut out = Vec::new();
    for rb in batches {
        let v = column::<Float64Array>(rb, name, "float64")?.values();
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(format!("column `{name}` holds {x}"));
        }
        out.extend_from_slice(v);
    }
    Ok(out)
}

/// The primitive column `name` (of Arrow type `T`, named `ty` in errors) of `batches`,
/// its nulls `None` (the values as they are).
fn nullable<T: arrow_array::ArrowPrimitiveType>(
    batches: &[RecordBatch],
    name: &str,
    ty: &str,
) -> Result<Vec<Option<T::Native>>, String> {
    let mut out = Vec::new();
    for rb in batches {
        let c = rb
            .column_by_name(name)
            .ok_or_else(|| format!("no column `{name}`"))?;
        let a = c
            .as_any()
            .downcast_ref::<arrow_array::PrimitiveArray<T>>()
            .ok_or_else(|| format!("column `{name}` is {}, expected {ty}", c.data_type()))?;
        out.extend((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))));
    }
    Ok(out)
}

/// The uint32 column `name` of `batches`, its nulls `None`.
pub(crate) fn nullable_u32s(
    batches: &[RecordBatch],
    name: &str,
) -> Result<Vec<Option<u32>>, String> {
    nullable::<arrow_array::types::UInt32Type>(batches, name, "uint32")
}

/// The float64 column `name` of `batches`, its nulls `None` (the values as they are).
pub(crate) fn nullable_f64s(
    batches: &[RecordBatch],
    name: &str,
) -> Result<Vec<Option<f64>>, String> {
    nullable::<arrow_array::types::Float64Type>(batches, name, "float64")
}

/// Checks that column `generation` of one generation's file (`batches`) holds `g` only.
pub(crate) fn check_generation(batches: &[RecordBatch], g: u32) -> Result<(), String> {
    let gens = u32s(batches, "generation")?;
    if let Some(x) = gens.iter().find(|&&x| x != g) {
        return Err(format!("column `generation` holds {x}, expected {g}"));
    }
    Ok(())
}

pub(crate) fn read_post(path: &Path, g: u32) -> Result<PostRow, String> {
    let b = read_batches(path)?;
    let gens = u32s(&b, "generation")?;
    let ids = u32s(&b, "genome_id")?;
    let h = f64s(&b, "harmonic_mean")?;
    let a = f64s(&b, "arithmetic_mean")?;
    if gens.len() != 1 {
        return Err(format!("{} rows, expected 1", gens.len()));
    }
    if gens[0] != g {
        return Err(format!("column `generation` is {}, expected {g}", gens[0]));
    }
    Ok(PostRow {
        genome_id: ids[0],
        harmonic_mean: h[0],
        arithmetic_mean: a[0],
    })
}

/// Reads one generation's state-count maps and archive; `archive` holds the states of the
/// members of the archive at the start of generation `g` and is updated to its end.
pub(crate) fn state_count_generation(
    gd: &Path,
    g: u32,
    archive: &mut BTreeMap<u32, Vec<u32>>,
) -> Result<StateCountRow, String> {
    let path = gd.join("characterisations.parquet");
    if !path.exists() {
        return Err("characterisations.parquet: missing".into());
    }
    let cf =
        read_characterisations(&path).map_err(|e| format!("characterisations.parquet: {e}"))?;
    let Characterisations::StateCounts(maps) = cf.chars else {
        return Err("characterisations.parquet: holds vectors, expected state counts".into());
    };
    let pop: Vec<Vec<u32>> = maps
        .iter()
        .map(|m| m.states.iter().map(|&(s, _)| s).collect())
        .collect();
    let members: Vec<&[u32]> = archive.values().map(Vec::as_slice).collect();
    let row = state_count_stats(&pop, &members);
    let b =
        read_batches(&gd.join("archive.parquet")).map_err(|e| format!("archive.parquet: {e}"))?;
    let ids = u32s(&b, "genome_id").map_err(|e| format!("archive.parquet: {e}"))?;
    let joined = u32s(&b, "joined").map_err(|e| format!("archive.parquet: {e}"))?;
    let index: BTreeMap<u32, usize> = cf
        .meta
        .individuals
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    let mut next = BTreeMap::new();
    for (&id, &j) in ids.iter().zip(&joined) {
        let states = if j == g {
            index.get(&id).map(|&i| pop[i].clone())
        } else {
            archive.remove(&id)
        };
        match states {
            Some(s) => {
                next.insert(id, s);
            }
            None => {
                return Err(format!(
                    "archive.parquet: member {id} (joined in {}) has no characterisation",
                    generation_dir(j)
                ));
            }
        }
    }
    *archive = next;
    Ok(row)
}

/// The state-count statistics of a population (each individual's states, sorted and
/// distinct) against an archive (its members' states): the mean number of states per
/// individual, the mean number of an individual's states that at least one *other*
/// individual also visits, and the mean number that at least one archive member visits.
pub fn state_count_stats(pop: &[Vec<u32>], archive: &[&[u32]]) -> StateCountRow {
    let mut visitors: BTreeMap<u32, u32> = BTreeMap::new();
    for m in pop {
        for &s in m {
            *visitors.entry(s).or_default() += 1;
        }
    }
    let archived: BTreeSet<u32> = archive.iter().flat_map(|m| m.iter().copied()).collect();
    let n = pop.len().max(1) as f64;
    let (mut states, mut shared_p, mut shared_a) = (0usize, 0usize, 0usize);
    for m in pop {
        states += m.len();
        shared_p += m.iter().filter(|s| visitors[s] >= 2).count();
        shared_a += m.iter().filter(|s| archived.contains(s)).count();
    }
    StateCountRow {
        individuals: pop.len() as u32,
        archive: archive.len() as u32,
        states: states as f64 / n,
        shared_population: shared_p as f64 / n,
        shared_archive: shared_a as f64 / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_states_count_other_individuals_and_archive_members() {
        let pop = vec![vec![1, 2, 3], vec![2, 3, 4, 5], vec![9]];
        let a1 = [5u32, 9, 100];
        let row = state_count_stats(&pop, &[&a1]);
        // States: 3, 4, 1. Shared with another individual: {2,3}, {2,3}, {} → 2, 2, 0.
        // Shared with the archive: {}, {5}, {9} → 0, 1, 1.
        assert_eq!(row.individuals, 3);
        assert_eq!(row.archive, 1);
        assert!((row.states - 8.0 / 3.0).abs() < 1e-15);
        assert!((row.shared_population - 4.0 / 3.0).abs() < 1e-15);
        assert!((row.shared_archive - 2.0 / 3.0).abs() < 1e-15);
        let empty = state_count_stats(&[], &[]);
        assert_eq!((empty.states, empty.shared_population), (0.0, 0.0));
    }
}
