//! The `neat4j` flavour: NEAT as the authors' NEAT4J code does it (`docs/neat4j.md`
//! lists every rule with the NEAT4J source it follows, and the departures).
//!
//! Reached through [`super::reproduce`] and [`super::initial_population`] when
//! `params.flavour` is [`Flavour::Neat4j`]. Determinism as in the rest of [`super`]: all
//! randomness from the one stream passed in, species in list (creation) order, children
//! in order, genes by innovation, nodes by id.

use serde::{Deserialize, Serialize};

use super::{
    Child, Flavour, Genome, Individual, InnovationTracker, LinkGene, NeatParams, NeatState,
    NodeGene, NodeKind, Origin, Reproduction, Species, SpeciesId, SpeciesSummary,
};
use crate::genome::Activation;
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

/// A tournament (`TournamentSelector.performATournament`): `size` draws with replacement
/// from `pool` (population indices); the winner is the first draw unless a later one
/// scores strictly higher. Draws `size` numbers.
pub fn tournament(pool: &[usize], scores: &[f64], size: u32, rng: &mut Stream) -> usize {
    let mut best = pool[rng.below(pool.len() as u64) as usize];
    for _ in 1..size {
        let c = pool[rng.below(pool.len() as u64) as usize];
        if scores[c] > scores[best] {
            best = c;
        }
    }
    best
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
    let mut enabled: Vec<usize> = (0..g.links.len()).filter(|&i| g.links[i].enabled).collect();
    if enabled.is_empty() {
        return false;
    }
    enabled.sort_by_key(|&i| g.links[i].innovation);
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

/// [`super::reproduce`] for the `neat4j` flavour (scores already checked).
pub(super) fn reproduce(
    pop: &[Individual],
    scores: &[f64],
    state: &mut NeatState,
    params: &NeatParams,
    rng: &mut Stream,
) -> Reproduction {
    debug_assert_eq!(params.flavour, Flavour::Neat4j);
    let q = &params.neat4j;
    let generation = state.generation;
    state.innovations.begin_generation(generation);
    let fresh = |score: f64| SpeciesState {
        representative_score: score,
        age: 0,
        fitness_age: 0,
        best_average: 0.0,
        best_fitness: 0.0,
        extinct: false,
    };

    // Species.resetSpecies: stagnant species are marked extinct (they still take members).
    for s in &mut state.species {
        let n4 = s.neat4j.get_or_insert_with(|| fresh(s.best_score));
        if !n4.extinct && n4.fitness_age >= params.stagnation {
            n4.extinct = true;
        }
    }
    let stagnant: Vec<bool> = state
        .species
        .iter()
        .map(|s| s.neat4j.as_ref().is_some_and(|n| n.extinct))
        .collect();

    // NEATGeneticAlgorithm.speciatePopulation: first species in list order whose
    // representative is closer than the threshold; the representative is replaced by a
    // member that scores higher.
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
                    neat4j: Some(fresh(scores[i])),
                });
                state.species.len() - 1
            }
        };
        assign.push(k);
    }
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

    // The generation's best (first on ties) and the best ever (a later tie wins).
    let gen_best = (0..pop.len()).fold(0, |b, i| if scores[i] > scores[b] { i } else { b });
    if state.champion.is_none_or(|c| scores[gen_best] >= c.score) {
        state.champion = Some(Champion {
            score: scores[gen_best],
            species: state.species[assign[gen_best]].id,
        });
    }
    let champ_species = state.champion.expect("set above").species;

    // Species.removeExtinctSpecies: extinct or empty species go, with their members,
    // unless they hold the champion or are the last in the list; those are reprieved.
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

    // Species.shareFitness: the age factor, the mean adjusted score, the fitness age.
    let mut averages = Vec::with_capacity(valid.len());
    for &k in &valid {
        let s = &mut state.species[k];
        let n4 = s.neat4j.as_mut().expect("set above");
        let factor = q.age_factor(n4.age);
        let m = &members[k];
        let avg = m.iter().map(|&i| scores[i] * factor).sum::<f64>() / m.len() as f64;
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
    let valid_counts = offspring_counts(&averages, params.population);
    let mut counts = vec![0u32; n_species];
    for (&k, &c) in valid.iter().zip(&valid_counts) {
        counts[k] = c;
    }

    // NEATSpecie.produceOffspring: the best member copied, the rest bred from the top
    // `survival_fraction` by tournament.
    let mut children = Vec::with_capacity(params.population as usize);
    for &k in &valid {
        let count = counts[k];
        let species = state.species[k].id;
        let n4 = state.species[k].neat4j.as_mut().expect("set above");
        if count == 0 {
            n4.extinct = true;
            continue;
        }
        n4.age += 1;
        let mut ranked = members[k].clone();
        ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let pool = ((ranked.len() as f64 * params.survival_fraction).ceil() as usize)
            .clamp(1, ranked.len());
        let pool = &ranked[..pool];
        let champ = ranked[0];
        children.push(Child {
            id: state.take_genome_id(),
            genome: pop[champ].genome.clone(),
            origin: Origin::Champion,
            parent: pop[champ].id,
            mate: None,
            species,
        });
        for _ in 1..count {
            let parent = tournament(pool, scores, q.tournament_size, rng);
            let (mut genome, origin, mate) = if rng.chance(params.crossover_rate) {
                let mate = tournament(pool, scores, q.tournament_size, rng);
                let (a, b) = (&pop[parent].genome, &pop[mate].genome);
                let child = if first_is_fitter(a, scores[parent], b, scores[mate]) {
                    crossover(a, b, rng)
                } else {
                    crossover(b, a, rng)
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
        }
    }
    debug_assert_eq!(children.len(), params.population as usize);

    // NEATGeneticAlgorithm.runEvolutionCycle: the threshold moves toward the target
    // number of valid species (not extinct, or the champion's, with members).
    let n_valid = valid
        .iter()
        .filter(|&&k| counts[k] > 0 || state.species[k].id == champ_species)
        .count();
    let target = params.target_species as usize;
    if n_valid > target {
        state.threshold += params.threshold_step;
    } else if n_valid < target && state.threshold > params.threshold_step {
        state.threshold -= params.threshold_step;
    }

    let summary = (0..n_species)
        .filter(|&k| !members[k].is_empty())
        .map(|k| SpeciesSummary {
            id: state.species[k].id,
            size: members[k].len() as u32,
            offspring: counts[k],
            best_score: best_now[k],
            stagnant: stagnant.get(k).copied().unwrap_or(false),
        })
        .collect();
    let species_of: Vec<SpeciesId> = assign.iter().map(|&k| state.species[k].id).collect();
    let mut k = 0;
    state.species.retain(|_| {
        k += 1;
        !removed[k - 1]
    });
    state.generation += 1;
    Reproduction {
        species: species_of,
        summary,
        children,
    }
}
