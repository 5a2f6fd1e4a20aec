//! The members of a population: ids ([`GenomeId`], [`SpeciesId`]), individuals
//! ([`Individual`]), the children of a reproduction ([`Child`], [`Origin`]), and a run's
//! initial population ([`initial_population`]).

use serde::{Deserialize, Serialize};

use super::{Flavour, NeatParams};
use crate::controller::genome::{Genome, InitialDraw};
use crate::model::task::Task;
use crate::rng::{Purpose, stream};

/// The id of one genome (individual) of a run, unique over the whole run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GenomeId(pub u32);

impl std::fmt::Display for GenomeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// The id of one species of a run, unique over the whole run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SpeciesId(pub u32);

impl std::fmt::Display for SpeciesId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// One member of a population: its id and genome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Individual {
    /// Run-wide id.
    pub id: GenomeId,
    /// The genome.
    pub genome: Genome,
}

/// How a child was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// Its species' champion, copied unchanged (not mutated).
    Champion,
    /// A mutated copy of one parent.
    Clone,
    /// Crossover of two parents, then mutated.
    Crossover,
}

/// One individual of the next generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Child {
    /// Its new run-wide id.
    pub id: GenomeId,
    /// Its genome (passes [`Genome::validate`] whenever its parents do).
    pub genome: Genome,
    /// How it was made.
    pub origin: Origin,
    /// The parent of its species (the champion, the cloned parent, or the first parent of
    /// a crossover).
    pub parent: GenomeId,
    /// The second parent of a crossover.
    pub mate: Option<GenomeId>,
    /// The species of `parent`, which allotted this child.
    pub species: SpeciesId,
}

impl Child {
    /// The child as a member of the next population.
    pub fn individual(&self) -> Individual {
        Individual {
            id: self.id,
            genome: self.genome.clone(),
        }
    }
}

/// The initial population of one run: `params.population` fully connected genomes, ids
/// 0.., genome `i` drawn from `stream(seed, Genome, [run, i])` (weights then biases, each
/// uniform in ±`initial_weight`). It does not depend on the treatment, so run `run` of
/// every treatment starts from the same population (DESIGN section 10).
///
/// Flavour `neat4j`: [`Genome::initial_neat4j`] from the same stream, weights uniform in
/// ±`initial_weight`, output biases −U[0, `neat4j.initial_bias`), output activation
/// factors uniform in ±`neat4j.initial_factor`.
pub fn initial_population(task: Task, params: &NeatParams, seed: u64, run: u64) -> Vec<Individual> {
    let w = params.initial_weight;
    let (b, f) = (params.neat4j.initial_bias, params.neat4j.initial_factor);
    (0..params.population)
        .map(|i| {
            let mut rng = stream(seed, Purpose::Genome, &[run, i as u64]);
            let genome = match params.flavour {
                Flavour::Stanley => Genome::initial(task, &mut || rng.uniform(-w, w)),
                Flavour::Neat4j => Genome::initial_neat4j(task, &mut |d| match d {
                    InitialDraw::Weight => rng.uniform(-w, w),
                    InitialDraw::Bias => -rng.uniform(0.0, b),
                    InitialDraw::Factor => rng.uniform(-f, f),
                }),
            };
            Individual {
                id: GenomeId(i),
                genome,
            }
        })
        .collect()
}
