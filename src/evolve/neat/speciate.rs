//! Speciation: the species carried from one generation to the next ([`Species`]), the
//! compatibility distance ([`compatibility`]), and the Stanley flavour's speciation pass.

use serde::{Deserialize, Serialize};

use super::{Individual, NeatParams, NeatState, SpeciesId, neat4j};
use crate::controller::genome::Genome;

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

/// Speciates `pop` against the state's representatives: each individual, in order, joins
/// the first species (by id) whose representative is closer than the threshold, or founds
/// a new one that it represents for the rest of the pass. Empty species are dropped.
/// Returns each individual's position in `state.species`.
pub(super) fn speciate(
    pop: &[Individual],
    state: &mut NeatState,
    params: &NeatParams,
) -> Vec<usize> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::neat::test_util::{minimal, parents};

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
}
