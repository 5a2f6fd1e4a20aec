//! NEAT: mutation, crossover, speciation and reproduction (DESIGN section 8).
//!
//! The entry point is [`reproduce`]: it takes one evaluated generation (genomes and their
//! scores), speciates it, allocates offspring to species and breeds the next generation.
//! Everything that must survive between generations (species, the adaptive threshold,
//! innovation records, id counters) lives in [`NeatState`], which serialises, so a run can
//! be stopped after any generation and resumed with identical results.
//!
//! Parameters not stated in DESIGN follow Stanley & Miikkulainen (2002); the choices made
//! where both are silent are listed in each item's documentation and in [`NeatParams`].
//!
//! Determinism: all randomness comes from the one [`Stream`] passed in, consumed in a fixed
//! order (species by id, children in order, genes by innovation, nodes by id); no hash-map
//! iteration order is used anywhere.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::controller::genome::{Genome, InitialDraw, LinkGene, NodeGene, NodeKind};
use crate::model::task::Task;
use crate::rng::{Purpose, Stream, stream};

pub mod neat4j;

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

/// Errors of the NEAT stage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NeatError {
    /// A NEAT parameter is out of range.
    #[error("NEAT parameter `{key}`: {what}")]
    Param {
        /// The parameter's key, as written in the pipeline file.
        key: &'static str,
        /// What is wrong with its value.
        what: String,
    },
    /// The population to reproduce is empty.
    #[error("cannot reproduce an empty population")]
    EmptyPopulation,
    /// Scores and population differ in length.
    #[error("{scores} scores for a population of {population}")]
    ScoreCount {
        /// Number of scores given.
        scores: usize,
        /// Number of individuals given.
        population: usize,
    },
    /// A score is negative or not finite (fitness sharing needs scores ≥ 0).
    #[error(
        "score of genome {id} (population index {index}) is {score}, expected a finite value ≥ 0"
    )]
    BadScore {
        /// Position in the population.
        index: usize,
        /// The individual's id.
        id: GenomeId,
        /// The offending score.
        score: f64,
    },
}

/// NEAT parameters (the `[neat]` table of a pipeline file). Defaults are DESIGN section 8's
/// values; those DESIGN does not state follow Stanley & Miikkulainen (2002).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NeatParams {
    /// Number of individuals per generation; at least 2. Default 200.
    pub population: u32,
    /// Initial-population link weights and output biases are uniform in
    /// [−`initial_weight`, `initial_weight`). Default 1.0.
    pub initial_weight: f64,
    /// Probability that a child (other than a kept champion) is made by crossover rather
    /// than cloned. Default 0.25.
    pub crossover_rate: f64,
    /// Probability that a crossover takes its second parent from another species.
    /// Default 0.001.
    pub interspecies_rate: f64,
    /// Probability that a gene disabled in either parent is disabled in the child
    /// (Stanley & Miikkulainen). Default 0.75.
    pub disabled_inheritance: f64,
    /// Per-link probability of a weight perturbation. Default 0.10.
    pub weight_mutation_rate: f64,
    /// A perturbation adds a value uniform in [−`weight_perturbation`,
    /// `weight_perturbation`). Default 0.5.
    pub weight_perturbation: f64,
    /// Per-node (hidden and output) probability of a bias perturbation. Default 0.3.
    pub bias_mutation_rate: f64,
    /// A bias perturbation adds a value uniform in [−`bias_perturbation`,
    /// `bias_perturbation`). Default 0.1.
    pub bias_perturbation: f64,
    /// Per-child probability of adding one link (recurrent and self links allowed).
    /// Default 0.05.
    pub add_link_rate: f64,
    /// A new link's weight is uniform in [−`new_link_weight`, `new_link_weight`).
    /// Default 1.0.
    pub new_link_weight: f64,
    /// Per-child probability of splitting one enabled link with a new hidden node.
    /// Default 0.03.
    pub add_node_rate: f64,
    /// Coefficient of the excess genes in the compatibility distance. Default 1.0.
    pub excess_coefficient: f64,
    /// Coefficient of the disjoint genes in the compatibility distance. Default 1.0.
    pub disjoint_coefficient: f64,
    /// Coefficient of the mean weight difference of matching genes. Default 0.4.
    pub weight_coefficient: f64,
    /// Compatibility threshold of the first generation. Default 0.3, not Stanley &
    /// Miikkulainen's 3.0, which suits their δ without the 1/N normalisation: here the
    /// initial genomes are about 0.27 apart (0.4 × the mean |Δw| of U[−1, 1] weights), so
    /// 3.0 would keep one species for the ~28 generations the threshold takes to come down.
    pub initial_threshold: f64,
    /// The threshold moves by this much per generation toward `target_species`.
    /// Default 0.1.
    pub threshold_step: f64,
    /// The threshold never drops below this. Default 0.1.
    pub threshold_floor: f64,
    /// Number of species the adaptive threshold aims at; at least 1. Default 10.
    pub target_species: u32,
    /// Fraction of a species (best first, rounded up, at least one) allowed to reproduce.
    /// Default 0.2.
    pub survival_fraction: f64,
    /// A species with at least this many members keeps its champion unchanged.
    /// Default 5.
    pub elite_min_size: u32,
    /// A species whose best score has not improved for this many generations gets no
    /// offspring, unless it holds the population's best; at least 1. Default 15.
    /// (Flavour `neat4j`: NEAT4J's `SPECIE.FITNESS.MAX`, see [`reproduce`].)
    pub stagnation: u32,
    /// Which NEAT: `"stanley"` (the default, DESIGN section 8) or `"neat4j"` (the
    /// authors' NEAT4J code, `docs/neat4j.md`). Not written when `stanley`.
    #[serde(skip_serializing_if = "Flavour::is_stanley")]
    pub flavour: Flavour,
    /// The `[neat.neat4j]` table: parameters only the `neat4j` flavour uses. Not written
    /// when all are at their defaults.
    #[serde(skip_serializing_if = "Neat4jParams::is_default")]
    pub neat4j: Neat4jParams,
}

/// The NEAT variant of a run (`flavour` in `[neat]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// NEAT as in DESIGN section 8 and Stanley & Miikkulainen (2002).
    #[default]
    Stanley,
    /// NEAT as in the authors' NEAT4J code (see `docs/neat4j.md`).
    Neat4j,
}

impl Flavour {
    /// Whether this is the default flavour (used to leave it out of the serialised form).
    pub fn is_stanley(&self) -> bool {
        *self == Flavour::Stanley
    }
}

/// Parameters of the `neat4j` flavour (`[neat.neat4j]`). Defaults are NEAT4J's
/// `baseNEATConfig.ga` values as used by the paper.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Neat4jParams {
    /// Compatibility threshold of the first generation (`COMPATABILITY.THRESHOLD`).
    /// Default 0.5; finite, ≥ 0.
    pub initial_threshold: f64,
    /// Individuals drawn (with replacement) per tournament; the fittest is a parent
    /// (`TournamentSelector`). Default 2; at least 1.
    pub tournament_size: u32,
    /// A species older than this many generations of breeding (`SPECIE.AGE.THRESHOLD`)
    /// has its scores multiplied by `age_penalty`. Default 80.
    pub age_threshold: u32,
    /// Score multiplier of old species (`SPECIE.OLD.PENALTY`). Default 0.7; finite, ≥ 0.
    pub age_penalty: f64,
    /// A species younger than this many generations of breeding
    /// (`SPECIE.YOUTH.THRESHOLD`) has its scores multiplied by `youth_boost`. Default 10.
    pub youth_threshold: u32,
    /// Score multiplier of young species (`SPECIE.YOUTH.BOOST`). Default 1.2; finite, ≥ 0.
    pub youth_boost: f64,
    /// Per-output-node probability of perturbing its activation factor (NEAT4J uses
    /// `PROBABILITY.MUTATION`, the weight rate: the paper's 0.1). Default 0.1.
    pub factor_mutation_rate: f64,
    /// A factor perturbation adds a value uniform in [−`factor_perturbation`,
    /// `factor_perturbation`) (NEAT4J: `MAX.PERTURB`). Default 0.5; finite, ≥ 0.
    pub factor_perturbation: f64,
    /// Initial output biases are −U[0, `initial_bias`) (NEAT4J subtracts a bias drawn in
    /// U[0, 1)). Default 1.0; finite, ≥ 0.
    pub initial_bias: f64,
    /// Initial output activation factors are uniform in [−`initial_factor`,
    /// `initial_factor`). Default 1.0; finite, ≥ 0.
    pub initial_factor: f64,
    /// A new hidden node's bias is uniform in [−`hidden_bias`, `hidden_bias`).
    /// Default 1.0; finite, ≥ 0.
    pub hidden_bias: f64,
    /// Attempts of an add-link mutation to draw an absent (source, target) pair
    /// (`MAX_LINK_ATTEMPTS`). Default 5; at least 1.
    pub link_attempts: u32,
}

