//! The rest of what evolution recorded: per generation the population's novelty (minimum,
//! mean, maximum), the archive size and the number of species, per treatment as the
//! fitness curves are drawn (median over runs and interquartile band), and every run's own
//! curve of each, and of its best post-evaluated fitness, in a second figure the reader
//! opens on request (an HTML `<details>` element: no script).
//!
//! The numbers come from the runs' [`EvolutionRow`]s: read from `population.parquet` and
//! `archive.parquet` of an experiment's run directories, or from the summaries of a
//! replication.

use std::fmt::Write;

use super::analysis::{TaskAnalysis, TreatmentAnalysis};
use super::html::task_title;
use super::load::{EvolutionRow, RunData};
use super::stats::{Summary, summarise};
use super::svg::{LineChart, Series, colour};

/// A per-generation quantity of a run besides fitness.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// The smallest novelty in the population.
    NoveltyMin,
    /// The population's mean novelty.
    NoveltyMean,
    /// The largest novelty in the population.
    NoveltyMax,
    /// The archive size after the generation's update.
    Archive,
    /// The number of species.
    Species,
}

impl Quantity {
    /// Every quantity, in the order of the report.
    pub const ALL: [Quantity; 5] = [
        Quantity::NoveltyMin,
        Quantity::NoveltyMean,
        Quantity::NoveltyMax,
        Quantity::Archive,
        Quantity::Species,
    ];

    /// The name in file names, element ids and the CSV (`novelty-mean`, `archive`, …).
    pub fn name(self) -> &'static str {
        match self {
            Quantity::NoveltyMin => "novelty-min",
            Quantity::NoveltyMean => "novelty-mean",
            Quantity::NoveltyMax => "novelty-max",
            Quantity::Archive => "archive",
            Quantity::Species => "species",
        }
    }

    /// The axis label and the figure's subject.
    pub fn label(self) -> &'static str {
        match self {
            Quantity::NoveltyMin => "minimum novelty in the population",
            Quantity::NoveltyMean => "mean novelty of the population",
            Quantity::NoveltyMax => "maximum novelty in the population",
            Quantity::Archive => "archive size",
            Quantity::Species => "species",
        }
    }

    /// The quantity's value in `r` (`None` under fitness-only, for novelty and archive).
    pub fn value(self, r: &EvolutionRow) -> Option<f64> {
        match self {
            Quantity::NoveltyMin => r.novelty_min,
            Quantity::NoveltyMean => r.novelty_mean,
            Quantity::NoveltyMax => r.novelty_max,
            Quantity::Archive => r.archive_size.map(f64::from),
            Quantity::Species => Some(f64::from(r.species)),
        }
    }
}

/// One quantity's curve of one treatment: `curve[g]` summarises the runs that reached
/// generation `g` and have the quantity (`None` where none does).
#[derive(Clone, Debug)]
pub struct EvolutionCurve {
    /// The quantity.
    pub quantity: Quantity,
    /// Per generation, the summary over runs.
    pub curve: Vec<Option<Summary>>,
}

/// Every quantity's curve over the runs `runs` of one treatment, for `generations`
/// generations.
pub fn curves(runs: &[&RunData], generations: u32) -> Vec<EvolutionCurve> {
    Quantity::ALL
        .iter()
        .map(|&q| EvolutionCurve {
            quantity: q,
            curve: (0..generations as usize)
                .map(|g| {
                    let v: Vec<f64> = runs
                        .iter()
                        .filter_map(|r| r.evolution.get(g).and_then(|row| q.value(row)))
                        .collect();
                    summarise(&v)
                })
                .collect(),
        })
        .collect()
}

/// The curve of `q` in `tr`.
fn curve_of(tr: &TreatmentAnalysis, q: Quantity) -> Option<&EvolutionCurve> {
    tr.evolution.iter().find(|c| c.quantity == q)
}

