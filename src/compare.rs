//! The comparison stage (issue 17): how far distance matrices of the same individuals
//! (files written by `swarmtrace distances`, e.g. one trace characterised with several
//! measures or parameters) agree, for every pair of matrices:
//!
//! - **Spearman** correlation of their cells, average ranks for ties, over every cell but
//!   the individuals' own: a matrix is the population (rows) against the population and
//!   an optional archive (columns, population first), so row `i`'s own cell is column `i`
//!   (the cells the novelty of [`crate::evolve::novelty::novelty`] skips);
//! - a **Mantel test** of that correlation: the statistic is the Pearson correlation of
//!   the two matrices' cell *ranks* (a rank Mantel test, so the statistic is the Spearman
//!   correlation itself), its p-value `(1 + #{permuted statistic ≥ observed}) / (1 + P)`
//!   over `P` seeded permutations of the second matrix's individuals. A permutation
//!   relabels the population (the rows and the matching first columns together, so an
//!   individual's own cell stays its own) and, independently, the archive columns; for a
//!   square matrix that is the classic Mantel permutation. As R's `vegan::mantel` does, a
//!   permuted statistic counts when it is ≥ the observed one less √ε (ε the f64 machine
//!   epsilon), so that a permutation that only reorders the same products counts;
//! - **k-nearest-neighbour agreement**: for each row, |kNN_A ∩ kNN_B| / k, the k nearest
//!   columns other than the row's own (ties broken by column index; all of them when there
//!   are fewer than k), averaged over the rows;
//! - **novelty rank correlation**: the Spearman correlation of the novelty scores the two
//!   matrices give the population, computed by [`crate::evolve::novelty::novelty`] with the
//!   same k, i.e. what evolution would see.
//!
//! A correlation is `None` when one side is constant (it is undefined). Everything is
//! deterministic: the permutations come from [`crate::rng::stream`] with
//! [`Purpose::Mantel`], one stream per permutation index (not per pair, so a pair's p-value
//! does not depend on the other files), and are counted in parallel with integer sums.
//!
//! Stage layer: imports [`crate::evolve`] (novelty), [`crate::distance`] (the reader) and
//! below.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::distance::batch::{DistFile, DistanceError, read_distances};
use crate::evolve::novelty::{NoveltyError, NoveltyParams, novelty};
use crate::rng::{Purpose, stream};

/// Errors of the comparison stage; each names the files at fault.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A distances file could not be read (foreign, truncated, a NaN …).
    #[error(transparent)]
    Read(#[from] DistanceError),
    /// Two matrices are not of the same individuals.
    #[error("{a} and {b}: {what}; compare needs matrices of the same individuals")]
    Different {
        /// The first file.
        a: PathBuf,
        /// The other file.
        b: PathBuf,
        /// What differs.
        what: String,
    },
    /// A matrix too small to compare.
    #[error("{path}: a {rows} × {cols} matrix; compare needs at least 2 rows")]
    TooSmall {
        /// The file.
        path: PathBuf,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// Fewer than two files.
    #[error("compare needs at least two distance matrices, got {0}")]
    TooFew(usize),
    /// A parameter is out of range.
    #[error("--{key}: {what}")]
    Param {
        /// The parameter.
        key: &'static str,
        /// What is wrong.
        what: String,
    },
    /// Novelty could not be computed from a matrix.
    #[error("{path}: novelty: {source}")]
    Novelty {
        /// The file.
        path: PathBuf,
        /// The novelty stage's error.
        source: NoveltyError,
    },
}

/// The parameters of a comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct CompareParams {
    /// Nearest neighbours for the kNN agreement and the novelty scores (≥ 1; default the
    /// novelty default, [`NoveltyParams::default`]`.k`).
    pub k: u32,
    /// Permutations of the Mantel test (default 999; 0 skips the test).
    pub permutations: u32,
    /// Seed of the permutations (default 1).
    pub seed: u64,
}

impl Default for CompareParams {
    fn default() -> Self {
        CompareParams {
            k: NoveltyParams::default().k,
            permutations: 999,
            seed: 1,
        }
    }
}

