//! From runs to the report's numbers: per task the sampled generations, each run's best
//! post-evaluated fitness found up to every generation, its summaries per treatment, the
//! pairwise Mann-Whitney U tests, and the state-count means (pure functions over
//! [`ExperimentData`]).
//!
//! Generations are numbered from 0, as everywhere in swarmtrace: "generation g" is directory
//! `gen-g` (the first is 0; a run of G generations ends at G − 1), and "the best up to
//! generation g" is the highest post-evaluated fitness (harmonic mean) among the champions
//! of generations 0..=g. The paper counts from 1: its generation 50 is generation 49 here.

use super::evolution::EvolutionCurve;
use super::load::{EvolutionRow, ExperimentData, RunData};
use super::stats::{MannWhitney, Summary, holm, mann_whitney_u, summarise};
use crate::characterise::Measure;
use crate::model::task::Task;

/// The paper's sampled generations of a task (DESIGN section 9), as the paper numbers them
/// (from 1; the last is the generation count they were chosen for). Generation `g` of the
/// paper is generation `g − 1` here ([`sample_generations`]).
pub fn paper_samples(task: Task) -> &'static [u32] {
    match task {
        Task::Aggregation => &[20, 75, 150],
        Task::ResourceSharing => &[50, 125, 250],
    }
}

/// The generations (from 0) at which a task's boxplots and tests are drawn: the paper's
/// (each one less than the paper's number) when the pipeline has at least as many
/// generations (the last generation, G − 1, added when it has more); otherwise early,
/// middle and last: `max(1, round(G/5)) − 1`, `ceil(G/2) − 1`, `G − 1`, without repeats.
pub fn sample_generations(task: Task, generations: u32) -> Vec<u32> {
    let paper = paper_samples(task);
    let mut out: Vec<u32> = if generations >= *paper.last().expect("samples") {
        let mut v: Vec<u32> = paper.iter().map(|g| g - 1).collect();
        v.push(generations - 1);
        v
    } else {
        let g = generations.max(1);
        vec![((g as f64 / 5.0).round() as u32).max(1), g.div_ceil(2), g]
            .into_iter()
            .map(|g| g - 1)
            .collect()
    };
    out.dedup();
    out
}

/// `best[g]` = the highest of `values[..=g]` (a running maximum).
pub fn best_so_far(values: &[f64]) -> Vec<f64> {
    let mut best = f64::NEG_INFINITY;
    values
        .iter()
        .map(|&v| {
            best = best.max(v);
            best
        })
        .collect()
}

/// One run's running best.
#[derive(Clone, Debug)]
pub struct RunSeries {
    /// Run index.
    pub run: u32,
    /// `best[g]`: best post-evaluated fitness up to generation g, for the generations the
    /// run has.
    pub best: Vec<f64>,
    /// `evolution[g]`: its novelty, archive and species at generation g.
    pub evolution: Vec<EvolutionRow>,
}

/// One treatment's values at one sampled generation.
#[derive(Clone, Debug)]
pub struct SampleValues {
    /// The sampled generation (from 0).
    pub generation: u32,
    /// (run, best up to the generation) of every run that reached it.
    pub values: Vec<(u32, f64)>,
    /// Their summary (`None` when no run reached it).
    pub summary: Option<Summary>,
}

/// Mean over runs of the per-run state-count statistics of one generation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateCountMean {
    /// Runs averaged.
    pub runs: usize,
    /// Mean number of states an individual visits.
    pub states: f64,
    /// Mean number it shares with the rest of the population.
    pub shared_population: f64,
    /// Mean number it shares with the archive.
    pub shared_archive: f64,
}

/// One treatment of one task.
#[derive(Clone, Debug)]
pub struct TreatmentAnalysis {
    /// Name.
    pub name: String,
    /// Measure (`None`: fitness-only).
    pub measure: Option<Measure>,
    /// Runs of the pipeline for this treatment.
    pub runs_expected: usize,
    /// Every run with at least one generation, by run index.
    pub runs: Vec<RunSeries>,
    /// `curve[g]`: summary over runs of the best up to generation g.
    pub curve: Vec<Option<Summary>>,
    /// Values at each sampled generation, in the order of [`TaskAnalysis::samples`].
    pub samples: Vec<SampleValues>,
    /// `state_counts[g]` for state-count treatments; empty otherwise.
    pub state_counts: Vec<Option<StateCountMean>>,
    /// The novelty, archive and species curves ([`super::evolution`]).
    pub evolution: Vec<EvolutionCurve>,
}

