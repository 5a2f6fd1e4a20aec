//! The `neat4j` flavour: NEAT as the authors' NEAT4J code does it (`docs/neat4j.md`
//! lists every rule with the NEAT4J source it follows, and the departures).
//!
//! Reached through [`reproduce`](fn@super::reproduce) and [`super::initial_population`] when
//! `params.flavour` is [`Flavour::Neat4j`](super::Flavour::Neat4j): the reproduction loop
//! both flavours share asks this module's rules (`Neat4j`) for each stage's choice.
//! Determinism as in the rest of [`super`]: all randomness from the one stream passed in,
//! species in list (creation) order, children in order, genes by innovation, nodes by id.

use serde::{Deserialize, Serialize};

use super::mutate::{enabled_in_innovation_order, push_split_links};
use super::reproduce::{Allocation, Rules, Speciated};
use super::select::Group;
pub use super::select::tournament;
use super::{Individual, InnovationTracker, NeatParams, NeatState, Species, SpeciesId};
use crate::controller::genome::{Activation, Genome, LinkGene, NodeGene, NodeKind};
use crate::rng::Stream;

/// What the `neat4j` flavour keeps of one species between generations (NEAT4J's
/// `Specie` / `NEATSpecie` fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeciesState {
    /// Score of the representative when it joined: the representative is the
    /// highest-scoring genome ever to join the species (`Specie.addSpecieMember`).
    pub representative_score: f64,
    /// Generations in which the species bred (`NEATSpecie.specieAge`).
    pub age: u32,
    /// Generations since its mean adjusted score or its representative's score last rose
    /// (`Specie.currentFitnessAge`).
    pub fitness_age: u32,
    /// Best mean adjusted score so far (`Specie.bestAvFitness`, initially 0).
    pub best_average: f64,
    /// Best representative score so far (`Specie.bestFitness`, initially 0).
    pub best_fitness: f64,
    /// Marked extinct: stagnant, or given no offspring (`Specie.extinct`). An extinct
    /// species still takes members at the next speciation; they are then discarded with
    /// it, unless it holds the champion.
    pub extinct: bool,
}

/// The best score of the run so far and the species it was in (NEAT4J's
/// `discoveredBest` with `KEEP.BEST.EVER=true`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Champion {
    /// The best score ever.
    pub score: f64,
    /// The species of the individual that scored it, in its generation.
    pub species: SpeciesId,
}

fn sorted_by<T: Clone, K: Ord>(v: &[T], key: impl Fn(&T) -> K) -> Vec<T> {
    let mut v = v.to_vec();
    v.sort_by_key(|x| key(x));
    v
}

/// Counts (matching, disjoint, excess) of two sorted key lists.
fn align<T>(
    a: &[T],
    b: &[T],
    key: impl Fn(&T) -> u32,
    mut on_match: impl FnMut(&T, &T),
) -> [usize; 3] {
    let (mut i, mut j) = (0, 0);
    let (mut m, mut d) = (0, 0);
    while i < a.len() && j < b.len() {
        match key(&a[i]).cmp(&key(&b[j])) {
            std::cmp::Ordering::Equal => {
                on_match(&a[i], &b[j]);
                m += 1;
                i += 1;
                j += 1;
            }
            std::cmp::Ordering::Less => {
                d += 1;
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                d += 1;
                j += 1;
            }
        }
    }
    [m, d, (a.len() - i) + (b.len() - j)]
}

