//! Measures side by side: the population of a generation with kept traces characterised
//! under each novelty measure of the experiment, built-in or external (from the traces,
//! as `recharacterise` does: nothing is re-simulated; an external treatment's program is
//! handed the trace as `recharacterise --treatment` hands it), its distances under each,
//! a map per measure, and the Spearman agreement of every pair of measures' distances
//! (`compare`'s figure: the off-diagonal cells of the two population matrices).

use std::path::Path;

use super::{ExploreError, RunView};
use crate::characterise::batch::TraceInput;
use crate::characterise::external::trace_file::{Caller, Job, characterise_trace};
use crate::characterise::{Characterisation, DistanceKind, ExternalMeasure, Measure};

/// A measure compared: a built-in one, or an external treatment's program.
#[derive(Clone, Debug, PartialEq)]
pub enum Compared {
    /// A built-in measure with its parameters.
    Builtin(Measure),
    /// An external measure (its command, output and distance).
    External(Box<ExternalMeasure>),
}

impl Compared {
    /// The distance between its characterisations.
    pub fn distance(&self) -> DistanceKind {
        match self {
            Compared::Builtin(m) => m.distance(),
            Compared::External(x) => x.distance,
        }
    }
}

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
    /// The measures: the treatments with one, in page order, by treatment name; the
    /// treatments of one measure (under different combinations) share an entry named
    /// `A = B = …`.
    pub measures: Vec<(String, Compared)>,
    /// Every population mapped, by run then generation.
    pub mapped: Vec<Mapped>,
}

/// The measures of the views' treatments, in page order, each once. An external
/// treatment's measure is `pipeline`'s when it has the treatment (its `input` and
/// `timeout_s`, which a run's spec does not record), else the run's.
fn measures_of(
    views: &[RunView],
    pipeline: Option<&crate::pipeline::Pipeline>,
) -> Vec<(String, Compared)> {
    let mut measures: Vec<(String, Compared)> = Vec::new();
    for v in views {
        let t = &v.run.spec.treatment;
        let m = match (t.measure, &t.external) {
            (Some(m), _) => Compared::Builtin(m),
            (None, Some(x)) => {
                let own = pipeline
                    .and_then(|p| p.treatment(&t.name))
                    .and_then(|pt| pt.external.clone())
                    // The same measure but for what a spec does not record.
                    .filter(|px| {
                        same_measure(
                            &Compared::External(Box::new(px.clone())),
                            &Compared::External(Box::new(x.clone())),
                        )
                    });
                Compared::External(Box::new(own.unwrap_or_else(|| x.clone())))
            }
            (None, None) => continue,
        };
        // Treatments of one measure (SC, PMCNS-SC, NSGA2-SC) characterise alike: one
        // entry, named after them all.
        match measures.iter_mut().find(|(_, e)| same_measure(e, &m)) {
            Some((name, _)) => *name = format!("{name} = {}", t.name),
            None => measures.push((t.name.clone(), m)),
        }
    }
    measures
}

/// Whether two measures characterise alike (an external one's `input` and `timeout_s`
/// change no result).
fn same_measure(a: &Compared, b: &Compared) -> bool {
    match (a, b) {
        (Compared::Builtin(a), Compared::Builtin(b)) => a == b,
        (Compared::External(a), Compared::External(b)) => {
            let mut a = a.as_ref().clone();
            a.input = b.input;
            a.timeout_s = b.timeout_s;
            a == **b
        }
        _ => false,
    }
}

