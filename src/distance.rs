//! The distance stage (DESIGN sections 6–7): distances between characterisations and the
//! population × (population ∪ archive) matrix.
//!
//! - [`bray_curtis`] between sparse state-count maps (sorted by state): the summed
//!   absolute differences over the union of states divided by the summed counts of both
//!   maps; 0 for two empty maps, 1 for maps that share no state;
//! - [`manhattan`] between average-state vectors;
//! - [`euclidean`] between domain vectors;
//! - [`hamming`] between Hamming bit sequences: popcount(a XOR b) / len.
//!
//! [`matrix`] computes every cell independently (in parallel with rayon), so the matrix
//! does not depend on the thread count.
//!
//! Stage layer: imports [`crate::characterise`] and below. Must not read traces.

pub mod batch;

use std::borrow::Borrow;

use rayon::prelude::*;

use crate::characterise::{BitSeq, StateCounts};

/// The distance paired with a measure (defined beside the measures, which name it).
pub use crate::characterise::DistanceKind;

/// Errors of the pure distance functions.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// Two vectors of different lengths.
    #[error("vector {index} of the {side} has length {len}, expected {expected}")]
    Length {
        /// `rows` or `against`.
        side: &'static str,
        /// Index of the vector in its list.
        index: usize,
        /// Its length.
        len: usize,
        /// The length of the first row vector.
        expected: usize,
    },
    /// Two bit sequences of different lengths.
    #[error("bit sequence {index} of the {side} has {len} bits, expected {expected}")]
    BitLength {
        /// `rows`, `against`, or `second` for a pair.
        side: &'static str,
        /// Index of the sequence in its list.
        index: usize,
        /// Its length in bits.
        len: u64,
        /// The length of the first row sequence (the first of a pair).
        expected: u64,
    },
}

/// Bray-Curtis dissimilarity of two state-count maps, each sorted by state with every
/// state once and positive counts:
/// Σ_{s ∈ a ∪ b} |a[s] − b[s]| / (Σ a + Σ b), 0 when both are empty.
///
/// Computed as (Σa + Σb − 2·Σ_{s ∈ a ∩ b} min(a[s], b[s])) / (Σa + Σb) (the same
/// quantity, since |x − y| = x + y − 2·min(x, y)), every sum taken in state order. This
/// is exactly symmetric, exactly 0 for equal maps, exactly 1 for disjoint ones, never
/// below 0 (the rounded sums are monotone in their terms) and bit-identical to the cells
/// of [`state_count_matrix`], which needs only the shared states.
pub fn bray_curtis(a: &[(u32, f64)], b: &[(u32, f64)]) -> f64 {
    let den = map_total(a) + map_total(b);
    if den == 0.0 {
        return 0.0;
    }
    let (mut i, mut j) = (0, 0);
    let mut common = 0.0f64;
    while i < a.len() && j < b.len() {
        let (ka, va) = a[i];
        let (kb, vb) = b[j];
        if ka == kb {
            common += va.min(vb);
        }
        i += (ka <= kb) as usize;
        j += (kb <= ka) as usize;
    }
    bray_curtis_from(den, common)
}

/// Σ of a map's counts, in state order.
fn map_total(a: &[(u32, f64)]) -> f64 {
    a.iter().fold(0.0, |s, &(_, v)| s + v)
}

#[inline(always)]
fn bray_curtis_from(den: f64, common: f64) -> f64 {
    if den == 0.0 {
        0.0
    } else {
        ((den - 2.0 * common) / den).max(0.0)
    }
}

/// Σ |a_i − b_i|, added in a fixed order of eight interleaved partial sums.
///
/// # Panics
/// If the lengths differ.
pub fn manhattan(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "manhattan: vectors of different lengths");
    reduce8(a, b, |x, y| (x - y).abs())
}

/// √Σ (a_i − b_i)², added in a fixed order of eight interleaved partial sums.
///
/// # Panics
/// If the lengths differ.
pub fn euclidean(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "euclidean: vectors of different lengths");
    reduce8(a, b, |x, y| (x - y) * (x - y)).sqrt()
}