/// NEAT4J's compatibility distance (`NEATSpecieManager.compatibilityScore`), over all
/// genes, node genes (aligned by id) and link genes (aligned by innovation):
/// δ = c₁·E/N + c₂·D/N + c₃·W̄, with N the gene count (nodes + links) of the larger
/// genome and W̄ = Σ|Δw| over matching links / (N − D − E) (NEAT4J's denominator, which
/// also counts matching node genes; when it is not positive, the number of matching
/// links, and 0 without any).
pub fn compatibility(a: &Genome, b: &Genome, params: &NeatParams) -> f64 {
    let (na, nb) = (sorted_by(&a.nodes, |n| n.id), sorted_by(&b.nodes, |n| n.id));
    let (la, lb) = (
        sorted_by(&a.links, |l| l.innovation),
        sorted_by(&b.links, |l| l.innovation),
    );
    let [_, dn, en] = align(&na, &nb, |n| n.id, |_, _| {});
    let mut wsum = 0.0;
    let [ml, dl, el] = align(
        &la,
        &lb,
        |l| l.innovation,
        |x, y| wsum += (x.weight - y.weight).abs(),
    );
    let n = (na.len() + la.len()).max(nb.len() + lb.len());
    if n == 0 {
        return 0.0;
    }
    let (d, e) = (dn + dl, en + el);
    let w_bar = if n > d + e {
        wsum / (n - d - e) as f64
    } else if ml > 0 {
        wsum / ml as f64
    } else {
        0.0
    };
    let n = n as f64;
    params.excess_coefficient * e as f64 / n
        + params.disjoint_coefficient * d as f64 / n
        + params.weight_coefficient * w_bar
}

/// NEAT4J's crossover (`NEATCrossover.crossOver`). `fitter` is the fitter parent (higher
/// score; on a tie the one with fewer genes, then the first). The child has exactly
/// `fitter`'s nodes and links; a gene the other parent also has is taken whole (weight
/// and enabled flag; bias and activation) from either parent with equal chance. No
/// re-enabling rule.
///
/// Draws, in order: one per matching link by innovation, then one per matching hidden or
/// output node by id.
pub fn crossover(fitter: &Genome, other: &Genome, rng: &mut Stream) -> Genome {
    let links = sorted_by(&fitter.links, |l| l.innovation)
        .into_iter()
        .map(
            |f| match other.links.iter().find(|o| o.innovation == f.innovation) {
                Some(o) if !rng.chance(0.5) => o.clone(),
                _ => f,
            },
        )
        .collect();
    let nodes = sorted_by(&fitter.nodes, |n| n.id)
        .into_iter()
        .map(|f| match other.nodes.iter().find(|o| o.id == f.id) {
            Some(o) if f.kind != NodeKind::Input && !rng.chance(0.5) => o.clone(),
            _ => f,
        })
        .collect();
    Genome {
        format: fitter.format.clone(),
        nodes,
        links,
    }
}

/// Whether `a` (score `sa`) is the fitter parent against `b` (NEAT4J's rule).
fn first_is_fitter(a: &Genome, sa: f64, b: &Genome, sb: f64) -> bool {
    if sa != sb {
        return sa > sb;
    }
    a.nodes.len() + a.links.len() <= b.nodes.len() + b.links.len()
}

/// NEAT4J's mutation (`NEATMutator.mutate`), in place. In order: each link (by
/// innovation) has its weight perturbed by U[±`weight_perturbation`) with probability
/// `weight_mutation_rate` (no cap); each hidden or output node (by id) with a sigmoid
/// factor has it perturbed by U[±`neat4j.factor_perturbation`) with probability
/// `neat4j.factor_mutation_rate`, then its bias by U[±`bias_perturbation`) with
/// probability `bias_mutation_rate`; then [`add_link`] with probability `add_link_rate`
/// and [`add_node`] with probability `add_node_rate`. Links end sorted by innovation,
/// nodes by id.
pub fn mutate(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) {
    let q = &params.neat4j;
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
    for l in &mut g.links {
        if rng.chance(params.weight_mutation_rate) {
            l.weight += rng.uniform(-params.weight_perturbation, params.weight_perturbation);
        }
    }
    for n in &mut g.nodes {
        if n.kind == NodeKind::Input {
            continue;
        }
        if let Some(Activation::Sigmoid(f)) = &mut n.activation
            && rng.chance(q.factor_mutation_rate)
        {
            *f += rng.uniform(-q.factor_perturbation, q.factor_perturbation);
        }
        if rng.chance(params.bias_mutation_rate) {
            n.bias += rng.uniform(-params.bias_perturbation, params.bias_perturbation);
        }
    }
    if rng.chance(params.add_link_rate) {
        add_link(g, tracker, params, rng);
    }
    if rng.chance(params.add_node_rate) {
        add_node(g, tracker, params, rng);
    }
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
}

