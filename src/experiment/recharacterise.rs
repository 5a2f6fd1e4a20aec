//! `swarmtrace recharacterise`: recompute characterisations and distances over a run's
//! kept traces with new parameters, never re-simulating. Each output is keyed by the
//! blake3 of (its input's hash, the measure and parameters, the software version) in
//! `OUT/cache.json`; a rerun skips every output whose key and bytes are current, and
//! `OUT/stage-log.jsonl` records what each invocation ran or skipped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::pipeline::sweep::SweptMeasure;
use crate::trace::created_by;

mod external;

/// One line of the stage log.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageRecord {
    /// `characterise` or `distances`.
    pub stage: String,
    /// The output, relative to the output directory.
    pub output: String,
    /// `ran` or `skipped`.
    pub action: String,
    /// The cache key.
    pub key: String,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Cache {
    /// Output path → (key, blake3 of the output).
    outputs: BTreeMap<String, (String, String)>,
}

/// Errors of the recomputation; each names the directory or file at fault.
#[derive(Debug, thiserror::Error)]
pub enum RecharacteriseError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// The run directory cannot be recharacterised.
    #[error("{dir}: {what}")]
    Run {
        /// The run directory.
        dir: PathBuf,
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
    /// The stage cache is malformed.
    #[error("{path}: unreadable cache: {source}")]
    Cache {
        /// `cache.json`.
        path: PathBuf,
        /// The parse error.
        source: serde_json::Error,
    },
    /// The characterisation pass failed.
    #[error(transparent)]
    Characterise(#[from] crate::characterise::io::CharacteriseError),
    /// The distance pass failed.
    #[error(transparent)]
    Distance(#[from] crate::distance::batch::DistanceError),
    /// An external measure's program failed or wrote what its contract refuses.
    #[error(transparent)]
    External(#[from] crate::characterise::external::process::ExternalError),
    /// An external measure's kept trace could not be read, or its outputs written.
    #[error("{path}: {what}")]
    ExternalFile {
        /// The trace or output at fault.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
}

type Result<T, E = RecharacteriseError> = std::result::Result<T, E>;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecharacteriseError + '_ {
    move |source| RecharacteriseError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn hash_bytes(path: &Path) -> Result<String> {
    Ok(crate::store::hash_file(path).map_err(io_err(path))?.0)
}

/// Whether every entry of `dir` is one `recharacterise` writes (`cache.json`,
/// `stage-log.jsonl`, a `gen-NNNN/` directory, `sweep.json`, `sweep/`), the default
/// directory of its sensitivity report (`report/`) or a leftover of the store.
fn is_recharacterise_dir(dir: &Path) -> bool {
    crate::store::output::entries(dir).is_ok_and(|names| {
        names.iter().all(|n| {
            let n = n.to_string_lossy();
            n == "cache.json"
                || n == "stage-log.jsonl"
                || n == "sweep.json"
                || (n == "sweep" && dir.join("sweep").is_dir())
                || (n == "report" && dir.join("report").is_dir())
                || (n.starts_with("gen-") && dir.join(&*n).is_dir())
        })
    })
}

const OUT_WHAT: &str = "a recharacterise output directory (only cache.json, stage-log.jsonl, \
                        gen-NNNN/, sweep.json, sweep/ and report/)";

/// Checks the run and the output directory (created); returns the run's generation
/// directories with kept traces, sorted, and the stage cache.
fn prepare(run_dir: &Path, out: &Path) -> Result<(Vec<PathBuf>, Cache)> {
    let gens = kept_generations(run_dir)?;
    Ok((gens, open_output(run_dir, out)?))
}

/// The run's generation directories with kept traces, sorted.
fn kept_generations(run_dir: &Path) -> Result<Vec<PathBuf>> {
    if !run_dir.join("run.json").exists() {
        return Err(RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: "not a run directory (no run.json)".into(),
        });
    }
    let mut gens: Vec<PathBuf> = std::fs::read_dir(run_dir)
        .map_err(io_err(run_dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("gen-") && !n.ends_with(".partial"))
                && p.join("traces.parquet").exists()
        })
        .collect();
    gens.sort();
    // Every kept trace must be of the run's task: a trace of another task put in a
    // generation would make a matrix of the wrong task.
    let rj = run_dir.join("run.json");
    let text = crate::store::read_text(&rj).map_err(io_err(&rj))?;
    let found: crate::store::layout::RunJson =
        serde_json::from_str(&text).map_err(|e| RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: format!("run.json is not valid JSON: {e}"),
        })?;
    if let Some(task) = found.spec.task.as_deref() {
        for g in &gens {
            let t = g.join("traces.parquet");
            let reader = crate::trace::TraceReader::open(&t).map_err(|e| {
                RecharacteriseError::Characterise(crate::characterise::io::CharacteriseError::from(
                    e,
                ))
            })?;
            if reader.task().name() != task {
                return Err(RecharacteriseError::Run {
                    dir: run_dir.to_path_buf(),
                    what: format!(
                        "{} is a trace of {}, but the run (run.json) is of {task}; refusing to recharacterise it",
                        t.display(),
                        reader.task().name()
                    ),
                });
            }
        }
    }
    if gens.is_empty() {
        return Err(RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: "no generation kept its traces (pipeline `traces` = none?); nothing to \
                   recharacterise"
                .into(),
        });
    }
    Ok(gens)
}

