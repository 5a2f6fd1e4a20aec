//! Reproduction: the one loop both flavours share ([`reproduce`]) and what it returns
//! ([`Reproduction`]).
//!
//! The loop calls one function per stage, in this order: speciate → species statistics →
//! stagnation → representatives → offspring allocation → breeding pools → per species:
//! elitism, then per child parent selection, crossover (with mate selection) or a clone,
//! mutation → species bookkeeping → threshold → summary → retained species. What differs
//! between the flavours is a choice at some stage, made by a [`Rules`] value: `Stanley`
//! (`stanley.rs`) or `Neat4j` (`neat4j.rs`). The random draws happen in the order of the
//! stages, so each flavour draws exactly what its own loop used to.

use serde::{Deserialize, Serialize};

use super::select::{Group, breeding_pools};
use super::stanley::Stanley;
use super::{
    Child, Flavour, Individual, InnovationTracker, NeatError, NeatParams, NeatState, Origin,
    SpeciesId, neat4j::Neat4j,
};
use crate::controller::genome::Genome;
use crate::rng::Stream;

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

/// Breeds the next generation from an evaluated one (DESIGN section 8).
///
/// Steps: speciate `pop` ([`compatibility`](super::compatibility) below the threshold,
/// against the previous generation's representatives); update each species' best score;
/// move the threshold by `threshold_step` toward `target_species` (never below
/// `threshold_floor`); pick new representatives at random. Offspring go to species in
/// proportion to the sum of their members' shared scores (score / species size, i.e. the
/// species' mean score), rounded by [`allocate`](super::allocate); a species that has not
/// improved for `stagnation` generations gets none unless it holds the population's best
/// score (first index on ties). Within a species the best `survival_fraction` reproduce; a
/// species of at least `elite_min_size` first keeps its champion unchanged; every other
/// child is a crossover (probability `crossover_rate`, the mate from another species with
/// probability `interspecies_rate`) or a clone, then [`mutate`](fn@super::mutate)d. In a
/// crossover the fitter parent is the higher score, then the one with fewer links, then the
/// first parent. Species that get no offspring go extinct.
///
/// Scores must be finite and ≥ 0, one per individual; `params` must have passed
/// [`NeatParams::validate`]. The result has exactly `params.population` children with
/// fresh ids. On an error nothing in `state` has changed.
///
/// With `params.flavour` [`Flavour::Neat4j`] the generation is bred by NEAT4J's rules
/// instead ([`neat4j`](super::neat4j); `docs/neat4j.md`): the same inputs, outputs and
/// guarantees.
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
    Ok(match params.flavour {
        Flavour::Stanley => breed(&Stanley, pop, scores, state, params, rng),
        Flavour::Neat4j => breed(&Neat4j, pop, scores, state, params, rng),
    })
}

/// A flavour's choice at each stage of the shared loop ([`breed`]). The loop calls the
/// methods in a fixed order, once per generation, species or child as documented.
pub(super) trait Rules {
    /// Speciation: puts each individual of `pop` in a species of `state.species` (founding
    /// new ones, dropping or keeping empty ones) and returns each individual's position in
    /// `state.species`.
    fn speciate(
        &self,
        pop: &[Individual],
        scores: &[f64],
        state: &mut NeatState,
        params: &NeatParams,
    ) -> Vec<usize>;

    /// Stagnation, after the species statistics: one flag per species of
    /// `state.species` (the summary's `stagnant`).
    fn stagnation(&self, state: &NeatState, params: &NeatParams) -> Vec<bool>;

    /// The representatives the next speciation compares with, chosen after the statistics
    /// from each species' members (`members`, population indices).
    fn representatives(
        &self,
        pop: &[Individual],
        members: &[Vec<usize>],
        state: &mut NeatState,
        rng: &mut Stream,
    );