impl Default for Neat4jParams {
    fn default() -> Self {
        Neat4jParams {
            initial_threshold: 0.5,
            tournament_size: 2,
            age_threshold: 80,
            age_penalty: 0.7,
            youth_threshold: 10,
            youth_boost: 1.2,
            factor_mutation_rate: 0.1,
            factor_perturbation: 0.5,
            initial_bias: 1.0,
            initial_factor: 1.0,
            hidden_bias: 1.0,
            link_attempts: 5,
        }
    }
}

impl Neat4jParams {
    /// Whether every parameter is at its default (used to leave the table out of the
    /// serialised form).
    pub fn is_default(&self) -> bool {
        *self == Neat4jParams::default()
    }

    /// The score multiplier of a species that has bred `age` times: `age_penalty` when
    /// `age > age_threshold`, else `youth_boost` when `age < youth_threshold`, else 1
    /// (`NEATSpecie.adjustFitness`).
    pub fn age_factor(&self, age: u32) -> f64 {
        if age > self.age_threshold {
            self.age_penalty
        } else if age < self.youth_threshold {
            self.youth_boost
        } else {
            1.0
        }
    }
}

impl Default for NeatParams {
    fn default() -> Self {
        NeatParams {
            population: 200,
            initial_weight: 1.0,
            crossover_rate: 0.25,
            interspecies_rate: 0.001,
            disabled_inheritance: 0.75,
            weight_mutation_rate: 0.10,
            weight_perturbation: 0.5,
            bias_mutation_rate: 0.3,
            bias_perturbation: 0.1,
            add_link_rate: 0.05,
            new_link_weight: 1.0,
            add_node_rate: 0.03,
            excess_coefficient: 1.0,
            disjoint_coefficient: 1.0,
            weight_coefficient: 0.4,
            initial_threshold: 0.3,
            threshold_step: 0.1,
            threshold_floor: 0.1,
            target_species: 10,
            survival_fraction: 0.2,
            elite_min_size: 5,
            stagnation: 15,
            flavour: Flavour::Stanley,
            neat4j: Neat4jParams::default(),
        }
    }
}

impl NeatParams {
    /// Checks every parameter's range; the error names the first key at fault.
    pub fn validate(&self) -> Result<(), NeatError> {
        let err = |key, what: String| Err(NeatError::Param { key, what });
        if self.population < 2 {
            return err("population", format!("{} is under 2", self.population));
        }
        for (key, v) in [
            ("crossover_rate", self.crossover_rate),
            ("interspecies_rate", self.interspecies_rate),
            ("disabled_inheritance", self.disabled_inheritance),
            ("weight_mutation_rate", self.weight_mutation_rate),
            ("bias_mutation_rate", self.bias_mutation_rate),
            ("add_link_rate", self.add_link_rate),
            ("add_node_rate", self.add_node_rate),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return err(key, format!("{v} is not a probability in [0, 1]"));
            }
        }
        for (key, v) in [
            ("initial_weight", self.initial_weight),
            ("weight_perturbation", self.weight_perturbation),
            ("bias_perturbation", self.bias_perturbation),
            ("new_link_weight", self.new_link_weight),
            ("excess_coefficient", self.excess_coefficient),
            ("disjoint_coefficient", self.disjoint_coefficient),
            ("weight_coefficient", self.weight_coefficient),
            ("threshold_step", self.threshold_step),
            ("threshold_floor", self.threshold_floor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(key, format!("{v} is not a finite value ≥ 0"));
            }
        }
        if !(self.initial_threshold.is_finite() && self.initial_threshold >= self.threshold_floor) {
            return err(
                "initial_threshold",
                format!(
                    "{} is not a finite value ≥ threshold_floor ({})",
                    self.initial_threshold, self.threshold_floor
                ),
            );
        }
        if self.target_species < 1 {
            return err("target_species", "0 is under 1".into());
        }
        if !(self.survival_fraction > 0.0 && self.survival_fraction <= 1.0) {
            return err(
                "survival_fraction",
                format!("{} is not in (0, 1]", self.survival_fraction),
            );
        }
        if self.stagnation < 1 {
            return err("stagnation", "0 is under 1".into());
        }
        match self.flavour {
            Flavour::Stanley => {
                if !self.neat4j.is_default() {
                    return err(
                        "neat4j",
                        "is set but only used with flavour = \"neat4j\"".into(),
                    );
                }
            }
            Flavour::Neat4j => self.validate_neat4j()?,
        }
        Ok(())
    }

    fn validate_neat4j(&self) -> Result<(), NeatError> {
        let err = |key, what: String| Err(NeatError::Param { key, what });
        let d = NeatParams::default();
        for (key, unused) in [
            (
                "interspecies_rate",
                self.interspecies_rate != d.interspecies_rate,
            ),
            (
                "disabled_inheritance",
                self.disabled_inheritance != d.disabled_inheritance,
            ),
            ("elite_min_size", self.elite_min_size != d.elite_min_size),
            ("threshold_floor", self.threshold_floor != d.threshold_floor),
            (
                "initial_threshold",
                self.initial_threshold != d.initial_threshold,
            ),
        ] {
            if unused {
                return err(
                    key,
                    "is not used by flavour \"neat4j\" (see docs/neat4j.md; the initial \
                     threshold is neat4j.initial_threshold)"
                        .into(),
                );
            }
        }
        let q = &self.neat4j;
        if !(0.0..=1.0).contains(&q.factor_mutation_rate) {
            return err(
                "neat4j.factor_mutation_rate",
                format!("{} is not a probability in [0, 1]", q.factor_mutation_rate),
            );
        }
        for (key, v) in [
            ("neat4j.initial_threshold", q.initial_threshold),
            ("neat4j.age_penalty", q.age_penalty),
            ("neat4j.youth_boost", q.youth_boost),
            ("neat4j.factor_perturbation", q.factor_perturbation),
            ("neat4j.initial_bias", q.initial_bias),
            ("neat4j.initial_factor", q.initial_factor),
            ("neat4j.hidden_bias", q.hidden_bias),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(key, format!("{v} is not a finite value ≥ 0"));
            }
        }
        for (key, v) in [
            ("neat4j.tournament_size", q.tournament_size),
            ("neat4j.link_attempts", q.link_attempts),
        ] {
            if v < 1 {
                return err(key, "0 is under 1".into());
            }
        }
        Ok(())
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

/// The innovation number given to a new link (source, target) in the current generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInnovation {
    /// Source node id.
    pub source: u32,
    /// Target node id.
    pub target: u32,
    /// The innovation number.
    pub innovation: u32,
}

/// What splitting one link made in the current generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Split {
    /// Innovation number of the link that was split.
    pub link: u32,
    /// Id of the new hidden node.
    pub node: u32,
    /// Innovation number of the link source → new node (weight 1).
    pub in_link: u32,
    /// Innovation number of the link new node → target (the old weight).
    pub out_link: u32,
}

/// Global innovation numbers and node ids of one run.
///
/// Numbers are handed out from run-wide counters; within one generation the same
/// structural mutation (add-link with the same source and target; add-node splitting the
/// same link) gets the same numbers, in a later generation new ones. So an innovation
/// number always stands for one (source, target) pair, and a node id for one split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InnovationTracker {
    generation: u32,
    next_innovation: u32,
    next_node: u32,
    /// This generation's new links, sorted by (source, target).
    links: Vec<LinkInnovation>,
    /// This generation's splits, sorted by the split link's innovation.
    splits: Vec<Split>,
}

