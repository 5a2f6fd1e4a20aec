//! The JSON files that describe a run directory and an experiment directory, as typed
//! structs: one definition serves the writer and every reader, so that a key cannot be
//! spelt two ways. Data layer: imports nothing of the crate (the spec and the pipeline are
//! type parameters, filled in by the stages that own them). Must not read or write files.
//!
//! ```text
//! RUN/run.json            RunJson       { spec, spec_hash }
//! RUN/manifest.json       RunManifest   { artefacts, generations_complete, run_spec_hash }
//! DIR/experiment.json     ExperimentJson     { experiment, pipeline, pipeline_hash, software }
//! DIR/manifest.json       ExperimentManifest { artefacts, experiment, pipeline_hash, runs, software }
//! DIR/explore/<task>/run-<i>/index.html   the explorer of run index i (`explorer_rel`)
//! ```
//!
//! Writers pass them through [`sorted`], which sorts the keys of every object (the order
//! of `serde_json`'s map), nested structs included, so that the files are byte for byte
//! those written before these structs existed. Fields are declared in that order too.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Where an experiment's explorer of run index `run` of `task` lives, relative to the
/// experiment directory (`swarmtrace explore --experiment`'s default output, which the
/// experiment report links when it exists): `explore/<task>/run-<run>`.
pub fn explorer_rel(task: &str, run: u32) -> String {
    format!("explore/{task}/run-{run}")
}

/// `run.json`: a run's spec and its hash, written once when the run directory is made.
///
/// `S` is the spec: [`crate::evolve::spec::RunSpec`] for the writer and for readers that
/// need all of it, [`SpecIdentity`] for readers that may meet a run of another pipeline
/// or version and only need to say whose it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunJson<S = SpecIdentity> {
    /// The run's spec.
    pub spec: S,
    /// Its hash (`RunSpec::hash`).
    pub spec_hash: String,
}

/// The fields of a spec that say whose run it is, each optional, so that a run of any
/// version of the spec can be named in an error message.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SpecIdentity {
    /// The experiment (pipeline) name.
    #[serde(default)]
    pub experiment: Option<String>,
    /// The pipeline file's hash.
    #[serde(default)]
    pub pipeline_hash: Option<String>,
    /// The run index.
    #[serde(default)]
    pub run: Option<u64>,
    /// The task's name.
    #[serde(default)]
    pub task: Option<String>,
    /// The treatment (only its name is read).
    #[serde(default)]
    pub treatment: Option<NamedTreatment>,
}

impl SpecIdentity {
    /// The treatment's name, if recorded.
    pub fn treatment_name(&self) -> Option<&str> {
        self.treatment.as_ref().and_then(|t| t.name.as_deref())
    }
}

/// A treatment of which only the name is read.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NamedTreatment {
    /// The treatment's name.
    #[serde(default)]
    pub name: Option<String>,
}

/// One artefact of a run manifest.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Path relative to the run directory.
    pub path: String,
    /// Kind of artefact.
    pub kind: String,
    /// blake3 of the file's bytes, hex.
    pub blake3: String,
    /// Size in bytes.
    pub bytes: u64,
    /// Generation it belongs to (`None` for run-level files).
    pub generation: Option<u32>,
}

/// A run directory's `manifest.json`: every artefact written so far, rewritten after
/// every complete generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunManifest {
    /// Every artefact, sorted by path.
    pub artefacts: Vec<ManifestEntry>,
    /// Generations complete.
    pub generations_complete: u32,
    /// The run's spec hash (as in `run.json`).
    pub run_spec_hash: String,
}

/// `experiment.json`: the resolved pipeline of an experiment directory, created once and
/// never replaced. `P` is the pipeline ([`crate::pipeline::Pipeline`]);
/// readers that can fall back on `pipeline.toml` read it as a JSON value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentJson<P = serde_json::Value> {
    /// The experiment (pipeline) name.
    pub experiment: String,
    /// The pipeline, resolved.
    pub pipeline: P,
    /// The pipeline file's hash.
    pub pipeline_hash: String,
    /// The software that made the directory.
    pub software: String,
}

