//! How a treatment combines novelty with fitness into the score NEAT selects on
//! ([`Combine`], a treatment's `combine` key; `docs/combinations.md`): the linear blend
//! (the default, [`super::novelty::blend`]), progressive minimal criteria novelty search
//! ([`pmcns`]), the progressive blend ([`progressive_blend`]), NSGA-II over novelty and
//! fitness (and optionally genotypic diversity; [`nsga2`]) and a seeded random score
//! ([`random_scores`]).
//!
//! What a method carries from one generation to the next (the criterion of PMCNS and the
//! progressive blend, the parent population of NSGA-II) is [`CombineState`], part of the
//! run's checkpoint; what it decides in a generation ([`Decision`]) goes into
//! `population.parquet` (`criterion`, `front`, `crowding`, `diversity`) so that a reader can
//! recompute every score from the stored fitness and novelty.

pub mod nsga2;

use serde::{Deserialize, Serialize};

use super::neat::{GenomeId, Individual, NeatParams};
use super::spec::RunSpec;
use crate::controller::genome::Genome;
use crate::rng::{Purpose, stream};

/// The fraction of its novelty an individual below PMCNS's criterion keeps (the authors'
/// `PMCNS.NULLIFY_FACTOR`).
pub const PMCNS_BELOW: f64 = 0.01;

/// A treatment's combination of novelty and fitness (its `combine` key). Serialised
/// `{"method": …, …}` and left out of a treatment's serialised form when it is the
/// default, [`Combine::Blend`], so that pipelines and runs written before it existed keep
/// their hashes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case")]
pub enum Combine {
    /// (1 − ρ)·norm(fitness) + ρ·norm(novelty) ([`super::novelty::blend`]); fitness alone
    /// for fitness-only.
    #[default]
    Blend,
    /// Progressive minimal criteria novelty search ([`pmcns`]).
    Pmcns(Criterion),
    /// The progressive blend ([`progressive_blend`]).
    ProgressiveBlend(Criterion),
    /// NSGA-II over fitness, novelty and optionally genotypic diversity ([`nsga2`]).
    Nsga2(Nsga2Params),
    /// A seeded uniform random score in [0, 1) ([`random_scores`]).
    Random,
}

/// The progressive criterion of PMCNS and the progressive blend: each generation it moves
/// by `smoothing` of the way toward the population's `percentile` of fitness, never down.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criterion {
    /// The percentile of the population's fitness the criterion rises toward, in [0, 1]
    /// (0: the lowest fitness; 1: the highest).
    pub percentile: f64,
    /// How far it moves toward it in one generation, in [0, 1] (1: all the way).
    pub smoothing: f64,
}

/// NSGA-II's options.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nsga2Params {
    /// A third objective (left out of the serialised form when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diversity: Option<Diversity>,
}

/// A diversity objective of NSGA-II.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Diversity {
    /// An individual's mean NEAT compatibility distance (the flavour's) to the other
    /// members of its generation, as the authors' `MultiObjectiveNEAT.diversityMeasure`.
    Genotypic,
}

impl Combine {
    /// Whether this is the default, the blend (left out of serialised treatments).
    pub fn is_blend(&self) -> bool {
        *self == Combine::Blend
    }

