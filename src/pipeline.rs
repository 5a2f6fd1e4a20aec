//! Pipeline files: the TOML description of an experiment (tasks, treatments, NEAT, novelty
//! and evaluation parameters, generations, seed, traces to keep), validated once when read.
//!
//! Stage layer, below `experiment`, `report` and `audit` (they read pipelines; it reads
//! none of them): the pipeline's run specs ([`Pipeline::run_spec`], [`runs`]) are what
//! `experiment` runs and `report` reads an experiment by. Its `[sweep]` table is
//! [`sweep`].
//!
//! ```toml
//! name = "demo"            # experiment and treatment names: ASCII letters, digits, . _ - + (see check_name)
//! seed = 2013
//! runs = 2
//! traces = "none"            # none | all | every:N
//! post_traces = "all"        # the champions' post-evaluation traces: the same values (the last generation's always kept)
//!
//! [tasks.aggregation]
//! generations = 150
//!
//! [evaluation]
//! sims = 10                  # simulations per individual
//! steps = 2500               # control steps per simulation
//! post_sims = 50             # post-evaluation simulations of each generation's best
//!
//! [neat]                     # NEAT parameters (neat::NeatParams), DESIGN defaults
//! population = 200
//!
//! [novelty]                  # novelty parameters (novelty::NoveltyParams)
//! k = 15
//!
//! [treatments.SC]
//! measure = "state-count"    # state-count | smoothed-state-count | average-state | domain
//! k = 3                      #   | hamming | fitness
//! filter = 0.01
//! filter_stage = "merged"    # merged | per-sim (the paper's Algorithm 1)
//!
//! [treatments.SSC]
//! measure = "smoothed-state-count"
//! radius = 2                 # 1..=3 (and k, filter, filter_stage as the state count)
//!
//! [treatments.H]
//! measure = "hamming"        # binarised sensor-effector sequence, Hamming distance
//! threshold = 0.5
//! stride = 10
//!
//! [treatments.PMCNS-SC]      # how novelty and fitness make the score (pipeline::combine)
//! measure = "state-count"
//! combine = "pmcns"          # blend (default) | pmcns | progressive-blend | nsga2 | random
//! percentile = 0.5           #   pmcns, progressive-blend: both required, in [0, 1]
//! smoothing = 0.5
//! # diversity = "genotypic"  #   nsga2: an optional third objective
//!
//! [sweep]                    # optional: what `recharacterise` sweeps (pipeline::sweep)
//! state-count = { k = [2, 3, 4], filter = [0.005, 0.01] }
//! average-state = { windows = [1, 10] }
//! ```

pub mod combine;
pub mod external;
pub mod sweep;
mod treatment;

pub use external::EXTERNAL_KEYS;

use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use serde::{Deserialize, Serialize};

use crate::characterise::{FilterStage, Measure, ParamKeys};
use crate::evolve::neat::NeatParams;
use crate::evolve::novelty::NoveltyParams;
use crate::evolve::spec::{EvaluationParams, KeepTraces, RunSpec, Treatment};
use crate::model::task::Task;

/// Errors reading a pipeline file; each names the file and the key (and, for syntax
/// errors, the line and column).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The file could not be read.
    #[error("pipeline file {path}: {source}")]
    Io {
        /// File at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key, a duplicate key or a wrong type.
    #[error("pipeline file {path}: {message}")]
    Parse {
        /// File at fault.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value out of range.
    #[error("pipeline file {path}: key `{key}`: {what}")]
    Invalid {
        /// File at fault.
        path: PathBuf,
        /// Dotted key at fault.
        key: String,
        /// What is wrong.
        what: String,
    },
}

/// Per-task settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Generations per run, ≥ 1.
    pub generations: u32,
    /// Control steps per simulation for this task (overrides `evaluation.steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<u32>,
}

/// A task of the pipeline, resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskPlan {
    /// The task.
    pub task: Task,
    /// Generations per run.
    pub generations: u32,
    /// Control steps per simulation.
    pub steps: u32,
}