/// The x range of a task's generation axes (from 0 to the last generation).
fn x_range(t: &TaskAnalysis) -> (f64, f64) {
    (0.0, t.generations.saturating_sub(1).max(1) as f64)
}

/// The median and interquartile curves of `q` per treatment, as an SVG element; `None`
/// when no treatment has the quantity (novelty and archive under fitness-only).
pub fn curve_svg(t: &TaskAnalysis, q: Quantity) -> Option<String> {
    let series: Vec<Series> = t
        .treatments
        .iter()
        .enumerate()
        .filter_map(|(i, tr)| {
            let pts: Vec<(f64, &Summary)> = curve_of(tr, q)?
                .curve
                .iter()
                .enumerate()
                .filter_map(|(g, s)| s.as_ref().map(|s| (g as f64, s)))
                .collect();
            (!pts.is_empty()).then(|| Series {
                name: tr.name.clone(),
                colour: colour(i),
                dash: None,
                points: pts.iter().map(|&(g, s)| (g, s.median)).collect(),
                band: pts.iter().map(|&(g, s)| (g, s.q1, s.q3)).collect(),
            })
        })
        .collect();
    if series.is_empty() {
        return None;
    }
    Some(super::svg::line_chart(&LineChart {
        aria: format!(
            "{}: median {} over generations per treatment",
            task_title(t.task),
            q.label()
        ),
        x_label: "generation".into(),
        y_label: q.label().into(),
        series,
        vlines: Vec::new(),
        x_range: x_range(t),
        y_from_zero: matches!(q, Quantity::Archive | Quantity::Species),
    }))
}

/// Every run's own curve of `q` (`None`: the best post-evaluated fitness so far), one
/// line per run in its treatment's colour, the treatment named once in the legend; `None`
/// when no run has the quantity.
pub fn runs_svg(t: &TaskAnalysis, q: Option<Quantity>) -> Option<String> {
    let mut series = Vec::new();
    for (i, tr) in t.treatments.iter().enumerate() {
        let mut named = false;
        for r in &tr.runs {
            let points: Vec<(f64, f64)> = match q {
                None => r
                    .best
                    .iter()
                    .enumerate()
                    .map(|(g, &b)| (g as f64, b))
                    .collect(),
                Some(q) => r
                    .evolution
                    .iter()
                    .enumerate()
                    .filter_map(|(g, row)| q.value(row).map(|v| (g as f64, v)))
                    .collect(),
            };
            if points.is_empty() {
                continue;
            }
            series.push(Series {
                name: if named {
                    String::new()
                } else {
                    tr.name.clone()
                },
                colour: colour(i),
                dash: None,
                points,
                band: Vec::new(),
            });
            named = true;
        }
    }
    if series.is_empty() {
        return None;
    }
    let label = q.map_or("best post-evaluated fitness", Quantity::label);
    Some(super::svg::line_chart(&LineChart {
        aria: format!("{}: {label} of every run", task_title(t.task)),
        x_label: "generation".into(),
        y_label: label.into(),
        series,
        vlines: Vec::new(),
        x_range: x_range(t),
        y_from_zero: matches!(q, Some(Quantity::Archive | Quantity::Species)),
    }))
}