/// One Mann-Whitney U test between two treatments at a sampled generation.
#[derive(Clone, Debug)]
pub struct PairTest {
    /// The sampled generation.
    pub generation: u32,
    /// Index of the first treatment in [`TaskAnalysis::treatments`].
    pub a: usize,
    /// Index of the second (after `a` in pipeline order).
    pub b: usize,
    /// Sample sizes.
    pub n: (usize, usize),
    /// The test (`None` when either treatment has no run at this generation).
    pub result: Option<MannWhitney>,
    /// The p-value Holm-corrected over the pairs of this sampled generation (with the
    /// test).
    pub p_holm: Option<f64>,
}

/// Significance level of the tests.
pub const ALPHA: f64 = 0.05;

impl PairTest {
    /// Whether p < [`ALPHA`].
    pub fn significant(&self) -> bool {
        self.result.is_some_and(|r| r.p < ALPHA)
    }

    /// The Vargha–Delaney Â12 of `a` over `b`, `U₁ / (n_a n_b)` from the test
    /// ([`super::stats::vargha_delaney_a12`] of the two samples).
    pub fn a12(&self) -> Option<f64> {
        self.result
            .map(|r| r.u / (self.n.0 as f64 * self.n.1 as f64))
    }

    /// Whether the Holm-corrected p < [`ALPHA`] (the report's bold mark).
    pub fn significant_holm(&self) -> bool {
        self.p_holm.is_some_and(|p| p < ALPHA)
    }
}

/// One task of the experiment.
#[derive(Clone, Debug)]
pub struct TaskAnalysis {
    /// The task.
    pub task: Task,
    /// Generations the pipeline asks for.
    pub generations: u32,
    /// Sampled generations.
    pub samples: Vec<u32>,
    /// Treatments in pipeline order.
    pub treatments: Vec<TreatmentAnalysis>,
    /// Tests per sampled generation, then pair (a < b in pipeline order).
    pub tests: Vec<PairTest>,
}

/// The numbers of the whole report.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// Tasks in pipeline order.
    pub tasks: Vec<TaskAnalysis>,
}

/// Which mean of a champion's post-evaluation simulations the analysis reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PostStatistic {
    /// The harmonic mean (the paper's fitness over several simulations; the default).
    #[default]
    Harmonic,
    /// The arithmetic mean (a robustness reading: less pulled down by one bad simulation).
    Arithmetic,
}

