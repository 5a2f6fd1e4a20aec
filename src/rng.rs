//! Seeded random streams (DESIGN section 10).
//!
//! Every random draw in swarmtrace comes from a `ChaCha8Rng` whose 32-byte seed is the
//! blake3 hash of (experiment seed, purpose, indices). Streams are therefore independent of
//! each other, of the thread count and of the order in which work is scheduled. Uniform
//! floats are built from raw `u64` words here, not by a library's distribution code, so the
//! values cannot change with a dependency's version.
//!
//! Base layer: imports nothing of the crate. Owns every seed derivation; nothing else may
//! create a random stream.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// What a stream is used for; part of its derivation, so streams never collide.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Purpose {
    /// Initial robot poses of one simulation.
    InitialConditions = 1,
    /// Weights and biases of an initial-population genome.
    Genome = 2,
    /// Per-simulation condition seeds of a `simulate` command or a generation.
    Conditions = 3,
    /// NEAT reproduction.
    Reproduction = 4,
    /// Novelty archive additions and evictions.
    Archive = 5,
    /// Fixed post-evaluation conditions.
    PostEvaluation = 6,
    /// Sampling of (individual, simulation) pairs by `verify --replay`.
    Replay = 7,
    /// Permutations of the Mantel test of `compare` (one stream per permutation).
    Mantel = 8,
    /// The random baseline's scores (`combine = "random"`), one stream per generation.
    RandomScore = 9,
}

/// A random stream derived from a seed, a purpose and a list of indices.
pub fn stream(seed: u64, purpose: Purpose, indices: &[u64]) -> Stream {
    let mut h = blake3::Hasher::new();
    h.update(b"swarmtrace-rng-v1");
    h.update(&seed.to_le_bytes());
    h.update(&(purpose as u32).to_le_bytes());
    h.update(&(indices.len() as u32).to_le_bytes());
    for i in indices {
        h.update(&i.to_le_bytes());
    }
    Stream(ChaCha8Rng::from_seed(*h.finalize().as_bytes()))
}

/// A seeded random stream with the few draws swarmtrace needs.
#[derive(Clone, Debug)]
pub struct Stream(ChaCha8Rng);

impl Stream {
    /// A raw 64-bit word.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in [0, 1), with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Uniform integer in [0, n), by rejection (no modulo bias). `n` must be positive.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        let zone = u64::MAX - (u64::MAX % n) - 1;
        loop {
            let v = self.0.next_u64();
            if v <= zone {
                return v % n;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| stream(7, Purpose::Genome, &[1]).next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let b = stream(7, Purpose::Genome, &[2]).next_u64();
        let c = stream(7, Purpose::InitialConditions, &[1]).next_u64();
        let d = stream(8, Purpose::Genome, &[1]).next_u64();
        assert!(a[0] != b && a[0] != c && a[0] != d);
        // Index lists of different lengths never alias.
        assert_ne!(
            stream(7, Purpose::Genome, &[1, 0]).next_u64(),
            stream(7, Purpose::Genome, &[1]).next_u64()
        );
    }

    #[test]
    fn draws_stay_in_range() {
        let mut s = stream(1, Purpose::Reproduction, &[]);
        for _ in 0..10_000 {
            let u = s.uniform(-1.0, 1.0);
            assert!((-1.0..1.0).contains(&u));
            assert!(s.below(7) < 7);
        }
    }
}
