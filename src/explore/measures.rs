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

/// One measure of the comparison.
#[derive(Clone, Debug)]
pub struct Entry {
    /// Its label: the treatments with this measure (under different combinations), in
    /// page order, `A = B = …`.
    pub label: String,
    /// The first of them: the treatment an external measure's program is told it runs.
    pub treatment: String,
    /// The measure.
    pub measure: Compared,
}

/// The measure comparison of an experiment page.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// The measures of the treatments with one, each once, in page order.
    pub measures: Vec<Entry>,
    /// Every population mapped, by run then generation.
    pub mapped: Vec<Mapped>,
}

/// The measures of the views' treatments, in page order, each once. An external
/// treatment's measure is `pipeline`'s when it has the treatment (its `input` and
/// `timeout_s`, which a run's spec does not record), else the run's.
fn measures_of(views: &[RunView], pipeline: Option<&crate::pipeline::Pipeline>) -> Vec<Entry> {
    let mut measures: Vec<Entry> = Vec::new();
    for v in views {
        let t = &v.run.spec.treatment;
        let m = match (t.measure, &t.external) {
            (Some(m), _) => Compared::Builtin(m),
            (None, Some(x)) => {
                let own = pipeline
                    .and_then(|p| p.treatment(&t.name))
                    .and_then(|pt| pt.external.clone())
                    // The same measure but for what a spec does not record.
                    .filter(|px| px.params_json() == x.params_json());
                Compared::External(Box::new(own.unwrap_or_else(|| x.clone())))
            }
            (None, None) => continue,
        };
        // Treatments of one measure (SC, PMCNS-SC, NSGA2-SC) characterise alike: one
        // entry, named after them all.
        match measures.iter_mut().find(|e| same_measure(&e.measure, &m)) {
            Some(e) => e.label = format!("{} = {}", e.label, t.name),
            None => measures.push(Entry {
                label: t.name.clone(),
                treatment: t.name.clone(),
                measure: m,
            }),
        }
    }
    measures
}

/// Whether two measures characterise alike: an external one's serialised form, its hash,
/// leaves out `input` and `timeout_s`, which change no result.
fn same_measure(a: &Compared, b: &Compared) -> bool {
    match (a, b) {
        (Compared::Builtin(a), Compared::Builtin(b)) => a == b,
        (Compared::External(a), Compared::External(b)) => a.params_json() == b.params_json(),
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
                .map(|(e, cs)| crate::evolve::distance_matrix(e.measure.distance(), cs, &[]))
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
    measures: &[Entry],
    caller: Caller<'_>,
) -> Result<(Vec<u32>, Vec<Vec<Characterisation>>), ExploreError> {
    let err = |what: String| ExploreError::Read {
        path: tp.to_path_buf(),
        what,
    };
    let builtin: Vec<Measure> = measures
        .iter()
        .filter_map(|e| match e.measure {
            Compared::Builtin(b) => Some(b),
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
    let externals: Vec<(&str, &ExternalMeasure)> = measures
        .iter()
        .filter_map(|e| match &e.measure {
            Compared::External(x) => Some((e.treatment.as_str(), x.as_ref())),
            Compared::Builtin(_) => None,
        })
        .collect();
    let mut external = Vec::with_capacity(externals.len());
    if !externals.is_empty() {
        let tmp = tempfile::tempdir().map_err(|e| err(format!("a temporary directory: {e}")))?;
        let jobs: Vec<Job<'_>> = externals
            .iter()
            .enumerate()
            .map(|(i, &(treatment, measure))| Job {
                treatment,
                measure,
                out: tmp.path().join(format!("external-{i}.parquet")),
            })
            .collect();
        characterise_trace(tp, &jobs, caller).map_err(|e| err(e.to_string()))?;
        for job in &jobs {
            let name = job.treatment;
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
    }
    let (mut built, mut external) = (built.into_iter(), external.into_iter());
    let chars = measures
        .iter()
        .map(|e| match e.measure {
            Compared::Builtin(_) => built.next().unwrap_or_default(),
            Compared::External(_) => external.next().unwrap_or_default(),
        })
        .collect();
    Ok((ids.unwrap_or_default(), chars))
}