/// One artefact of the experiment manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentArtefact {
    /// Path relative to the experiment directory.
    pub path: String,
    /// Kind.
    pub kind: String,
    /// Producing stage.
    pub stage: String,
    /// blake3 hex.
    pub blake3: String,
    /// Size in bytes.
    pub bytes: u64,
    /// Run directory it belongs to (key of `runs`), if any.
    pub run: Option<String>,
    /// Generation, if any.
    pub generation: Option<u32>,
}

/// An experiment directory's `manifest.json`. `R` is the per-run entry (written by
/// [`crate::experiment`]; readers that only verify hashes read it as a JSON value).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentManifest<R = serde_json::Value> {
    /// Every artefact, sorted by path.
    pub artefacts: Vec<ExperimentArtefact>,
    /// The experiment (pipeline) name.
    pub experiment: String,
    /// The pipeline file's hash.
    pub pipeline_hash: String,
    /// Per run directory (relative path): its parameters, seeds and progress.
    pub runs: BTreeMap<String, R>,
    /// The software that wrote the manifest.
    pub software: String,
}

/// `value` as a JSON value, every object's keys sorted (nested structs included), the form
/// in which the files of this module are written.
pub fn sorted(value: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(value).expect("the layout structs serialise")
}

/// The index of a sweep (`OUT/sweep.json`): its settings and their files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepIndex {
    /// The settings, sorted by name.
    pub settings: Vec<SweepSetting>,
}

/// One setting of a sweep (fields in sorted order, so the JSON's keys are sorted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepSetting {
    /// The distance paired with the measure.
    pub distance: String,
    /// Per kept generation: its characterisations and distances, relative to `OUT`.
    pub generations: Vec<SweepFiles>,
    /// The measure's name.
    pub measure: String,
    /// The setting's name (its directory `sweep/NAME/`).
    pub name: String,
    /// The measure's parameters.
    pub params: serde_json::Value,
    /// An external setting's treatment (of the pipeline whose command it varies); absent
    /// for a built-in measure's setting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub treatment: Option<String>,
}

/// The files of one setting and generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepFiles {
    /// `sweep/NAME/gen-NNNN/characterisations.parquet`.
    pub characterisations: String,
    /// `sweep/NAME/gen-NNNN/distances.parquet`.
    pub distances: String,
    /// `gen-NNNN`.
    pub generation: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_written_in_the_order_of_a_json_map() {
        let m = RunManifest {
            artefacts: vec![],
            generations_complete: 3,
            run_spec_hash: "h".into(),
        };
        let typed = serde_json::to_string_pretty(&sorted(&m)).unwrap();
        let untyped = serde_json::to_string_pretty(&serde_json::json!({
            "run_spec_hash": "h",
            "generations_complete": 3,
            "artefacts": [],
        }))
        .unwrap();
        assert_eq!(typed, untyped);
        let e = ExperimentJson {
            experiment: "x".into(),
            pipeline: ManifestEntry {
                path: "p".into(),
                kind: "k".into(),
                blake3: "b".into(),
                bytes: 1,
                generation: None,
            },
            pipeline_hash: "p".into(),
            software: "s".into(),
        };
        let untyped = serde_json::json!({
            "software": "s", "pipeline_hash": "p", "experiment": "x",
            "pipeline": {"path": "p", "kind": "k", "blake3": "b", "bytes": 1, "generation": null},
        });
        // Nested structs too: the pipeline's keys come out sorted.
        assert_eq!(
            serde_json::to_string(&sorted(&e)).unwrap(),
            serde_json::to_string(&untyped).unwrap()
        );
    }

    #[test]
    fn a_spec_of_another_version_still_names_its_run() {
        let r: RunJson = serde_json::from_str(
            r#"{"spec_hash": "h", "spec": {"experiment": "e", "treatment": {"name": "SC", "k": 2},
                "run": 4, "future_field": [1, 2]}}"#,
        )
        .unwrap();
        assert_eq!(r.spec.experiment.as_deref(), Some("e"));
        assert_eq!(r.spec.treatment_name(), Some("SC"));
        assert_eq!(r.spec.run, Some(4));
        assert_eq!(r.spec.task, None);
        // A missing hash is an error, not a default.
        assert!(serde_json::from_str::<RunJson>(r#"{"spec": {}}"#).is_err());
    }
}