/// One treatment as written in the file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreatmentSpec {
    /// `state-count`, `smoothed-state-count`, `average-state`, `domain`, `hamming` or
    /// `fitness` (fitness-only).
    pub measure: String,
    /// State count: discretisation levels K (default 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<u32>,
    /// State count: filter threshold T (default 0.01).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<f64>,
    /// State count: `merged` (default) or `per-sim`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter_stage: Option<FilterStage>,
    /// Average state: windows W (default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<u32>,
    /// Smoothed state count: radius R of the state similarity, 1..=3 (default 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<u32>,
    /// Hamming: binarisation threshold in [0, 1) (default 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    /// Hamming: sampling stride in steps, ≥ 1 (default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stride: Option<u32>,
    /// How novelty and fitness make the score: `blend` (default), `pmcns`,
    /// `progressive-blend`, `nsga2` or `random` ([`combine`], `docs/combinations.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub combine: Option<String>,
    /// `pmcns`, `progressive-blend`: the fitness percentile the criterion rises toward,
    /// in [0, 1] (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub percentile: Option<f64>,
    /// `pmcns`, `progressive-blend`: how far the criterion moves toward it each
    /// generation, in [0, 1] (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<f64>,
    /// `nsga2`: a third objective, `genotypic` (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diversity: Option<String>,
    /// External: the program and its arguments (`docs/external-measures.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// External: what it writes, `vector`, `state-count` or `bits`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<String>,
    /// External: the distance swarmtrace applies, `manhattan` or `euclidean` (vectors, the
    /// first the default), `bray-curtis` (state counts), `hamming` (bits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance: Option<String>,
    /// External: the files the program depends on; their digests enter the hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files: Option<Vec<String>>,
    /// External: the longest swarmtrace waits for the program, seconds (default 600).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout_s: Option<u32>,
    /// External: how the traces reach the program, `file` (the default) or `stdin`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<String>,
    /// External: the trace columns handed to the program besides the ids (names, or
    /// prefixes ending in `*`); all of them when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub columns: Option<Vec<String>>,
}

/// The measures a treatment may name (every measure of the table in
/// [`crate::characterise`], then `fitness`), each with the parameter keys it takes; a key
/// given for a measure that does not take it is an error naming it.
pub fn treatment_measures() -> Vec<(&'static str, &'static [&'static str])> {
    let mut v: Vec<(&'static str, &'static [&'static str])> = Measure::defaults()
        .iter()
        .map(|m| (m.name(), m.keys()))
        .collect();
    v.push(("fitness", &[]));
    v.push((crate::characterise::ExternalMeasure::NAME, &EXTERNAL_KEYS));
    v
}

impl TreatmentSpec {
    /// The treatment's parameter keys as given.
    pub fn keys(&self) -> ParamKeys {
        ParamKeys {
            k: self.k,
            filter: self.filter,
            filter_stage: self.filter_stage,
            windows: self.windows,
            radius: self.radius,
            threshold: self.threshold,
            stride: self.stride,
        }
    }

    /// Every parameter key of a treatment, in file order, and whether it is given.
    fn given_keys(&self) -> [(&'static str, bool); 7] {
        self.keys().given().map(|(key, _, given)| (key, given))
    }
}

/// A pipeline file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    /// Experiment name.
    pub name: String,
    /// Experiment seed: every random stream derives from it.
    pub seed: u64,
    /// Independent runs per treatment, ≥ 1.
    pub runs: u32,
    /// Traces to keep.
    #[serde(default = "keep_none")]
    pub traces: KeepTraces,
    /// Post-evaluation traces of each generation's champion to keep (default all); the
    /// last generation's are always kept.
    #[serde(
        default = "KeepTraces::all",
        skip_serializing_if = "KeepTraces::is_all"
    )]
    pub post_traces: KeepTraces,
    /// Tasks, by name.
    pub tasks: IndexMap<String, TaskSpec>,
    /// Evaluation protocol.
    #[serde(default)]
    pub evaluation: EvaluationParams,
    /// NEAT parameters.
    #[serde(default)]
    pub neat: NeatParams,
    /// Novelty parameters.
    #[serde(default)]
    pub novelty: NoveltyParams,
    /// `[sensors]`: the sensor model (crate::model::setting).
    #[serde(default)]
    pub sensors: crate::model::setting::SensorSetting,
    /// `[network]`: the network input encoding.
    #[serde(default)]
    pub network: crate::model::setting::NetworkSetting,
    /// `[station]`: the charging rule (resource sharing).
    #[serde(default)]
    pub station: crate::model::setting::StationSetting,
    /// `[placement]`: initial positions.
    #[serde(default)]
    pub placement: crate::model::setting::PlacementSetting,
    /// Treatments, by name, in file order.
    pub treatments: IndexMap<String, TreatmentSpec>,
    /// `[sweep]`: the settings `recharacterise` sweeps over the kept traces
    /// ([`crate::pipeline::sweep`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<crate::pipeline::sweep::SweepTable>,
}

fn keep_none() -> KeepTraces {
    KeepTraces::None
}

/// A validated pipeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pipeline {
    /// Experiment name.
    pub name: String,
    /// Experiment seed.
    pub seed: u64,
    /// Runs per treatment.
    pub runs: u32,
    /// Traces to keep.
    pub traces: KeepTraces,
    /// Post-evaluation traces to keep (omitted from the serialised form when `all`, the
    /// default, so that pipelines written before it existed keep their hash).
    #[serde(
        default = "KeepTraces::all",
        skip_serializing_if = "KeepTraces::is_all"
    )]
    pub post_traces: KeepTraces,
    /// Tasks with their generations and steps, in file order.
    pub tasks: Vec<TaskPlan>,
    /// Evaluation protocol.
    pub evaluation: EvaluationParams,
    /// NEAT parameters.
    pub neat: NeatParams,
    /// Novelty parameters.
    pub novelty: NoveltyParams,
    /// The simulation setting (omitted from the serialised form when default, so that
    /// pipelines written before it existed keep their hash).
    #[serde(default, skip_serializing_if = "crate::model::setting::is_default")]
    pub setting: crate::model::setting::Setting,
    /// Treatments in file order.
    pub treatments: Vec<Treatment>,
    /// `[sweep]`, checked: used by `recharacterise` only, so it is not part of the
    /// pipeline's serialised form nor of its hash (adding a sweep to an experiment's
    /// pipeline does not make its runs stale).
    #[serde(skip)]
    pub sweep: Option<crate::pipeline::sweep::SweepTable>,
}