impl InnovationTracker {
    /// A tracker whose next numbers follow everything in `genomes` (generation 0).
    pub fn from_genomes<'a>(genomes: impl IntoIterator<Item = &'a Genome>) -> Self {
        let (mut next_innovation, mut next_node) = (0u32, 0u32);
        for g in genomes {
            for l in &g.links {
                next_innovation = next_innovation.max(l.innovation + 1);
            }
            for n in &g.nodes {
                next_node = next_node.max(n.id + 1);
            }
        }
        InnovationTracker {
            generation: 0,
            next_innovation,
            next_node,
            links: Vec::new(),
            splits: Vec::new(),
        }
    }

    /// The generation whose mutations are being recorded.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The next unused innovation number.
    pub fn next_innovation(&self) -> u32 {
        self.next_innovation
    }

    /// The next unused node id.
    pub fn next_node(&self) -> u32 {
        self.next_node
    }

    /// Starts recording `generation`'s mutations; a different generation forgets the
    /// previous one's records (its numbers stay used).
    pub fn begin_generation(&mut self, generation: u32) {
        if generation != self.generation {
            self.generation = generation;
            self.links.clear();
            self.splits.clear();
        }
    }

    fn fresh_innovation(&mut self) -> u32 {
        let i = self.next_innovation;
        self.next_innovation = i.checked_add(1).expect("innovation numbers exhausted");
        i
    }

    fn record_link(&mut self, source: u32, target: u32, innovation: u32) {
        if let Err(at) = self
            .links
            .binary_search_by_key(&(source, target), |r| (r.source, r.target))
        {
            self.links.insert(
                at,
                LinkInnovation {
                    source,
                    target,
                    innovation,
                },
            );
        }
    }

    /// The innovation number of a new link source → target in this generation.
    pub fn link(&mut self, source: u32, target: u32) -> u32 {
        match self
            .links
            .binary_search_by_key(&(source, target), |r| (r.source, r.target))
        {
            Ok(i) => self.links[i].innovation,
            Err(_) => {
                let innovation = self.fresh_innovation();
                self.record_link(source, target, innovation);
                innovation
            }
        }
    }

    /// The node and link numbers of splitting `link` in this generation.
    pub fn split(&mut self, link: &LinkGene) -> Split {
        match self
            .splits
            .binary_search_by_key(&link.innovation, |s| s.link)
        {
            Ok(i) => self.splits[i],
            Err(at) => {
                let node = self.next_node;
                self.next_node = node.checked_add(1).expect("node ids exhausted");
                let in_link = self.fresh_innovation();
                let out_link = self.fresh_innovation();
                let s = Split {
                    link: link.innovation,
                    node,
                    in_link,
                    out_link,
                };
                self.splits.insert(at, s);
                self.record_link(link.source, node, in_link);
                self.record_link(node, link.target, out_link);
                s
            }
        }
    }
}

/// One species, as carried from one generation to the next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Species {
    /// Run-wide id.
    pub id: SpeciesId,
    /// The genome the next generation is compared with (a random member of the last
    /// generation, as in Stanley & Miikkulainen).
    pub representative: Genome,
    /// Generation in which the species appeared.
    pub created: u32,
    /// Its best score so far.
    pub best_score: f64,
    /// Last generation in which `best_score` rose.
    pub last_improved: u32,
    /// What the `neat4j` flavour keeps of a species (absent, and not written, otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub neat4j: Option<neat4j::SpeciesState>,
}

/// The NEAT state of a run between generations; serialise it to resume a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeatState {
    generation: u32,
    threshold: f64,
    next_genome: u32,
    next_species: u32,
    species: Vec<Species>,
    innovations: InnovationTracker,
    /// Flavour `neat4j`: the best score ever and the species it was in (absent, and not
    /// written, otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    champion: Option<neat4j::Champion>,
}

impl NeatState {
    /// The state before the first call of [`reproduce`] on `initial` (generation 0).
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

    /// The generation the next call of [`reproduce`] takes.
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

    fn take_genome_id(&mut self) -> GenomeId {
        let id = GenomeId(self.next_genome);
        self.next_genome = id.0.checked_add(1).expect("genome ids exhausted");
        id
    }
}

/// What one species did in one generation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeciesSummary {
    /// The species.
    pub id: SpeciesId,
    /// Members in the generation.
    pub size: u32,
    /// Children allotted.
    pub offspring: u32,
    /// The best score of its members in this generation.
    pub best_score: f64,
    /// Whether it had not improved for `stagnation` generations.
    pub stagnant: bool,
}

/// The result of one generation's reproduction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reproduction {
    /// The species of each individual of the reproduced population, in its order.
    pub species: Vec<SpeciesId>,
    /// The species of that generation, by id.
    pub summary: Vec<SpeciesSummary>,
    /// The next generation: species by id, each species' champion (when kept) first.
    pub children: Vec<Child>,
}

/// Compatibility distance δ = c₁·E/N + c₂·D/N + c₃·W̄ over link genes aligned by
/// innovation: E excess and D disjoint genes, W̄ the mean absolute weight difference of
/// matching genes (0 when none), N the link count of the larger genome (δ = 0 when both
/// have none). Enabled and disabled genes count alike; biases do not count.
pub fn compatibility(a: &Genome, b: &Genome, params: &NeatParams) -> f64 {
    let sorted = |g: &Genome| {
        let mut v: Vec<(u32, f64)> = g.links.iter().map(|l| (l.innovation, l.weight)).collect();
        v.sort_by_key(|x| x.0);
        v
    };
    let (la, lb) = (sorted(a), sorted(b));
    let n = la.len().max(lb.len());
    if n == 0 {
        return 0.0;
    }
    let (mut i, mut j) = (0, 0);
    let (mut matching, mut disjoint, mut wsum) = (0usize, 0usize, 0.0f64);
    while i < la.len() && j < lb.len() {
        match la[i].0.cmp(&lb[j].0) {
            std::cmp::Ordering::Equal => {
                matching += 1;
                wsum += (la[i].1 - lb[j].1).abs();
                i += 1;
                j += 1;
            }
            std::cmp::Ordering::Less => {
                disjoint += 1;
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                disjoint += 1;
                j += 1;
            }
        }
    }
    let excess = (la.len() - i) + (lb.len() - j);
    let w_bar = if matching > 0 {
        wsum / matching as f64
    } else {
        0.0
    };
    let n = n as f64;
    params.excess_coefficient * excess as f64 / n
        + params.disjoint_coefficient * disjoint as f64 / n
        + params.weight_coefficient * w_bar
}

/// Crossover aligned by innovation. `fitter` is the fitter parent: the child has exactly
/// its link and node genes; a gene the other parent also has (matching) takes its weight,
/// or bias, from either parent with equal chance. A link disabled in either parent is
/// disabled in the child with probability `disabled_inheritance`, else enabled.
///
/// Draws, in order: per link of `fitter` by innovation, one draw when matching, one more
/// when disabled in a parent; then per hidden or output node of `fitter` by id that the
/// other parent has, one draw.
pub fn crossover(fitter: &Genome, other: &Genome, params: &NeatParams, rng: &mut Stream) -> Genome {
    let other_links: BTreeMap<u32, &LinkGene> =
        other.links.iter().map(|l| (l.innovation, l)).collect();
    let other_nodes: BTreeMap<u32, &NodeGene> = other.nodes.iter().map(|n| (n.id, n)).collect();
    let mut links: Vec<&LinkGene> = fitter.links.iter().collect();
    links.sort_by_key(|l| l.innovation);
    let links = links
        .into_iter()
        .map(|f| {
            let (mut gene, disabled) = match other_links.get(&f.innovation) {
                Some(&o) => {
                    let pick = if rng.chance(0.5) { f } else { o };
                    (pick.clone(), !f.enabled || !o.enabled)
                }
                None => (f.clone(), !f.enabled),
            };
            if disabled {
                gene.enabled = !rng.chance(params.disabled_inheritance);
            }
            gene
        })
        .collect();
    let mut nodes: Vec<NodeGene> = fitter.nodes.clone();
    nodes.sort_by_key(|n| n.id);
    for n in &mut nodes {
        if n.kind == NodeKind::Input {
            continue;
        }
        if let Some(o) = other_nodes.get(&n.id)
            && !rng.chance(0.5)
        {
            n.bias = o.bias;
        }
    }
    Genome {
        format: fitter.format.clone(),
        nodes,
        links,
    }
}

/// Mutates a genome in place, recording structural innovations in `tracker`.
///
/// In order: each link (by innovation) has its weight perturbed with probability
/// `weight_mutation_rate`; each hidden or output node (by id) its bias with probability
/// `bias_mutation_rate`; then with probability `add_link_rate` one link is added, and with
/// probability `add_node_rate` one enabled link is split. Links end sorted by innovation,
/// nodes by id.
pub fn mutate(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) {
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
    for l in &mut g.links {
        if rng.chance(params.weight_mutation_rate) {
            l.weight += rng.uniform(-params.weight_perturbation, params.weight_perturbation);
        }
    }
    for n in &mut g.nodes {
        if n.kind != NodeKind::Input && rng.chance(params.bias_mutation_rate) {
            n.bias += rng.uniform(-params.bias_perturbation, params.bias_perturbation);
        }
    }
    if rng.chance(params.add_link_rate) {
        add_link(g, tracker, params, rng);
    }
    if rng.chance(params.add_node_rate) {
        add_node(g, tracker, rng);
    }
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
}

