//! Novelty, the novelty archive and the score blend (DESIGN section 7).
//!
//! Novelty is read from the generation's distance matrix, rows the population (P), columns
//! the population followed by the archive (P + A), row-major: the novelty of individual
//! `i` is the mean of its `k` smallest distances `D[i, j]`, `j ≠ i`. The archive is updated
//! after novelty is computed, so novelty always sees the archive as it was at the start of
//! the generation. The score blends min-max normalised fitness and novelty with weight ρ.

use serde::{Deserialize, Serialize};

use crate::neat::GenomeId;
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