impl Pipeline {
    /// Reads and validates a pipeline file.
    pub fn read(path: &Path) -> Result<Pipeline, PipelineError> {
        let text = crate::store::read_text(path).map_err(|source| PipelineError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Pipeline::parse(&text, path)
    }

    /// Parses and validates pipeline text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Pipeline, PipelineError> {
        let file: PipelineFile = toml::from_str(text).map_err(|e| PipelineError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        file.validate(path)
    }

    /// The treatment called `name`; an error naming the file (`path`, the one it was read
    /// from) and the treatments it has otherwise.
    pub fn treatment_in(&self, path: &Path, name: &str) -> Result<&Treatment, PipelineError> {
        self.treatment(name).ok_or_else(|| {
            let names: Vec<&str> = self.treatments.iter().map(|t| t.name.as_str()).collect();
            invalid(
                path,
                &format!("treatments.{name}"),
                format!("no such treatment (it has {})", names.join(", ")),
            )
        })
    }

    /// blake3 of the canonical JSON of the validated pipeline.
    pub fn hash(&self) -> String {
        blake3::hash(
            serde_json::to_string(self)
                .expect("pipeline serialises")
                .as_bytes(),
        )
        .to_hex()
        .to_string()
    }

    /// The treatment called `name`.
    pub fn treatment(&self, name: &str) -> Option<&Treatment> {
        self.treatments.iter().find(|t| t.name == name)
    }

    /// The spec of one run.
    pub fn run_spec(&self, task: Task, treatment: &str, run: u32) -> Result<RunSpec, String> {
        let plan = *self
            .tasks
            .iter()
            .find(|t| t.task == task)
            .ok_or_else(|| format!("task {task} is not in pipeline `{}`", self.name))?;
        let treatment = self.treatment(treatment).cloned().ok_or_else(|| {
            let names: Vec<&str> = self.treatments.iter().map(|t| t.name.as_str()).collect();
            format!(
                "unknown treatment `{treatment}`: pipeline `{}` has {}",
                self.name,
                names.join(", ")
            )
        })?;
        if run >= self.runs {
            return Err(format!(
                "run {run} is out of range: pipeline `{}` has runs 0..{}",
                self.name, self.runs
            ));
        }
        Ok(RunSpec {
            experiment: self.name.clone(),
            pipeline_hash: self.hash(),
            task,
            generations: plan.generations,
            treatment,
            run,
            seed: self.seed,
            traces: self.traces,
            post_traces: self.post_traces,
            evaluation: EvaluationParams {
                steps: plan.steps,
                ..self.evaluation
            },
            neat: self.neat,
            novelty: self.novelty,
            setting: self.setting,
            software: crate::trace::created_by(),
        })
    }
}

/// The longest experiment or treatment name, in bytes.
pub const NAME_MAX: usize = 64;

/// Checks an experiment or treatment name. Names become directory names
/// (`out/<name>`, `DIR/<task>/<treatment>/`), Slurm job names and words of generated shell
/// scripts, so they are restricted to a safe set: 1 to [`NAME_MAX`] ASCII letters, digits,
/// `.`, `_`, `-` and `+`, not starting with `.` or `-` (which would make a hidden file or
/// an option).
pub fn check_name(name: &str) -> Result<(), String> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '+');
    if name.is_empty() {
        Err("must not be empty".into())
    } else if name.len() > NAME_MAX {
        Err(format!("is {} bytes long, over {NAME_MAX}", name.len()))
    } else if let Some(c) = name.chars().find(|&c| !allowed(c)) {
        Err(format!(
            "`{}` holds {:?}: names may hold only ASCII letters, digits, `.`, `_`, `-` and `+`",
            name.escape_debug(),
            c
        ))
    } else if name.starts_with(['.', '-']) {
        Err(format!(
            "`{name}` starts with `{}`: a name may not start with `.` or `-`",
            &name[..1]
        ))
    } else {
        Ok(())
    }
}