/// NEAT4J's add-link (`NEATMutator.mutateAddLink`): up to `neat4j.link_attempts` times,
/// draw a source and a target uniformly among all nodes (by id); the first pair whose
/// target is not an input and that is not linked yet (enabled or not) gets a link with a
/// weight uniform in ±`new_link_weight`. Recurrent and self links are allowed. Returns
/// whether a link was added.
pub fn add_link(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) -> bool {
    let ids: Vec<(u32, NodeKind)> = sorted_by(&g.nodes, |n| n.id)
        .iter()
        .map(|n| (n.id, n.kind))
        .collect();
    if ids.is_empty() {
        return false;
    }
    for _ in 0..params.neat4j.link_attempts {
        let (source, _) = ids[rng.below(ids.len() as u64) as usize];
        let (target, kind) = ids[rng.below(ids.len() as u64) as usize];
        if kind == NodeKind::Input
            || g.links
                .iter()
                .any(|l| l.source == source && l.target == target)
        {
            continue;
        }
        let weight = rng.uniform(-params.new_link_weight, params.new_link_weight);
        g.links.push(LinkGene {
            innovation: tracker.link(source, target),
            source,
            target,
            weight,
            enabled: true,
        });
        return true;
    }
    false
}

/// NEAT4J's add-node (`NEATMutator.mutateAddNode`): splits one enabled link, chosen
/// uniformly in innovation order, with a new [`Activation::Tanh`] hidden node whose bias
/// is uniform in ±`neat4j.hidden_bias`: source → node with weight 1, node → target with
/// the old weight. As in NEAT4J, the split link's gene is removed (NEAT4J overwrites it
/// with the node gene). Returns false, drawing nothing, when no link is enabled.
pub fn add_node(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) -> bool {
    let enabled = enabled_in_innovation_order(g);
    if enabled.is_empty() {
        return false;
    }
    let at = enabled[rng.below(enabled.len() as u64) as usize];
    let old = g.links.remove(at);
    let split = tracker.split(&old);
    let h = params.neat4j.hidden_bias;
    let bias = rng.uniform(-h, h);
    g.nodes.push(NodeGene {
        id: split.node,
        kind: NodeKind::Hidden,
        bias,
        activation: Some(Activation::Tanh),
    });
    push_split_links(g, &split, &old);
    true
}

/// NEAT4J's offspring counts (`NEATGeneticAlgorithm.spawn`,
/// `Species.calcSpecieOffspringCount`): species `k` of the list gets
/// ⌊`averages[k]` / Σ averages × `population`⌋ (0 when the sum is 0: Java's `(int)NaN`),
/// except the last, which gets what is left.
pub fn offspring_counts(averages: &[f64], population: u32) -> Vec<u32> {
    let total: f64 = averages.iter().sum();
    let mut made = 0u32;
    let n = averages.len();
    averages
        .iter()
        .enumerate()
        .map(|(k, &a)| {
            let c = if k + 1 == n {
                population - made
            } else {
                // `as` saturates: NaN → 0, as Java's (int) cast.
                ((a / total * population as f64).floor() as u32).min(population - made)
            };
            made += c;
            c
        })
        .collect()
}

impl SpeciesState {
    /// A new species' state, its representative scoring `score`.
    fn fresh(score: f64) -> SpeciesState {
        SpeciesState {
            representative_score: score,
            age: 0,
            fitness_age: 0,
            best_average: 0.0,
            best_fitness: 0.0,
            extinct: false,
        }
    }
}

/// The `neat4j` flavour's choice at each stage of the shared reproduction loop
/// ([`reproduce`](fn@super::reproduce), scores already checked):
/// `NEATGeneticAlgorithm.runEvolutionCycle`.
pub(super) struct Neat4j;

