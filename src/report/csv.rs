//! The report's CSV files: every number the page plots or tabulates, long format, one
//! header row, RFC 4180 quoting, floats in Rust's shortest round-trip form.

use super::analysis::Analysis;
use super::load::ExperimentData;
use super::stats::Summary;
use crate::evolve::generation_dir;

/// A CSV file of the report: name and content.
#[derive(Clone, Debug)]
pub struct CsvFile {
    /// File name inside the report directory.
    pub name: &'static str,
    /// What it holds (shown on the page).
    pub description: &'static str,
    /// Its text.
    pub text: String,
}

/// One CSV field, quoted when needed.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A CSV table being written: its text so far.
struct Table {
    text: String,
}

impl Table {
    /// A table of the header row `header`.
    fn new(header: &[&str]) -> Table {
        let mut t = Table {
            text: String::new(),
        };
        t.row(header.iter().map(|s| s.to_string()).collect());
        t
    }

    /// Appends one row (each field quoted when needed).
    fn row(&mut self, fields: Vec<String>) {
        let line: Vec<String> = fields.iter().map(|f| field(f)).collect();
        self.text.push_str(&line.join(","));
        self.text.push('\n');
    }

    /// A table of curves: the header row `lead` (the columns naming a curve), then
    /// [`CURVE_COLUMNS`].
    fn curves(lead: &[&str]) -> Table {
        Table::new(&[lead, &CURVE_COLUMNS[..]].concat())
    }

    /// Appends the rows of one curve of a [`Table::curves`]: per generation with a
    /// summary, the fields `lead` naming the curve, then the generation and the summary.
    fn curve_rows(&mut self, lead: &[String], curve: &[Option<Summary>]) {
        for (g, s) in curve.iter().enumerate() {
            if let Some(s) = s {
                let mut row = lead.to_vec();
                row.extend([
                    g.to_string(),
                    s.n.to_string(),
                    num(s.median),
                    num(s.q1),
                    num(s.q3),
                    num(s.min),
                    num(s.max),
                ]);
                self.row(row);
            }
        }
    }
}

/// The columns of a curve's rows after those naming the curve: the generation and the
/// summary over runs there.
const CURVE_COLUMNS: [&str; 7] = ["generation", "runs", "median", "q1", "q3", "min", "max"];

/// A float in Rust's shortest round-trip form.
fn num(v: f64) -> String {
    format!("{v}")
}

/// A value, or the empty field.
fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// Names of the CSV files, in the order [`csv_files`] returns them.
pub const CSV_NAMES: [&str; 10] = [
    "runs.csv",
    "fitness-by-generation.csv",
    "fitness-curves.csv",
    "fitness-boxplots.csv",
    "fitness-samples.csv",
    "mann-whitney.csv",
    "state-counts.csv",
    "state-counts-runs.csv",
    "evolution-curves.csv",
    "evolution-by-generation.csv",
];

/// Every CSV file of the report.
pub fn csv_files(e: &ExperimentData, a: &Analysis) -> Vec<CsvFile> {
    let files = [
        (
            runs_table(e),
            "every run of the pipeline: generations read, status, what is missing",
        ),
        (
            by_generation_table(e),
            "per run and generation: the post-evaluated champion and the best so far",
        ),
        (
            curves_table(a),
            "per treatment and generation: median and quartiles over runs of the best so far (the curves)",
        ),
        (
            boxplots_table(a),
            "per sampled generation and treatment: the boxplot summary (and the summary table)",
        ),
        (
            samples_table(a),
            "per sampled generation, treatment and run: the best so far (the boxplots' points)",
        ),
        (
            tests_table(a),
            "Mann-Whitney U tests between every pair of treatments at each sampled generation",
        ),
        (
            state_counts_table(a),
            "state-count treatments, per generation: means over runs (the state-count figure)",
        ),
        (
            state_counts_runs_table(e),
            "state-count treatments, per run and generation: means over individuals",
        ),
        (
            evolution_curves_table(a),
            "per treatment, quantity (novelty min, mean, max; archive size; species) and generation: median and quartiles over runs",
        ),
        (
            evolution_runs_table(e),
            "per run and generation: the population's novelty (min, mean, max), the archive size and the species",
        ),
    ];
    files
        .into_iter()
        .zip(CSV_NAMES)
        .map(|((t, description), name)| CsvFile {
            name,
            description,
            text: t.text,
        })
        .collect()
}