impl PipelineFile {
    /// The size bounds ([`crate::model::bounds`]) of every task's generation and of the
    /// experiment, each error naming its key.
    fn check_bounds(
        &self,
        tasks: &[TaskPlan],
        treatments: usize,
        path: &Path,
    ) -> Result<(), PipelineError> {
        use crate::model::bounds::*;
        let bad = |e: BoundError, key: Option<String>| PipelineError::Invalid {
            path: path.to_path_buf(),
            key: key.unwrap_or(e.key.clone()),
            what: format!("{} is over its bound {}: {}", e.value, e.bound, e.why),
        };
        let ev = &self.evaluation;
        let mut run_generations: u64 = 0;
        for plan in tasks {
            let name = plan.task.name();
            let steps_key = match self.tasks.get(name).and_then(|t| t.steps) {
                Some(_) => format!("tasks.{name}.steps"),
                None => "evaluation.steps".to_string(),
            };
            check_steps(&steps_key, plan.steps as u64).map_err(|e| bad(e, None))?;
            check(
                &format!("tasks.{name}.generations"),
                plan.generations as u64,
                MAX_GENERATIONS,
                "gen-NNNN directories sort in order up to 9999, and the run manifest grows with them",
            )
            .map_err(|e| bad(e, None))?;
            check_evaluation(
                self.neat.population as u64,
                self.novelty.archive_max as u64,
                ev.sims as u64,
                ev.post_sims as u64,
                plan.steps as u64,
                plan.task.robots() as u64,
            )
            .map_err(|e| {
                let key = (e.key == "evaluation.steps").then(|| steps_key.clone());
                bad(e, key)
            })?;
            run_generations += plan.generations as u64 * treatments as u64 * self.runs as u64;
        }
        check_experiment(self.runs as u64, run_generations).map_err(|e| bad(e, None))
    }