/// Checks the output directory, creates it and reads its stage cache.
fn open_output(run_dir: &Path, out: &Path) -> Result<Cache> {
    crate::store::check_output_dir(out, &[run_dir], None, &[], OUT_WHAT, is_recharacterise_dir)?;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let cache_path = out.join("cache.json");
    Ok(match crate::store::read_text(&cache_path) {
        Ok(t) => serde_json::from_str(&t).map_err(|source| RecharacteriseError::Cache {
            path: cache_path.clone(),
            source,
        })?,
        Err(_) => Cache::default(),
    })
}

/// Runs the recomputation; returns the stage records of this invocation. The output
/// directory must not be the run directory nor lie inside it, and if it holds anything it
/// must be an earlier output of this command.
pub fn recharacterise(
    run_dir: &Path,
    cfg_measure: &crate::characterise::Measure,
    out: &Path,
) -> Result<Vec<StageRecord>> {
    recharacterise_setting(run_dir, &SweptMeasure::Builtin(*cfg_measure), out)
}

/// Runs the recomputation with the external measure `m` of treatment `treatment`: each
/// kept trace is handed to its program as `evolve` hands a generation's traces (one record
/// batch per simulation, in order), its characterisations are checked and written to
/// `OUT/gen-NNNN/characterisations.parquet` (the external characterisation form), and the
/// matrix of the population against itself to `OUT/gen-NNNN/distances.parquet` by the
/// batch `distances` pass, the form `compare` reads, as [`recharacterise`] writes them.
/// The stages are cached on the trace's bytes and the measure (its command, arguments,
/// output, distance and file digests).
pub fn recharacterise_external(
    run_dir: &Path,
    treatment: &str,
    m: &crate::characterise::ExternalMeasure,
    out: &Path,
) -> Result<Vec<StageRecord>> {
    let setting = SweptMeasure::External {
        treatment: treatment.to_string(),
        measure: m.clone(),
    };
    recharacterise_setting(run_dir, &setting, out)
}