#[inline(always)]
fn reduce8(a: &[f64], b: &[f64], f: impl Fn(f64, f64) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += f(x[k], y[k]);
        }
    }
    for (k, (&x, &y)) in ra.iter().zip(rb).enumerate() {
        acc[k] += f(x, y);
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// The normalised Hamming distance of two bit sequences: popcount(a XOR b) / len, the
/// fraction of bits that differ (for the Hamming measure, the mean over simulations,
/// sampled steps and robots of the fraction of a robot-step's bits that differ); 0 when
/// both are empty. The count is an exact integer, so the value is a single division.
pub fn hamming(a: &BitSeq, b: &BitSeq) -> Result<f64, ShapeError> {
    if a.len != b.len {
        return Err(ShapeError::BitLength {
            side: "second",
            index: 0,
            len: b.len,
            expected: a.len,
        });
    }
    Ok(hamming_from(xor_popcount(&a.words, &b.words), a.len))
}

#[inline(always)]
fn hamming_from(differ: u64, len: u64) -> f64 {
    if len == 0 {
        0.0
    } else {
        differ as f64 / len as f64
    }
}

/// Σ popcount(a_i XOR b_i) over equally long word slices, in four interleaved integer
/// accumulators (exact, so any order gives the same count).
#[inline(always)]
fn xor_popcount(a: &[u64], b: &[u64]) -> u64 {
    let mut acc = [0u64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += (x[k] ^ y[k]).count_ones() as u64;
        }
    }
    for (&x, &y) in ra.iter().zip(rb) {
        acc[0] += (x ^ y).count_ones() as u64;
    }
    acc.iter().sum()
}

/// Matrix rows computed together: each column's words are read once per block of rows.
const ROW_BLOCK: usize = 8;

/// Words of a sequence taken at a time: a block's row chunks (8 × 2 KB) stay in L1 while
/// every column's chunk streams past them.
const WORD_CHUNK: usize = 256;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt,avx2")]
fn bits_block_popcnt(rows: &[&BitSeq], cols: &[&BitSeq], out: &mut [f64]) {
    bits_block_generic(rows, cols, out)
}

/// Up to [`ROW_BLOCK`] matrix rows (`out` holds `rows.len()` lines of `cols.len()`
/// cells): for each chunk of words, each column's chunk against every row's, the differing
/// bits of each (row, column) summed as exact integers, so the cells equal [`hamming`]'s.
#[inline(always)]
fn bits_block_generic(rows: &[&BitSeq], cols: &[&BitSeq], out: &mut [f64]) {
    let k = rows.len();
    let m = cols.len();
    // A partial block repeats its first row (computed, then not written).
    let block: [&[u64]; ROW_BLOCK] =
        std::array::from_fn(|r| rows[if r < k { r } else { 0 }].words.as_slice());
    let words = block[0].len();
    let mut acc = vec![[0u64; ROW_BLOCK]; m];
    let mut a = 0;
    while a < words {
        let z = (a + WORD_CHUNK).min(words);
        let rs: [&[u64]; ROW_BLOCK] = std::array::from_fn(|r| &block[r][a..z]);
        for (cell, c) in acc.iter_mut().zip(cols) {
            let cw = &c.words[a..z];
            let mut part = [0u64; ROW_BLOCK];
            for (i, &x) in cw.iter().enumerate() {
                for r in 0..ROW_BLOCK {
                    part[r] += (rs[r][i] ^ x).count_ones() as u64;
                }
            }
            for r in 0..ROW_BLOCK {
                cell[r] += part[r];
            }
        }
        a = z;
    }
    let len = rows[0].len;
    for (r, line) in out.chunks_exact_mut(m).enumerate().take(k) {
        for (cell, counts) in line.iter_mut().zip(&acc) {
            *cell = hamming_from(counts[r], len);
        }
    }
}