    /// Validates the file into a [`Pipeline`]; the first value out of range is an error
    /// naming its key.
    fn validate(self, path: &Path) -> Result<Pipeline, PipelineError> {
        let bad = |key: &str, what: String| invalid(path, key, what);
        // Names are directory names (`out/<name>`, `DIR/<task>/<treatment>/`): `.` and `..`
        // would name another directory.
        if let Err(what) = check_name(&self.name) {
            return Err(bad("name", what));
        }
        if self.runs == 0 {
            return Err(bad("runs", "must be at least 1".into()));
        }
        let tasks = self.task_plans(path)?;
        let ev = self.evaluation;
        self.check_parameters(path)?;
        let mut treatments = Vec::new();
        for (name, t) in &self.treatments {
            treatments.push(treatment::treatment(name, t, &tasks, path)?);
        }
        if treatments.is_empty() {
            return Err(bad("treatments", "at least one treatment is needed".into()));
        }
        let setting = crate::model::setting::Setting {
            sensors: self.sensors,
            network: self.network,
            station: self.station,
            placement: self.placement,
        };
        setting.validate().map_err(|e| bad(&e.key, e.what))?;
        self.check_bounds(&tasks, treatments.len(), path)?;
        if let Some(t) = &self.sweep {
            let of = sweep::Treatments {
                file: Some(path),
                list: &treatments,
            };
            t.sweeps(&of).map_err(|e| bad(&e.key, e.what))?;
        }
        Ok(Pipeline {
            name: self.name,
            seed: self.seed,
            runs: self.runs,
            traces: self.traces,
            post_traces: self.post_traces,
            tasks,
            evaluation: ev,
            neat: self.neat,
            novelty: self.novelty,
            setting,
            treatments,
            sweep: self.sweep,
        })
    }

    /// The tasks, resolved in file order (at least one): each a known task with at least
    /// one generation and one step.
    fn task_plans(&self, path: &Path) -> Result<Vec<TaskPlan>, PipelineError> {
        let bad = |key: &str, what: String| invalid(path, key, what);
        let mut tasks = Vec::new();
        for (name, spec) in &self.tasks {
            let task = Task::from_name(name).ok_or_else(|| {
                bad(
                    &format!("tasks.{name}"),
                    "unknown task: expected aggregation or resource-sharing".into(),
                )
            })?;
            if spec.generations == 0 {
                return Err(bad(
                    &format!("tasks.{name}.generations"),
                    "must be at least 1".into(),
                ));
            }
            if spec.steps == Some(0) {
                return Err(bad(
                    &format!("tasks.{name}.steps"),
                    "must be at least 1".into(),
                ));
            }
            tasks.push(TaskPlan {
                task,
                generations: spec.generations,
                steps: spec.steps.unwrap_or(self.evaluation.steps),
            });
        }
        if tasks.is_empty() {
            return Err(bad("tasks", "at least one task is needed".into()));
        }
        Ok(tasks)
    }

    /// The evaluation (every count at least 1), NEAT (a population of at least 2) and
    /// novelty parameters.
    fn check_parameters(&self, path: &Path) -> Result<(), PipelineError> {
        let bad = |key: &str, what: String| invalid(path, key, what);
        let ev = self.evaluation;
        for (key, v) in [
            ("evaluation.sims", ev.sims),
            ("evaluation.steps", ev.steps),
            ("evaluation.post_sims", ev.post_sims),
        ] {
            if v == 0 {
                return Err(bad(key, "must be at least 1".into()));
            }
        }
        if self.neat.population < 2 {
            return Err(bad(
                "neat.population",
                format!("{} is under 2", self.neat.population),
            ));
        }
        self.neat
            .validate()
            .map_err(|e| bad("neat", e.to_string()))?;
        self.novelty
            .validate()
            .map_err(|e| bad("novelty", e.to_string()))?;
        Ok(())
    }
}

/// The error of a pipeline file `path` at `key`.
fn invalid(path: &Path, key: &str, what: String) -> PipelineError {
    PipelineError::Invalid {
        path: path.to_path_buf(),
        key: key.to_string(),
        what,
    }
}

/// One run of an experiment.
#[derive(Clone, Debug)]
pub struct RunRef {
    /// Its spec.
    pub spec: RunSpec,
    /// Its directory, relative to the experiment directory.
    pub rel: String,
}