/// Adds one link chosen uniformly among the absent (source, target) pairs, source any
/// node, target a hidden or output node (so recurrent and self links are allowed), with a
/// weight uniform in ±`new_link_weight`. Returns false, drawing nothing more, when every
/// pair is already linked (enabled or not).
pub fn add_link(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) -> bool {
    let present: BTreeSet<(u32, u32)> = g.links.iter().map(|l| (l.source, l.target)).collect();
    let sources: BTreeSet<u32> = g.nodes.iter().map(|n| n.id).collect();
    let targets: BTreeSet<u32> = g
        .nodes
        .iter()
        .filter(|n| n.kind != NodeKind::Input)
        .map(|n| n.id)
        .collect();
    let candidates = || {
        sources
            .iter()
            .flat_map(|&s| targets.iter().map(move |&t| (s, t)))
            .filter(|p| !present.contains(p))
    };
    let count = candidates().count();
    if count == 0 {
        return false;
    }
    let (source, target) = candidates()
        .nth(rng.below(count as u64) as usize)
        .expect("index below the count");
    let weight = rng.uniform(-params.new_link_weight, params.new_link_weight);
    g.links.push(LinkGene {
        innovation: tracker.link(source, target),
        source,
        target,
        weight,
        enabled: true,
    });
    true
}

/// Splits one enabled link, chosen uniformly in innovation order, with a new hidden node
/// (bias 0): source → node with weight 1, node → target with the old weight; the old link
/// is disabled. Returns false, drawing nothing, when no link is enabled.
pub fn add_node(g: &mut Genome, tracker: &mut InnovationTracker, rng: &mut Stream) -> bool {
    let enabled = enabled_in_innovation_order(g);
    if enabled.is_empty() {
        return false;
    }
    let at = enabled[rng.below(enabled.len() as u64) as usize];
    let old = g.links[at].clone();
    let split = tracker.split(&old);
    debug_assert!(
        g.nodes.iter().all(|n| n.id != split.node),
        "node split twice"
    );
    g.links[at].enabled = false;
    g.nodes.push(NodeGene {
        id: split.node,
        kind: NodeKind::Hidden,
        bias: 0.0,
        activation: None,
    });
    push_split_links(g, &split, &old);
    true
}

/// The indices of `g`'s enabled links, in innovation order: the candidates of an add-node
/// mutation, of which one is drawn uniformly.
pub(crate) fn enabled_in_innovation_order(g: &Genome) -> Vec<usize> {
    let mut enabled: Vec<usize> = (0..g.links.len()).filter(|&i| g.links[i].enabled).collect();
    enabled.sort_by_key(|&i| g.links[i].innovation);
    enabled
}

/// The two links of a split of `old`: source → new node with weight 1, then new node →
/// target with the old weight.
pub(crate) fn push_split_links(g: &mut Genome, split: &Split, old: &LinkGene) {
    g.links.push(LinkGene {
        innovation: split.in_link,
        source: old.source,
        target: split.node,
        weight: 1.0,
        enabled: true,
    });
    g.links.push(LinkGene {
        innovation: split.out_link,
        source: split.node,
        target: old.target,
        weight: old.weight,
        enabled: true,
    });
}

/// Splits `total` into integer parts proportional to `shares` by the largest remainder:
/// each part gets the floor of its quota, and the parts left go one each to the largest
/// fractional remainders, ties to the lower index. All-zero shares count as equal.
/// Shares must be finite and ≥ 0; the parts sum to `total`.
pub fn allocate(shares: &[f64], total: u32) -> Vec<u32> {
    if shares.is_empty() {
        return Vec::new();
    }
    let sum: f64 = shares.iter().sum();
    let quota: Vec<f64> = if sum > 0.0 {
        shares.iter().map(|&s| total as f64 * s / sum).collect()
    } else {
        vec![total as f64 / shares.len() as f64; shares.len()]
    };
    let mut parts: Vec<u32> = quota.iter().map(|&q| q.floor() as u32).collect();
    let mut order: Vec<usize> = (0..shares.len()).collect();
    order.sort_by(|&a, &b| {
        let (ra, rb) = (quota[a] - quota[a].floor(), quota[b] - quota[b].floor());
        rb.total_cmp(&ra).then(a.cmp(&b))
    });
    let given: u64 = parts.iter().map(|&p| p as u64).sum();
    if given <= total as u64 {
        for &i in order.iter().cycle().take((total as u64 - given) as usize) {
            parts[i] += 1;
        }
    } else {
        // Only reachable through rounding in the quotas: take back from the smallest
        // remainders.
        let mut excess = given - total as u64;
        for &i in order.iter().rev().cycle() {
            if excess == 0 {
                break;
            }
            if parts[i] > 0 {
                parts[i] -= 1;
                excess -= 1;
            }
        }
    }
    parts
}

/// Members of one species in this generation, best first.
struct Group {
    species: usize,
    /// Population indices by score descending, ties by index.
    ranked: Vec<usize>,
    /// How many of `ranked` may reproduce.
    pool: usize,
}

/// Speciates `pop` against the state's representatives: each individual, in order, joins
/// the first species (by id) whose representative is closer than the threshold, or founds
/// a new one that it represents for the rest of the pass. Empty species are dropped.
/// Returns each individual's position in `state.species`.
fn speciate(pop: &[Individual], state: &mut NeatState, params: &NeatParams) -> Vec<usize> {
    let mut reps: Vec<Genome> = state
        .species
        .iter()
        .map(|s| s.representative.clone())
        .collect();
    let mut assign = Vec::with_capacity(pop.len());
    for ind in pop {
        let found = reps
            .iter()
            .position(|r| compatibility(&ind.genome, r, params) < state.threshold);
        let k = match found {
            Some(k) => k,
            None => {
                let id = SpeciesId(state.next_species);
                state.next_species += 1;
                state.species.push(Species {
                    id,
                    representative: ind.genome.clone(),
                    created: state.generation,
                    best_score: f64::NEG_INFINITY,
                    last_improved: state.generation,
                    neat4j: None,
                });
                reps.push(ind.genome.clone());
                reps.len() - 1
            }
        };
        assign.push(k);
    }
    // Drop species nobody joined, renumbering positions.
    let mut used = vec![false; state.species.len()];
    for &k in &assign {
        used[k] = true;
    }
    let mut new_pos = vec![usize::MAX; used.len()];
    let mut kept = Vec::new();
    for (k, s) in std::mem::take(&mut state.species).into_iter().enumerate() {
        if used[k] {
            new_pos[k] = kept.len();
            kept.push(s);
        }
    }
    state.species = kept;
    assign.iter().map(|&k| new_pos[k]).collect()
}

