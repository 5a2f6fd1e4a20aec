//! Offspring allocation and breeding pools: the largest-remainder split of the Stanley
//! flavour ([`allocate`]), and each breeding species' members ranked best first with the
//! pool of them that may reproduce (`Group`, `breeding_pools`); parent selection from a pool,
//! uniform (Stanley) or by tournament (NEAT4J, [`tournament`]).

use crate::rng::Stream;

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

/// Members of one breeding species in this generation, best first.
pub(super) struct Group {
    /// Its position in `NeatState::species`.
    pub(super) species: usize,
    /// Population indices by score descending, ties by index.
    pub(super) ranked: Vec<usize>,
    /// How many of `ranked` may reproduce.
    pub(super) pool: usize,
}

impl Group {
    /// The members that may reproduce: the first `pool` of `ranked`.
    pub(super) fn parents(&self) -> &[usize] {
        &self.ranked[..self.pool]
    }
}

/// The breeding pools of the species `breeding` (positions in `members`), in that order:
/// each species' members by score descending (ties by index), and `pool_size(n)` of its
/// `n` members, at least one and at most all, may reproduce.
pub(super) fn breeding_pools(
    members: &[Vec<usize>],
    breeding: &[usize],
    scores: &[f64],
    pool_size: impl Fn(usize) -> usize,
) -> Vec<Group> {
    breeding
        .iter()
        .map(|&k| {
            let mut ranked = members[k].clone();
            ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            let pool = pool_size(ranked.len()).clamp(1, ranked.len());
            Group {
                species: k,
                ranked,
                pool,
            }
        })
        .collect()
}

/// Uniform parent selection (the Stanley flavour): one member of the pool, each with equal
/// chance. Draws one number.
pub(super) fn uniform(g: &Group, rng: &mut Stream) -> usize {
    g.ranked[rng.below(g.pool as u64) as usize]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::neat::test_util::rng;
    use crate::rng::{Purpose, stream};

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

    #[test]
    fn tournament_picks_the_fitter_draw() {
        let scores = [0.1, 0.9, 0.5, 0.3];
        let pool = [0, 1, 2, 3];
        // Size 1: the draw itself.
        let mut r = stream(1, Purpose::Reproduction, &[]);
        let mut check = r.clone();
        let first = pool[check.below(4) as usize];
        assert_eq!(tournament(&pool, &scores, 1, &mut r), first);
        // Size 2: replay the two draws and take the better (the first on ties).
        for seed in 0..20 {
            let mut r = stream(seed, Purpose::Reproduction, &[]);
            let mut check = r.clone();
            let (a, b) = (check.below(4) as usize, check.below(4) as usize);
            let want = if scores[b] > scores[a] { b } else { a };
            assert_eq!(tournament(&pool, &scores, 2, &mut r), want, "seed {seed}");
            assert_eq!(r.next_u64(), check.next_u64(), "two draws used");
        }
        // A fixed population: a big tournament finds the best; ties keep the first draw.
        let mut r = stream(2, Purpose::Reproduction, &[]);
        assert_eq!(tournament(&pool, &scores, 64, &mut r), 1);
        let tied = [0.5, 0.5];
        let mut r = stream(3, Purpose::Reproduction, &[]);
        let mut check = r.clone();
        let first = check.below(2) as usize;
        assert_eq!(tournament(&[0, 1], &tied, 5, &mut r), first);
    }
}