/// [`recharacterise`] or [`recharacterise_external`] with measure `m`: per kept
/// generation, its characterisations and then its distances, each through the stage cache.
fn recharacterise_setting(
    run_dir: &Path,
    m: &SweptMeasure,
    out: &Path,
) -> Result<Vec<StageRecord>> {
    let (gens, mut cache) = prepare(run_dir, out)?;
    let spec = match m {
        SweptMeasure::Builtin(_) => serde_json::Value::Null,
        SweptMeasure::External { .. } => external::run_spec(run_dir)?,
    };
    let mut records = Vec::new();
    for g in gens {
        let name = g
            .file_name()
            .expect("dir name")
            .to_string_lossy()
            .into_owned();
        let od = out.join(&name);
        std::fs::create_dir_all(&od).map_err(io_err(&od))?;
        let trace = g.join("traces.parquet");
        let chars_rel = format!("{name}/characterisations.parquet");
        let dist_rel = format!("{name}/distances.parquet");
        let current = |cache: &Cache, rel: &str, k: &str| is_current(out, cache, rel, k);
        let ck = stage_key("characterise", &hash_bytes(&trace)?, m);
        let action = if current(&cache, &chars_rel, &ck) {
            "skipped"
        } else {
            let chars = out.join(&chars_rel);
            match m {
                SweptMeasure::Builtin(b) => {
                    crate::characterise::batch::run_many_in(&trace, &[(*b, chars)], Some(out))?;
                }
                SweptMeasure::External { treatment, measure } => {
                    let job = external::Job {
                        treatment,
                        measure,
                        out: chars,
                    };
                    external::characterise(&trace, &name, &[job], &spec)?;
                }
            }
            cache.outputs.insert(
                chars_rel.clone(),
                (ck.clone(), hash_bytes(&out.join(&chars_rel))?),
            );
            "ran"
        };
        records.push(StageRecord {
            stage: "characterise".into(),
            output: chars_rel.clone(),
            action: action.into(),
            key: ck,
        });
        let dk = stage_key("distances", &hash_bytes(&out.join(&chars_rel))?, m);
        let action = if current(&cache, &dist_rel, &dk) {
            "skipped"
        } else {
            crate::distance::batch::run_in(
                &out.join(&chars_rel),
                None,
                &out.join(&dist_rel),
                Some(out),
            )?;
            cache.outputs.insert(
                dist_rel.clone(),
                (dk.clone(), hash_bytes(&out.join(&dist_rel))?),
            );
            "ran"
        };
        records.push(StageRecord {
            stage: "distances".into(),
            output: dist_rel,
            action: action.into(),
            key: dk,
        });
    }
    finish(out, &cache, &records)?;
    Ok(records)
}

/// Writes the cache (atomically) and appends the records to the stage log.
fn finish(out: &Path, cache: &Cache, records: &[StageRecord]) -> Result<()> {
    let cache_path = out.join("cache.json");
    let text = serde_json::to_string_pretty(cache).expect("the cache serialises") + "\n";
    crate::store::write_atomic(&cache_path, text.as_bytes()).map_err(io_err(&cache_path))?;
    use std::io::Write;
    let log = out.join("stage-log.jsonl");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)
        .map_err(io_err(&log))?;
    for r in records {
        let line = serde_json::to_string(r).expect("a stage record serialises");
        writeln!(f, "{line}").map_err(io_err(&log))?;
    }
    Ok(())
}

/// The cache key of a stage's output: blake3 of (stage, input hash, measure and
/// parameters, software version); an external measure's parameters are its command,
/// arguments, output, distance and file digests.
fn stage_key(stage: &str, input_hash: &str, measure: &SweptMeasure) -> String {
    let params =
        serde_json::json!({"measure": measure.name(), "params": measure.params_json()}).to_string();
    blake3::hash(format!("{stage}\n{input_hash}\n{params}\n{}", created_by()).as_bytes())
        .to_hex()
        .to_string()
}

/// Whether the cache holds `rel` with key `key` and its bytes are unchanged.
fn is_current(out: &Path, cache: &Cache, rel: &str, key: &str) -> bool {
    cache
        .outputs
        .get(rel)
        .is_some_and(|(ck, h)| ck == key && hash_bytes(&out.join(rel)).is_ok_and(|now| &now == h))
}