    /// Offspring allocation (with extinction): which species breed, and how many
    /// children each gets.
    fn allocate(&self, s: &Speciated<'_>, stagnant: &[bool], state: &mut NeatState) -> Allocation;

    /// How many of a species' `size` best members may reproduce (clamped to [1, `size`]
    /// by the caller).
    fn pool_size(&self, size: usize, params: &NeatParams) -> usize;

    /// Elitism: a species with offspring and at least this many members first keeps its
    /// champion unchanged.
    fn elite_min_size(&self, params: &NeatParams) -> usize;

    /// Parent selection from `group`'s pool: a population index.
    fn select(&self, group: &Group, scores: &[f64], params: &NeatParams, rng: &mut Stream)
    -> usize;

    /// Interspecies mating: the probability that a crossover's mate comes from another
    /// species (drawn only when there is another species), or `None` for never (no draw).
    fn interspecies_rate(&self, params: &NeatParams) -> Option<f64>;

    /// Whether the parent `a` (score `sa`) is the fitter against the mate `b` (score `sb`).
    fn first_is_fitter(&self, a: &Genome, sa: f64, b: &Genome, sb: f64) -> bool;

    /// Crossover of the fitter parent with the other.
    fn crossover(
        &self,
        fitter: &Genome,
        other: &Genome,
        params: &NeatParams,
        rng: &mut Stream,
    ) -> Genome;

    /// Mutation of a child (not of a kept champion).
    fn mutate(
        &self,
        g: &mut Genome,
        tracker: &mut InnovationTracker,
        params: &NeatParams,
        rng: &mut Stream,
    );

    /// Species bookkeeping after breeding (none by default).
    fn bookkeeping(&self, _state: &mut NeatState, _alloc: &Allocation) {}

    /// Moves the compatibility threshold for the next speciation.
    fn move_threshold(&self, state: &mut NeatState, alloc: &Allocation, params: &NeatParams);
}

/// One speciated generation: what offspring allocation reads.
pub(super) struct Speciated<'a> {
    /// The population.
    pub(super) pop: &'a [Individual],
    /// One score per individual.
    pub(super) scores: &'a [f64],
    /// The parameters.
    pub(super) params: &'a NeatParams,
    /// Each individual's position in `state.species`.
    pub(super) assign: &'a [usize],
    /// Each species' members (population indices, in population order).
    pub(super) members: &'a [Vec<usize>],
}

/// The outcome of offspring allocation.
pub(super) struct Allocation {
    /// The species that breed (positions in `state.species`), in breeding order.
    pub(super) breeding: Vec<usize>,
    /// Children of each species of `state.species` (0 outside `breeding`).
    pub(super) counts: Vec<u32>,
    /// Whether each species of `state.species` lives on into the next generation.
    pub(super) retained: Vec<bool>,
}

/// Each species' members and best score in this generation.
struct Statistics {
    /// Population indices of each species' members, in population order.
    members: Vec<Vec<usize>>,
    /// The best score of each species' members (−∞ for a species without any).
    best: Vec<f64>,
}

/// One generation's reproduction, every stage in order, the flavour's choices from
/// `rules`; scores already checked.
fn breed<R: Rules>(
    rules: &R,
    pop: &[Individual],
    scores: &[f64],
    state: &mut NeatState,
    params: &NeatParams,
    rng: &mut Stream,
) -> Reproduction {
    state.innovations.begin_generation(state.generation);
    let assign = rules.speciate(pop, scores, state, params);
    let stats = statistics(&assign, scores, state);
    let stagnant = rules.stagnation(state, params);
    rules.representatives(pop, &stats.members, state, rng);
    let speciated = Speciated {
        pop,
        scores,
        params,
        assign: &assign,
        members: &stats.members,
    };
    let alloc = rules.allocate(&speciated, &stagnant, state);
    let groups = breeding_pools(&stats.members, &alloc.breeding, scores, |n| {
        rules.pool_size(n, params)
    });
    let breeder = Breeder {
        rules,
        pop,
        scores,
        params,
        groups: &groups,
    };
    let children = breeder.children(&alloc.counts, state, rng);
    debug_assert_eq!(children.len(), params.population as usize);
    rules.bookkeeping(state, &alloc);
    rules.move_threshold(state, &alloc, params);
    let summary = summary(state, &stats, &alloc.counts, &stagnant);
    let species = assign.iter().map(|&k| state.species[k].id).collect();
    let mut k = 0;
    state.species.retain(|_| {
        k += 1;
        alloc.retained[k - 1]
    });
    state.generation += 1;
    Reproduction {
        species,
        summary,
        children,
    }
}

