//! Novelty, the novelty archive and the score blend (DESIGN section 7).
//!
//! Novelty is read from the generation's distance matrix, rows the population (P), columns
//! the population followed by the archive (P + A), row-major: the novelty of individual
//! `i` is the mean of its `k` smallest distances `D[i, j]`, `j ≠ i`. The archive is updated
//! after novelty is computed, so novelty always sees the archive as it was at the start of
//! the generation. The score blends min-max normalised fitness and novelty with weight ρ.

use serde::{Deserialize, Serialize};

use crate::evolve::neat::GenomeId;
use crate::rng::Stream;

/// Errors of the novelty stage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoveltyError {
    /// A novelty parameter is out of range.
    #[error("novelty parameter `{key}`: {what}")]
    Param {
        /// The parameter's key, as written in the pipeline file.
        key: &'static str,
        /// What is wrong with its value.
        what: String,
    },
    /// The distance matrix does not have the stated shape.
    #[error(
        "distance matrix of {len} values is not {rows} × {cols} with at least as many columns as rows"
    )]
    Shape {
        /// Number of values given.
        len: usize,
        /// Rows stated (the population).
        rows: usize,
        /// Columns stated (population and archive).
        cols: usize,
    },
    /// A distance is negative or not finite.
    #[error(
        "distance matrix at row {row}, column {col} holds {value}, expected a finite value ≥ 0"
    )]
    BadDistance {
        /// Row (population index).
        row: usize,
        /// Column (population index, then archive index + P).
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// Two per-individual inputs differ in length.
    #[error("{what}: {found} values, expected {expected}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Length expected (the population size).
        expected: usize,
        /// Length found.
        found: usize,
    },
}

/// Novelty parameters (the `[novelty]` table of a pipeline file). Defaults are DESIGN
/// section 7's values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoveltyParams {
    /// Number of nearest neighbours averaged; at least 1. Default 15.
    pub k: u32,
    /// Weight ρ of novelty in the score, in [0, 1]. Default 0.7.
    pub rho: f64,
    /// Probability that an individual joins the archive, in [0, 1]. Default 0.02.
    pub archive_probability: f64,
    /// Archive size bound: after additions, random members are removed while the archive
    /// holds more. Default 500.
    pub archive_max: u32,
}

impl Default for NoveltyParams {
    fn default() -> Self {
        NoveltyParams {
            k: 15,
            rho: 0.7,
            archive_probability: 0.02,
            archive_max: 500,
        }
    }
}

impl NoveltyParams {
    /// Checks every parameter's range; the error names the first key at fault.
    pub fn validate(&self) -> Result<(), NoveltyError> {
        let err = |key, what: String| Err(NoveltyError::Param { key, what });
        if self.k < 1 {
            return err("k", "0 is under 1".into());
        }
        if !(0.0..=1.0).contains(&self.rho) {
            return err("rho", format!("{} is not in [0, 1]", self.rho));
        }
        if !(0.0..=1.0).contains(&self.archive_probability) {
            return err(
                "archive_probability",
                format!(
                    "{} is not a probability in [0, 1]",
                    self.archive_probability
                ),
            );
        }
        Ok(())
    }
}

/// k-nearest-neighbour novelty of each row of a row-major `rows × cols` distance matrix
/// (rows the population, columns the population then the archive, so `cols ≥ rows`).
///
/// novelty(i) is the mean of the `k` smallest `D[i, j]` over `j ≠ i` (column `i` is the
/// individual itself and is skipped whatever it holds), of all of them when fewer, and 0
/// when there are none. The `k` values are summed in ascending order. Distances off the
/// diagonal must be finite and ≥ 0.
pub fn novelty(
    distances: &[f64],
    rows: usize,
    cols: usize,
    k: u32,
) -> Result<Vec<f64>, NoveltyError> {
    if cols < rows || rows.checked_mul(cols) != Some(distances.len()) {
        return Err(NoveltyError::Shape {
            len: distances.len(),
            rows,
            cols,
        });
    }
    let mut scratch = Vec::with_capacity(cols);
    let mut out = Vec::with_capacity(rows);
    for i in 0..rows {
        scratch.clear();
        for (j, &d) in distances[i * cols..(i + 1) * cols].iter().enumerate() {
            if j == i {
                continue;
            }
            if !(d.is_finite() && d >= 0.0) {
                return Err(NoveltyError::BadDistance {
                    row: i,
                    col: j,
                    value: d,
                });
            }
            scratch.push(d);
        }
        let n = (k as usize).min(scratch.len());
        if n == 0 {
            out.push(0.0);
            continue;
        }
        if n < scratch.len() {
            scratch.select_nth_unstable_by(n - 1, f64::total_cmp);
        }
        let nearest = &mut scratch[..n];
        nearest.sort_by(f64::total_cmp);
        out.push(nearest.iter().sum::<f64>() / n as f64);
    }
    Ok(out)
}