/// The comparison of one pair of matrices.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairComparison {
    /// The first file, as given.
    pub a: String,
    /// The second file, as given.
    pub b: String,
    /// Matrix rows (the population).
    pub rows: usize,
    /// Matrix columns (the population, then the archive).
    pub cols: usize,
    /// Cells compared: every cell but the rows' own, `rows · (cols − 1)`.
    pub cells: usize,
    /// Spearman correlation of the cells.
    pub spearman: Option<f64>,
    /// The Mantel statistic: Pearson correlation of the cells' ranks (equal to
    /// `spearman`).
    pub mantel_r: Option<f64>,
    /// Permuted statistics ≥ the observed one (less √ε).
    pub mantel_count: Option<u32>,
    /// `(1 + mantel_count) / (1 + permutations)`; `None` without permutations or when
    /// the statistic is undefined.
    pub mantel_p: Option<f64>,
    /// Permutations of the Mantel test.
    pub permutations: u32,
    /// Seed of the permutations.
    pub seed: u64,
    /// Nearest neighbours (as given; a row with fewer other columns uses them all).
    pub k: u32,
    /// Mean over the rows of |kNN_A ∩ kNN_B| / k.
    pub knn_agreement: f64,
    /// Spearman correlation of the two matrices' novelty scores of the rows.
    pub novelty_spearman: Option<f64>,
}

/// Average ranks (1-based) of `xs`, ties sharing the mean of their ranks.
pub fn ranks(xs: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&i, &j| xs[i].total_cmp(&xs[j]).then(i.cmp(&j)));
    let mut r = vec![0.0; xs.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && xs[order[j + 1]] == xs[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &o in &order[i..=j] {
            r[o] = rank;
        }
        i = j + 1;
    }
    r
}

/// The deviations of `xs` from their mean and their sum of squares.
fn deviations(xs: &[f64]) -> (Vec<f64>, f64) {
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    let d: Vec<f64> = xs.iter().map(|x| x - mean).collect();
    let ss = d.iter().map(|x| x * x).sum();
    (d, ss)
}

/// Pearson correlation of two equally long vectors; `None` when fewer than two values
/// or either is constant.
///
/// # Panics
/// If the lengths differ.
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    assert_eq!(a.len(), b.len(), "pearson: vectors of different lengths");
    if a.len() < 2 {
        return None;
    }
    let (da, sa) = deviations(a);
    let (db, sb) = deviations(b);
    let den = (sa * sb).sqrt();
    if den == 0.0 {
        return None;
    }
    Some(da.iter().zip(&db).map(|(x, y)| x * y).sum::<f64>() / den)
}

/// Spearman correlation: [`pearson`] of the [`ranks`].
pub fn spearman(a: &[f64], b: &[f64]) -> Option<f64> {
    pearson(&ranks(a), &ranks(b))
}

/// The cells of a row-major `rows × cols` matrix but the rows' own (`(i, i)`), row-major.
pub fn off_self(values: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows * cols.saturating_sub(1));
    for i in 0..rows {
        for (j, &v) in values[i * cols..(i + 1) * cols].iter().enumerate() {
            if j != i {
                out.push(v);
            }
        }
    }
    out
}

/// The result of a Mantel test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mantel {
    /// The observed statistic (Pearson correlation of the cells' ranks); `None` when a
    /// matrix's cells are all equal.
    pub r: Option<f64>,
    /// Permuted statistics ≥ `r` − √ε.
    pub count: Option<u32>,
    /// `(1 + count) / (1 + permutations)`, `None` without permutations or statistic.
    pub p: Option<f64>,
}

/// A uniformly random permutation of `0..n` (Fisher–Yates).
fn shuffle(s: &mut crate::rng::Stream, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = s.below(i as u64 + 1) as usize;
        p.swap(i, j);
    }
    p
}

