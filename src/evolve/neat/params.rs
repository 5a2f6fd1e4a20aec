//! NEAT's parameters: the `[neat]` table ([`NeatParams`]), the flavour switch
//! ([`Flavour`]), the `[neat.neat4j]` table ([`Neat4jParams`]), their validation, and the
//! errors of the NEAT stage ([`NeatError`]).

use serde::{Deserialize, Serialize};

use super::GenomeId;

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
    /// (Flavour `neat4j`: NEAT4J's `SPECIE.FITNESS.MAX`, see [`reproduce`](fn@super::reproduce).)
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