fn treatment(
    runs: &[&RunData],
    name: &str,
    measure: Option<Measure>,
    expected: usize,
    generations: u32,
    samples: &[u32],
    statistic: PostStatistic,
) -> TreatmentAnalysis {
    let series: Vec<RunSeries> = runs
        .iter()
        .filter(|r| !r.post.is_empty())
        .map(|r| RunSeries {
            run: r.run,
            best: best_so_far(
                &r.post
                    .iter()
                    .map(|p| match statistic {
                        PostStatistic::Harmonic => p.harmonic_mean,
                        PostStatistic::Arithmetic => p.arithmetic_mean,
                    })
                    .collect::<Vec<_>>(),
            ),
            evolution: r.evolution.clone(),
        })
        .collect();
    let at = |g: u32| -> Vec<(u32, f64)> {
        series
            .iter()
            .filter_map(|s| s.best.get(g as usize).map(|&b| (s.run, b)))
            .collect()
    };
    let curve = (0..generations)
        .map(|g| summarise(&at(g).iter().map(|&(_, v)| v).collect::<Vec<_>>()))
        .collect();
    let samples = samples
        .iter()
        .map(|&g| {
            let values = at(g);
            SampleValues {
                generation: g,
                summary: summarise(&values.iter().map(|&(_, v)| v).collect::<Vec<_>>()),
                values,
            }
        })
        .collect();
    let state_counts = if matches!(measure, Some(Measure::StateCount(_))) {
        (0..generations as usize)
            .map(|i| {
                let rows: Vec<_> = runs.iter().filter_map(|r| r.state_counts.get(i)).collect();
                (!rows.is_empty()).then(|| {
                    let n = rows.len() as f64;
                    StateCountMean {
                        runs: rows.len(),
                        states: rows.iter().map(|r| r.states).sum::<f64>() / n,
                        shared_population: rows.iter().map(|r| r.shared_population).sum::<f64>()
                            / n,
                        shared_archive: rows.iter().map(|r| r.shared_archive).sum::<f64>() / n,
                    }
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    TreatmentAnalysis {
        name: name.to_string(),
        measure,
        runs_expected: expected,
        runs: series,
        curve,
        samples,
        state_counts,
        evolution: super::evolution::curves(runs, generations),
    }
}

/// Computes every number of the report (best-so-far post-evaluated harmonic means).
pub fn analyse(e: &ExperimentData) -> Analysis {
    analyse_with(e, PostStatistic::Harmonic)
}

/// [`analyse`], reading the champions' post-evaluations by `statistic`.
pub fn analyse_with(e: &ExperimentData, statistic: PostStatistic) -> Analysis {
    let p = &e.pipeline;
    let tasks = p
        .tasks
        .iter()
        .map(|plan| {
            let (task, generations) = (plan.task, plan.generations);
            let samples = sample_generations(task, generations);
            let treatments: Vec<TreatmentAnalysis> = p
                .treatments
                .iter()
                .map(|t| {
                    let runs: Vec<&RunData> = e
                        .runs
                        .iter()
                        .filter(|r| r.task == task && r.treatment == t.name)
                        .collect();
                    treatment(
                        &runs,
                        &t.name,
                        t.measure,
                        p.runs as usize,
                        generations,
                        &samples,
                        statistic,
                    )
                })
                .collect();
            let mut tests = Vec::new();
            let pairs_per_sample = treatments.len() * treatments.len().saturating_sub(1) / 2;
            for (k, &g) in samples.iter().enumerate() {
                for a in 0..treatments.len() {
                    for b in a + 1..treatments.len() {
                        let va: Vec<f64> = treatments[a].samples[k]
                            .values
                            .iter()
                            .map(|&(_, v)| v)
                            .collect();
                        let vb: Vec<f64> = treatments[b].samples[k]
                            .values
                            .iter()
                            .map(|&(_, v)| v)
                            .collect();
                        tests.push(PairTest {
                            generation: g,
                            a,
                            b,
                            n: (va.len(), vb.len()),
                            result: mann_whitney_u(&va, &vb),
                            p_holm: None,
                        });
                    }
                }
                // Holm over this generation's pairs that could be tested.
                let family: Vec<usize> = (tests.len() - pairs_per_sample..tests.len())
                    .filter(|&i| tests[i].result.is_some())
                    .collect();
                let ps: Vec<f64> = family
                    .iter()
                    .map(|&i| tests[i].result.expect("filtered").p)
                    .collect();
                for (&i, ph) in family.iter().zip(holm(&ps)) {
                    tests[i].p_holm = Some(ph);
                }
            }
            TaskAnalysis {
                task,
                generations,
                samples,
                treatments,
                tests,
            }
        })
        .collect();
    Analysis { tasks }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_follow_the_paper_or_early_middle_last() {
        // From 0: the paper's generation 50 (counted from 1) is generation 49.
        assert_eq!(sample_generations(Task::Aggregation, 150), [19, 74, 149]);
        assert_eq!(
            sample_generations(Task::ResourceSharing, 250),
            [49, 124, 249]
        );
        assert_eq!(
            sample_generations(Task::Aggregation, 200),
            [19, 74, 149, 199]
        );
        assert_eq!(
            sample_generations(Task::ResourceSharing, 150),
            [29, 74, 149]
        );
        assert_eq!(sample_generations(Task::Aggregation, 3), [0, 1, 2]);
        assert_eq!(sample_generations(Task::Aggregation, 1), [0]);
        assert_eq!(sample_generations(Task::Aggregation, 2), [0, 1]);
    }

    #[test]
    fn best_so_far_is_a_running_maximum() {
        assert_eq!(best_so_far(&[0.1, 0.3, 0.2, 0.5]), [0.1, 0.3, 0.3, 0.5]);
        assert!(best_so_far(&[]).is_empty());
    }
}
