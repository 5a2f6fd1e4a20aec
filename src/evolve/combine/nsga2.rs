//! NSGA-II (Deb et al. 2002) over a generation's objectives, as the combination
//! `combine = "nsga2"` uses it with NEAT (`docs/combinations.md`): the evaluated offspring
//! are merged with the parent population the previous generation kept, the union is sorted
//! into non-dominated fronts ([`fronts`]), each front's crowding distance is computed
//! ([`crowding`]), and the best N by the crowded comparison ([`order`]) are kept as the next
//! parent population; NEAT then speciates and breeds those N with the score
//! [`score`] gives each (a function of its front and crowding distance alone).
//!
//! Every objective is maximised. Ties are broken by genome id, so that the result does not
//! depend on the order of the union and a reader can recompute it.

use super::Parent;
use crate::evolve::neat::{GenomeId, Individual};

/// What NSGA-II decided about the evaluated individuals of one generation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ranked {
    /// Each one's front in parents ∪ offspring, from 1 (non-dominated).
    pub front: Vec<u32>,
    /// Each one's crowding distance within its front (∞ at a front's ends).
    pub crowding: Vec<f64>,
    /// With the genotypic objective: each one's diversity.
    pub diversity: Option<Vec<f64>>,
}

/// The result of one generation's selection.
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    /// What the evaluated individuals got (in their order).
    pub ranked: Ranked,
    /// Each evaluated individual's score: [`score`] if kept, else 0.
    pub score: Vec<f64>,
    /// The kept parent population, in crowded-comparison order, with the score NEAT
    /// breeds it by.
    pub kept: Vec<(Parent, f64)>,
}

/// Whether `a` dominates `b`: no worse in every objective and better in one (maximised).
fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        if x < y {
            return false;
        }
        if x > y {
            better = true;
        }
    }
    better
}

/// Each individual's non-dominated front, from 1: front 1 is dominated by none, front k+1
/// by members of front k or earlier only (Deb's fast non-dominated sort). `objectives` has
/// one equal-length row per individual.
pub fn fronts(objectives: &[Vec<f64>]) -> Vec<u32> {
    let n = objectives.len();
    let mut dominated: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut count = vec![0usize; n];
    for p in 0..n {
        for q in 0..n {
            if p != q && dominates(&objectives[p], &objectives[q]) {
                dominated[p].push(q);
                count[q] += 1;
            }
        }
    }
    let mut front = vec![0u32; n];
    let mut current: Vec<usize> = (0..n).filter(|&i| count[i] == 0).collect();
    let mut k = 1;
    while !current.is_empty() {
        let mut next = Vec::new();
        for &p in &current {
            front[p] = k;
            for &q in &dominated[p] {
                count[q] -= 1;
                if count[q] == 0 {
                    next.push(q);
                }
            }
        }
        current = next;
        k += 1;
    }
    front
}

/// Each individual's crowding distance within its front: per objective in order, the
/// front's members sorted by (value, genome id); the first and last get ∞, every other one
/// adds (next − previous)/(max − min) of that objective in its front (nothing when
/// max = min).
pub fn crowding(objectives: &[Vec<f64>], front: &[u32], ids: &[GenomeId]) -> Vec<f64> {
    let n = objectives.len();
    let mut c = vec![0.0; n];
    let m = objectives.first().map_or(0, Vec::len);
    let last = front.iter().copied().max().unwrap_or(0);
    for f in 1..=last {
        let members: Vec<usize> = (0..n).filter(|&i| front[i] == f).collect();
        for o in 0..m {
            let v: Vec<f64> = objectives.iter().map(|row| row[o]).collect();
            let mut s = members.clone();
            s.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(ids[a].cmp(&ids[b])));
            let (first, last) = (s[0], s[s.len() - 1]);
            let (lo, hi) = (v[first], v[last]);
            c[first] = f64::INFINITY;
            c[last] = f64::INFINITY;
            if hi > lo {
                for w in s.windows(3) {
                    c[w[1]] += (v[w[2]] - v[w[0]]) / (hi - lo);
                }
            }
        }
    }
    c
}

/// The crowded-comparison order: front ascending, then crowding distance descending, then
/// genome id ascending. Returns the indices in that order.
pub fn order(front: &[u32], crowding: &[f64], ids: &[GenomeId]) -> Vec<usize> {
    let mut o: Vec<usize> = (0..front.len()).collect();
    o.sort_by(|&a, &b| {
        front[a]
            .cmp(&front[b])
            .then(crowding[b].total_cmp(&crowding[a]))
            .then(ids[a].cmp(&ids[b]))
    });
    o
}

/// The score NEAT breeds a kept individual by: from 1/(front + 1) at crowding 0 to
/// 1/front at crowding ∞, by the weight c/(1 + c); so the crowded-comparison order is the
/// score's order (a lower front always scores higher) and the score is positive.
pub fn score(front: u32, crowding: f64) -> f64 {
    let (lo, hi) = (1.0 / (front as f64 + 1.0), 1.0 / front as f64);
    let w = if crowding.is_infinite() {
        1.0
    } else {
        crowding / (1.0 + crowding)
    };
    lo + (hi - lo) * w
}