    /// The name of the method, as the `combine` key writes it.
    pub fn name(&self) -> &'static str {
        match self {
            Combine::Blend => "blend",
            Combine::Pmcns(_) => "pmcns",
            Combine::ProgressiveBlend(_) => "progressive-blend",
            Combine::Nsga2(_) => "nsga2",
            Combine::Random => "random",
        }
    }

    /// The method's criterion, for PMCNS and the progressive blend.
    pub fn criterion(&self) -> Option<Criterion> {
        match self {
            Combine::Pmcns(c) | Combine::ProgressiveBlend(c) => Some(*c),
            _ => None,
        }
    }

    /// Checks the parameters and whether the method applies with a measure (`novelty`) or
    /// without one (fitness-only); the error names the treatment key at fault.
    pub fn validate(&self, novelty: bool) -> Result<(), (&'static str, String)> {
        if let Some(c) = self.criterion() {
            for (key, v) in [("percentile", c.percentile), ("smoothing", c.smoothing)] {
                if !(0.0..=1.0).contains(&v) {
                    return Err((key, format!("{v} is outside [0, 1]")));
                }
            }
        }
        let needs_novelty = match self {
            Combine::Pmcns(_) | Combine::ProgressiveBlend(_) => true,
            Combine::Nsga2(p) => p.diversity.is_none(),
            Combine::Blend | Combine::Random => false,
        };
        if needs_novelty && !novelty {
            let what = match self {
                Combine::Nsga2(_) => {
                    "nsga2 needs a second objective: with measure `fitness` it takes only \
                     diversity = \"genotypic\" (fitness and genotypic diversity), else it \
                     would be fitness-only evolution"
                }
                _ => {
                    "a criterion on fitness scales novelty: it needs a measure (measure \
                     `fitness` has no novelty)"
                }
            };
            return Err(("combine", format!("`{}`: {what}", self.name())));
        }
        Ok(())
    }
}

/// What a method carries between generations; part of the checkpoint (`state.json`),
/// left out of it when empty (the blend, fitness-only, random).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CombineState {
    /// PMCNS and the progressive blend: the criterion after the last generation (absent
    /// before the first, where it is 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub criterion: Option<f64>,
    /// NSGA-II: the parent population kept by the last generation's selection, in
    /// crowded-comparison order (empty before the first).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parents: Vec<Parent>,
}

impl CombineState {
    /// Whether nothing is carried (left out of `state.json`).
    pub fn is_empty(&self) -> bool {
        self.criterion.is_none() && self.parents.is_empty()
    }
}

/// A member of NSGA-II's parent population: its genome and the objectives it was
/// evaluated with (kept, not re-evaluated, as in NSGA-II and the authors' code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parent {
    /// Run-wide id.
    pub id: GenomeId,
    /// The generation it was evaluated in.
    pub generation: u32,
    /// Its genome.
    pub genome: Genome,
    /// Its objectives: fitness, then novelty (with a measure), then diversity (with
    /// `diversity = "genotypic"`).
    pub objectives: Vec<f64>,
}

/// What a method decided in one generation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Decision {
    /// The score of each evaluated individual (`population.parquet`'s `score`); for
    /// NSGA-II 0 for those its selection did not keep.
    pub score: Vec<f64>,
    /// PMCNS and the progressive blend: the generation's criterion.
    pub criterion: Option<f64>,
    /// NSGA-II: per evaluated individual its front, crowding distance and (with the
    /// genotypic objective) diversity, among parents ∪ offspring.
    pub nsga2: Option<nsga2::Ranked>,
}

/// The criterion after a generation whose sorted fitness is `sorted` (ascending): the
/// previous one plus `smoothing` of the way to the fitness at index ⌊percentile·N⌋
/// (clamped to the last), never lower than before (the authors' `PMCNS.mix`). Returns
/// (criterion, that cut).
pub fn next_criterion(previous: f64, sorted: &[f64], c: Criterion) -> (f64, f64) {
    let n = sorted.len();
    let index = ((c.percentile * n as f64) as usize).min(n.saturating_sub(1));
    let cut = sorted[index];
    (
        previous + f64::max(0.0, (cut - previous) * c.smoothing),
        cut,
    )
}

/// Fitness sorted ascending (total order; fitness is finite).
fn sorted(fitness: &[f64]) -> Vec<f64> {
    let mut s = fitness.to_vec();
    s.sort_by(f64::total_cmp);
    s
}