pub use crate::store::layout::{SweepFiles, SweepIndex, SweepSetting};

/// Runs a sweep: every setting (named, as [`crate::pipeline::sweep::settings`] gives
/// them) over every kept trace of the run, into `OUT/sweep/NAME/gen-NNNN/`, through the
/// stage cache. Each trace is read and decoded once for all the built-in settings it has
/// stale outputs of ([`crate::characterise::batch::run_many`]), and once more for all the
/// external ones (handed to their programs at once); the distance matrices of the settings
/// are computed in parallel. Every file's bytes equal those of a [`recharacterise`] (or
/// [`recharacterise_external`]) with that setting alone. Writes `OUT/sweep.json`
/// (atomically) and returns the stage records with the index.
pub fn sweep(
    run_dir: &Path,
    settings: &[(String, SweptMeasure)],
    out: &Path,
) -> Result<(Vec<StageRecord>, SweepIndex)> {
    if settings.is_empty() {
        return Err(RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: "the sweep has no settings".into(),
        });
    }
    // Every average-state setting's windows must divide every trace's steps: checked
    // before anything is written.
    let gens = kept_generations(run_dir)?;
    check_sweep_windows(run_dir, &gens, settings)?;
    let spec = if settings.iter().any(|(_, m)| m.treatment().is_some()) {
        external::run_spec(run_dir)?
    } else {
        serde_json::Value::Null
    };
    let mut cache = open_output(run_dir, out)?;
    let mut records = Vec::new();
    let mut index: Vec<SweepSetting> = settings
        .iter()
        .map(|(name, m)| SweepSetting {
            distance: m.distance().name().into(),
            generations: Vec::new(),
            measure: m.name().into(),
            name: name.clone(),
            params: m.params_json(),
            treatment: m.treatment().map(str::to_string),
        })
        .collect();
    for g in gens {
        let gen_name = g
            .file_name()
            .expect("dir name")
            .to_string_lossy()
            .into_owned();
        let trace = g.join("traces.parquet");
        let char_records =
            sweep_characterisations(&trace, &gen_name, settings, out, &cache, &spec)?;
        let dist_records = sweep_distances(&gen_name, settings, out, &mut cache, &char_records)?;
        for ((cr, dr), entry) in char_records.into_iter().zip(dist_records).zip(&mut index) {
            if dr.action == "ran" {
                let h = hash_bytes(&out.join(&dr.output))?;
                cache.outputs.insert(dr.output.clone(), (dr.key.clone(), h));
            }
            entry.generations.push(SweepFiles {
                characterisations: cr.output.clone(),
                distances: dr.output.clone(),
                generation: gen_name.clone(),
            });
            records.push(cr);
            records.push(dr);
        }
    }
    let idx = SweepIndex { settings: index };
    let path = out.join("sweep.json");
    let text = serde_json::to_string_pretty(&idx).expect("the index serialises") + "\n";
    crate::store::write_atomic(&path, text.as_bytes()).map_err(io_err(&path))?;
    finish(out, &cache, &records)?;
    Ok((records, idx))
}

/// Refuses a sweep any of whose average-state settings has windows that do not divide the
/// steps of one of the traces of `gens`.
fn check_sweep_windows(
    run_dir: &Path,
    gens: &[PathBuf],
    settings: &[(String, SweptMeasure)],
) -> Result<()> {
    for t in gens.iter().map(|g| g.join("traces.parquet")) {
        let reader = crate::trace::TraceReader::open(&t)
            .map_err(crate::characterise::io::CharacteriseError::from)?;
        let meta = reader
            .meta()
            .map_err(crate::characterise::io::CharacteriseError::from)?;
        if let Some(steps) = meta.steps {
            for (name, m) in settings {
                if let SweptMeasure::Builtin(m) = m
                    && let Some(windows) = m.steps_multiple()
                    && steps % windows as u64 != 0
                {
                    return Err(RecharacteriseError::Run {
                        dir: run_dir.to_path_buf(),
                        what: format!(
                            "sweep setting {name}: windows = {} does not divide the {steps} \
                             steps of {}",
                            windows,
                            t.display()
                        ),
                    });
                }
            }
        }
    }
    Ok(())
}