/// Breeds the next generation from an evaluated one (DESIGN section 8).
///
/// Steps: speciate `pop` ([`compatibility`] below the threshold, against the previous
/// generation's representatives); update each species' best score; move the threshold by
/// `threshold_step` toward `target_species` (never below `threshold_floor`); pick new
/// representatives at random. Offspring go to species in proportion to the sum of their
/// members' shared scores (score / species size, i.e. the species' mean score), rounded by
/// [`allocate`]; a species that has not improved for `stagnation` generations gets none
/// unless it holds the population's best score (first index on ties). Within a species the
/// best `survival_fraction` reproduce; a species of at least `elite_min_size` first keeps
/// its champion unchanged; every other child is a crossover (probability `crossover_rate`,
/// the mate from another species with probability `interspecies_rate`) or a clone, then
/// [`mutate`]d. In a crossover the fitter parent is the higher score, then the one with
/// fewer links, then the first parent. Species that get no offspring go extinct.
///
/// Scores must be finite and ≥ 0, one per individual; `params` must have passed
/// [`NeatParams::validate`]. The result has exactly `params.population` children with
/// fresh ids. On an error nothing in `state` has changed.
///
/// With `params.flavour` [`Flavour::Neat4j`] the generation is bred by NEAT4J's rules
/// instead ([`neat4j`]; `docs/neat4j.md`): the same inputs, outputs and guarantees.
pub fn reproduce(
    pop: &[Individual],
    scores: &[f64],
    state: &mut NeatState,
    params: &NeatParams,
    rng: &mut Stream,
) -> Result<Reproduction, NeatError> {
    if pop.is_empty() {
        return Err(NeatError::EmptyPopulation);
    }
    if scores.len() != pop.len() {
        return Err(NeatError::ScoreCount {
            scores: scores.len(),
            population: pop.len(),
        });
    }
    if let Some(index) = scores.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(NeatError::BadScore {
            index,
            id: pop[index].id,
            score: scores[index],
        });
    }
    if params.flavour == Flavour::Neat4j {
        return Ok(neat4j::reproduce(pop, scores, state, params, rng));
    }
    let generation = state.generation;
    state.innovations.begin_generation(generation);

    // Speciation and species statistics.
    let assign = speciate(pop, state, params);
    let n_species = state.species.len();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_species];
    for (i, &k) in assign.iter().enumerate() {
        members[k].push(i);
    }
    let mut best_now = vec![f64::NEG_INFINITY; n_species];
    for (k, m) in members.iter().enumerate() {
        best_now[k] = m
            .iter()
            .map(|&i| scores[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let s = &mut state.species[k];
        if best_now[k] > s.best_score {
            s.best_score = best_now[k];
            s.last_improved = generation;
        }
    }
    if n_species < params.target_species as usize {
        state.threshold = (state.threshold - params.threshold_step).max(params.threshold_floor);
    } else if n_species > params.target_species as usize {
        state.threshold += params.threshold_step;
    }
    for (k, m) in members.iter().enumerate() {
        let pick = m[rng.below(m.len() as u64) as usize];
        state.species[k].representative = pop[pick].genome.clone();
    }

    // Offspring allocation.
    let best = (0..pop.len())
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(b.cmp(&a)))
        .expect("population is not empty");
    let stagnant: Vec<bool> = state
        .species
        .iter()
        .map(|s| generation.saturating_sub(s.last_improved) >= params.stagnation)
        .collect();
    let eligible: Vec<bool> = (0..n_species)
        .map(|k| !stagnant[k] || assign[best] == k)
        .collect();
    let mut shares: Vec<f64> = (0..n_species)
        .map(|k| {
            if eligible[k] {
                let n = members[k].len() as f64;
                members[k].iter().map(|&i| scores[i] / n).sum()
            } else {
                0.0
            }
        })
        .collect();
    if shares.iter().all(|&s| s == 0.0) {
        for (s, &e) in shares.iter_mut().zip(&eligible) {
            *s = if e { 1.0 } else { 0.0 };
        }
    }
    let counts = allocate(&shares, params.population);

    // Breeding pools.
    let groups: Vec<Group> = members
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let mut ranked = m.clone();
            ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            let pool = ((params.survival_fraction * ranked.len() as f64 - 1e-9).ceil() as usize)
                .clamp(1, ranked.len());
            Group {
                species: k,
                ranked,
                pool,
            }
        })
        .collect();

    let mut children = Vec::with_capacity(params.population as usize);
    for g in &groups {
        let count = counts[g.species];
        let species = state.species[g.species].id;
        let mut made = 0;
        if count > 0 && g.ranked.len() >= params.elite_min_size as usize {
            let champ = g.ranked[0];
            children.push(Child {
                id: state.take_genome_id(),
                genome: pop[champ].genome.clone(),
                origin: Origin::Champion,
                parent: pop[champ].id,
                mate: None,
                species,
            });
            made += 1;
        }
        while made < count {
            let parent = g.ranked[rng.below(g.pool as u64) as usize];
            let (mut genome, origin, mate) = if rng.chance(params.crossover_rate) {
                let from = if n_species > 1 && rng.chance(params.interspecies_rate) {
                    let other = rng.below(n_species as u64 - 1) as usize;
                    &groups[if other >= g.species { other + 1 } else { other }]
                } else {
                    g
                };
                let mate = from.ranked[rng.below(from.pool as u64) as usize];
                let (a, b) = (&pop[parent].genome, &pop[mate].genome);
                let mate_fitter = scores[mate] > scores[parent]
                    || (scores[mate] == scores[parent] && b.links.len() < a.links.len());
                let child = if mate_fitter {
                    crossover(b, a, params, rng)
                } else {
                    crossover(a, b, params, rng)
                };
                (child, Origin::Crossover, Some(pop[mate].id))
            } else {
                (pop[parent].genome.clone(), Origin::Clone, None)
            };
            mutate(&mut genome, &mut state.innovations, params, rng);
            children.push(Child {
                id: state.take_genome_id(),
                genome,
                origin,
                parent: pop[parent].id,
                mate,
                species,
            });
            made += 1;
        }
    }

    let summary = (0..n_species)
        .map(|k| SpeciesSummary {
            id: state.species[k].id,
            size: members[k].len() as u32,
            offspring: counts[k],
            best_score: best_now[k],
            stagnant: stagnant[k],
        })
        .collect();
    let species_of = assign.iter().map(|&k| state.species[k].id).collect();
    let mut k = 0;
    state.species.retain(|_| {
        k += 1;
        counts[k - 1] > 0
    });
    state.generation += 1;
    Ok(Reproduction {
        species: species_of,
        summary,
        children,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::genome::FORMAT;

    fn node(id: u32, kind: NodeKind, bias: f64) -> NodeGene {
        NodeGene {
            id,
            kind,
            bias,
            activation: None,
        }
    }

    fn link(innovation: u32, source: u32, target: u32, weight: f64, enabled: bool) -> LinkGene {
        LinkGene {
            innovation,
            source,
            target,
            weight,
            enabled,
        }
    }

    fn genome(nodes: Vec<NodeGene>, links: Vec<LinkGene>) -> Genome {
        Genome {
            format: FORMAT.into(),
            nodes,
            links,
        }
    }

    /// One input (0), one output (1), and the link 0→1 (innovation 0).
    fn minimal() -> Genome {
        genome(
            vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.2),
            ],
            vec![link(0, 0, 1, 0.5, true)],
        )
    }

    fn always(rate_add_link: f64, rate_add_node: f64) -> NeatParams {
        NeatParams {
            add_link_rate: rate_add_link,
            add_node_rate: rate_add_node,
            ..NeatParams::default()
        }
    }

    fn rng(seed: u64) -> Stream {
        stream(seed, Purpose::Reproduction, &[])
    }

    #[test]
    fn defaults_are_the_design_values_and_parse_from_toml() {
        let p = NeatParams::default();
        assert_eq!(p.population, 200);
        assert_eq!((p.crossover_rate, p.interspecies_rate), (0.25, 0.001));
        assert_eq!((p.weight_mutation_rate, p.weight_perturbation), (0.10, 0.5));
        assert_eq!((p.bias_mutation_rate, p.bias_perturbation), (0.3, 0.1));
        assert_eq!((p.add_link_rate, p.add_node_rate), (0.05, 0.03));
        assert_eq!(
            (
                p.excess_coefficient,
                p.disjoint_coefficient,
                p.weight_coefficient
            ),
            (1.0, 1.0, 0.4)
        );
        assert_eq!(
            (p.threshold_step, p.threshold_floor, p.target_species),
            (0.1, 0.1, 10)
        );
        assert_eq!(
            (p.survival_fraction, p.elite_min_size, p.stagnation),
            (0.2, 5, 15)
        );
        p.validate().unwrap();
        let q: NeatParams = toml::from_str("population = 50\ncrossover_rate = 0.5\n").unwrap();
        assert_eq!(q.population, 50);
        assert_eq!(q.crossover_rate, 0.5);
        assert_eq!(q.add_node_rate, 0.03);
        let e = toml::from_str::<NeatParams>("populaton = 50\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("populaton"), "{e}");
        let back: NeatParams = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn out_of_range_parameters_name_their_key() {
        let cases: [(NeatParams, &str); 7] = [
            (
                NeatParams {
                    population: 1,
                    ..Default::default()
                },
                "population",
            ),
            (
                NeatParams {
                    crossover_rate: 1.5,
                    ..Default::default()
                },
                "crossover_rate",
            ),
            (
                NeatParams {
                    add_node_rate: f64::NAN,
                    ..Default::default()
                },
                "add_node_rate",
            ),
            (
                NeatParams {
                    weight_perturbation: -0.1,
                    ..Default::default()
                },
                "weight_perturbation",
            ),
            (
                NeatParams {
                    initial_threshold: 0.05,
                    ..Default::default()
                },
                "initial_threshold",
            ),
            (
                NeatParams {
                    target_species: 0,
                    ..Default::default()
                },
                "target_species",
            ),
            (
                NeatParams {
                    survival_fraction: 0.0,
                    ..Default::default()
                },
                "survival_fraction",
            ),
        ];
        for (p, key) in cases {
            let e = p.validate().unwrap_err();
            assert!(
                matches!(e, NeatError::Param { key: k, .. } if k == key),
                "{e}"
            );
            assert!(e.to_string().contains(&format!("`{key}`")), "{e}");
        }
    }

    /// The default parameters serialise exactly as before `flavour` existed (the string
    /// main's code gave; run specs are hashed from it).
    #[test]
    fn default_params_serialise_unchanged() {
        const MAIN: &str = r#"{"population":200,"initial_weight":1.0,"crossover_rate":0.25,"interspecies_rate":0.001,"disabled_inheritance":0.75,"weight_mutation_rate":0.1,"weight_perturbation":0.5,"bias_mutation_rate":0.3,"bias_perturbation":0.1,"add_link_rate":0.05,"new_link_weight":1.0,"add_node_rate":0.03,"excess_coefficient":1.0,"disjoint_coefficient":1.0,"weight_coefficient":0.4,"initial_threshold":0.3,"threshold_step":0.1,"threshold_floor":0.1,"target_species":10,"survival_fraction":0.2,"elite_min_size":5,"stagnation":15}"#;
        assert_eq!(serde_json::to_string(&NeatParams::default()).unwrap(), MAIN);
        let back: NeatParams = serde_json::from_str(MAIN).unwrap();
        assert_eq!(back, NeatParams::default());
        // The neat4j flavour writes its key (so its runs hash differently), and its
        // table only when changed.
        let p = NeatParams {
            flavour: Flavour::Neat4j,
            ..Default::default()
        };
        let j = serde_json::to_string(&p).unwrap();
        assert!(j.ends_with(r#""stagnation":15,"flavour":"neat4j"}"#), "{j}");
        let q = NeatParams {
            neat4j: Neat4jParams {
                tournament_size: 3,
                ..Default::default()
            },
            ..p
        };
        let j = serde_json::to_string(&q).unwrap();
        assert!(
            j.contains(r#""neat4j":{"initial_threshold":0.5,"tournament_size":3,"#),
            "{j}"
        );
        assert_eq!(serde_json::from_str::<NeatParams>(&j).unwrap(), q);
    }

    #[test]
    fn neat4j_params_parse_from_toml_and_name_bad_keys() {
        let p: NeatParams = toml::from_str(
            "flavour = \"neat4j\"\npopulation = 50\n[neat4j]\ntournament_size = 4\nage_penalty = 0.5\n",
        )
        .unwrap();
        assert_eq!(p.flavour, Flavour::Neat4j);
        assert_eq!((p.neat4j.tournament_size, p.neat4j.age_penalty), (4, 0.5));
        assert_eq!(p.neat4j.youth_boost, 1.2);
        p.validate().unwrap();
        let d = Neat4jParams::default();
        assert_eq!(
            (d.initial_threshold, d.age_threshold, d.age_penalty),
            (0.5, 80, 0.7)
        );
        assert_eq!((d.youth_threshold, d.youth_boost), (10, 1.2));
        let e = toml::from_str::<NeatParams>("flavour = \"neet\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("neet"), "{e}");
        let e = toml::from_str::<NeatParams>("[neat4j]\ntournament = 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("tournament"), "{e}");
        let n4 = |neat4j: Neat4jParams| NeatParams {
            flavour: Flavour::Neat4j,
            neat4j,
            ..Default::default()
        };
        let cases: [(NeatParams, &str); 7] = [
            (
                n4(Neat4jParams {
                    tournament_size: 0,
                    ..d
                }),
                "neat4j.tournament_size",
            ),
            (
                n4(Neat4jParams {
                    age_penalty: -0.7,
                    ..d
                }),
                "neat4j.age_penalty",
            ),
            (
                n4(Neat4jParams {
                    factor_mutation_rate: 2.0,
                    ..d
                }),
                "neat4j.factor_mutation_rate",
            ),
            (
                n4(Neat4jParams {
                    initial_threshold: f64::NAN,
                    ..d
                }),
                "neat4j.initial_threshold",
            ),
            (
                n4(Neat4jParams {
                    link_attempts: 0,
                    ..d
                }),
                "neat4j.link_attempts",
            ),
            (
                NeatParams {
                    interspecies_rate: 0.2,
                    ..n4(d)
                },
                "interspecies_rate",
            ),
            (
                NeatParams {
                    neat4j: Neat4jParams {
                        youth_boost: 2.0,
                        ..d
                    },
                    ..Default::default()
                },
                "neat4j",
            ),
        ];
        for (p, key) in cases {
            let e = p.validate().unwrap_err();
            assert!(
                matches!(e, NeatError::Param { key: k, .. } if k == key),
                "{key}: {e}"
            );
            assert!(e.to_string().contains(&format!("`{key}`")), "{e}");
        }
    }

    #[test]
    fn same_mutation_in_one_generation_gets_the_same_number() {
        let g = minimal();
        let mut t = InnovationTracker::from_genomes([&g]);
        assert_eq!((t.next_innovation(), t.next_node()), (1, 2));
        t.begin_generation(1);
        let a = t.link(0, 1);
        assert_eq!(a, 1);
        assert_eq!(t.link(0, 1), a);
        assert_eq!(t.link(1, 1), 2);
        let s = t.split(&g.links[0]);
        assert_eq!(
            s,
            Split {
                link: 0,
                node: 2,
                in_link: 3,
                out_link: 4
            }
        );
        assert_eq!(t.split(&g.links[0]), s);
        // The split's links are known as links too.
        assert_eq!(t.link(0, 2), 3);
        // A new generation gives new numbers to the same mutations.
        t.begin_generation(2);
        assert_eq!(t.link(0, 1), 5);
        assert_eq!(t.split(&g.links[0]).node, 3);
        // begin_generation on the current generation keeps its records.
        t.begin_generation(2);
        assert_eq!(t.link(0, 1), 5);
    }

    #[test]
    fn mutations_of_different_genomes_share_numbers_within_a_generation() {
        // With 0→1 present, the only absent pair is the self link 1→1.
        let params = always(1.0, 0.0);
        let mut t = InnovationTracker::from_genomes([&minimal()]);
        t.begin_generation(0);
        let (mut a, mut b) = (minimal(), minimal());
        mutate(&mut a, &mut t, &params, &mut rng(1));
        mutate(&mut b, &mut t, &params, &mut rng(2));
        let new = |g: &Genome| g.links.iter().find(|l| l.innovation != 0).cloned().unwrap();
        assert_eq!((new(&a).source, new(&a).target), (1, 1));
        assert_eq!(new(&a).innovation, new(&b).innovation);
        t.begin_generation(1);
        let mut c = minimal();
        mutate(&mut c, &mut t, &params, &mut rng(3));
        assert_eq!((new(&c).source, new(&c).target), (1, 1));
        assert_ne!(new(&c).innovation, new(&a).innovation);
        // Nothing is left to add: add_link reports it and changes nothing.
        let before = a.clone();
        assert!(!add_link(&mut a, &mut t, &params, &mut rng(4)));
        assert_eq!(a, before);
    }

    #[test]
    fn add_node_splits_a_link() {
        let params = always(0.0, 1.0);
        let mut t = InnovationTracker::from_genomes([&minimal()]);
        let (mut a, mut b) = (minimal(), minimal());
        let p = NeatParams {
            weight_mutation_rate: 0.0,
            bias_mutation_rate: 0.0,
            ..params
        };
        mutate(&mut a, &mut t, &p, &mut rng(1));
        mutate(&mut b, &mut t, &p, &mut rng(2));
        assert_eq!(a, b, "same split in one generation, same node and numbers");
        assert_eq!(
            a.links,
            vec![
                link(0, 0, 1, 0.5, false),
                link(1, 0, 2, 1.0, true),
                link(2, 2, 1, 0.5, true)
            ]
        );
        assert_eq!(a.nodes[2], node(2, NodeKind::Hidden, 0.0));
        // No enabled link left after disabling them all: nothing to split.
        let mut c = minimal();
        c.links[0].enabled = false;
        assert!(!add_node(&mut c, &mut t, &mut rng(3)));
    }

    /// Fitter parent A and other parent B, aligned by innovation:
    ///
    /// ```text
    /// innovation  0  1  2  3  4  5
    /// A           x  x  x     x  x      (2 disabled)
    /// B           x  x     x
    /// ```
    /// Matching 0, 1; disjoint 2 (A), 3 (B); excess 4, 5 (A).
    fn parents() -> (Genome, Genome) {
        let a = genome(
            vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.1),
                node(2, NodeKind::Hidden, 0.2),
                node(3, NodeKind::Hidden, 0.3),
            ],
            vec![
                link(0, 0, 1, 1.0, true),
                link(1, 0, 2, 2.0, true),
                link(2, 2, 1, 3.0, false),
                link(4, 0, 3, 4.0, true),
                link(5, 3, 1, 5.0, true),
            ],
        );
        let b = genome(
            vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, -0.1),
                node(2, NodeKind::Hidden, -0.2),
                node(4, NodeKind::Hidden, -0.4),
            ],
            vec![
                link(0, 0, 1, -1.0, true),
                link(1, 0, 2, -2.0, true),
                link(3, 0, 4, -3.0, true),
            ],
        );
        (a, b)
    }

    #[test]
    fn compatibility_by_hand() {
        let (a, b) = parents();
        let p = NeatParams::default();
        // E = 2, D = 2, N = 5, W̄ = (|1 − (−1)| + |2 − (−2)|)/2 = 3:
        // δ = 2/5 + 2/5 + 0.4·3 = 2.0.
        assert!((compatibility(&a, &b, &p) - 2.0).abs() < 1e-12);
        assert!((compatibility(&b, &a, &p) - 2.0).abs() < 1e-12);
        assert_eq!(compatibility(&a, &a, &p), 0.0);
        let q = NeatParams {
            excess_coefficient: 2.0,
            disjoint_coefficient: 0.5,
            weight_coefficient: 0.0,
            ..p
        };
        assert!((compatibility(&a, &b, &q) - (2.0 * 2.0 / 5.0 + 0.5 * 2.0 / 5.0)).abs() < 1e-12);
        // No links at all: distance 0; one side empty: all genes excess.
        let mut empty = minimal();
        empty.links.clear();
        assert_eq!(compatibility(&empty, &empty, &p), 0.0);
        assert!((compatibility(&empty, &b, &p) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn crossover_aligns_by_innovation() {
        let (a, b) = parents();
        let p = NeatParams::default();
        let (mut from_b, mut disabled, mut bias_from_b) = (0, 0, 0);
        let runs = 400;
        for seed in 0..runs {
            let c = crossover(&a, &b, &p, &mut rng(seed));
            let inns: Vec<u32> = c.links.iter().map(|l| l.innovation).collect();
            assert_eq!(
                inns,
                vec![0, 1, 2, 4, 5],
                "exactly the fitter parent's genes"
            );
            assert_eq!(
                c.nodes.iter().map(|n| n.id).collect::<Vec<_>>(),
                vec![0, 1, 2, 3]
            );
            for (l, la) in c.links.iter().zip(&a.links) {
                assert_eq!((l.source, l.target), (la.source, la.target));
            }
            // Matching genes come from either parent, whole.
            for i in 0..2 {
                let w = c.links[i].weight;
                assert!(w == a.links[i].weight || w == b.links[i].weight);
                from_b += (w == b.links[i].weight) as u32;
            }
            // Disjoint and excess genes come from the fitter parent.
            assert_eq!(c.links[2].weight, 3.0);
            assert_eq!((c.links[3].weight, c.links[4].weight), (4.0, 5.0));
            assert!(c.links[0].enabled && c.links[1].enabled && c.links[3].enabled);
            disabled += (!c.links[2].enabled) as u32;
            // Biases of shared nodes come from either parent; node 3 only from A.
            assert!(c.nodes[1].bias == 0.1 || c.nodes[1].bias == -0.1);
            bias_from_b += (c.nodes[1].bias == -0.1) as u32;
            assert_eq!(c.nodes[3].bias, 0.3);
        }
        let frac = |n: u32, of: u64| n as f64 / of as f64;
        assert!((0.4..0.6).contains(&frac(from_b, 2 * runs)), "{from_b}");
        assert!(
            (0.4..0.6).contains(&frac(bias_from_b, runs)),
            "{bias_from_b}"
        );
        assert!((0.68..0.82).contains(&frac(disabled, runs)), "{disabled}");
    }

    #[test]
    fn largest_remainder_allocation() {
        assert_eq!(allocate(&[1.0, 1.0, 1.0], 10), vec![4, 3, 3]);
        // Quotas 3.5, 1.75, 1.75: floors 3, 1, 1; the two left go to the 0.75 remainders.
        assert_eq!(allocate(&[0.5, 0.25, 0.25], 7), vec![3, 2, 2]);
        // Equal remainders: lower index first.
        assert_eq!(allocate(&[0.0, 1.0, 1.0], 3), vec![0, 2, 1]);
        assert_eq!(allocate(&[0.0, 0.0], 5), vec![3, 2]);
        assert_eq!(allocate(&[], 5), Vec::<u32>::new());
        let mut r = rng(9);
        for _ in 0..200 {
            let n = 1 + r.below(30) as usize;
            let shares: Vec<f64> = (0..n).map(|_| r.unit()).collect();
            let total = r.below(500) as u32;
            let parts = allocate(&shares, total);
            assert_eq!(parts.iter().sum::<u32>(), total);
            let sum: f64 = shares.iter().sum();
            for (&part, &s) in parts.iter().zip(&shares) {
                assert!((part as f64 - total as f64 * s / sum).abs() < 1.0 + 1e-9);
            }
        }
    }

    /// A population whose genomes differ only in weights: genome i has all weights
    /// 0.1·i, so δ(i, j) = 0.04·|i − j|.
    fn weight_ladder(n: u32) -> Vec<Individual> {
        (0..n)
            .map(|i| {
                let mut g = Genome::initial(Task::Aggregation, &mut || 0.0);
                for l in &mut g.links {
                    l.weight = 0.1 * i as f64;
                }
                Individual {
                    id: GenomeId(i),
                    genome: g,
                }
            })
            .collect()
    }

    #[test]
    fn threshold_moves_the_species_count_toward_the_target() {
        let pop = weight_ladder(100);
        let scores = vec![1.0; 100];
        for start in [3.0, 0.1] {
            let params = NeatParams {
                population: 100,
                initial_threshold: start,
                ..Default::default()
            };
            let mut state = NeatState::new(&pop, &params);
            let mut r = rng(5);
            let mut counts = Vec::new();
            for _ in 0..60 {
                let before = state.threshold();
                let rep = reproduce(&pop, &scores, &mut state, &params, &mut r).unwrap();
                let n = rep.summary.len();
                let expected = match n.cmp(&10) {
                    std::cmp::Ordering::Less => (before - 0.1).max(0.1),
                    std::cmp::Ordering::Greater => before + 0.1,
                    std::cmp::Ordering::Equal => before,
                };
                assert!((state.threshold() - expected).abs() < 1e-12);
                counts.push(n);
            }
            // From far away, the count moves toward the target, then stays near it.
            if start == 3.0 {
                assert!(counts[0] < 10, "{counts:?}");
            } else {
                assert!(counts[0] > 10, "{counts:?}");
            }
            let late = &counts[30..];
            assert!(late.iter().all(|&n| (5..=20).contains(&n)), "{counts:?}");
            let mean = late.iter().sum::<usize>() as f64 / late.len() as f64;
            assert!((7.0..=14.0).contains(&mean), "{counts:?}");
        }
    }

    /// Two structurally different groups (far apart for any threshold): `n_a` copies of the
    /// initial genome without its first link, and `n_b` copies of the full initial genome.
    fn two_groups(n_a: u32, n_b: u32) -> Vec<Individual> {
        let full = Genome::initial(Task::Aggregation, &mut || 0.25);
        let mut pruned = full.clone();
        pruned.links.drain(..20);
        (0..n_a + n_b)
            .map(|i| Individual {
                id: GenomeId(i),
                genome: if i < n_a {
                    pruned.clone()
                } else {
                    full.clone()
                },
            })
            .collect()
    }

    #[test]
    fn champions_survive_unchanged() {
        let mut pop = two_groups(10, 3);
        // Make every genome distinct so "unchanged" is meaningful.
        for (i, ind) in pop.iter_mut().enumerate() {
            ind.genome.nodes[17].bias = i as f64 * 0.01;
        }
        let scores: Vec<f64> = (0..13).map(|i| ((i * 7) % 13) as f64 / 13.0).collect();
        let params = NeatParams {
            population: 13,
            ..Default::default()
        };
        let mut state = NeatState::new(&pop, &params);
        let rep = reproduce(&pop, &scores, &mut state, &params, &mut rng(1)).unwrap();
        assert_eq!(rep.summary.len(), 2);
        let champs: Vec<&Child> = rep
            .children
            .iter()
            .filter(|c| c.origin == Origin::Champion)
            .collect();
        assert_eq!(
            champs.len(),
            1,
            "only the species of ≥ 5 keeps its champion"
        );
        let best_a = (0..10)
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
            .unwrap();
        assert_eq!(champs[0].parent, pop[best_a].id);
        assert_eq!(champs[0].genome, pop[best_a].genome);
        assert_eq!(champs[0].species, rep.species[best_a]);
        assert_eq!(
            rep.children[0].origin,
            Origin::Champion,
            "the champion comes first"
        );
        // Cloned children are mutated copies of a parent of the top 20% of their species.
        let rank_a: Vec<usize> = {
            let mut r: Vec<usize> = (0..10).collect();
            r.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
            r
        };
        for c in &rep.children {
            if c.species == rep.species[0] && c.origin != Origin::Champion {
                assert!(rank_a[..2].iter().any(|&i| pop[i].id == c.parent), "{c:?}");
            }
        }
    }

    #[test]
    fn stagnant_species_get_no_offspring_unless_they_hold_the_best() {
        let pop = two_groups(6, 6);
        let scores: Vec<f64> = (0..12).map(|i| if i < 6 { 0.5 } else { 1.0 }).collect();
        let params = NeatParams {
            population: 12,
            ..Default::default()
        };
        let mut state = NeatState::new(&pop, &params);
        let mut r = rng(2);
        for generation in 0..17u32 {
            let rep = reproduce(&pop, &scores, &mut state, &params, &mut r).unwrap();
            assert_eq!(rep.summary.len(), 2);
            let (a, b) = (rep.summary[0], rep.summary[1]);
            assert_eq!(a.offspring + b.offspring, 12);
            match generation {
                // Mean scores 0.5 and 1.0: offspring 4 and 8.
                0..15 => {
                    assert_eq!((a.id, b.id), (SpeciesId(0), SpeciesId(1)));
                    assert!(!a.stagnant && !b.stagnant);
                    assert_eq!((a.offspring, b.offspring), (4, 8));
                }
                15 => {
                    assert!(a.stagnant && b.stagnant, "{a:?} {b:?}");
                    assert_eq!((a.offspring, b.offspring), (0, 12), "B holds the best");
                    assert!(
                        state.species().iter().all(|s| s.id != a.id),
                        "A went extinct"
                    );
                }
                // A's genomes found a new species, which is not stagnant.
                _ => {
                    assert!(a.id.0 >= 2 || b.id.0 >= 2, "{a:?} {b:?}");
                }
            }
        }
    }

    /// A cheap synthetic objective rewarding weight sums near 3 and some structure.
    fn synthetic_score(g: &Genome) -> f64 {
        let w: f64 = g.links.iter().filter(|l| l.enabled).map(|l| l.weight).sum();
        let hidden = g
            .nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Hidden)
            .count();
        1.0 / (1.0 + (w - 3.0).powi(2)) + 0.05 * hidden.min(5) as f64
    }

    struct Run {
        state: NeatState,
        pop: Vec<Individual>,
        history: Vec<Reproduction>,
    }

    fn run(task: Task, params: &NeatParams, seed: u64, generations: u32) -> Run {
        let pop = initial_population(task, params, seed, 0);
        let state = NeatState::new(&pop, params);
        continue_run(
            Run {
                state,
                pop,
                history: Vec::new(),
            },
            params,
            seed,
            generations,
        )
    }

    fn continue_run(mut run: Run, params: &NeatParams, seed: u64, generations: u32) -> Run {
        for _ in 0..generations {
            let g = run.state.generation() as u64;
            let scores: Vec<f64> = run.pop.iter().map(|i| synthetic_score(&i.genome)).collect();
            let mut r = stream(seed, Purpose::Reproduction, &[0, g]);
            let rep = reproduce(&run.pop, &scores, &mut run.state, params, &mut r).unwrap();
            run.pop = rep.children.iter().map(Child::individual).collect();
            run.history.push(rep);
        }
        run
    }

    fn busy_params() -> NeatParams {
        NeatParams {
            population: 60,
            add_link_rate: 0.3,
            add_node_rate: 0.2,
            crossover_rate: 0.5,
            interspecies_rate: 0.1,
            ..Default::default()
        }
    }

    #[test]
    fn children_are_valid_counted_and_consistently_numbered() {
        for task in Task::ALL {
            let params = busy_params();
            let r = run(task, &params, 11, 25);
            let mut pair_of: BTreeMap<u32, (u32, u32)> = BTreeMap::new();
            let mut next_id = params.population;
            let mut hidden = 0;
            for (generation, rep) in r.history.iter().enumerate() {
                assert_eq!(rep.children.len(), params.population as usize);
                assert_eq!(
                    rep.summary.iter().map(|s| s.offspring).sum::<u32>(),
                    params.population
                );
                assert_eq!(rep.species.len(), params.population as usize);
                for c in &rep.children {
                    assert_eq!(c.id, GenomeId(next_id), "fresh ids in order");
                    next_id += 1;
                    let name = format!("generation {generation} child {}", c.id);
                    c.genome.validate(task, &name).unwrap();
                    let pairs: BTreeSet<(u32, u32)> = c
                        .genome
                        .links
                        .iter()
                        .map(|l| (l.source, l.target))
                        .collect();
                    assert_eq!(pairs.len(), c.genome.links.len(), "{name}: duplicate link");
                    assert!(
                        c.genome
                            .links
                            .windows(2)
                            .all(|w| w[0].innovation < w[1].innovation)
                    );
                    assert!(c.genome.nodes.windows(2).all(|w| w[0].id < w[1].id));
                    // One innovation number, one (source, target) pair, across the run.
                    for l in &c.genome.links {
                        let p = *pair_of.entry(l.innovation).or_insert((l.source, l.target));
                        assert_eq!(
                            p,
                            (l.source, l.target),
                            "{name}: innovation {}",
                            l.innovation
                        );
                    }
                    hidden += c
                        .genome
                        .nodes
                        .iter()
                        .filter(|n| n.kind == NodeKind::Hidden)
                        .count();
                }
            }
            assert!(hidden > 0, "structure grows");
            assert!(
                r.history
                    .iter()
                    .any(|h| h.children.iter().any(|c| c.origin == Origin::Crossover))
            );
            // The synthetic objective improves.
            let best =
                |h: &Reproduction| h.summary.iter().map(|s| s.best_score).fold(0.0, f64::max);
            assert!(best(r.history.last().unwrap()) > best(&r.history[0]));
        }
    }

    #[test]
    fn same_seed_same_children() {
        let params = busy_params();
        let a = run(Task::Aggregation, &params, 3, 12);
        let b = run(Task::Aggregation, &params, 3, 12);
        assert!(a.history == b.history);
        assert!(a.state == b.state);
        let c = run(Task::Aggregation, &params, 4, 12);
        assert!(a.history != c.history);
        // Run i of every treatment shares its initial population; runs differ.
        assert_eq!(
            initial_population(Task::Aggregation, &params, 3, 1),
            initial_population(Task::Aggregation, &params, 3, 1)
        );
        assert_ne!(
            initial_population(Task::Aggregation, &params, 3, 1),
            initial_population(Task::Aggregation, &params, 3, 2)
        );
    }

    /// Everything a resumed run needs is in the serialised state and population, and JSON
    /// text keeps every f64 exactly (serde_json's `float_roundtrip`).
    #[test]
    fn resumed_state_continues_identically() {
        let params = busy_params();
        let whole = run(Task::ResourceSharing, &params, 8, 14);
        let half = run(Task::ResourceSharing, &params, 8, 7);
        let state: NeatState =
            serde_json::from_str(&serde_json::to_string(&half.state).unwrap()).unwrap();
        let pop: Vec<Individual> =
            serde_json::from_str(&serde_json::to_string(&half.pop).unwrap()).unwrap();
        assert!(state == half.state);
        let resumed = continue_run(
            Run {
                state,
                pop,
                history: half.history,
            },
            &params,
            8,
            7,
        );
        assert!(resumed.history == whole.history);
        assert!(resumed.state == whole.state);
    }

    #[test]
    fn bad_scores_are_refused() {
        let params = NeatParams {
            population: 4,
            ..Default::default()
        };
        let pop = initial_population(Task::Aggregation, &params, 1, 0);
        let mut state = NeatState::new(&pop, &params);
        let mut r = rng(1);
        let e = reproduce(&pop, &[1.0; 3], &mut state, &params, &mut r).unwrap_err();
        assert_eq!(
            e,
            NeatError::ScoreCount {
                scores: 3,
                population: 4
            }
        );
        let e = reproduce(
            &pop,
            &[1.0, f64::NAN, 1.0, 1.0],
            &mut state,
            &params,
            &mut r,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                NeatError::BadScore {
                    index: 1,
                    id: GenomeId(1),
                    ..
                }
            ),
            "{e}"
        );
        let e = reproduce(&pop, &[1.0, 1.0, -0.5, 1.0], &mut state, &params, &mut r).unwrap_err();
        assert!(e.to_string().contains("genome 2"), "{e}");
        assert_eq!(
            reproduce(&[], &[], &mut state, &params, &mut r).unwrap_err(),
            NeatError::EmptyPopulation
        );
        assert_eq!(
            state,
            NeatState::new(&pop, &params),
            "a refused call changes nothing"
        );
        // All-zero scores: offspring are still allotted.
        let rep = reproduce(&pop, &[0.0; 4], &mut state, &params, &mut r).unwrap();
        assert_eq!(rep.children.len(), 4);
    }
}