/// `evolution-curves.csv`: per treatment, quantity and generation, the summary over runs
/// (the novelty, archive and species figures).
fn evolution_curves_table(a: &Analysis) -> Table {
    let mut t = Table::curves(&["task", "treatment", "quantity"]);
    for task in &a.tasks {
        for tr in &task.treatments {
            for c in &tr.evolution {
                let lead = [
                    task.task.name().into(),
                    tr.name.clone(),
                    c.quantity.name().into(),
                ];
                t.curve_rows(&lead, &c.curve);
            }
        }
    }
    t
}

/// `evolution-by-generation.csv`: per run and generation, its novelty, archive and
/// species (empty novelty and archive under fitness-only).
fn evolution_runs_table(e: &ExperimentData) -> Table {
    let mut t = Table::new(&[
        "task",
        "treatment",
        "run",
        "generation",
        "novelty_min",
        "novelty_mean",
        "novelty_max",
        "archive_size",
        "species",
    ]);
    for r in &e.runs {
        for (g, v) in r.evolution.iter().enumerate() {
            t.row(vec![
                r.task.name().into(),
                r.treatment.clone(),
                r.run.to_string(),
                g.to_string(),
                opt(v.novelty_min.map(num)),
                opt(v.novelty_mean.map(num)),
                opt(v.novelty_max.map(num)),
                opt(v.archive_size),
                v.species.to_string(),
            ]);
        }
    }
    t
}

/// `runs.csv`: every run of the pipeline.
fn runs_table(e: &ExperimentData) -> Table {
    let mut runs = Table::new(&[
        "task",
        "treatment",
        "run",
        "directory",
        "seed",
        "generations_expected",
        "generations_read",
        "status",
        "missing",
    ]);
    for r in &e.runs {
        runs.row(vec![
            r.task.name().into(),
            r.treatment.clone(),
            r.run.to_string(),
            r.rel.clone(),
            opt(r.seed),
            r.expected.to_string(),
            r.post.len().to_string(),
            r.status().into(),
            r.missing.join("; "),
        ]);
    }
    runs
}

/// `fitness-by-generation.csv`: per run and generation, the post-evaluated champion and
/// the best so far.
fn by_generation_table(e: &ExperimentData) -> Table {
    let mut by_gen = Table::new(&[
        "task",
        "treatment",
        "run",
        "generation",
        "directory",
        "genome_id",
        "post_harmonic_mean",
        "post_arithmetic_mean",
        "best_so_far",
    ]);
    for r in &e.runs {
        let mut best = f64::NEG_INFINITY;
        for (i, p) in r.post.iter().enumerate() {
            best = best.max(p.harmonic_mean);
            by_gen.row(vec![
                r.task.name().into(),
                r.treatment.clone(),
                r.run.to_string(),
                i.to_string(),
                generation_dir(i as u32),
                p.genome_id.to_string(),
                num(p.harmonic_mean),
                num(p.arithmetic_mean),
                num(best),
            ]);
        }
    }
    by_gen
}

/// `state-counts-runs.csv`: per state-count run and generation, means over individuals.
fn state_counts_runs_table(e: &ExperimentData) -> Table {
    let mut sc_runs = Table::new(&[
        "task",
        "treatment",
        "run",
        "generation",
        "individuals",
        "archive_size",
        "mean_states",
        "mean_shared_population",
        "mean_shared_archive",
    ]);
    for r in &e.runs {
        for (i, s) in r.state_counts.iter().enumerate() {
            sc_runs.row(vec![
                r.task.name().into(),
                r.treatment.clone(),
                r.run.to_string(),
                i.to_string(),
                s.individuals.to_string(),
                s.archive.to_string(),
                num(s.states),
                num(s.shared_population),
                num(s.shared_archive),
            ]);
        }
    }
    sc_runs
}

/// `fitness-curves.csv`: per treatment and generation, the summary over runs of the best
/// so far.
fn curves_table(a: &Analysis) -> Table {
    let mut curves = Table::curves(&["task", "treatment"]);
    for t in &a.tasks {
        let task = t.task.name().to_string();
        for tr in &t.treatments {
            curves.curve_rows(&[task.clone(), tr.name.clone()], &tr.curve);
        }
    }
    curves
}