/// One archived behaviour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArchiveMember<C> {
    /// The genome whose behaviour this is.
    pub id: GenomeId,
    /// The generation in which it joined.
    pub generation: u32,
    /// Its characterisation.
    pub characterisation: C,
}

/// What one archive update did.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArchiveUpdate {
    /// Genomes added, in population order (some may have been removed again at once).
    pub added: Vec<GenomeId>,
    /// Genomes removed, in removal order.
    pub removed: Vec<GenomeId>,
}

/// The novelty archive: characterisations of past individuals, in the order they joined.
/// Its members are the distance matrix's columns after the population, in this order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Archive<C> {
    members: Vec<ArchiveMember<C>>,
}

impl<C> Default for Archive<C> {
    fn default() -> Self {
        Archive {
            members: Vec::new(),
        }
    }
}

impl<C> Archive<C> {
    /// An empty archive.
    pub fn new() -> Self {
        Archive::default()
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether the archive has no members.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The members, in column order.
    pub fn members(&self) -> &[ArchiveMember<C>] {
        &self.members
    }

    /// The members' characterisations, in column order.
    pub fn characterisations(&self) -> impl Iterator<Item = &C> {
        self.members.iter().map(|m| &m.characterisation)
    }

    /// The generation's update, after its novelty has been computed: each individual, in
    /// population order, joins with probability `archive_probability` (one draw each);
    /// then, while the archive holds more than `archive_max` members, a uniformly random
    /// member is removed (the others keep their order).
    pub fn update(
        &mut self,
        ids: &[GenomeId],
        characterisations: &[C],
        generation: u32,
        params: &NoveltyParams,
        rng: &mut Stream,
    ) -> Result<ArchiveUpdate, NoveltyError>
    where
        C: Clone,
    {
        if characterisations.len() != ids.len() {
            return Err(NoveltyError::Length {
                what: "characterisations",
                expected: ids.len(),
                found: characterisations.len(),
            });
        }
        let mut update = ArchiveUpdate::default();
        for (&id, c) in ids.iter().zip(characterisations) {
            if rng.chance(params.archive_probability) {
                self.members.push(ArchiveMember {
                    id,
                    generation,
                    characterisation: c.clone(),
                });
                update.added.push(id);
            }
        }
        while self.members.len() > params.archive_max as usize {
            let at = rng.below(self.members.len() as u64) as usize;
            update.removed.push(self.members.remove(at).id);
        }
        Ok(update)
    }
}

/// Min-max normalisation over the population: (v − min)/(max − min), all 0 when
/// max = min. Values must be finite.
pub fn normalise(values: &[f64]) -> Vec<f64> {
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max > min {
        values.iter().map(|&v| (v - min) / (max - min)).collect()
    } else {
        vec![0.0; values.len()]
    }
}

/// The novelty treatments' score: (1 − ρ)·norm(fitness) + ρ·norm(novelty), each
/// normalised over the population by [`normalise`].
pub fn blend(fitness: &[f64], novelty: &[f64], rho: f64) -> Result<Vec<f64>, NoveltyError> {
    if novelty.len() != fitness.len() {
        return Err(NoveltyError::Length {
            what: "novelty",
            expected: fitness.len(),
            found: novelty.len(),
        });
    }
    let (f, n) = (normalise(fitness), normalise(novelty));
    Ok(f.iter()
        .zip(&n)
        .map(|(&f, &n)| (1.0 - rho) * f + rho * n)
        .collect())
}

/// The fitness-only treatment's score: the fitness itself.
pub fn fitness_only(fitness: &[f64]) -> Vec<f64> {
    fitness.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    fn rng(seed: u64) -> Stream {
        stream(seed, Purpose::Archive, &[])
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    /// P = 3, A = 2. The diagonal (self) entries hold junk that must be ignored.
    #[rustfmt::skip]
    const D: [f64; 15] = [
        f64::NAN, 1.0, 4.0,   2.0, 8.0,
        1.0,      9.0, 3.0,   5.0, 7.0,
        4.0,      3.0, 100.0, 0.5, 6.0,
    ];

    #[test]
    fn novelty_on_a_hand_made_matrix() {
        // k = 2: row 0 {1, 2}, row 1 {1, 3}, row 2 {0.5, 3}.
        assert!(close(&novelty(&D, 3, 5, 2).unwrap(), &[1.5, 2.0, 1.75]));
        // k = 1: the nearest neighbour.
        assert!(close(&novelty(&D, 3, 5, 1).unwrap(), &[1.0, 1.0, 0.5]));
        // k = 15 > 4 neighbours: the mean of all of them.
        assert!(close(
            &novelty(&D, 3, 5, 15).unwrap(),
            &[15.0 / 4.0, 16.0 / 4.0, 13.5 / 4.0]
        ));
        // Without the archive columns (P × P).
        let pp = [0.0, 1.0, 4.0, 1.0, 0.0, 3.0, 4.0, 3.0, 0.0];
        assert!(close(&novelty(&pp, 3, 3, 15).unwrap(), &[2.5, 2.0, 3.5]));
        // One individual, empty archive: no neighbours, novelty 0.
        assert_eq!(novelty(&[0.0], 1, 1, 15).unwrap(), vec![0.0]);
        assert_eq!(novelty(&[], 0, 0, 15).unwrap(), Vec::<f64>::new());
        // Ties among the k smallest.
        let tied = [0.0, 2.0, 2.0, 2.0, 1.0];
        assert!(close(&novelty(&tied, 1, 5, 3).unwrap(), &[5.0 / 3.0]));
    }

    #[test]
    fn novelty_matches_a_brute_force_mean() {
        let mut r = rng(4);
        let (p, a) = (40, 25);
        let d: Vec<f64> = (0..p * (p + a)).map(|_| r.unit()).collect();
        for k in [1u32, 15, 100] {
            let got = novelty(&d, p, p + a, k).unwrap();
            for i in 0..p {
                let mut row: Vec<f64> = (0..p + a)
                    .filter(|&j| j != i)
                    .map(|j| d[i * (p + a) + j])
                    .collect();
                row.sort_by(f64::total_cmp);
                let n = (k as usize).min(row.len());
                let want = row[..n].iter().sum::<f64>() / n as f64;
                assert_eq!(got[i], want, "row {i}, k {k}");
            }
        }
    }

    #[test]
    fn bad_matrices_are_refused() {
        assert!(matches!(
            novelty(&D, 3, 4, 2),
            Err(NoveltyError::Shape { .. })
        ));
        assert!(matches!(
            novelty(&D[..6], 3, 2, 2),
            Err(NoveltyError::Shape { .. })
        ));
        let mut d = D;
        d[7] = f64::INFINITY;
        let e = novelty(&d, 3, 5, 2).unwrap_err();
        assert_eq!(
            e,
            NoveltyError::BadDistance {
                row: 1,
                col: 2,
                value: f64::INFINITY
            }
        );
        assert!(e.to_string().contains("row 1, column 2"), "{e}");
        d[7] = -1.0;
        assert!(novelty(&d, 3, 5, 2).is_err());
    }

    fn ids(n: u32) -> Vec<GenomeId> {
        (0..n).map(GenomeId).collect()
    }

    #[test]
    fn archive_stays_within_its_bound() {
        let always = NoveltyParams {
            archive_probability: 1.0,
            archive_max: 5,
            ..Default::default()
        };
        let mut archive = Archive::new();
        let chars: Vec<Vec<f64>> = (0..20).map(|i| vec![i as f64]).collect();
        let u = archive
            .update(&ids(20), &chars, 3, &always, &mut rng(1))
            .unwrap();
        assert_eq!(u.added, ids(20));
        assert_eq!(u.removed.len(), 15);
        assert_eq!(archive.len(), 5);
        // Survivors keep their order of joining, and their characterisations.
        let kept: Vec<u32> = archive.members().iter().map(|m| m.id.0).collect();
        assert!(kept.windows(2).all(|w| w[0] < w[1]), "{kept:?}");
        for m in archive.members() {
            assert_eq!(m.characterisation, vec![m.id.0 as f64]);
            assert_eq!(m.generation, 3);
        }
        assert_eq!(archive.characterisations().count(), 5);
        // Bound 0: nothing stays.
        let none = NoveltyParams {
            archive_max: 0,
            ..always
        };
        archive
            .update(&ids(3), &chars[..3], 4, &none, &mut rng(2))
            .unwrap();
        assert!(archive.is_empty());
        // Probability 0: nothing joins.
        let never = NoveltyParams {
            archive_probability: 0.0,
            ..Default::default()
        };
        let u = archive
            .update(&ids(20), &chars, 5, &never, &mut rng(3))
            .unwrap();
        assert!(u.added.is_empty() && archive.is_empty());
    }

    #[test]
    fn archive_grows_at_its_rate_until_full_and_evicts_uniformly() {
        let params = NoveltyParams::default();
        let mut archive: Archive<u32> = Archive::new();
        let chars: Vec<u32> = (0..200).collect();
        let mut r = rng(7);
        let mut added = 0;
        let mut sizes = Vec::new();
        for generation in 0..250u32 {
            let gen_ids: Vec<GenomeId> = (0..200).map(|i| GenomeId(generation * 200 + i)).collect();
            let u = archive
                .update(&gen_ids, &chars, generation, &params, &mut r)
                .unwrap();
            added += u.added.len();
            assert!(archive.len() <= 500);
            sizes.push(archive.len());
        }
        // 250 · 200 · 0.02 = 1000 expected additions.
        assert!((850..1150).contains(&added), "{added}");
        assert_eq!(*sizes.last().unwrap(), 500);
        // Uniform eviction keeps some old members (FIFO would keep none from the first
        // half of the run).
        assert!(archive.members().iter().any(|m| m.generation < 125));
    }

    #[test]
    fn archive_update_is_reproducible_and_serialises() {
        let params = NoveltyParams {
            archive_probability: 0.5,
            archive_max: 7,
            ..Default::default()
        };
        let chars: Vec<Vec<f64>> = (0..30).map(|i| vec![i as f64, 0.5]).collect();
        let mut a = Archive::new();
        let mut b = Archive::new();
        let ua = a.update(&ids(30), &chars, 0, &params, &mut rng(9)).unwrap();
        let ub = b.update(&ids(30), &chars, 0, &params, &mut rng(9)).unwrap();
        assert_eq!((ua, &a), (ub, &b));
        let back: Archive<Vec<f64>> =
            serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(back, a);
        let e = a
            .update(&ids(3), &chars[..2], 1, &params, &mut rng(1))
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("characterisations: 2 values, expected 3"),
            "{e}"
        );
    }

    #[test]
    fn blend_by_hand_and_when_max_equals_min() {
        // norm(f) = [0, 0.5, 1], norm(n) = [0, 1, 0].
        let s = blend(&[0.2, 0.4, 0.6], &[2.0, 4.0, 2.0], 0.7).unwrap();
        assert!(close(&s, &[0.0, 0.3 * 0.5 + 0.7, 0.3]));
        // Constant fitness: its term is 0, the score is ρ·norm(novelty).
        let s = blend(&[0.5; 3], &[1.0, 2.0, 3.0], 0.7).unwrap();
        assert!(close(&s, &[0.0, 0.35, 0.7]));
        // Both constant: all 0.
        assert_eq!(blend(&[0.3; 4], &[9.0; 4], 0.7).unwrap(), vec![0.0; 4]);
        // ρ = 0 is fitness-based, ρ = 1 pure novelty.
        assert!(close(
            &blend(&[1.0, 3.0], &[5.0, 1.0], 0.0).unwrap(),
            &[0.0, 1.0]
        ));
        assert!(close(
            &blend(&[1.0, 3.0], &[5.0, 1.0], 1.0).unwrap(),
            &[1.0, 0.0]
        ));
        assert_eq!(normalise(&[]), Vec::<f64>::new());
        assert!(blend(&[1.0], &[1.0, 2.0], 0.7).is_err());
        assert_eq!(fitness_only(&[0.04, 0.38]), vec![0.04, 0.38]);
    }

    #[test]
    fn params_defaults_parsing_and_validation() {
        let p = NoveltyParams::default();
        assert_eq!(
            (p.k, p.rho, p.archive_probability, p.archive_max),
            (15, 0.7, 0.02, 500)
        );
        p.validate().unwrap();
        let q: NoveltyParams = toml::from_str("k = 5\nrho = 0.5\n").unwrap();
        assert_eq!((q.k, q.rho, q.archive_max), (5, 0.5, 500));
        assert!(
            toml::from_str::<NoveltyParams>("kk = 5\n")
                .unwrap_err()
                .to_string()
                .contains("kk")
        );
        for (bad, key) in [
            (NoveltyParams { k: 0, ..p }, "k"),
            (NoveltyParams { rho: 1.5, ..p }, "rho"),
            (NoveltyParams { rho: f64::NAN, ..p }, "rho"),
            (
                NoveltyParams {
                    archive_probability: -0.1,
                    ..p
                },
                "archive_probability",
            ),
        ] {
            let e = bad.validate().unwrap_err();
            assert!(
                matches!(e, NoveltyError::Param { key: k, .. } if k == key),
                "{e}"
            );
            assert!(e.to_string().contains(&format!("`{key}`")), "{e}");
        }
    }
}