/// A block of matrix rows of Hamming distances, with the `popcnt` instruction and AVX2
/// where the CPU has them (integer counts: the same results as [`hamming`] either way).
fn bits_block(rows: &[&BitSeq], cols: &[&BitSeq], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("popcnt") && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports popcnt and AVX2 (checked just above).
        return unsafe { bits_block_popcnt(rows, cols, out) };
    }
    bits_block_generic(rows, cols, out)
}

/// The Hamming matrix of bit sequences (see [`matrix`]), cell for cell equal to
/// [`hamming`]; every sequence must have the length of the first row (or, with no rows,
/// of the first of `against`). Takes sequences or references to them, so a caller need
/// not copy them.
///
/// Rows are computed in blocks of 8 in parallel (rayon), the words 256 at a time, so each
/// column is read from memory once per block rather than once per row; every cell is an
/// exact integer count divided once, so the matrix does not depend on the blocking or the
/// thread count.
pub fn bits_matrix<B: Borrow<BitSeq> + Sync>(
    rows: &[B],
    against: &[B],
) -> Result<Vec<f64>, ShapeError> {
    let expected = rows
        .first()
        .or(against.first())
        .map_or(0, |b| b.borrow().len);
    for (side, list) in [("rows", rows), ("against", against)] {
        if let Some((index, b)) = list
            .iter()
            .map(Borrow::borrow)
            .enumerate()
            .find(|(_, b)| b.len != expected)
        {
            return Err(ShapeError::BitLength {
                side,
                index,
                len: b.len,
                expected,
            });
        }
    }
    let cols: Vec<&BitSeq> = rows.iter().chain(against).map(Borrow::borrow).collect();
    let m = cols.len();
    let mut out = vec![0.0; rows.len() * m];
    if m == 0 || rows.is_empty() {
        return Ok(out);
    }
    let row_refs: Vec<&BitSeq> = cols[..rows.len()].to_vec();
    out.par_chunks_mut(ROW_BLOCK * m)
        .zip(row_refs.par_chunks(ROW_BLOCK))
        .for_each(|(lines, block)| bits_block(block, &cols, lines));
    Ok(out)
}

/// The distance matrix between `rows` and `rows ∪ against` (rows first, then against),
/// row-major: cell (i, j) is `d(rows[i], cols[j])`, `rows.len() · (rows.len() +
/// against.len())` cells. Rows are computed in parallel, each cell on its own.
pub fn matrix<T: Sync>(rows: &[T], against: &[T], d: impl Fn(&T, &T) -> f64 + Sync) -> Vec<f64> {
    let cols: Vec<&T> = rows.iter().chain(against).collect();
    let m = cols.len();
    let mut out = vec![0.0; rows.len() * m];
    if m == 0 {
        return out;
    }
    out.par_chunks_mut(m)
        .zip(rows.par_iter())
        .for_each(|(line, r)| {
            for (cell, c) in line.iter_mut().zip(&cols) {
                *cell = d(r, c);
            }
        });
    out
}

/// The Bray-Curtis matrix of state-count maps (see [`matrix`]), cell for cell equal to
/// [`bray_curtis`].
///
/// Through an inverted index: for each state, the columns holding it with their counts.
/// Row i walks its own states and adds min(a[s], b[s]) to the accumulator of every column
/// that shares s, in state order, so each cell costs only its shared states.
pub fn state_count_matrix(rows: &[StateCounts], against: &[StateCounts]) -> Vec<f64> {
    let cols: Vec<&StateCounts> = rows.iter().chain(against).collect();
    let m = cols.len();
    let mut out = vec![0.0; rows.len() * m];
    if m == 0 {
        return out;
    }
    let totals: Vec<f64> = cols.iter().map(|c| map_total(&c.states)).collect();
    let mut entries: Vec<(u32, u32, f64)> = cols
        .iter()
        .enumerate()
        .flat_map(|(j, c)| c.states.iter().map(move |&(s, v)| (s, j as u32, v)))
        .collect();
    entries.sort_unstable_by_key(|&(s, j, _)| (s, j));
    let mut keys: Vec<u32> = Vec::new();
    let mut starts: Vec<usize> = Vec::new();
    for (k, &(s, _, _)) in entries.iter().enumerate() {
        if keys.last() != Some(&s) {
            keys.push(s);
            starts.push(k);
        }
    }
    starts.push(entries.len());
    let postings: Vec<(u32, f64)> = entries.iter().map(|&(_, j, v)| (j, v)).collect();
    out.par_chunks_mut(m).enumerate().for_each_init(
        || vec![0.0f64; m],
        |acc, (i, line)| {
            acc.fill(0.0);
            let mut k = 0;
            for &(s, a) in &rows[i].states {
                k += keys[k..].partition_point(|&x| x < s);
                for &(j, b) in &postings[starts[k]..starts[k + 1]] {
                    acc[j as usize] += a.min(b);
                }
            }
            for ((cell, &c), &t) in line.iter_mut().zip(acc.iter()).zip(&totals) {
                *cell = bray_curtis_from(totals[i] + t, c);
            }
        },
    );
    out
}