/// Characterises the kept populations of every view under every measure among them
/// (`pipeline`: the experiment's, for its external treatments' settings).
pub fn compare(
    views: &[RunView],
    pipeline: Option<&crate::pipeline::Pipeline>,
) -> Result<Comparison, ExploreError> {
    let measures = measures_of(views, pipeline);
    let mut mapped = Vec::new();
    if measures.is_empty() {
        return Ok(Comparison { measures, mapped });
    }
    for (run, v) in views.iter().enumerate() {
        for gn in &v.run.generations {
            let Some(tp) = &gn.traces else { continue };
            let caller = Caller {
                experiment: &v.run.spec.experiment,
                run: Some(v.run.spec.run),
                generation: Some(gn.g),
            };
            let (ids, chars) = characterise_all(tp, &measures, caller)?;
            let n = ids.len();
            let dists: Vec<Vec<f64>> = measures
                .iter()
                .zip(&chars)
                .map(|((_, m), cs)| crate::evolve::distance_matrix(m.distance(), cs, &[]))
                .collect();
            let maps = dists.iter().map(|d| super::mds::classical(d, n)).collect();
            let cells: Vec<Vec<f64>> = dists
                .iter()
                .map(|d| crate::compare::off_self(d, n, n))
                .collect();
            let mut spearman = Vec::new();
            for a in 0..measures.len() {
                for b in a + 1..measures.len() {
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

/// The individuals of the trace `tp` and their characterisations under each measure (in
/// `measures`' order): the built-in ones in one pass over the trace, the external ones
/// by their programs, all handed the trace at once and written to a temporary directory.
fn characterise_all(
    tp: &Path,
    measures: &[(String, Compared)],
    caller: Caller<'_>,
) -> Result<(Vec<u32>, Vec<Vec<Characterisation>>), ExploreError> {
    let err = |what: String| ExploreError::Read {
        path: tp.to_path_buf(),
        what,
    };
    let builtin: Vec<Measure> = measures
        .iter()
        .filter_map(|(_, m)| match m {
            Compared::Builtin(b) => Some(*b),
            Compared::External(_) => None,
        })
        .collect();
    let mut ids: Option<Vec<u32>> = None;
    let mut built: Vec<Vec<Characterisation>> = vec![Vec::new(); builtin.len()];
    if !builtin.is_empty() {
        let input = TraceInput::open_many(tp, &builtin).map_err(|e| err(e.to_string()))?;
        let mut order: Vec<u32> = Vec::new();
        input
            .for_each_many(&builtin, |m, ind, c| {
                if m == 0 {
                    order.push(ind);
                }
                built[m].push(c);
                Ok(())
            })
            .map_err(|e| err(e.to_string()))?;
        ids = Some(order);
    }
    let tmp = tempfile::tempdir().map_err(|e| err(format!("a temporary directory: {e}")))?;
    let jobs: Vec<Job<'_>> = measures
        .iter()
        .enumerate()
        .filter_map(|(i, (name, m))| match m {
            Compared::External(x) => Some(Job {
                treatment: name,
                measure: x,
                out: tmp.path().join(format!("external-{i}.parquet")),
            }),
            Compared::Builtin(_) => None,
        })
        .collect();
    characterise_trace(tp, &jobs, caller).map_err(|e| err(e.to_string()))?;
    let mut external = Vec::with_capacity(jobs.len());
    for (job, (name, _)) in jobs.iter().zip(
        measures
            .iter()
            .filter(|(_, m)| matches!(m, Compared::External(_))),
    ) {
        let cf = crate::characterise::io::read_characterisations(&job.out)
            .map_err(|e| err(format!("treatment {name}: {e}")))?;
        match &ids {
            Some(order) if *order != cf.meta.individuals => {
                return Err(err(format!(
                    "treatment {name}: its program characterised individuals {:?}, the \
                     built-in measures {:?}",
                    cf.meta.individuals, order
                )));
            }
            Some(_) => {}
            None => ids = Some(cf.meta.individuals.clone()),
        }
        external.push(cf.chars.into_each());
    }
    let (mut built, mut external) = (built.into_iter(), external.into_iter());
    let chars = measures
        .iter()
        .map(|(_, m)| match m {
            Compared::Builtin(_) => built.next().unwrap_or_default(),
            Compared::External(_) => external.next().unwrap_or_default(),
        })
        .collect();
    Ok((ids.unwrap_or_default(), chars))
}