/// The output of setting `name` in generation `gen_name` of a sweep, relative to the
/// output directory.
fn sweep_rel(name: &str, gen_name: &str, file: &str) -> String {
    format!("sweep/{name}/{gen_name}/{file}")
}

/// A sweep's characterisations of one generation's `trace`: the stale built-in settings',
/// from one read of the trace, then the stale external settings', their programs handed
/// the trace at once (`spec` the run's spec). Returns one stage record per setting, in
/// order.
fn sweep_characterisations(
    trace: &Path,
    gen_name: &str,
    settings: &[(String, SweptMeasure)],
    out: &Path,
    cache: &Cache,
    spec: &serde_json::Value,
) -> Result<Vec<StageRecord>> {
    let trace_hash = hash_bytes(trace)?;
    let mut stale: Vec<(crate::characterise::Measure, PathBuf)> = Vec::new();
    let mut jobs: Vec<external::Job<'_>> = Vec::new();
    let mut char_records = Vec::new();
    for (name, m) in settings {
        let r = sweep_rel(name, gen_name, "characterisations.parquet");
        let key = stage_key("characterise", &trace_hash, m);
        let current = is_current(out, cache, &r, &key);
        if !current {
            let p = out.join(&r);
            let dir = p.parent().expect("a parent");
            std::fs::create_dir_all(dir).map_err(io_err(dir))?;
            match m {
                SweptMeasure::Builtin(b) => stale.push((*b, p)),
                SweptMeasure::External { treatment, measure } => jobs.push(external::Job {
                    treatment,
                    measure,
                    out: p,
                }),
            }
        }
        char_records.push(StageRecord {
            stage: "characterise".into(),
            output: r,
            action: if current { "skipped" } else { "ran" }.into(),
            key,
        });
    }
    if !stale.is_empty() {
        crate::characterise::batch::run_many_in(trace, &stale, Some(out))?;
    }
    external::characterise(trace, gen_name, &jobs, spec)?;
    Ok(char_records)
}

/// A sweep's distances of one generation: every setting whose characterisations changed
/// (recorded in the cache first), in parallel. Returns one stage record per setting, in
/// order.
fn sweep_distances(
    gen_name: &str,
    settings: &[(String, SweptMeasure)],
    out: &Path,
    cache: &mut Cache,
    char_records: &[StageRecord],
) -> Result<Vec<StageRecord>> {
    use rayon::prelude::*;
    let mut dist_jobs = Vec::new();
    let mut dist_records = Vec::new();
    for ((name, m), cr) in settings.iter().zip(char_records) {
        if cr.action == "ran" {
            let h = hash_bytes(&out.join(&cr.output))?;
            cache.outputs.insert(cr.output.clone(), (cr.key.clone(), h));
        }
        let chars_hash = cache.outputs[&cr.output].1.clone();
        let r = sweep_rel(name, gen_name, "distances.parquet");
        let key = stage_key("distances", &chars_hash, m);
        let current = is_current(out, cache, &r, &key);
        if !current {
            dist_jobs.push((out.join(&cr.output), out.join(&r)));
        }
        dist_records.push(StageRecord {
            stage: "distances".into(),
            output: r,
            action: if current { "skipped" } else { "ran" }.into(),
            key,
        });
    }
    dist_jobs
        .par_iter()
        .map(|(chars, dist)| {
            crate::distance::batch::run_in(chars, None, dist, Some(out)).map(|_| ())
        })
        .collect::<Result<Vec<()>, _>>()?;
    Ok(dist_records)
}
