//! `swarmtrace recharacterise`: recompute characterisations and distances over a run's
//! kept traces with new parameters, never re-simulating. Each output is keyed by the
//! blake3 of (its input's hash, the measure and parameters, the software version) in
//! `OUT/cache.json`; a rerun skips every output whose key and bytes are current, and
//! `OUT/stage-log.jsonl` records what each invocation ran or skipped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::characterise::batch::CharacteriseConfig;
use crate::trace::created_by;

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
/// `stage-log.jsonl`, a `gen-NNNN/` directory) or a leftover of the store.
fn is_recharacterise_dir(dir: &Path) -> bool {
    crate::store::output::entries(dir).is_ok_and(|names| {
        names.iter().all(|n| {
            let n = n.to_string_lossy();
            n == "cache.json"
                || n == "stage-log.jsonl"
                || (n.starts_with("gen-") && dir.join(&*n).is_dir())
        })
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
    if gens.is_empty() {
        return Err(RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: "no generation kept its traces (pipeline `traces` = none?); nothing to \
                   recharacterise"
                .into(),
        });
    }
    crate::store::check_output_dir(
        out,
        &[run_dir],
        None,
        "a recharacterise output directory (only cache.json, stage-log.jsonl and gen-NNNN/)",
        is_recharacterise_dir,
    )?;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let cache_path = out.join("cache.json");
    let mut cache: Cache = match std::fs::read_to_string(&cache_path) {
        Ok(t) => serde_json::from_str(&t).map_err(|source| RecharacteriseError::Cache {
            path: cache_path.clone(),
            source,
        })?,
        Err(_) => Cache::default(),
    };
    let params =
        serde_json::json!({"measure": cfg_measure.name(), "params": cfg_measure.params_json()})
            .to_string();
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
        let key = |input_hash: &str, stage: &str| {
            blake3::hash(format!("{stage}\n{input_hash}\n{params}\n{}", created_by()).as_bytes())
                .to_hex()
                .to_string()
        };
        let current = |cache: &Cache, rel: &str, k: &str| -> bool {
            cache.outputs.get(rel).is_some_and(|(ck, h)| {
                ck == k && hash_bytes(&out.join(rel)).is_ok_and(|now| &now == h)
            })
        };
        let ck = key(&hash_bytes(&trace)?, "characterise");
        let action = if current(&cache, &chars_rel, &ck) {
            "skipped"
        } else {
            crate::characterise::batch::run(&CharacteriseConfig {
                traces: trace.clone(),
                measure: *cfg_measure,
                out: out.join(&chars_rel),
            })?;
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
        let dk = key(&hash_bytes(&out.join(&chars_rel))?, "distances");
        let action = if current(&cache, &dist_rel, &dk) {
            "skipped"
        } else {
            crate::distance::batch::run(&out.join(&chars_rel), None, &out.join(&dist_rel))?;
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
    let text = serde_json::to_string_pretty(&cache).expect("the cache serialises") + "\n";
    crate::store::write_atomic(&cache_path, text.as_bytes()).map_err(io_err(&cache_path))?;
    {
        use std::io::Write;
        let log = out.join("stage-log.jsonl");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .map_err(io_err(&log))?;
        for r in &records {
            let line = serde_json::to_string(r).expect("a stage record serialises");
            writeln!(f, "{line}").map_err(io_err(&log))?;
        }
    }
    Ok(records)
}