/// PMCNS: with the criterion `previous` updated by [`next_criterion`], an individual at
/// or above it scores its novelty, one below it [`PMCNS_BELOW`] of its novelty. Returns
/// the scores and the new criterion. `fitness` must not be empty.
pub fn pmcns(fitness: &[f64], novelty: &[f64], previous: f64, c: Criterion) -> (Vec<f64>, f64) {
    let (criterion, _) = next_criterion(previous, &sorted(fitness), c);
    let score = fitness
        .iter()
        .zip(novelty)
        .map(|(&f, &n)| if f >= criterion { n } else { n * PMCNS_BELOW })
        .collect();
    (score, criterion)
}

/// The progressive blend: with the criterion updated as PMCNS's, an individual at or above
/// it scores its novelty, one below it its novelty × (f − min)/(criterion − min), min the
/// population's lowest fitness (so the factor runs from 0 at the lowest fitness to 1 at the
/// criterion). Returns the scores and the new criterion. `fitness` must not be empty.
pub fn progressive_blend(
    fitness: &[f64],
    novelty: &[f64],
    previous: f64,
    c: Criterion,
) -> (Vec<f64>, f64) {
    let s = sorted(fitness);
    let (criterion, _) = next_criterion(previous, &s, c);
    let min = s[0];
    let score = fitness
        .iter()
        .zip(novelty)
        .map(|(&f, &n)| {
            if f >= criterion {
                n
            } else {
                // min ≤ f < criterion: the divisor is positive.
                n * ((f - min) / (criterion - min))
            }
        })
        .collect();
    (score, criterion)
}

/// The random baseline's scores: one uniform draw in [0, 1) per individual, in population
/// order, from the stream of purpose [`Purpose::RandomScore`] keyed by (task, run,
/// generation), as the authors' `RandomNEAT` scores with `Math.random()`.
pub fn random_scores(seed: u64, task: u64, run: u64, g: u32, n: usize) -> Vec<f64> {
    let mut rng = stream(seed, Purpose::RandomScore, &[task, run, g as u64]);
    (0..n).map(|_| rng.unit()).collect()
}

/// The individuals NEAT breeds and their scores, when they are not the evaluated
/// population (NSGA-II's kept parents).
pub struct Breeders {
    /// The individuals, in the order NEAT sees them.
    pub individuals: Vec<Individual>,
    /// Their scores.
    pub score: Vec<f64>,
}

/// Stage 4b of a generation: the treatment's method applied to the generation's
/// `fitness` and `novelty` (`None` for fitness-only) of `population`, updating `state`
/// (the criterion, NSGA-II's parents). Returns the decision and, for NSGA-II, the
/// individuals NEAT breeds instead of the population.
pub fn decide(
    spec: &RunSpec,
    g: u32,
    population: &[(GenomeId, &Genome)],
    fitness: &[f64],
    novelty: Option<&[f64]>,
    state: &mut CombineState,
) -> Result<(Decision, Option<Breeders>), String> {
    let with = |score: Vec<f64>, criterion: Option<f64>| Decision {
        score,
        criterion,
        nsga2: None,
    };
    let need = |what: &str| {
        novelty.ok_or_else(|| format!("combine = \"{what}\" needs novelty (a measure)"))
    };
    let previous = state.criterion.unwrap_or(0.0);
    let decision = match spec.treatment.combine {
        Combine::Blend => match novelty {
            Some(n) => with(
                super::novelty::blend(fitness, n, spec.novelty.rho).map_err(|e| e.to_string())?,
                None,
            ),
            None => with(super::novelty::fitness_only(fitness), None),
        },
        Combine::Pmcns(c) => {
            let (s, crit) = pmcns(fitness, need("pmcns")?, previous, c);
            state.criterion = Some(crit);
            with(s, Some(crit))
        }
        Combine::ProgressiveBlend(c) => {
            let (s, crit) = progressive_blend(fitness, need("progressive-blend")?, previous, c);
            state.criterion = Some(crit);
            with(s, Some(crit))
        }
        Combine::Random => with(
            random_scores(
                spec.seed,
                spec.task as u64,
                spec.run as u64,
                g,
                fitness.len(),
            ),
            None,
        ),
        Combine::Nsga2(p) => {
            return Ok(nsga2_step(spec, g, population, fitness, novelty, p, state));
        }
    };
    Ok((decision, None))
}