impl Rules for Neat4j {
    /// `Species.resetSpecies`, then `NEATGeneticAlgorithm.speciatePopulation`.
    fn speciate(
        &self,
        pop: &[Individual],
        scores: &[f64],
        state: &mut NeatState,
        params: &NeatParams,
    ) -> Vec<usize> {
        reset_species(state, params);
        speciate_population(pop, scores, state, params)
    }

    /// Marked extinct (by [`reset_species`], before speciation).
    fn stagnation(&self, state: &NeatState, _params: &NeatParams) -> Vec<bool> {
        state
            .species
            .iter()
            .map(|s| s.neat4j.as_ref().is_some_and(|n| n.extinct))
            .collect()
    }

    /// None drawn: speciation has already replaced each representative by a member that
    /// scored higher.
    fn representatives(
        &self,
        _pop: &[Individual],
        _members: &[Vec<usize>],
        _state: &mut NeatState,
        _rng: &mut Stream,
    ) {
    }

    /// The champion ([`update_champion`]), `Species.removeExtinctSpecies`
    /// ([`remove_extinct`]), `Species.shareFitness` ([`share_fitness`]), then
    /// [`offspring_counts`] over the species left, in list order.
    fn allocate(&self, s: &Speciated<'_>, _stagnant: &[bool], state: &mut NeatState) -> Allocation {
        let champ_species = update_champion(s, state);
        let (removed, valid) = remove_extinct(s.members, champ_species, state);
        let averages = share_fitness(&valid, s, state);
        let valid_counts = offspring_counts(&averages, s.params.population);
        let mut counts = vec![0u32; state.species.len()];
        for (&k, &c) in valid.iter().zip(&valid_counts) {
            counts[k] = c;
        }
        Allocation {
            breeding: valid,
            counts,
            retained: removed.iter().map(|&r| !r).collect(),
        }
    }

    /// `NEATSpecie.produceOffspring`: the top `survival_fraction`, rounded up.
    fn pool_size(&self, size: usize, params: &NeatParams) -> usize {
        (size as f64 * params.survival_fraction).ceil() as usize
    }

    /// Every species with offspring has its best member copied.
    fn elite_min_size(&self, _params: &NeatParams) -> usize {
        1
    }

    /// A [`tournament`] of `neat4j.tournament_size` in the pool.
    fn select(
        &self,
        group: &Group,
        scores: &[f64],
        params: &NeatParams,
        rng: &mut Stream,
    ) -> usize {
        tournament(group.parents(), scores, params.neat4j.tournament_size, rng)
    }

    /// No interspecies mating: the mate comes from the parent's pool.
    fn interspecies_rate(&self, _params: &NeatParams) -> Option<f64> {
        None
    }

    fn first_is_fitter(&self, a: &Genome, sa: f64, b: &Genome, sb: f64) -> bool {
        first_is_fitter(a, sa, b, sb)
    }

    /// NEAT4J's [`crossover`].
    fn crossover(
        &self,
        fitter: &Genome,
        other: &Genome,
        _params: &NeatParams,
        rng: &mut Stream,
    ) -> Genome {
        crossover(fitter, other, rng)
    }

    /// NEAT4J's [`mutate`].
    fn mutate(
        &self,
        g: &mut Genome,
        tracker: &mut InnovationTracker,
        params: &NeatParams,
        rng: &mut Stream,
    ) {
        mutate(g, tracker, params, rng)
    }

    /// `NEATSpecie.produceOffspring`: a breeding species given no offspring is marked
    /// extinct; the others age by one.
    fn bookkeeping(&self, state: &mut NeatState, alloc: &Allocation) {
        for &k in &alloc.breeding {
            let n4 = state.species[k].neat4j.as_mut().expect("set above");
            if alloc.counts[k] == 0 {
                n4.extinct = true;
            } else {
                n4.age += 1;
            }
        }
    }

