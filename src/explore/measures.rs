//! Measures side by side: the population of a generation with kept traces characterised
//! under each novelty measure of the experiment (from the traces, as `recharacterise`
//! does: nothing is re-simulated), its distances under each, a map per measure, and the
//! Spearman agreement of every pair of measures' distances (`compare`'s figure: the
//! off-diagonal cells of the two population matrices).

use super::{ExploreError, RunView};
use crate::characterise::Measure;
use crate::characterise::batch::TraceInput;

/// One population under every measure.
#[derive(Clone, Debug)]
pub struct Mapped {
    /// The treatment whose run the population is from (index into the page's runs).
    pub run: usize,
    /// The generation.
    pub g: u32,
    /// The population's genome ids, in the maps' order.
    pub ids: Vec<u32>,
    /// One map per measure (in [`Comparison::measures`]' order).
    pub maps: Vec<super::mds::Map>,
    /// Spearman agreement of each pair `(a, b)`, `a < b`, of measures: `None` when a
    /// matrix is constant.
    pub spearman: Vec<(usize, usize, Option<f64>)>,
}

/// The measure comparison of an experiment page.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// The measures: the treatments with one, by treatment name, in page order.
    pub measures: Vec<(String, Measure)>,
    /// Every population mapped, by run then generation.
    pub mapped: Vec<Mapped>,
}

/// Characterises the kept populations of every view under every measure among them.
pub fn compare(views: &[RunView]) -> Result<Comparison, ExploreError> {
    let mut measures: Vec<(String, Measure)> = Vec::new();
    for v in views {
        let t = &v.run.spec.treatment;
        if let Some(m) = t.measure
            && !measures.iter().any(|(n, _)| *n == t.name)
        {
            measures.push((t.name.clone(), m));
        }
    }
    let list: Vec<Measure> = measures.iter().map(|(_, m)| *m).collect();
    let mut mapped = Vec::new();
    if list.is_empty() {
        return Ok(Comparison { measures, mapped });
    }
    for (run, v) in views.iter().enumerate() {
        for gn in &v.run.generations {
            let Some(tp) = &gn.traces else { continue };
            let input = TraceInput::open_many(tp, &list).map_err(|e| ExploreError::Read {
                path: tp.clone(),
                what: e.to_string(),
            })?;
            let mut chars: Vec<Vec<crate::characterise::Characterisation>> =
                vec![Vec::new(); list.len()];
            let mut ids: Vec<u32> = Vec::new();
            input
                .for_each_many(&list, |m, ind, c| {
                    if m == 0 {
                        ids.push(ind);
                    }
                    chars[m].push(c);
                    Ok(())
                })
                .map_err(|e| ExploreError::Read {
                    path: tp.clone(),
                    what: e.to_string(),
                })?;
            let n = ids.len();
            let dists: Vec<Vec<f64>> = list
                .iter()
                .zip(&chars)
                .map(|(m, cs)| crate::evolve::distance_matrix(m.distance(), cs, &[]))
                .collect();
            let maps = dists.iter().map(|d| super::mds::classical(d, n)).collect();
            let cells: Vec<Vec<f64>> = dists
                .iter()
                .map(|d| crate::compare::off_self(d, n, n))
                .collect();
            let mut spearman = Vec::new();
            for a in 0..list.len() {
                for b in a + 1..list.len() {
                    spearman.push((a, b, crate::compare::spearman(&cells[a], &cells[b])));
                }
            }
            mapped.push(Mapped {
                run,
                g: gn.g,
                ids,
                maps,
                spearman,
            });
        }
    }
    Ok(Comparison { measures, mapped })
}