/// The HTML of a task's novelty, archive and species figures, then every run's curves
/// behind a `<details>` toggle.
pub fn section(t: &TaskAnalysis) -> String {
    let id = t.task.name();
    let mut o = format!(
        "<h3 id=\"evolution-{id}\">Novelty, archive and species</h3>\n<p>Per generation, what evolution recorded besides fitness: the population's novelty (minimum, mean and maximum over its individuals), the archive size after the generation's update, and the number of species; median over runs (line) and interquartile range (band), per treatment. Fitness-only treatments have no novelty and no archive. Under NEAT4J reproduction the species count alternates between a few and one per individual, its compatibility threshold falling to about zero every other generation (docs/neat4j.md). Data: <a href=\"evolution-curves.csv\">evolution-curves.csv</a>, per run: <a href=\"evolution-by-generation.csv\">evolution-by-generation.csv</a>.</p>\n"
    );
    for q in Quantity::ALL {
        if let Some(svg) = curve_svg(t, q) {
            let _ = writeln!(
                o,
                "<figure id=\"fig-{id}-{}\" class=\"evolution\">\n{svg}<figcaption>{}: {}, median and interquartile range over runs.</figcaption>\n</figure>",
                q.name(),
                task_title(t.task),
                q.label()
            );
        }
    }
    let _ = writeln!(
        o,
        "<details id=\"runs-{id}\" class=\"every-run\"><summary>Every run's own curves ({})</summary>",
        task_title(t.task)
    );
    let all = std::iter::once(None).chain(Quantity::ALL.map(Some));
    for q in all {
        if let Some(svg) = runs_svg(t, q) {
            let name = q.map_or("fitness", Quantity::name);
            let label = q.map_or("best post-evaluated fitness found so far", Quantity::label);
            let _ = writeln!(
                o,
                "<figure id=\"fig-{id}-runs-{name}\" class=\"runs\">\n{svg}<figcaption>{}: {label}, one line per run in its treatment's colour.</figcaption>\n</figure>",
                task_title(t.task)
            );
        }
    }
    o.push_str("</details>\n");
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::task::Task;

    fn run(evolution: Vec<EvolutionRow>) -> RunData {
        RunData {
            rel: "r".into(),
            task: Task::Aggregation,
            treatment: "SC".into(),
            measure: None,
            run: 0,
            seed: None,
            software: None,
            expected: 3,
            post: Vec::new(),
            state_counts: Vec::new(),
            evolution,
            missing: Vec::new(),
        }
    }

    fn row(novelty: Option<&[f64]>, archive: Option<u32>, species: u32) -> EvolutionRow {
        EvolutionRow::new(novelty, archive, species)
    }

    #[test]
    fn a_row_holds_the_populations_extremes_and_mean() {
        let r = row(Some(&[0.5, 0.1, 0.9]), Some(4), 2);
        assert_eq!(r.novelty_min, Some(0.1));
        assert_eq!(r.novelty_max, Some(0.9));
        assert!((r.novelty_mean.unwrap() - 0.5).abs() < 1e-15);
        assert_eq!(Quantity::Archive.value(&r), Some(4.0));
        let f = row(None, None, 7);
        assert_eq!(Quantity::NoveltyMean.value(&f), None);
        assert_eq!(Quantity::Species.value(&f), Some(7.0));
    }

    #[test]
    fn curves_summarise_the_runs_that_reached_each_generation() {
        let a = run(vec![
            row(Some(&[1.0]), Some(1), 1),
            row(Some(&[3.0]), Some(2), 5),
        ]);
        let b = run(vec![row(Some(&[2.0]), Some(1), 3)]);
        let c = curves(&[&a, &b], 3);
        let mean = &c
            .iter()
            .find(|c| c.quantity == Quantity::NoveltyMean)
            .unwrap()
            .curve;
        assert_eq!(mean.len(), 3);
        let g0 = mean[0].as_ref().unwrap();
        assert_eq!((g0.n, g0.median), (2, 1.5));
        let g1 = mean[1].as_ref().unwrap();
        assert_eq!((g1.n, g1.median), (1, 3.0));
        assert!(mean[2].is_none(), "no run reached generation 2");
        let species = &c
            .iter()
            .find(|c| c.quantity == Quantity::Species)
            .unwrap()
            .curve;
        assert_eq!(species[0].as_ref().unwrap().median, 2.0);
        let fit_only = run(vec![row(None, None, 4)]);
        let c = curves(&[&fit_only], 1);
        assert!(c[0].curve[0].is_none(), "no novelty under fitness-only");
        assert_eq!(c[4].curve[0].as_ref().unwrap().median, 4.0);
    }
}