/// The rank Mantel test of two row-major `rows × cols` matrices (module documentation):
/// permutation `t` of `permutations` draws from `stream(seed, Purpose::Mantel, [t])` a
/// permutation of the rows (applied to the first `rows` columns too) and then one of the
/// other columns, and relabels `b` by them.
///
/// # Panics
/// If a matrix does not have `rows · cols` cells or `cols < rows`.
pub fn mantel(
    a: &[f64],
    b: &[f64],
    rows: usize,
    cols: usize,
    permutations: u32,
    seed: u64,
) -> Mantel {
    assert!(cols >= rows && a.len() == rows * cols && b.len() == rows * cols);
    let none = Mantel {
        r: None,
        count: None,
        p: None,
    };
    let ca = off_self(a, rows, cols);
    if ca.len() < 2 {
        return none;
    }
    let (da, sa) = deviations(&ranks(&ca));
    let (db, sb) = deviations(&ranks(&off_self(b, rows, cols)));
    let den = (sa * sb).sqrt();
    if den == 0.0 {
        return none;
    }
    // The rank deviations of b back in matrix form (own cells 0, never read).
    let mut mb = vec![0.0; rows * cols];
    let mut it = db.iter();
    for i in 0..rows {
        for j in 0..cols {
            if j != i {
                mb[i * cols + j] = *it.next().expect("one deviation per cell");
            }
        }
    }
    // Σ over the cells (i, j), j ≠ i, row-major, of da · b's deviation at (p[i], q[j]).
    let stat = |p: &[usize], q: &[usize]| -> f64 {
        let mut sum = 0.0;
        let mut k = 0;
        for (i, &pi) in p.iter().enumerate() {
            let line = &mb[pi * cols..(pi + 1) * cols];
            for (j, &qj) in q.iter().enumerate() {
                if j != i {
                    sum += da[k] * line[qj];
                    k += 1;
                }
            }
        }
        sum / den
    };
    let identity: Vec<usize> = (0..cols).collect();
    let r = stat(&identity[..rows], &identity);
    if permutations == 0 {
        return Mantel {
            r: Some(r),
            count: None,
            p: None,
        };
    }
    let threshold = r - f64::EPSILON.sqrt();
    let count: u32 = (0..permutations)
        .into_par_iter()
        .map(|t| {
            let mut s = stream(seed, Purpose::Mantel, &[t as u64]);
            let p = shuffle(&mut s, rows);
            let archive = shuffle(&mut s, cols - rows);
            let q: Vec<usize> = p
                .iter()
                .copied()
                .chain(archive.iter().map(|&x| rows + x))
                .collect();
            (stat(&p, &q) >= threshold) as u32
        })
        .sum();
    Mantel {
        r: Some(r),
        count: Some(count),
        p: Some((1.0 + count as f64) / (1.0 + permutations as f64)),
    }
}

/// The `k` nearest columns of row `i` (its own column `i` excluded), ties broken by column
/// index, sorted by column.
fn nearest(row: &[f64], i: usize, k: usize) -> Vec<usize> {
    let mut cand: Vec<usize> = (0..row.len()).filter(|&j| j != i).collect();
    cand.sort_by(|&x, &y| row[x].total_cmp(&row[y]).then(x.cmp(&y)));
    cand.truncate(k);
    cand.sort_unstable();
    cand
}

/// Mean over the rows of |kNN_A ∩ kNN_B| / k' with k' = min(k, cols − 1): the agreement
/// of the two matrices' k nearest neighbours (0 when there are no rows or neighbours).
///
/// # Panics
/// If a matrix does not have `rows · cols` cells or `cols < rows`.
pub fn knn_agreement(a: &[f64], b: &[f64], rows: usize, cols: usize, k: u32) -> f64 {
    assert!(cols >= rows && a.len() == rows * cols && b.len() == rows * cols);
    let kk = (k as usize).min(cols.saturating_sub(1));
    if rows == 0 || kk == 0 {
        return 0.0;
    }
    let per_row: Vec<f64> = (0..rows)
        .into_par_iter()
        .map(|i| {
            let na = nearest(&a[i * cols..(i + 1) * cols], i, kk);
            let nb = nearest(&b[i * cols..(i + 1) * cols], i, kk);
            let shared = na.iter().filter(|j| nb.binary_search(j).is_ok()).count();
            shared as f64 / kk as f64
        })
        .collect();
    per_row.iter().sum::<f64>() / rows as f64
}

/// Refuses two matrices that are not of the same individuals (shape, task, row and
/// column individual ids).
fn check_same(a: &DistFile, b: &DistFile) -> Result<(), CompareError> {
    let diff = |what: String| {
        Err(CompareError::Different {
            a: a.path.clone(),
            b: b.path.clone(),
            what,
        })
    };
    let (ma, mb) = (&a.meta, &b.meta);
    if (ma.rows, ma.cols) != (mb.rows, mb.cols) {
        return diff(format!(
            "{} × {} and {} × {} matrices",
            ma.rows, ma.cols, mb.rows, mb.cols
        ));
    }
    if ma.task != mb.task {
        return diff(format!("tasks {} and {}", ma.task, mb.task));
    }
    for (what, x, y) in [
        ("row", &ma.row_individuals, &mb.row_individuals),
        ("column", &ma.col_individuals, &mb.col_individuals),
    ] {
        if let Some(i) = (0..x.len()).find(|&i| x[i] != y[i]) {
            return diff(format!(
                "{what} {i} is individual {} in the first and {} in the second",
                x[i], y[i]
            ));
        }
    }
    Ok(())
}