    /// NEATGeneticAlgorithm.runEvolutionCycle: the threshold moves toward the target
    /// number of valid species (not extinct, or the champion's, with members).
    fn move_threshold(&self, state: &mut NeatState, alloc: &Allocation, params: &NeatParams) {
        let champ_species = state.champion.expect("set by allocate").species;
        let n_valid = alloc
            .breeding
            .iter()
            .filter(|&&k| alloc.counts[k] > 0 || state.species[k].id == champ_species)
            .count();
        let target = params.target_species as usize;
        if n_valid > target {
            state.threshold += params.threshold_step;
        } else if n_valid < target && state.threshold > params.threshold_step {
            state.threshold -= params.threshold_step;
        }
    }
}

/// `Species.resetSpecies`: stagnant species (`fitness_age` ≥ `stagnation`) are marked
/// extinct; they still take members.
fn reset_species(state: &mut NeatState, params: &NeatParams) {
    for s in &mut state.species {
        let n4 = s
            .neat4j
            .get_or_insert_with(|| SpeciesState::fresh(s.best_score));
        if !n4.extinct && n4.fitness_age >= params.stagnation {
            n4.extinct = true;
        }
    }
}

/// `NEATGeneticAlgorithm.speciatePopulation`: each individual joins the first species in
/// list order whose representative is closer than the threshold (no species is dropped);
/// the representative is replaced by a member that scores higher. Returns each
/// individual's position in `state.species`.
fn speciate_population(
    pop: &[Individual],
    scores: &[f64],
    state: &mut NeatState,
    params: &NeatParams,
) -> Vec<usize> {
    let generation = state.generation;
    let mut assign = Vec::with_capacity(pop.len());
    for (i, ind) in pop.iter().enumerate() {
        let found = state
            .species
            .iter()
            .position(|s| compatibility(&ind.genome, &s.representative, params) < state.threshold);
        let k = match found {
            Some(k) => {
                let s = &mut state.species[k];
                let n4 = s.neat4j.as_mut().expect("set above");
                if scores[i] > n4.representative_score {
                    s.representative = ind.genome.clone();
                    n4.representative_score = scores[i];
                }
                k
            }
            None => {
                let id = SpeciesId(state.next_species);
                state.next_species += 1;
                state.species.push(Species {
                    id,
                    representative: ind.genome.clone(),
                    created: generation,
                    best_score: f64::NEG_INFINITY,
                    last_improved: generation,
                    neat4j: Some(SpeciesState::fresh(scores[i])),
                });
                state.species.len() - 1
            }
        };
        assign.push(k);
    }
    assign
}

/// The generation's best (first on ties) and the best ever (a later tie wins): updates
/// `state.champion` and returns the champion's species.
fn update_champion(s: &Speciated<'_>, state: &mut NeatState) -> SpeciesId {
    let scores = s.scores;
    let gen_best = (0..s.pop.len()).fold(0, |b, i| if scores[i] > scores[b] { i } else { b });
    if state.champion.is_none_or(|c| scores[gen_best] >= c.score) {
        state.champion = Some(Champion {
            score: scores[gen_best],
            species: state.species[s.assign[gen_best]].id,
        });
    }
    state.champion.expect("set above").species
}

/// `Species.removeExtinctSpecies`: extinct or empty species go, with their members,
/// unless they hold the champion or are the last in the list; those are reprieved.
/// Returns which species go and the valid ones (kept, with members), in list order.
fn remove_extinct(
    members: &[Vec<usize>],
    champ_species: SpeciesId,
    state: &mut NeatState,
) -> (Vec<bool>, Vec<usize>) {
    let n_species = state.species.len();
    let mut removed = vec![false; n_species];
    let mut left = n_species;
    for k in 0..n_species {
        let s = &mut state.species[k];
        let n4 = s.neat4j.as_mut().expect("set above");
        if n4.extinct || members[k].is_empty() {
            if s.id != champ_species && left > 1 {
                removed[k] = true;
                left -= 1;
            } else {
                n4.extinct = false;
                n4.fitness_age = 0;
            }
        }
    }
    let mut valid: Vec<usize> = (0..n_species)
        .filter(|&k| !removed[k] && !members[k].is_empty())
        .collect();
    if valid.is_empty() {
        // NEAT4J would have no parents here; keep every species that has members.
        removed.fill(false);
        valid = (0..n_species).filter(|&k| !members[k].is_empty()).collect();
        for &k in &valid {
            let n4 = state.species[k].neat4j.as_mut().expect("set above");
            n4.extinct = false;
        }
    }
    (removed, valid)
}