/// One generation's environmental selection: `parents` (the previous selection) ∪
/// `offspring` (this generation, with their objectives), sorted and cut to `n`. The
/// offspring's [`Ranked`] columns are returned in their order.
pub fn select(
    parents: &[Parent],
    offspring: &[Parent],
    diversity: Option<Vec<f64>>,
    n: usize,
) -> Selection {
    let union: Vec<&Parent> = parents.iter().chain(offspring).collect();
    let objectives: Vec<Vec<f64>> = union.iter().map(|p| p.objectives.clone()).collect();
    let ids: Vec<GenomeId> = union.iter().map(|p| p.id).collect();
    let front = fronts(&objectives);
    let crowd = crowding(&objectives, &front, &ids);
    let ordered = order(&front, &crowd, &ids);
    let mut score_of = vec![0.0; union.len()];
    let mut kept = Vec::with_capacity(n);
    for &i in ordered.iter().take(n) {
        let s = score(front[i], crowd[i]);
        score_of[i] = s;
        kept.push((union[i].clone(), s));
    }
    let off = parents.len()..union.len();
    Selection {
        ranked: Ranked {
            front: front[off.clone()].to_vec(),
            crowding: crowd[off.clone()].to_vec(),
            diversity,
        },
        score: score_of[off].to_vec(),
        kept,
    }
}

/// The individuals NEAT breeds from a selection, and their scores.
pub fn breeders(kept: &[(Parent, f64)]) -> (Vec<Individual>, Vec<f64>) {
    kept.iter()
        .map(|(p, s)| {
            (
                Individual {
                    id: p.id,
                    genome: p.genome.clone(),
                },
                *s,
            )
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::genome::Genome;

    fn ids(n: u32) -> Vec<GenomeId> {
        (0..n).map(GenomeId).collect()
    }

    #[test]
    fn fronts_by_hand() {
        // (fitness, novelty): 0 and 1 are non-dominated, 2 is dominated by 1, 3 by 2,
        // 4 equals 3 (neither dominates the other).
        let o = vec![
            vec![3.0, 1.0],
            vec![1.0, 3.0],
            vec![1.0, 2.0],
            vec![0.5, 1.0],
            vec![0.5, 1.0],
        ];
        assert_eq!(fronts(&o), vec![1, 1, 2, 3, 3]);
    }

    #[test]
    fn crowding_by_hand() {
        // One front of four along a line: ends ∞; the middle ones (2 − 0)/3 + (3 − 1)/3
        // = 4/3 and the same.
        let o = vec![
            vec![0.0, 3.0],
            vec![1.0, 2.0],
            vec![2.0, 1.0],
            vec![3.0, 0.0],
        ];
        let f = fronts(&o);
        assert_eq!(f, vec![1; 4]);
        let c = crowding(&o, &f, &ids(4));
        assert_eq!(c[0], f64::INFINITY);
        assert_eq!(c[3], f64::INFINITY);
        assert_eq!(c[1], 2.0 / 3.0 + 2.0 / 3.0);
        assert_eq!(c[1], c[2]);
        // Ties in an objective are broken by id: the lower id is the front's start.
        let o = vec![vec![1.0], vec![1.0], vec![1.0]];
        let c = crowding(&o, &[1, 1, 1], &ids(3));
        assert_eq!(c, vec![f64::INFINITY, 0.0, f64::INFINITY]);
    }

    #[test]
    fn the_score_follows_the_crowded_comparison() {
        assert_eq!(score(1, f64::INFINITY), 1.0);
        assert_eq!(score(1, 0.0), 0.5);
        assert!(score(1, 0.0) >= score(2, f64::INFINITY));
        assert!(score(2, 3.0) > score(2, 1.0) && score(2, 1.0) > score(2, 0.0));
        assert!(score(50, 0.0) > 0.0);
    }

    #[test]
    fn selection_keeps_the_best_n_of_parents_and_offspring() {
        let g = Genome {
            format: crate::controller::genome::FORMAT.into(),
            nodes: Vec::new(),
            links: Vec::new(),
        };
        let p = |id: u32, o: &[f64]| Parent {
            id: GenomeId(id),
            generation: 0,
            genome: g.clone(),
            objectives: o.to_vec(),
        };
        let parents = vec![p(0, &[5.0, 5.0]), p(1, &[0.0, 0.0])];
        let offspring = vec![p(2, &[1.0, 1.0]), p(3, &[6.0, 0.0])];
        let s = select(&parents, &offspring, None, 2);
        // Fronts: 0 and 3 first, 2 second, 1 third; kept 0 and 3.
        let kept: Vec<u32> = s.kept.iter().map(|(p, _)| p.id.0).collect();
        assert_eq!(kept, vec![0, 3]);
        assert_eq!(s.ranked.front, vec![2, 1]);
        assert_eq!(s.score[0], 0.0);
        assert_eq!(s.score[1], score(1, f64::INFINITY));
        let (ind, sc) = breeders(&s.kept);
        assert_eq!(ind.len(), 2);
        assert_eq!(sc, vec![1.0, 1.0]);
    }
}