/// NSGA-II's step of [`decide`]: the offspring's objectives, the selection from parents ∪
/// offspring, the kept parents into `state`.
fn nsga2_step(
    spec: &RunSpec,
    g: u32,
    population: &[(GenomeId, &Genome)],
    fitness: &[f64],
    novelty: Option<&[f64]>,
    p: Nsga2Params,
    state: &mut CombineState,
) -> (Decision, Option<Breeders>) {
    let diversity = p.diversity.map(|Diversity::Genotypic| {
        let genomes: Vec<&Genome> = population.iter().map(|(_, g)| *g).collect();
        genotypic_diversity(&genomes, &spec.neat)
    });
    let offspring: Vec<Parent> = population
        .iter()
        .enumerate()
        .map(|(i, (id, genome))| {
            let mut objectives = vec![fitness[i]];
            objectives.extend(novelty.map(|n| n[i]));
            objectives.extend(diversity.as_ref().map(|d| d[i]));
            Parent {
                id: *id,
                generation: g,
                genome: (*genome).clone(),
                objectives,
            }
        })
        .collect();
    let sel = nsga2::select(&state.parents, &offspring, diversity, population.len());
    let (individuals, score) = nsga2::breeders(&sel.kept);
    state.parents = sel.kept.into_iter().map(|(p, _)| p).collect();
    (
        Decision {
            score: sel.score,
            criterion: None,
            nsga2: Some(sel.ranked),
        },
        Some(Breeders { individuals, score }),
    )
}