/// `Species.shareFitness`: per valid species the age factor, the mean adjusted score
/// (returned, in `valid`'s order) and the fitness age.
fn share_fitness(valid: &[usize], s: &Speciated<'_>, state: &mut NeatState) -> Vec<f64> {
    let q = &s.params.neat4j;
    let mut averages = Vec::with_capacity(valid.len());
    for &k in valid {
        let n4 = state.species[k].neat4j.as_mut().expect("set above");
        let factor = q.age_factor(n4.age);
        let m = &s.members[k];
        let avg = m.iter().map(|&i| s.scores[i] * factor).sum::<f64>() / m.len() as f64;
        if avg > n4.best_average {
            n4.fitness_age = 0;
            n4.best_average = avg;
        } else if n4.representative_score > n4.best_fitness {
            n4.fitness_age = 0;
            n4.best_fitness = n4.representative_score;
        } else {
            n4.fitness_age += 1;
        }
        averages.push(avg);
    }
    averages
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::genome::FORMAT;
    use crate::evolve::neat::{Child, Flavour, GenomeId, Neat4jParams, Origin, initial_population};
    use crate::model::task::Task;
    use crate::rng::{Purpose, stream};

    fn params() -> NeatParams {
        NeatParams {
            flavour: Flavour::Neat4j,
            ..NeatParams::default()
        }
    }

    fn node(id: u32, kind: NodeKind, bias: f64) -> NodeGene {
        NodeGene {
            id,
            kind,
            bias,
            activation: None,
        }
    }

    fn link(innovation: u32, source: u32, target: u32, weight: f64) -> LinkGene {
        LinkGene {
            innovation,
            source,
            target,
            weight,
            enabled: true,
        }
    }

    fn genome(nodes: Vec<NodeGene>, links: Vec<LinkGene>) -> Genome {
        Genome {
            format: FORMAT.into(),
            nodes,
            links,
        }
    }

    /// Input 0, output 1, link 0→1.
    fn small(w: f64) -> Genome {
        genome(
            vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.0),
            ],
            vec![link(0, 0, 1, w)],
        )
    }

    /// `small` with two hidden nodes 2 and 3 and four more links.
    fn big(w: f64) -> Genome {
        let mut g = small(w);
        g.nodes.push(node(2, NodeKind::Hidden, 0.0));
        g.nodes.push(node(3, NodeKind::Hidden, 0.0));
        g.links.extend([
            link(1, 0, 2, w),
            link(2, 2, 1, w),
            link(3, 0, 3, w),
            link(4, 3, 1, w),
        ]);
        g
    }

    #[test]
    fn age_penalty_and_youth_boost() {
        let q = Neat4jParams::default();
        for (age, f) in [
            (0, 1.2),
            (9, 1.2),
            (10, 1.0),
            (80, 1.0),
            (81, 0.7),
            (500, 0.7),
        ] {
            assert_eq!(q.age_factor(age), f, "age {age}");
        }
        // Equal raw means; a young species (×1.2) against a middle-aged one: 22 children
        // split ⌊1.2/2.2·22⌋ = 12 and the rest, 10.
        assert_eq!(offspring_counts(&[1.2 * 0.5, 0.5], 22), vec![12, 10]);
        assert_eq!(offspring_counts(&[0.0, 0.0, 0.0], 7), vec![0, 0, 7]);
        assert_eq!(offspring_counts(&[1.0, 1.0, 1.0], 10), vec![3, 3, 4]);
    }

    /// Two species (small and big genomes); ages set by hand; the species' adjusted
    /// means decide the offspring.
    #[test]
    fn species_scores_are_adjusted_by_age() {
        let p = NeatParams {
            population: 22,
            ..params()
        };
        let pop: Vec<Individual> = (0..22)
            .map(|i| Individual {
                id: GenomeId(i),
                genome: if i < 11 { small(0.5) } else { big(0.5) },
            })
            .collect();
        // δ(small, big) = 6/9 = 0.667 ≥ 0.5: two species.
        assert!((compatibility(&small(0.5), &big(0.5), &p) - 6.0 / 9.0).abs() < 1e-15);
        let scores = vec![1.0; 22];
        let mut state = NeatState::new(&pop, &p);
        assert_eq!(state.threshold(), 0.5);
        let mut r = stream(1, Purpose::Reproduction, &[]);
        let rep = super::super::reproduce(&pop, &scores, &mut state, &p, &mut r).unwrap();
        assert_eq!(rep.summary.len(), 2);
        assert_eq!(
            (rep.summary[0].offspring, rep.summary[1].offspring),
            (11, 11)
        );
        // Make species 0 middle-aged (×1) and species 1 young (×1.2); the same
        // population again.
        state.species[0].neat4j.as_mut().unwrap().age = 40;
        state.species[1].neat4j.as_mut().unwrap().age = 3;
        let rep = super::super::reproduce(&pop, &scores, &mut state, &p, &mut r).unwrap();
        // ⌊1/2.2·22⌋ = 10, the rest 12.
        assert_eq!(
            (rep.summary[0].offspring, rep.summary[1].offspring),
            (10, 12)
        );
        // Old (×0.7) against young (×1.2): ⌊0.7/1.9·22⌋ = 8.
        state.species[0].neat4j.as_mut().unwrap().age = 81;
        let rep = super::super::reproduce(&pop, &scores, &mut state, &p, &mut r).unwrap();
        assert_eq!(
            (rep.summary[0].offspring, rep.summary[1].offspring),
            (8, 14)
        );
        // Every species' best member is copied first.
        assert_eq!(rep.children[0].origin, Origin::Champion);
        assert_eq!(rep.children[8].origin, Origin::Champion);
    }

    #[test]
    fn initial_genomes_have_neat4j_ranges() {
        let p = params();
        let pop = initial_population(Task::Aggregation, &p, 7, 0);
        assert_eq!(pop.len(), 200);
        for ind in &pop {
            let g = &ind.genome;
            g.validate(Task::Aggregation, "t").unwrap();
            assert_eq!(g.links.len(), 17 * 3);
            assert!(g.links.iter().all(|l| (-1.0..1.0).contains(&l.weight)));
            for n in &g.nodes {
                match n.kind {
                    NodeKind::Output => {
                        assert!(n.bias <= 0.0 && n.bias > -1.0, "bias {}", n.bias);
                        let Some(Activation::Sigmoid(f)) = n.activation else {
                            panic!("output without a factor")
                        };
                        assert!((-1.0..1.0).contains(&f), "factor {f}");
                    }
                    _ => assert!(n.activation.is_none() && n.bias == 0.0),
                }
            }
        }
        // Drawn from the seeded streams: reproducible, and different per run.
        assert_eq!(pop, initial_population(Task::Aggregation, &p, 7, 0));
        assert_ne!(pop, initial_population(Task::Aggregation, &p, 7, 1));
        // The stanley flavour's population is unchanged by the new code.
        let s = initial_population(Task::Aggregation, &NeatParams::default(), 7, 0);
        assert!(s[0].genome.nodes.iter().all(|n| n.activation.is_none()));
    }

    #[test]
    fn compatibility_counts_nodes_and_links() {
        let p = params();
        // Same structure, weights 0.5 and 0.1: 3 genes, no mismatch, W̄ = 0.4/3.
        let d = compatibility(&small(0.5), &small(0.1), &p);
        assert!((d - 0.4 * 0.4 / 3.0).abs() < 1e-15, "{d}");
        assert_eq!(compatibility(&big(0.3), &big(0.3), &p), 0.0);
    }

    #[test]
    fn add_node_replaces_the_link_with_a_tanh_node() {
        let p = params();
        let mut g = small(0.8);
        let mut t = InnovationTracker::from_genomes([&g]);
        t.begin_generation(1);
        let mut r = stream(4, Purpose::Reproduction, &[]);
        assert!(add_node(&mut g, &mut t, &p, &mut r));
        assert_eq!(g.links.len(), 2, "the split link is gone");
        assert!(g.links.iter().all(|l| l.innovation != 0));
        let h = g.nodes.iter().find(|n| n.kind == NodeKind::Hidden).unwrap();
        assert_eq!(h.activation, Some(Activation::Tanh));
        assert!((-1.0..1.0).contains(&h.bias));
        let w: Vec<f64> = g.links.iter().map(|l| l.weight).collect();
        assert_eq!(w, vec![1.0, 0.8]);
    }

    #[test]
    fn crossover_takes_the_fitter_structure() {
        let (a, b) = (big(0.2), small(0.9));
        let mut r = stream(5, Purpose::Reproduction, &[]);
        let c = crossover(&a, &b, &mut r);
        assert_eq!(c.links.len(), 5);
        assert!([0.2, 0.9].contains(&c.links[0].weight));
        assert!(c.links[1..].iter().all(|l| l.weight == 0.2));
        // On equal scores the smaller genome is the fitter.
        assert!(!first_is_fitter(&a, 1.0, &b, 1.0));
        assert!(first_is_fitter(&a, 2.0, &b, 1.0));
    }

    fn synthetic_score(g: &Genome) -> f64 {
        let w: f64 = g.links.iter().filter(|l| l.enabled).map(|l| l.weight).sum();
        let hidden = g
            .nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Hidden)
            .count();
        1.0 / (1.0 + (w - 3.0).powi(2)) + 0.05 * hidden.min(5) as f64
    }

    fn evolve(p: &NeatParams, seed: u64, generations: u32) -> (NeatState, Vec<Individual>) {
        let mut pop = initial_population(Task::Aggregation, p, seed, 0);
        let mut state = NeatState::new(&pop, p);
        for g in 0..generations {
            let scores: Vec<f64> = pop.iter().map(|i| synthetic_score(&i.genome)).collect();
            let mut r = stream(seed, Purpose::Reproduction, &[0, g as u64]);
            let rep = super::super::reproduce(&pop, &scores, &mut state, p, &mut r).unwrap();
            assert_eq!(rep.children.len(), p.population as usize);
            assert_eq!(rep.species.len(), pop.len());
            pop = rep.children.iter().map(Child::individual).collect();
            for i in &pop {
                i.genome.validate(Task::Aggregation, "child").unwrap();
            }
        }
        (state, pop)
    }

    #[test]
    fn short_neat4j_evolution_is_deterministic() {
        let p = NeatParams {
            population: 40,
            add_link_rate: 0.3,
            add_node_rate: 0.2,
            ..params()
        };
        let (s1, p1) = evolve(&p, 9, 12);
        let (s2, p2) = evolve(&p, 9, 12);
        assert_eq!(p1, p2);
        assert_eq!(s1, s2);
        let (_, p3) = evolve(&p, 10, 12);
        assert_ne!(p1, p3);
        // Structure grew, with tanh hidden nodes.
        assert!(p1.iter().any(|i| {
            i.genome
                .nodes
                .iter()
                .any(|n| n.activation == Some(Activation::Tanh))
        }));
        // The state round-trips through JSON (resume).
        let j = serde_json::to_string(&s1).unwrap();
        assert_eq!(serde_json::from_str::<NeatState>(&j).unwrap(), s1);
    }
}