/// Species statistics: each species' members and best score; a species whose best rose
/// records it (`best_score`, `last_improved`).
fn statistics(assign: &[usize], scores: &[f64], state: &mut NeatState) -> Statistics {
    let generation = state.generation;
    let n_species = state.species.len();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_species];
    for (i, &k) in assign.iter().enumerate() {
        members[k].push(i);
    }
    let mut best = vec![f64::NEG_INFINITY; n_species];
    for (k, m) in members.iter().enumerate() {
        best[k] = m
            .iter()
            .map(|&i| scores[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let s = &mut state.species[k];
        if best[k] > s.best_score {
            s.best_score = best[k];
            s.last_improved = generation;
        }
    }
    Statistics { members, best }
}

/// The summary: every species with members, by position.
fn summary(
    state: &NeatState,
    stats: &Statistics,
    counts: &[u32],
    stagnant: &[bool],
) -> Vec<SpeciesSummary> {
    (0..state.species.len())
        .filter(|&k| !stats.members[k].is_empty())
        .map(|k| SpeciesSummary {
            id: state.species[k].id,
            size: stats.members[k].len() as u32,
            offspring: counts[k],
            best_score: stats.best[k],
            stagnant: stagnant[k],
        })
        .collect()
}

/// What breeding reads: the flavour, the evaluated population and the breeding pools.
struct Breeder<'a, R> {
    rules: &'a R,
    pop: &'a [Individual],
    scores: &'a [f64],
    params: &'a NeatParams,
    groups: &'a [Group],
}

impl<R: Rules> Breeder<'_, R> {
    /// The children of every breeding species in turn, `counts[k]` for species `k`:
    /// its champion first when elitism keeps it, then [`Breeder::offspring`].
    fn children(&self, counts: &[u32], state: &mut NeatState, rng: &mut Stream) -> Vec<Child> {
        let mut children = Vec::with_capacity(self.params.population as usize);
        for (at, g) in self.groups.iter().enumerate() {
            let count = counts[g.species];
            let species = state.species[g.species].id;
            let mut made = 0;
            if count > 0 && g.ranked.len() >= self.rules.elite_min_size(self.params) {
                let champ = &self.pop[g.ranked[0]];
                children.push(Child {
                    id: state.take_genome_id(),
                    genome: champ.genome.clone(),
                    origin: Origin::Champion,
                    parent: champ.id,
                    mate: None,
                    species,
                });
                made += 1;
            }
            while made < count {
                children.push(self.offspring(at, species, state, rng));
                made += 1;
            }
        }
        children
    }

    /// One child of the species of group `at`: parent selection, then a crossover
    /// (probability `crossover_rate`) with a selected mate or a clone, then mutation.
    fn offspring(
        &self,
        at: usize,
        species: SpeciesId,
        state: &mut NeatState,
        rng: &mut Stream,
    ) -> Child {
        let (rules, pop, scores, params) = (self.rules, self.pop, self.scores, self.params);
        let parent = rules.select(&self.groups[at], scores, params, rng);
        let (mut genome, origin, mate) = if rng.chance(params.crossover_rate) {
            let mate = rules.select(self.mate_group(at, rng), scores, params, rng);
            let (a, b) = (&pop[parent].genome, &pop[mate].genome);
            let child = if rules.first_is_fitter(a, scores[parent], b, scores[mate]) {
                rules.crossover(a, b, params, rng)
            } else {
                rules.crossover(b, a, params, rng)
            };
            (child, Origin::Crossover, Some(pop[mate].id))
        } else {
            (pop[parent].genome.clone(), Origin::Clone, None)
        };
        rules.mutate(&mut genome, &mut state.innovations, params, rng);
        Child {
            id: state.take_genome_id(),
            genome,
            origin,
            parent: pop[parent].id,
            mate,
            species,
        }
    }

    /// Mate selection's species: another breeding species, uniformly, with the flavour's
    /// interspecies probability (drawn only when there is another), else group `at`'s own.
    fn mate_group(&self, at: usize, rng: &mut Stream) -> &Group {
        let n = self.groups.len();
        match self.rules.interspecies_rate(self.params) {
            Some(rate) if n > 1 && rng.chance(rate) => {
                let other = rng.below(n as u64 - 1) as usize;
                &self.groups[if other >= at { other + 1 } else { other }]
            }
            _ => &self.groups[at],
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::{BTreeMap, BTreeSet};

    use super::*;
    use crate::controller::genome::NodeKind;
    use crate::evolve::neat::test_util::rng;
    use crate::evolve::neat::{GenomeId, initial_population};
    use crate::model::task::Task;
    use crate::rng::{Purpose, stream};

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