/// The Manhattan or Euclidean matrix of vectors (see [`matrix`]); every vector must have
/// the length of the first row.
///
/// # Panics
/// If `kind` is [`DistanceKind::BrayCurtis`] or [`DistanceKind::Hamming`], which apply to
/// maps and bit sequences.
pub fn vector_matrix(
    kind: DistanceKind,
    rows: &[Vec<f64>],
    against: &[Vec<f64>],
) -> Result<Vec<f64>, ShapeError> {
    let expected = rows.first().or(against.first()).map_or(0, Vec::len);
    for (side, list) in [("rows", rows), ("against", against)] {
        if let Some((index, v)) = list.iter().enumerate().find(|(_, v)| v.len() != expected) {
            return Err(ShapeError::Length {
                side,
                index,
                len: v.len(),
                expected,
            });
        }
    }
    assert!(
        matches!(kind, DistanceKind::Manhattan | DistanceKind::Euclidean),
        "{} does not apply to vectors",
        kind.name()
    );
    let cols: Vec<&Vec<f64>> = rows.iter().chain(against).collect();
    let m = cols.len();
    let mut out = vec![0.0; rows.len() * m];
    if m == 0 {
        return Ok(out);
    }
    out.par_chunks_mut(m)
        .zip(rows.par_iter())
        .for_each(|(line, r)| vector_row(kind, r, &cols, line));
    Ok(out)
}