/// Genotypic diversity: each genome's mean compatibility distance (by `params`'s flavour)
/// to the other genomes of `genomes` (0 for a single genome). Each pair's distance is
/// computed once, as compatibility(genomes[i], genomes[j]) with i < j, and each genome's
/// sum runs over the others in index order, so the result is the same at any thread
/// count.
pub fn genotypic_diversity(genomes: &[&Genome], params: &NeatParams) -> Vec<f64> {
    use rayon::prelude::*;
    let n = genomes.len();
    let distance = |a: &Genome, b: &Genome| match params.flavour {
        super::neat::Flavour::Stanley => super::neat::compatibility(a, b, params),
        super::neat::Flavour::Neat4j => super::neat::neat4j::compatibility(a, b, params),
    };
    // Row i holds the distances to j > i.
    let upper: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|i| {
            (i + 1..n)
                .map(|j| distance(genomes[i], genomes[j]))
                .collect()
        })
        .collect();
    let pair = |i: usize, j: usize| {
        let (a, b) = if i < j { (i, j) } else { (j, i) };
        upper[a][b - a - 1]
    };
    (0..n)
        .map(|i| {
            let mut sum = 0.0;
            for j in (0..n).filter(|&j| j != i) {
                sum += pair(i, j);
            }
            if n > 1 { sum / (n - 1) as f64 } else { 0.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: Criterion = Criterion {
        percentile: 0.5,
        smoothing: 0.5,
    };

    #[test]
    fn the_criterion_rises_toward_the_percentile_and_never_falls() {
        // Sorted [1, 2, 3, 4]: index ⌊0.5·4⌋ = 2, cut 3; from 0 half-way: 1.5.
        assert_eq!(next_criterion(0.0, &[1.0, 2.0, 3.0, 4.0], C), (1.5, 3.0));
        // From 1.5 toward 3: 2.25.
        assert_eq!(next_criterion(1.5, &[1.0, 2.0, 3.0, 4.0], C).0, 2.25);
        // A lower cut does not lower it.
        assert_eq!(next_criterion(2.25, &[0.0, 0.0, 1.0, 1.0], C).0, 2.25);
        // Percentile 1 is the highest fitness (the index is clamped).
        let top = Criterion {
            percentile: 1.0,
            smoothing: 1.0,
        };
        assert_eq!(next_criterion(0.0, &[1.0, 5.0], top), (5.0, 5.0));
    }

    #[test]
    fn pmcns_keeps_one_percent_of_novelty_below_the_criterion() {
        let (s, c) = pmcns(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0], 0.0, C);
        assert_eq!(c, 1.5);
        assert_eq!(s, vec![10.0 * 0.01, 20.0, 30.0, 40.0]);
    }

    #[test]
    fn the_progressive_blend_scales_novelty_from_the_minimum_to_the_criterion() {
        // Criterion 1.5 + (3 − 1.5)/2 = 2.25 from 1.5; min 1.
        let (s, c) = progressive_blend(&[1.0, 2.0, 3.0, 4.0], &[10.0; 4], 1.5, C);
        assert_eq!(c, 2.25);
        assert_eq!(s, vec![0.0, 10.0 * (1.0 / 1.25), 10.0, 10.0]);
    }

    #[test]
    fn methods_refuse_what_they_cannot_do() {
        let bad = Combine::Pmcns(Criterion {
            percentile: 1.5,
            smoothing: 0.5,
        });
        assert_eq!(bad.validate(true).unwrap_err().0, "percentile");
        let bad = Combine::ProgressiveBlend(Criterion {
            percentile: 0.5,
            smoothing: -0.1,
        });
        assert_eq!(bad.validate(true).unwrap_err().0, "smoothing");
        assert_eq!(Combine::Pmcns(C).validate(false).unwrap_err().0, "combine");
        let nsga = Combine::Nsga2(Nsga2Params::default());
        assert!(nsga.validate(false).is_err() && nsga.validate(true).is_ok());
        let genotypic = Combine::Nsga2(Nsga2Params {
            diversity: Some(Diversity::Genotypic),
        });
        assert!(genotypic.validate(false).is_ok());
        assert!(Combine::Random.validate(false).is_ok());
    }

    #[test]
    fn the_serialised_form_is_stable() {
        let j = |c: &Combine| serde_json::to_string(c).unwrap();
        assert_eq!(j(&Combine::Blend), r#"{"method":"blend"}"#);
        assert_eq!(
            j(&Combine::Pmcns(C)),
            r#"{"method":"pmcns","percentile":0.5,"smoothing":0.5}"#
        );
        assert_eq!(
            j(&Combine::Nsga2(Nsga2Params::default())),
            r#"{"method":"nsga2"}"#
        );
        let back: Combine =
            serde_json::from_str(r#"{"method":"nsga2","diversity":"genotypic"}"#).unwrap();
        assert_eq!(
            back,
            Combine::Nsga2(Nsga2Params {
                diversity: Some(Diversity::Genotypic)
            })
        );
        assert_eq!(j(&Combine::Random), r#"{"method":"random"}"#);
    }

    #[test]
    fn genotypic_diversity_is_the_mean_distance_to_the_others() {
        use crate::evolve::neat::{compatibility, initial_population};
        let p = NeatParams::default();
        let pop = initial_population(crate::model::task::Task::Aggregation, &p, 1, 0);
        let (a, b) = (pop[0].genome.clone(), pop[1].genome.clone());
        let d = genotypic_diversity(&[&a, &b, &a], &p);
        let ab = compatibility(&a, &b, &p);
        assert!(ab > 0.0);
        assert_eq!(
            d,
            vec![ab / 2.0, (ab + compatibility(&b, &a, &p)) / 2.0, ab / 2.0]
        );
        assert_eq!(genotypic_diversity(&[&a], &p), vec![0.0]);
    }

    #[test]
    fn random_scores_are_seeded_and_in_range() {
        let a = random_scores(1, 0, 0, 3, 50);
        assert_eq!(a, random_scores(1, 0, 0, 3, 50));
        assert_ne!(a, random_scores(1, 0, 0, 4, 50));
        assert!(a.iter().all(|x| (0.0..1.0).contains(x)));
    }
}
