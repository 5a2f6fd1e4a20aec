//! What one evolution run is: its spec ([`RunSpec`]: task, treatment, seeds, the NEAT,
//! novelty and evaluation parameters, the setting) and the parts of it a pipeline file
//! also names. The evolution stage needs nothing else; pipelines
//! ([`crate::pipeline`]) resolve into run specs.

use serde::{Deserialize, Serialize};

use crate::characterise::{ExternalMeasure, Measure};
use crate::evolve::combine::Combine;
use crate::evolve::neat::NeatParams;
use crate::evolve::novelty::NoveltyParams;
use crate::model::task::Task;

/// Which traces of the evaluated population a run keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum KeepTraces {
    /// None (post-evaluation traces of champions are always kept).
    None,
    /// Every generation's.
    All,
    /// Those of generations divisible by N.
    Every(u32),
}

impl KeepTraces {
    /// Every generation's: the default of `post_traces`.
    pub fn all() -> KeepTraces {
        KeepTraces::All
    }

    /// Whether this is [`KeepTraces::All`] (the default of `post_traces`, left out of
    /// serialised specs so that they keep their hash).
    pub fn is_all(&self) -> bool {
        *self == KeepTraces::All
    }

    /// Whether generation `g`'s traces are kept.
    pub fn keeps(self, g: u32) -> bool {
        match self {
            KeepTraces::None => false,
            KeepTraces::All => true,
            KeepTraces::Every(n) => g.is_multiple_of(n),
        }
    }
}

impl TryFrom<String> for KeepTraces {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        match s.as_str() {
            "none" => Ok(KeepTraces::None),
            "all" => Ok(KeepTraces::All),
            _ => s
                .strip_prefix("every:")
                .and_then(|n| n.parse::<u32>().ok())
                .filter(|&n| n > 0)
                .map(KeepTraces::Every)
                .ok_or_else(|| format!("`{s}`: expected none, all or every:N with N ≥ 1")),
        }
    }
}

impl From<KeepTraces> for String {
    fn from(k: KeepTraces) -> String {
        match k {
            KeepTraces::None => "none".into(),
            KeepTraces::All => "all".into(),
            KeepTraces::Every(n) => format!("every:{n}"),
        }
    }
}

/// Evaluation protocol (DESIGN section 9).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationParams {
    /// Simulations per individual (on conditions shared by the generation, or drawn per
    /// individual: `conditions`). Default 10.
    pub sims: u32,
    /// Control steps per simulation (0.1 s each). Default 2500.
    pub steps: u32,
    /// Post-evaluation simulations of each generation's best, on fixed conditions.
    /// Default 50.
    pub post_sims: u32,
    /// Whose conditions the `sims` simulations of a generation run on. Default `shared`.
    /// Left out of the serialised spec when it is the default, so the pipelines and runs
    /// written before it existed keep their hashes.
    #[serde(skip_serializing_if = "crate::model::setting::is_default")]
    pub conditions: Conditions,
}

/// Where the evaluation conditions of a generation come from (`[evaluation] conditions`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Conditions {
    /// Every individual of a generation is evaluated on the same `sims` conditions
    /// (DESIGN section 9: a paired comparison within the generation, and across
    /// treatments of one run index).
    #[default]
    Shared,
    /// Each individual draws its own `sims` conditions, from a stream keyed by (seed,
    /// task, run, generation, simulation, the individual's genome id), as the authors'
    /// code draws fresh (unseeded) placements for every evaluation. Results stay
    /// byte-identical at any thread count.
    PerIndividual,
}

impl Default for EvaluationParams {
    fn default() -> Self {
        EvaluationParams {
            sims: 10,
            steps: crate::model::world::DEFAULT_STEPS,
            post_sims: 50,
            conditions: Conditions::Shared,
        }
    }
}

/// A treatment, resolved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Treatment {
    /// Its name.
    pub name: String,
    /// Its measure, or `None` for fitness-only and for an external measure.
    pub measure: Option<Measure>,
    /// How novelty and fitness make the score (default the blend, then not written, so
    /// that pipelines and runs written before it existed keep their hashes).
    #[serde(default, skip_serializing_if = "Combine::is_blend")]
    pub combine: Combine,
    /// Its external measure (`measure = "external"`), when it has one. Absent from the
    /// serialised form otherwise, so the treatments written before it existed keep their
    /// hashes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalMeasure>,
}

impl Treatment {
    /// Whether the treatment characterises its individuals (a measure or an external
    /// one), so novelty, the archive and the characterisation files apply.
    pub fn characterises(&self) -> bool {
        self.measure.is_some() || self.external.is_some()
    }

    /// The distance between its characterisations (`None` for fitness-only).
    pub fn distance(&self) -> Option<crate::characterise::DistanceKind> {
        match (&self.measure, &self.external) {
            (Some(m), _) => Some(m.distance()),
            (None, Some(e)) => Some(e.distance),
            (None, None) => None,
        }
    }

    /// The name of its measure (`fitness` for fitness-only, `external` for an external
    /// one).
    pub fn measure_name(&self) -> &'static str {
        match (&self.measure, &self.external) {
            (Some(m), _) => m.name(),
            (None, Some(_)) => ExternalMeasure::NAME,
            (None, None) => "fitness",
        }
    }
}

/// Everything that determines one run (task × treatment × run index); its hash
/// identifies the run directory's owner.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Experiment name.
    pub experiment: String,
    /// Hash of the whole validated pipeline.
    pub pipeline_hash: String,
    /// Task.
    pub task: Task,
    /// Generations.
    pub generations: u32,
    /// Treatment.
    pub treatment: Treatment,
    /// Run index.
    pub run: u32,
    /// Experiment seed.
    pub seed: u64,
    /// Traces kept.
    pub traces: KeepTraces,
    /// Post-evaluation traces of the champion kept (default every generation's); the
    /// last generation's are always kept.
    #[serde(
        default = "KeepTraces::all",
        skip_serializing_if = "KeepTraces::is_all"
    )]
    pub post_traces: KeepTraces,
    /// Evaluation protocol.
    pub evaluation: EvaluationParams,
    /// NEAT parameters.
    pub neat: NeatParams,
    /// Novelty parameters.
    pub novelty: NoveltyParams,
    /// The simulation setting (omitted when default).
    #[serde(default, skip_serializing_if = "crate::model::setting::is_default")]
    pub setting: crate::model::setting::Setting,
    /// Software version.
    pub software: String,
}

impl RunSpec {
    /// blake3 of the canonical JSON of the spec.
    pub fn hash(&self) -> String {
        blake3::hash(
            serde_json::to_string(self)
                .expect("spec serialises")
                .as_bytes(),
        )
        .to_hex()
        .to_string()
    }
}