#[inline(always)]
fn vector_row_generic(kind: DistanceKind, r: &[f64], cols: &[&Vec<f64>], line: &mut [f64]) {
    match kind {
        DistanceKind::Manhattan => {
            for (cell, c) in line.iter_mut().zip(cols) {
                *cell = reduce8(r, c, |x, y| (x - y).abs());
            }
        }
        _ => {
            for (cell, c) in line.iter_mut().zip(cols) {
                *cell = reduce8(r, c, |x, y| (x - y) * (x - y)).sqrt();
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn vector_row_avx2(kind: DistanceKind, r: &[f64], cols: &[&Vec<f64>], line: &mut [f64]) {
    vector_row_generic(kind, r, cols, line)
}

/// One matrix row of vector distances, with AVX2 code where the CPU has it (the same
/// operations in the same order, so the same results as [`manhattan`] and [`euclidean`]).
fn vector_row(kind: DistanceKind, r: &[f64], cols: &[&Vec<f64>], line: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { vector_row_avx2(kind, r, cols, line) };
    }
    vector_row_generic(kind, r, cols, line)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    fn random_map(seed: u64, states: u64, len: usize) -> Vec<(u32, f64)> {
        let mut r = stream(seed, Purpose::Reproduction, &[91]);
        let mut m = std::collections::BTreeMap::new();
        while m.len() < len {
            m.insert(r.below(states) as u32, r.uniform(0.01, 3.0));
        }
        m.into_iter().collect()
    }

    /// The paper's formula, written out over the intersection and both differences.
    fn bray_curtis_reference(a: &[(u32, f64)], b: &[(u32, f64)]) -> f64 {
        let ma: std::collections::BTreeMap<u32, f64> = a.iter().copied().collect();
        let mb: std::collections::BTreeMap<u32, f64> = b.iter().copied().collect();
        let mut num = 0.0;
        for (k, v) in &ma {
            num += match mb.get(k) {
                Some(w) => (v - w).abs(),
                None => *v,
            };
        }
        for (k, w) in &mb {
            if !ma.contains_key(k) {
                num += w;
            }
        }
        let den: f64 = ma.values().sum::<f64>() + mb.values().sum::<f64>();
        if den == 0.0 { 0.0 } else { num / den }
    }

    #[test]
    fn bray_curtis_properties() {
        assert_eq!(bray_curtis(&[], &[]), 0.0);
        let a = random_map(1, 200, 60);
        let b = random_map(2, 200, 45);
        assert_eq!(bray_curtis(&a, &a), 0.0, "equal maps");
        assert_eq!(bray_curtis(&a, &[]), 1.0);
        assert_eq!(bray_curtis(&[], &b), 1.0);
        let disjoint: Vec<(u32, f64)> = a.iter().map(|&(k, v)| (k + 1000, v * 0.5)).collect();
        assert_eq!(bray_curtis(&a, &disjoint), 1.0, "disjoint maps");
        let d = bray_curtis(&a, &b);
        assert!(d > 0.0 && d < 1.0);
        assert_eq!(d, bray_curtis(&b, &a), "symmetric");
        assert!((d - bray_curtis_reference(&a, &b)).abs() < 1e-14);
        for c in [2.0, 0.125, 3.7, 1e-6] {
            let sa: Vec<(u32, f64)> = a.iter().map(|&(k, v)| (k, v * c)).collect();
            let sb: Vec<(u32, f64)> = b.iter().map(|&(k, v)| (k, v * c)).collect();
            let ds = bray_curtis(&sa, &sb);
            if c == 2.0 || c == 0.125 {
                assert_eq!(ds, d, "scaling by a power of two is exact");
            } else {
                assert!((ds - d).abs() < 1e-14, "scaled by {c}: {ds} vs {d}");
            }
        }
        // A worked example: {1: 1, 2: 3} vs {2: 1, 5: 2}: (1 + 2 + 2) / (4 + 3).
        assert_eq!(
            bray_curtis(&[(1, 1.0), (2, 3.0)], &[(2, 1.0), (5, 2.0)]),
            5.0 / 7.0
        );
    }

    #[test]
    fn vector_distances() {
        let a = [0.0, 1.0, 0.5, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let b = [1.0, 1.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(manhattan(&a, &b), 2.75);
        assert_eq!(euclidean(&a, &b), (1.0f64 + 0.25 + 0.0625 + 1.0).sqrt());
        assert_eq!(manhattan(&a, &a), 0.0);
        assert_eq!(euclidean(&[], &[]), 0.0);
    }

    #[test]
    fn hamming_counts_differing_bits() {
        let a = BitSeq::from_bits(&[true, false, true, true, false]);
        let b = BitSeq::from_bits(&[true, true, false, true, false]);
        assert_eq!(hamming(&a, &b), Ok(2.0 / 5.0));
        assert_eq!(hamming(&a, &a), Ok(0.0));
        assert_eq!(hamming(&BitSeq::default(), &BitSeq::default()), Ok(0.0));
        let ones = BitSeq::from_bits(&[true; 130]);
        assert_eq!(hamming(&ones, &BitSeq::zeros(130)), Ok(1.0));
        assert_eq!(
            hamming(&a, &ones),
            Err(ShapeError::BitLength {
                side: "second",
                index: 0,
                len: 130,
                expected: 5
            })
        );
    }

    #[test]
    fn hamming_of_the_hand_built_characterisations() {
        // The sequences of individuals A and B of
        // `characterise::hamming::tests::hand_built_sequences_and_their_distance`
        // (resource sharing, 2 sampled steps × 3 robots × 30 bits).
        let bits = |t: &str| -> BitSeq {
            BitSeq::from_bits(
                &t.chars()
                    .filter(|c| !c.is_whitespace())
                    .map(|c| c == '1')
                    .collect::<Vec<_>>(),
            )
        };
        let a = bits(
            "1 10000000 00000000 00000000 01100 \
             1 00000000 00000000 00000001 00000 \
             0 00000000 00000000 00000000 00000 \
             1 00000000 00000000 00000000 10000 \
             1 00000000 00000000 00000000 00010 \
             0 00000000 00000000 00000000 00000",
        );
        let b = bits(
            "1 10010000 00000000 00000000 01100 \
             1 00000000 00000000 00000001 00000 \
             1 10000000 00000000 00000000 00000 \
             1 00000000 00000000 00000000 10000 \
             1 00000000 00000000 00000000 00000 \
             0 00000000 00000000 00000000 00000",
        );
        // By hand: 1 (s_wall_3, step 0 robot 0) + 2 (alive and s_wall_0, step 0 robot 2)
        // + 1 (e_right, step 2 robot 1) = 4 differing bits of 180: 4/180 = 1/45.
        assert_eq!(a.len, 180);
        assert_eq!(hamming(&a, &b), Ok(4.0 / 180.0));
        assert_eq!(
            bits_matrix(std::slice::from_ref(&a), std::slice::from_ref(&b)).unwrap()[1],
            4.0 / 180.0
        );
    }

    #[test]
    fn bits_matrix_equals_pairwise_hamming_on_any_thread_count() {
        // 11 rows (a full block of 8 and a partial one) of 20 000 bits (313 words: two
        // word chunks, the second partial).
        let (n, total, bits) = (11, 19, 20_000u64);
        let seqs: Vec<BitSeq> = (0..total)
            .map(|s| {
                let mut r = stream(s, Purpose::Reproduction, &[93]);
                BitSeq::from_bits(&(0..bits).map(|_| r.unit() < 0.3).collect::<Vec<_>>())
            })
            .collect();
        let (rows, against) = seqs.split_at(n);
        let m = bits_matrix(rows, against).unwrap();
        assert_eq!(m.len(), n * total as usize);
        let t = total as usize;
        for i in 0..n {
            for j in 0..t {
                assert_eq!(m[i * t + j], hamming(&seqs[i], &seqs[j]).unwrap());
                let differ = (0..bits)
                    .filter(|&k| seqs[i].get(k) != seqs[j].get(k))
                    .count();
                assert_eq!(m[i * t + j], differ as f64 / bits as f64, "bit by bit");
            }
            assert_eq!(m[i * t + i], 0.0);
        }
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        assert_eq!(one.install(|| bits_matrix(rows, against).unwrap()), m);
        assert_eq!(three.install(|| bits_matrix(rows, against).unwrap()), m);
        let refs: Vec<&BitSeq> = seqs.iter().collect();
        assert_eq!(bits_matrix(&refs[..n], &refs[n..]).unwrap(), m);
        assert_eq!(
            bits_matrix(rows, &[BitSeq::zeros(999)]),
            Err(ShapeError::BitLength {
                side: "against",
                index: 0,
                len: 999,
                expected: bits
            })
        );
        assert_eq!(bits_matrix::<BitSeq>(&[], &[]), Ok(vec![]));
        assert_eq!(bits_matrix(&[], &seqs[..2]).unwrap(), Vec::<f64>::new());
    }

    #[test]
    fn matrix_is_rows_by_rows_then_against_and_thread_independent() {
        let maps: Vec<StateCounts> = (0..7)
            .map(|s| StateCounts {
                states: random_map(s, 50, 10 + s as usize),
            })
            .collect();
        let (rows, against) = maps.split_at(3);
        let m = state_count_matrix(rows, against);
        assert_eq!(m.len(), 3 * 7);
        for i in 0..3 {
            for j in 0..7 {
                assert_eq!(m[i * 7 + j], bray_curtis(&maps[i].states, &maps[j].states));
            }
            assert_eq!(m[i * 7 + i], 0.0);
        }
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let four = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let vs: Vec<Vec<f64>> = (0..20)
            .map(|s| {
                let mut r = stream(s, Purpose::Reproduction, &[92]);
                (0..37).map(|_| r.unit()).collect()
            })
            .collect();
        for kind in [DistanceKind::Manhattan, DistanceKind::Euclidean] {
            let a = one.install(|| vector_matrix(kind, &vs[..5], &vs[5..]).unwrap());
            let b = four.install(|| vector_matrix(kind, &vs[..5], &vs[5..]).unwrap());
            assert_eq!(a, b);
        }
        let a = one.install(|| state_count_matrix(rows, against));
        assert_eq!(a, m);
        let bad = [vec![0.0; 3], vec![0.0; 4]];
        assert_eq!(
            vector_matrix(DistanceKind::Manhattan, &bad[..1], &bad[1..]),
            Err(ShapeError::Length {
                side: "against",
                index: 0,
                len: 4,
                expected: 3
            })
        );
    }

    /// The two tiny maps of `characterise`'s `smoothing_two_tiny_maps_by_hand`, smoothed
    /// at radius `r` (n = 2 elements, K = 3).
    fn tiny_smoothed(r: u32) -> (StateCounts, StateCounts) {
        use crate::characterise::{jenkins_one_at_a_time, smooth_state_counts};
        let map = |states: &[(&[u8], f64)]| {
            let mut v: Vec<(u32, &[u8], f64)> = states
                .iter()
                .map(|&(l, c)| (jenkins_one_at_a_time(l), l, c))
                .collect();
            v.sort_by_key(|x| x.0);
            let counts: Vec<(u32, f64)> = v.iter().map(|x| (x.0, x.2)).collect();
            let levels: Vec<u8> = v.iter().flat_map(|x| x.1.iter().copied()).collect();
            smooth_state_counts(&counts, &levels, 2, 3, r)
        };
        (
            map(&[(&[0, 1], 2.0), (&[1, 1], 1.0), (&[0xFF, 0xFF], 0.5)]),
            map(&[(&[2, 1], 1.0), (&[0, 1], 1.0)]),
        )
    }

    #[test]
    fn bray_curtis_of_smoothed_maps_by_hand() {
        // R = 2 (z(1) = ½). Za = {[0,1] 2.5, [1,1] 2, [0,0] 1, [0,2] 1, [2,1] 0.5,
        // [1,0] 0.5, [1,2] 0.5, dead 0.5} (Σ 8.5); Zb = {[2,1] 1, [0,1] 1, [1,1] 1,
        // [2,0] 0.5, [2,2] 0.5, [0,0] 0.5, [0,2] 0.5} (Σ 5). Σ|Za − Zb| = [0,1] 1.5 +
        // [1,1] 1 + [0,0] 0.5 + [0,2] 0.5 + [2,1] 0.5 + [1,0] 0.5 + [1,2] 0.5 + dead 0.5 +
        // [2,0] 0.5 + [2,2] 0.5 = 6.5, over Σ(Za + Zb) = 13.5: d = 13/27 ≈ 0.481.
        let (za, zb) = tiny_smoothed(2);
        let d = bray_curtis(&za.states, &zb.states);
        assert_eq!(d, 6.5 / 13.5);
        // The plain maps (R = 1): only [0,1] is shared, min 1; (3.5 + 2 − 2)/5.5 = 7/11.
        let (a, b) = tiny_smoothed(1);
        let plain = bray_curtis(&a.states, &b.states);
        assert_eq!(plain, 3.5 / 5.5);
        assert!(d < plain, "similar states are credited");
        // The matrix gives the same cells.
        let m = state_count_matrix(&[za.clone(), zb.clone()], &[]);
        assert_eq!(m, vec![0.0, d, d, 0.0]);
        let m1 = state_count_matrix(&[a, b], &[]);
        assert_eq!(m1[1].to_bits(), plain.to_bits());
    }
}
