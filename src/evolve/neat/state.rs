//! The NEAT state of a run between generations ([`NeatState`]).

use serde::{Deserialize, Serialize};

use super::{Flavour, GenomeId, Individual, InnovationTracker, NeatParams, Species, neat4j};

/// The NEAT state of a run between generations; serialise it to resume a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeatState {
    pub(super) generation: u32,
    pub(super) threshold: f64,
    pub(super) next_genome: u32,
    pub(super) next_species: u32,
    pub(super) species: Vec<Species>,
    pub(super) innovations: InnovationTracker,
    /// Flavour `neat4j`: the best score ever and the species it was in (absent, and not
    /// written, otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) champion: Option<neat4j::Champion>,
}

impl NeatState {
    /// The state before the first call of [`reproduce`](fn@super::reproduce) on `initial`
    /// (generation 0).
    pub fn new(initial: &[Individual], params: &NeatParams) -> NeatState {
        NeatState {
            generation: 0,
            threshold: match params.flavour {
                Flavour::Stanley => params.initial_threshold,
                Flavour::Neat4j => params.neat4j.initial_threshold,
            },
            next_genome: initial.iter().map(|i| i.id.0 + 1).max().unwrap_or(0),
            next_species: 0,
            species: Vec::new(),
            innovations: InnovationTracker::from_genomes(initial.iter().map(|i| &i.genome)),
            champion: None,
        }
    }

    /// The generation the next call of [`reproduce`](fn@super::reproduce) takes.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The compatibility threshold the next speciation uses.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The living species, by id.
    pub fn species(&self) -> &[Species] {
        &self.species
    }

    /// The innovation records.
    pub fn innovations(&self) -> &InnovationTracker {
        &self.innovations
    }

    /// The id the next new genome gets.
    pub fn next_genome(&self) -> GenomeId {
        GenomeId(self.next_genome)
    }

    /// Hands out the next genome id.
    pub(super) fn take_genome_id(&mut self) -> GenomeId {
        let id = GenomeId(self.next_genome);
        self.next_genome = id.0.checked_add(1).expect("genome ids exhausted");
        id
    }
}