/// `state-counts.csv`: per state-count treatment and generation, means over runs.
fn state_counts_table(a: &Analysis) -> Table {
    let mut sc = Table::new(&[
        "task",
        "treatment",
        "generation",
        "runs",
        "mean_states",
        "mean_shared_population",
        "mean_shared_archive",
    ]);
    for t in &a.tasks {
        let task = t.task.name().to_string();
        for tr in &t.treatments {
            for (i, s) in tr.state_counts.iter().enumerate() {
                if let Some(s) = s {
                    sc.row(vec![
                        task.clone(),
                        tr.name.clone(),
                        i.to_string(),
                        s.runs.to_string(),
                        num(s.states),
                        num(s.shared_population),
                        num(s.shared_archive),
                    ]);
                }
            }
        }
    }
    sc
}

/// `fitness-boxplots.csv`: per sampled generation and treatment, the boxplot summary
/// (empty but for the count when no run reached the generation).
fn boxplots_table(a: &Analysis) -> Table {
    let mut boxes = Table::new(&[
        "task",
        "generation",
        "treatment",
        "runs",
        "min",
        "whisker_low",
        "q1",
        "median",
        "q3",
        "whisker_high",
        "max",
        "mean",
    ]);
    for t in &a.tasks {
        let task = t.task.name().to_string();
        for (k, &g) in t.samples.iter().enumerate() {
            for tr in &t.treatments {
                match &tr.samples[k].summary {
                    Some(s) => boxes.row(vec![
                        task.clone(),
                        g.to_string(),
                        tr.name.clone(),
                        s.n.to_string(),
                        num(s.min),
                        num(s.whisker_low),
                        num(s.q1),
                        num(s.median),
                        num(s.q3),
                        num(s.whisker_high),
                        num(s.max),
                        num(s.mean),
                    ]),
                    None => {
                        let mut row =
                            vec![task.clone(), g.to_string(), tr.name.clone(), "0".into()];
                        row.resize(12, String::new());
                        boxes.row(row);
                    }
                }
            }
        }
    }
    boxes
}

/// `fitness-samples.csv`: per sampled generation, treatment and run, the best so far.
fn samples_table(a: &Analysis) -> Table {
    let mut samples = Table::new(&["task", "generation", "treatment", "run", "best_so_far"]);
    for t in &a.tasks {
        let task = t.task.name().to_string();
        for (k, &g) in t.samples.iter().enumerate() {
            for tr in &t.treatments {
                for &(run, v) in &tr.samples[k].values {
                    samples.row(vec![
                        task.clone(),
                        g.to_string(),
                        tr.name.clone(),
                        run.to_string(),
                        num(v),
                    ]);
                }
            }
        }
    }
    samples
}

/// `mann-whitney.csv`: every test of every task, with its effect size and Holm-corrected
/// p-value.
fn tests_table(a: &Analysis) -> Table {
    let mut tests = Table::new(&[
        "task",
        "generation",
        "treatment_a",
        "treatment_b",
        "n_a",
        "n_b",
        "u_a",
        "z",
        "p_value",
        "significant",
        "a12",
        "a12_magnitude",
        "p_holm",
        "significant_holm",
    ]);
    for t in &a.tasks {
        let task = t.task.name().to_string();
        for p in &t.tests {
            let r = p.result;
            tests.row(vec![
                task.clone(),
                p.generation.to_string(),
                t.treatments[p.a].name.clone(),
                t.treatments[p.b].name.clone(),
                p.n.0.to_string(),
                p.n.1.to_string(),
                opt(r.map(|r| num(r.u))),
                opt(r.map(|r| num(r.z))),
                opt(r.map(|r| num(r.p))),
                if r.is_some() {
                    p.significant().to_string()
                } else {
                    String::new()
                },
                opt(p.a12().map(num)),
                p.a12()
                    .map(|a| super::stats::a12_magnitude(a).to_string())
                    .unwrap_or_default(),
                opt(p.p_holm.map(num)),
                if p.p_holm.is_some() {
                    p.significant_holm().to_string()
                } else {
                    String::new()
                },
            ]);
        }
    }
    tests
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_quoted_when_needed() {
        assert_eq!(field("AS-10"), "AS-10");
        assert_eq!(field("a,b"), "\"a,b\"");
        assert_eq!(field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }
}