/// Every run of `p`, in pipeline order (task, treatment, run).
pub fn runs(p: &Pipeline) -> Vec<RunRef> {
    let mut out = Vec::new();
    for plan in &p.tasks {
        let task = &plan.task;
        for t in &p.treatments {
            for r in 0..p.runs {
                let spec = p
                    .run_spec(*task, &t.name, r)
                    .expect("runs of the pipeline exist");
                out.push(RunRef {
                    rel: format!("{}/{}/run-{r}", task.name(), t.name),
                    spec,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::{HammingParams, SmoothedStateCountParams};

    const GOOD: &str = r#"
name = "t"
seed = 1
runs = 2
traces = "every:5"
[tasks.aggregation]
generations = 3
[evaluation]
sims = 2
steps = 100
[neat]
population = 10
[treatments.SC]
measure = "state-count"
k = 2
[treatments.AS-10]
measure = "average-state"
windows = 10
[treatments.Fit]
measure = "fitness"
[treatments.H]
measure = "hamming"
threshold = 0.25
"#;

    fn parse(text: &str) -> Result<Pipeline, PipelineError> {
        Pipeline::parse(text, Path::new("p.toml"))
    }

    #[test]
    fn a_good_file_resolves() {
        let p = parse(GOOD).unwrap();
        assert_eq!(
            p.tasks,
            vec![TaskPlan {
                task: Task::Aggregation,
                generations: 3,
                steps: 100
            }]
        );
        assert_eq!(p.traces, KeepTraces::Every(5));
        let names: Vec<&str> = p.treatments.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, ["SC", "AS-10", "Fit", "H"]);
        assert!(p.treatments[2].measure.is_none());
        assert_eq!(
            p.treatments[3].measure,
            Some(Measure::Hamming(HammingParams {
                threshold: 0.25,
                stride: 10
            }))
        );
        assert_eq!(p.evaluation.post_sims, 50);
        assert_eq!(p.neat.population, 10);
        assert_eq!(p.hash(), parse(GOOD).unwrap().hash());
        let spec = p.run_spec(Task::Aggregation, "SC", 1).unwrap();
        assert_ne!(
            spec.hash(),
            p.run_spec(Task::Aggregation, "SC", 0).unwrap().hash()
        );
        assert!(
            p.run_spec(Task::Aggregation, "XX", 0)
                .unwrap_err()
                .contains("unknown treatment")
        );
        assert!(
            p.run_spec(Task::Aggregation, "SC", 2)
                .unwrap_err()
                .contains("out of range")
        );
        assert!(p.run_spec(Task::ResourceSharing, "SC", 0).is_err());
    }

    #[test]
    fn a_smoothed_state_count_treatment_resolves() {
        let text = GOOD.replace(
            "[treatments.Fit]",
            "[treatments.SSC]\nmeasure = \"smoothed-state-count\"\nradius = 3\n\
             filter_stage = \"per-sim\"\n[treatments.SSC-default]\n\
             measure = \"smoothed-state-count\"\n[treatments.Fit]",
        );
        let p = parse(&text).unwrap();
        let m = |name: &str| {
            p.treatments
                .iter()
                .find(|t| t.name == name)
                .unwrap()
                .measure
                .unwrap()
        };
        assert_eq!(
            m("SSC"),
            Measure::SmoothedStateCount(SmoothedStateCountParams {
                radius: 3,
                filter_stage: FilterStage::PerSim,
                ..SmoothedStateCountParams::default()
            })
        );
        assert_eq!(
            m("SSC-default"),
            Measure::SmoothedStateCount(SmoothedStateCountParams::default())
        );
    }

    #[test]
    fn bad_files_name_the_key() {
        let cases = [
            (GOOD.replace("runs = 2", "runs = 2\nbogus = 1"), "bogus"),
            (
                GOOD.replace("windows = 10", "windows = 7"),
                "treatments.AS-10.windows",
            ),
            (GOOD.replace("k = 2", "k = 1"), "treatments.SC"),
            (
                GOOD.replace("population = 10", "population = 1"),
                "neat.population",
            ),
            (
                GOOD.replace("[evaluation]", "[novelty]\nrho = 1.5\n[evaluation]"),
                "rho",
            ),
            (GOOD.replace("[novelty]", "") + "[novelty]\nk = 0\n", "k"),
            (
                GOOD.replace("[treatments.Fit]", "[treatments.SC]"),
                "duplicate",
            ),
            (GOOD.replace("\"every:5\"", "\"sometimes\""), "traces"),
            (
                GOOD.replace("measure = \"fitness\"", "measure = \"fitness\"\nk = 3"),
                "Fit.k",
            ),
            (GOOD.replace("steps = 100", "steps = 0"), "evaluation.steps"),
            (
                GOOD.replace("[tasks.aggregation]", "[tasks.foraging]"),
                "tasks.foraging",
            ),
            ("name = \"t\"\nseed = [".to_string(), "line"),
            (
                GOOD.replace("k = 2", "k = 2\nradius = 2"),
                "treatments.SC.radius",
            ),
            (
                GOOD.replace("windows = 10", "windows = 10\nradius = 1"),
                "treatments.AS-10.radius",
            ),
            (
                GOOD.replace(
                    "measure = \"state-count\"",
                    "measure = \"smoothed-state-count\"",
                )
                .replace("k = 2", "radius = 0"),
                "treatments.SC",
            ),
            (
                GOOD.replace(
                    "measure = \"state-count\"",
                    "measure = \"smoothed-state-count\"",
                )
                .replace("k = 2", "radius = 4"),
                "radius",
            ),
            (
                GOOD.replace(
                    "measure = \"state-count\"",
                    "measure = \"smoothed-state-count\"",
                )
                .replace("k = 2", "windows = 10"),
                "treatments.SC.windows",
            ),
            (
                GOOD.replace(
                    "measure = \"state-count\"",
                    "measure = \"smoothed-state-count\"",
                )
                .replace("k = 2", "sigma = 1"),
                "sigma",
            ),
            (
                GOOD.replace("threshold = 0.25", "threshold = 1.5"),
                "treatments.H.threshold",
            ),
            (
                GOOD.replace("threshold = 0.25", "stride = 0"),
                "treatments.H.stride",
            ),
            (
                GOOD.replace("threshold = 0.25", "windows = 10"),
                "treatments.H.windows",
            ),
            (GOOD.replace("threshold = 0.25", "bits = 10"), "bits"),
            (
                GOOD.replace("k = 2", "k = 2\nstride = 5"),
                "treatments.SC.stride",
            ),
        ];
        for (text, needle) in cases {
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains("p.toml") && e.contains(needle), "{needle}: {e}");
        }
    }

    #[test]
    fn every_measure_takes_its_keys_and_refuses_the_others() {
        // The key list is the struct's: a field added to `TreatmentSpec` must be added to
        // `given_keys` and to the table.
        let all = TreatmentSpec {
            measure: "state-count".into(),
            k: Some(3),
            filter: Some(0.01),
            filter_stage: Some(FilterStage::Merged),
            windows: Some(10),
            radius: Some(2),
            threshold: Some(0.5),
            stride: Some(10),
            ..TreatmentSpec::default()
        };
        let fields: Vec<String> = match toml::Value::try_from(&all).unwrap() {
            toml::Value::Table(t) => t.keys().filter(|k| *k != "measure").cloned().collect(),
            _ => unreachable!(),
        };
        let mut given: Vec<String> = all.given_keys().map(|(k, _)| k.to_string()).to_vec();
        assert!(all.given_keys().iter().all(|(_, g)| *g));
        given.sort();
        let mut fields = fields;
        fields.sort();
        assert_eq!(given, fields);
        let value = |k: &str| match k {
            "k" => "3",
            "filter" => "0.01",
            "filter_stage" => "\"per-sim\"",
            "windows" => "10",
            "radius" => "2",
            "threshold" => "0.5",
            "stride" => "5",
            _ => unreachable!("{k}"),
        };
        for (measure, keys) in treatment_measures() {
            for (k, _) in all.given_keys() {
                let text = GOOD.replace(
                    "[treatments.Fit]\nmeasure = \"fitness\"",
                    &format!(
                        "[treatments.Fit]\nmeasure = \"{measure}\"\n{k} = {}",
                        value(k)
                    ),
                );
                let r = parse(&text);
                if keys.contains(&k) {
                    assert!(r.is_ok(), "{measure} takes {k}: {:?}", r.err());
                } else {
                    let e = r.unwrap_err().to_string();
                    assert!(
                        e.contains(&format!("treatments.Fit.{k}"))
                            && e.contains(&format!("does not apply to measure `{measure}`")),
                        "{measure} refuses {k}: {e}"
                    );
                }
            }
        }
        let e = parse(&GOOD.replace("\"fitness\"", "\"novelty\""))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("treatments.Fit.measure") && e.contains("hamming, fitness"),
            "{e}"
        );
    }
}