/// Compares two matrices already checked to be of the same individuals, given each one's
/// novelty scores.
fn compare_pair(
    a: &DistFile,
    b: &DistFile,
    novelty_a: &[f64],
    novelty_b: &[f64],
    params: &CompareParams,
) -> PairComparison {
    let (rows, cols) = (a.meta.rows as usize, a.meta.cols as usize);
    let m = mantel(
        &a.values,
        &b.values,
        rows,
        cols,
        params.permutations,
        params.seed,
    );
    PairComparison {
        a: a.path.display().to_string(),
        b: b.path.display().to_string(),
        rows,
        cols,
        cells: rows * (cols - 1),
        spearman: spearman(
            &off_self(&a.values, rows, cols),
            &off_self(&b.values, rows, cols),
        ),
        mantel_r: m.r,
        mantel_count: m.count,
        mantel_p: m.p,
        permutations: params.permutations,
        seed: params.seed,
        k: params.k,
        knn_agreement: knn_agreement(&a.values, &b.values, rows, cols, params.k),
        novelty_spearman: spearman(novelty_a, novelty_b),
    }
}

/// Compares already read matrices pair by pair (`(0, 1), (0, 2), …, (1, 2), …`), after
/// checking that all are of the same individuals as the first.
pub fn compare(
    files: &[DistFile],
    params: &CompareParams,
) -> Result<Vec<PairComparison>, CompareError> {
    if params.k < 1 {
        return Err(CompareError::Param {
            key: "k",
            what: "0 is under 1".into(),
        });
    }
    if files.len() < 2 {
        return Err(CompareError::TooFew(files.len()));
    }
    for f in files {
        if f.meta.rows < 2 {
            return Err(CompareError::TooSmall {
                path: f.path.clone(),
                rows: f.meta.rows as usize,
                cols: f.meta.cols as usize,
            });
        }
    }
    for f in &files[1..] {
        check_same(&files[0], f)?;
    }
    let scores = files
        .iter()
        .map(|f| {
            novelty(
                &f.values,
                f.meta.rows as usize,
                f.meta.cols as usize,
                params.k,
            )
            .map_err(|source| CompareError::Novelty {
                path: f.path.clone(),
                source,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    for i in 0..files.len() {
        for j in i + 1..files.len() {
            out.push(compare_pair(
                &files[i], &files[j], &scores[i], &scores[j], params,
            ));
        }
    }
    Ok(out)
}

/// Reads the distances files and [`compare`]s them.
pub fn run(paths: &[&Path], params: &CompareParams) -> Result<Vec<PairComparison>, CompareError> {
    if paths.len() < 2 {
        return Err(CompareError::TooFew(paths.len()));
    }
    let files = paths
        .iter()
        .map(|p| read_distances(p))
        .collect::<Result<Vec<_>, _>>()?;
    compare(&files, params)
}

/// The comparisons as CSV: a header and one line per pair; an undefined value is empty,
/// numbers are Rust's shortest round-trip form.
pub fn to_csv(pairs: &[PairComparison]) -> String {
    fn opt<T: std::fmt::Display>(x: Option<T>) -> String {
        x.map(|v| v.to_string()).unwrap_or_default()
    }
    fn quote(s: &str) -> String {
        if s.contains([',', '"', '\n', '\r']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    }
    let mut out = String::from(
        "a,b,rows,cols,cells,spearman,mantel_r,mantel_count,mantel_p,permutations,seed,k,knn_agreement,novelty_spearman\n",
    );
    for p in pairs {
        out += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            quote(&p.a),
            quote(&p.b),
            p.rows,
            p.cols,
            p.cells,
            opt(p.spearman),
            opt(p.mantel_r),
            opt(p.mantel_count),
            opt(p.mantel_p),
            p.permutations,
            p.seed,
            p.k,
            p.knn_agreement,
            opt(p.novelty_spearman),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn ranks_average_ties() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(ranks(&[]), Vec::<f64>::new());
    }

    #[test]
    fn spearman_by_hand() {
        // Ranks 1 2 3 4 against 1 3 2 4: d² = 0 1 1 0, ρ = 1 − 6·2 / (4·15) = 0.8.
        let r = spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 30.0, 20.0, 40.0]).unwrap();
        assert!(close(r, 0.8), "{r}");
        assert!(close(spearman(&[1.0, 2.0], &[2.0, 1.0]).unwrap(), -1.0));
        assert_eq!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
    }

    /// A symmetric 4 × 4 matrix from its upper triangle (0-1, 0-2, 0-3, 1-2, 1-3, 2-3).
    fn sym4(u: [f64; 6]) -> Vec<f64> {
        let [a, b, c, d, e, f] = u;
        vec![
            0.0, a, b, c, //
            a, 0.0, d, e, //
            b, d, 0.0, f, //
            c, e, f, 0.0,
        ]
    }

    #[test]
    fn four_by_four_by_hand() {
        let a = sym4([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let b = sym4([1.0, 2.0, 3.0, 4.0, 6.0, 5.0]);
        // The 12 off-diagonal cells: each upper-triangle value twice, so ranks pair up
        // (1.5, 3.5, …, 11.5); swapping the last two values is the 6-value ρ = 1 − 6·2 /
        // (6·35) = 0.942857…, the same with every value doubled.
        let rho = spearman(&off_self(&a, 4, 4), &off_self(&b, 4, 4)).unwrap();
        assert!(close(rho, 1.0 - 12.0 / 210.0), "{rho}");
        let m = mantel(&a, &b, 4, 4, 99, 1);
        assert!(close(m.r.unwrap(), rho));
        let c = m.count.unwrap();
        assert!(close(m.p.unwrap(), (1.0 + c as f64) / 100.0));
        // A matrix against itself: ρ = 1; a permutation reaches it only by an
        // automorphism, and the identity is among the 24 permutations of 4.
        let same = mantel(&a, &a, 4, 4, 999, 3);
        assert!(close(same.r.unwrap(), 1.0));
        assert!(same.count.unwrap() >= 1, "the identity must count");
        // Reproducible with the seed.
        assert_eq!(mantel(&a, &b, 4, 4, 99, 1), m);
        // k nearest: row 0 of a is (1, 2, 3) → {1, 2} for k = 2, of b the same; row 3
        // of a (3, 5, 6) → {0, 1}, of b (3, 6, 5) → {0, 2}: agreement (1 + 1 + 1 + ½) / 4.
        // Rows 1: a (1, 4, 5) → {0, 2}, b (1, 4, 6) → {0, 2}; row 2: a (2, 4, 6) →
        // {0, 1}, b (2, 4, 5) → {0, 1}.
        assert!(close(knn_agreement(&a, &b, 4, 4, 2), 3.5 / 4.0));
        assert!(close(knn_agreement(&a, &a, 4, 4, 2), 1.0));
        // k ≥ the 3 other columns: every neighbour, agreement 1.
        assert!(close(knn_agreement(&a, &b, 4, 4, 15), 1.0));
    }

    #[test]
    fn ties_in_nearest_neighbours_go_to_the_lower_column() {
        assert_eq!(nearest(&[0.0, 1.0, 1.0, 1.0], 0, 2), vec![1, 2]);
        assert_eq!(nearest(&[1.0, 0.0, 1.0, 1.0], 1, 2), vec![0, 2]);
    }

    #[test]
    fn an_archive_is_permuted_apart_and_the_own_cells_are_skipped() {
        // 2 × 4: population 2, archive 2. Own cells (0,0) and (1,1) hold junk that must
        // not count.
        let a = vec![99.0, 1.0, 2.0, 3.0, 1.0, -5.0, 4.0, 5.0];
        let b = vec![0.0, 1.0, 2.0, 3.0, 1.0, 0.0, 5.0, 4.0];
        assert_eq!(off_self(&a, 2, 4), vec![1.0, 2.0, 3.0, 1.0, 4.0, 5.0]);
        let rho = spearman(&off_self(&a, 2, 4), &off_self(&b, 2, 4)).unwrap();
        let m = mantel(&a, &b, 2, 4, 50, 9);
        assert!(close(m.r.unwrap(), rho));
        assert!(m.p.unwrap() > 0.0 && m.p.unwrap() <= 1.0);
        // Row 0: a → {1, 2} (1, 2), b → {1, 2}; row 1: a → {0, 2}, b → {0, 3}.
        assert!(close(knn_agreement(&a, &b, 2, 4, 2), 0.75));
    }

    #[test]
    fn constant_distances_give_no_correlation() {
        let a = sym4([1.0; 6]);
        let b = sym4([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let m = mantel(&a, &b, 4, 4, 10, 1);
        assert_eq!((m.r, m.count, m.p), (None, None, None));
        assert_eq!(spearman(&off_self(&a, 4, 4), &off_self(&b, 4, 4)), None);
    }

    #[test]
    fn csv_leaves_undefined_values_empty() {
        let p = PairComparison {
            a: "a,1.parquet".into(),
            b: "b.parquet".into(),
            rows: 2,
            cols: 2,
            cells: 2,
            spearman: None,
            mantel_r: None,
            mantel_count: None,
            mantel_p: None,
            permutations: 9,
            seed: 1,
            k: 15,
            knn_agreement: 1.0,
            novelty_spearman: Some(-1.0),
        };
        assert_eq!(
            to_csv(&[p]).lines().nth(1).unwrap(),
            "\"a,1.parquet\",b.parquet,2,2,2,,,,,9,1,15,1,-1"
        );
    }
}
