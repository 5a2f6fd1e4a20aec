//! The Stanley flavour (DESIGN section 8, Stanley & Miikkulainen 2002): its choice at each
//! stage of the shared reproduction loop, documented in full at
//! [`reproduce`](fn@super::reproduce).

use super::reproduce::{Allocation, Rules, Speciated};
use super::select::{Group, allocate, uniform};
use super::{Individual, InnovationTracker, NeatParams, NeatState, crossover, mutate, speciate};
use crate::controller::genome::Genome;
use crate::rng::Stream;

/// The Stanley flavour's rules.
pub(super) struct Stanley;

impl Rules for Stanley {
    /// [`speciate::speciate`]: against the previous representatives, empty species dropped.
    fn speciate(
        &self,
        pop: &[Individual],
        _scores: &[f64],
        state: &mut NeatState,
        params: &NeatParams,
    ) -> Vec<usize> {
        speciate::speciate(pop, state, params)
    }

    /// Stagnant: not improved for `stagnation` generations.
    fn stagnation(&self, state: &NeatState, params: &NeatParams) -> Vec<bool> {
        let generation = state.generation;
        state
            .species
            .iter()
            .map(|s| generation.saturating_sub(s.last_improved) >= params.stagnation)
            .collect()
    }

    /// A random member of each species, species by position.
    fn representatives(
        &self,
        pop: &[Individual],
        members: &[Vec<usize>],
        state: &mut NeatState,
        rng: &mut Stream,
    ) {
        for (k, m) in members.iter().enumerate() {
            let pick = m[rng.below(m.len() as u64) as usize];
            state.species[k].representative = pop[pick].genome.clone();
        }
    }

    /// Every species breeds, in order; offspring in proportion to the species' summed
    /// shared scores by [`allocate`], none for a stagnant species unless it holds the
    /// population's best (first index on ties), all eligible species alike when every
    /// share is 0. A species without offspring goes extinct.
    fn allocate(&self, s: &Speciated<'_>, stagnant: &[bool], _state: &mut NeatState) -> Allocation {
        let (scores, members) = (s.scores, s.members);
        let n_species = members.len();
        let best = (0..s.pop.len())
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(b.cmp(&a)))
            .expect("population is not empty");
        let eligible: Vec<bool> = (0..n_species)
            .map(|k| !stagnant[k] || s.assign[best] == k)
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
        let counts = allocate(&shares, s.params.population);
        Allocation {
            breeding: (0..n_species).collect(),
            retained: counts.iter().map(|&c| c > 0).collect(),
            counts,
        }
    }

    /// The best `survival_fraction` of the members, rounded up after subtracting 10⁻⁹.
    fn pool_size(&self, size: usize, params: &NeatParams) -> usize {
        (params.survival_fraction * size as f64 - 1e-9).ceil() as usize
    }

    fn elite_min_size(&self, params: &NeatParams) -> usize {
        params.elite_min_size as usize
    }

    /// Uniform in the pool.
    fn select(
        &self,
        group: &Group,
        _scores: &[f64],
        _params: &NeatParams,
        rng: &mut Stream,
    ) -> usize {
        uniform(group, rng)
    }

    fn interspecies_rate(&self, params: &NeatParams) -> Option<f64> {
        Some(params.interspecies_rate)
    }

    /// The mate `b` is the fitter on a higher score, then on fewer links; else `a` is.
    fn first_is_fitter(&self, a: &Genome, sa: f64, b: &Genome, sb: f64) -> bool {
        let mate_fitter = sb > sa || (sb == sa && b.links.len() < a.links.len());
        !mate_fitter
    }

    /// [`crossover`](super::crossover()).
    fn crossover(
        &self,
        fitter: &Genome,
        other: &Genome,
        params: &NeatParams,
        rng: &mut Stream,
    ) -> Genome {
        crossover(fitter, other, params, rng)
    }

    /// [`mutate`](super::mutate()).
    fn mutate(
        &self,
        g: &mut Genome,
        tracker: &mut InnovationTracker,
        params: &NeatParams,
        rng: &mut Stream,
    ) {
        mutate(g, tracker, params, rng)
    }

    /// Toward `target_species` by `threshold_step`, never below `threshold_floor`.
    fn move_threshold(&self, state: &mut NeatState, _alloc: &Allocation, params: &NeatParams) {
        let n_species = state.species.len();
        if n_species < params.target_species as usize {
            state.threshold = (state.threshold - params.threshold_step).max(params.threshold_floor);
        } else if n_species > params.target_species as usize {
            state.threshold += params.threshold_step;
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::controller::genome::Genome;
    use crate::evolve::neat::test_util::rng;
    use crate::evolve::neat::{
        Child, GenomeId, Individual, NeatParams, NeatState, Origin, SpeciesId, reproduce,
    };
    use crate::model::task::Task;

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
}
