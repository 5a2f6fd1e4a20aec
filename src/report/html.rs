//! The report page: one self-contained HTML file (inline CSS and SVG, no scripts, no
//! external resources, no timestamps), rendered from the analysis.

use std::collections::BTreeSet;
use std::fmt::Write;

use super::analysis::{ALPHA, Analysis, TaskAnalysis, TreatmentAnalysis, paper_samples};
use super::csv::CsvFile;
use super::load::{ExperimentData, short};
use super::svg::{self, BoxItem, BoxPanel, LineChart, Series, colour, esc, fmt_num};
use crate::characterise::Measure;
use crate::model::task::Task;

const CSS: &str = "
body { font-family: sans-serif; color: #1d1d1d; background: #fff; margin: 0 auto; max-width: 1200px; padding: 0 24px 48px; line-height: 1.45; }
h1 { font-size: 1.7em; margin: 24px 0 8px; }
h2 { font-size: 1.35em; margin-top: 36px; border-bottom: 2px solid #ddd; padding-bottom: 4px; }
h3 { font-size: 1.1em; margin-top: 26px; }
code { background: #f3f3f3; padding: 0 3px; border-radius: 3px; }
.status { padding: 10px 14px; border-radius: 4px; }
.status.ok { background: #e8f4ec; border-left: 5px solid #009E73; }
.status.warn { background: #fff3e0; border-left: 5px solid #D55E00; }
nav ol { columns: 2; }
figure { margin: 16px 0; overflow-x: auto; }
figure svg { max-width: 100%; height: auto; display: block; }
figcaption { font-size: 0.92em; color: #444; margin-top: 6px; max-width: 900px; }
table { border-collapse: collapse; margin: 12px 0; font-size: 0.9em; }
caption { caption-side: top; text-align: left; padding-bottom: 4px; max-width: 900px; }
th, td { border: 1px solid #d0d0d0; padding: 3px 8px; text-align: right; vertical-align: top; }
th { background: #f2f2f2; }
td.name, th.name { text-align: left; }
td.sig { font-weight: bold; background: #fde9dc; }
.dir { display: block; font-weight: normal; font-size: 0.85em; color: #555; }
.holm, .a12 { display: block; font-weight: normal; font-size: 0.8em; color: #666; }
tr.incomplete td { background: #fff3e0; }
dl { display: grid; grid-template-columns: max-content auto; gap: 4px 16px; }
dt { font-weight: bold; }
dd { margin: 0; overflow-wrap: anywhere; }
pre { background: #f6f6f6; padding: 10px; overflow-x: auto; font-size: 0.85em; }
.swatch { display: inline-block; width: 10px; height: 10px; margin-right: 4px; }
";

pub(super) fn task_title(t: Task) -> &'static str {
    match t {
        Task::Aggregation => "Aggregation",
        Task::ResourceSharing => "Resource sharing",
    }
}

/// A treatment's measure described: [`measure_desc`], or an external measure's command,
/// output and distance.
fn treatment_desc(t: &crate::evolve::spec::Treatment) -> String {
    match &t.external {
        Some(x) => format!(
            "external (command = {}, output = {}, distance = {})",
            x.command.join(" "),
            x.output.name(),
            x.distance.name()
        ),
        None => measure_desc(&t.measure),
    }
}

/// A measure described with its parameters (`fitness only` for none).
pub(super) fn measure_desc(m: &Option<Measure>) -> String {
    match m {
        None => "fitness only".into(),
        Some(m) => {
            let params = m.params_json();
            let kv: Vec<String> = params
                .as_object()
                .map(|o| o.iter().map(|(k, v)| format!("{k} = {v}")).collect())
                .unwrap_or_default();
            if kv.is_empty() {
                m.name().to_string()
            } else {
                format!("{} ({})", m.name(), kv.join(", "))
            }
        }
    }
}

pub(super) fn fmt_p(p: f64) -> String {
    if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.4}")
    }
}

/// The sampling sentence of a task.
fn samples_sentence(t: &TaskAnalysis) -> String {
    let list: Vec<String> = t.samples.iter().map(u32::to_string).collect();
    let paper = paper_samples(t.task);
    let last = *paper.last().expect("samples");
    if t.generations >= last {
        let theirs: Vec<String> = paper.iter().map(u32::to_string).collect();
        format!(
            "sampled at generations {} (the paper's {}, which counts from 1{})",
            list.join(", "),
            theirs.join(", "),
            if t.generations > last {
                ", and the last"
            } else {
                ""
            }
        )
    } else {
        format!(
            "sampled at generations {} (early, middle and last: the pipeline has fewer than the paper's {last})",
            list.join(", ")
        )
    }
}

/// The boxplots of a task's sampled generations (the paper's Figure 2), as an SVG element.
pub(super) fn boxplot_svg(t: &TaskAnalysis) -> String {
    let panels: Vec<BoxPanel> = t
        .samples
        .iter()
        .enumerate()
        .map(|(k, &g)| BoxPanel {
            title: format!("generation {g}"),
            boxes: t
                .treatments
                .iter()
                .enumerate()
                .map(|(i, tr)| BoxItem {
                    name: tr.name.clone(),
                    colour: colour(i),
                    summary: tr.samples[k].summary.clone(),
                    expected: tr.runs_expected,
                    values: tr.samples[k].values.iter().map(|&(_, v)| v).collect(),
                })
                .collect(),
        })
        .collect();
    svg::boxplots(
        &format!(
            "{}: boxplots of the best post-evaluated fitness per treatment at generations {:?}",
            task_title(t.task),
            t.samples
        ),
        "best post-evaluated fitness",
        &panels,
    )
}

fn boxplot_figure(t: &TaskAnalysis) -> String {
    let id = t.task.name();
    format!(
        "<figure id=\"fig-{id}-boxplots\" class=\"boxplots\">\n{}<figcaption>Best post-evaluated fitness found up to each sampled generation, one value per run, per treatment; {}. Boxes: quartiles and median; whiskers: the furthest values within 1.5 IQR of the box; circles: values beyond. Data: <a href=\"fitness-boxplots.csv\">fitness-boxplots.csv</a>, <a href=\"fitness-samples.csv\">fitness-samples.csv</a>.</figcaption>\n</figure>\n",
        boxplot_svg(t),
        esc(&samples_sentence(t))
    )
}

/// The median and interquartile curves of a task's best post-evaluated fitness, as an SVG
/// element.
pub(super) fn curve_svg(t: &TaskAnalysis) -> String {
    let series: Vec<Series> = t
        .treatments
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            let pts: Vec<(usize, &super::stats::Summary)> = tr
                .curve
                .iter()
                .enumerate()
                .filter_map(|(g, s)| s.as_ref().map(|s| (g, s)))
                .collect();
            Series {
                name: tr.name.clone(),
                colour: colour(i),
                dash: None,
                points: pts.iter().map(|&(g, s)| (g as f64, s.median)).collect(),
                band: pts.iter().map(|&(g, s)| (g as f64, s.q1, s.q3)).collect(),
            }
        })
        .collect();
    let chart = LineChart {
        aria: format!(
            "{}: median best post-evaluated fitness over generations per treatment",
            task_title(t.task)
        ),
        x_label: "generation".into(),
        y_label: "best post-evaluated fitness".into(),
        series,
        vlines: t
            .samples
            .iter()
            .map(|&g| (g as f64, g.to_string()))
            .collect(),
        x_range: (0.0, t.generations.saturating_sub(1).max(1) as f64),
        y_from_zero: false,
    };
    svg::line_chart(&chart)
}

fn curve_figure(t: &TaskAnalysis) -> String {
    let id = t.task.name();
    format!(
        "<figure id=\"fig-{id}-curves\" class=\"curves\">\n{}<figcaption>Best post-evaluated fitness found up to each generation: median over runs (line) and interquartile range (band), per treatment. Dashed lines: the sampled generations. Data: <a href=\"fitness-curves.csv\">fitness-curves.csv</a>, per run: <a href=\"fitness-by-generation.csv\">fitness-by-generation.csv</a>.</figcaption>\n</figure>\n",
        curve_svg(t)
    )
}

fn summary_table(t: &TaskAnalysis) -> String {
    let mut o = String::new();
    let _ = write!(
        o,
        "<table id=\"summary-{}\" class=\"summary\">\n<caption>Best post-evaluated fitness up to each sampled generation: runs, median and quartiles (linear interpolation), min and max.</caption>\n<thead><tr><th class=\"name\" rowspan=\"2\">treatment</th>",
        t.task.name()
    );
    for g in &t.samples {
        let _ = write!(o, "<th colspan=\"6\">generation {g}</th>");
    }
    o.push_str("</tr>\n<tr>");
    for _ in &t.samples {
        o.push_str("<th>n</th><th>median</th><th>Q1</th><th>Q3</th><th>min</th><th>max</th>");
    }
    o.push_str("</tr></thead>\n<tbody>\n");
    for (i, tr) in t.treatments.iter().enumerate() {
        let _ = write!(
            o,
            "<tr><td class=\"name\"><span class=\"swatch\" style=\"background:{}\"></span>{}</td>",
            colour(i),
            esc(&tr.name)
        );
        for sv in &tr.samples {
            match &sv.summary {
                Some(s) => {
                    let _ = write!(
                        o,
                        "<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
                        s.n,
                        fmt_num(s.median),
                        fmt_num(s.q1),
                        fmt_num(s.q3),
                        fmt_num(s.min),
                        fmt_num(s.max)
                    );
                }
                None => o.push_str("<td>0</td><td colspan=\"5\" class=\"name\">no run reached this generation</td>"),
            }
        }
        o.push_str("</tr>\n");
    }
    o.push_str("</tbody></table>\n");
    o
}

fn tests_table(t: &TaskAnalysis) -> String {
    let mut o = String::new();
    // Samples too small for any test to reach α, said before the table shows them.
    let mut small: Vec<(usize, usize)> = t
        .tests
        .iter()
        .filter(|p| p.result.is_some() && super::stats::smallest_p(p.n.0, p.n.1) >= ALPHA)
        .map(|p| (p.n.0.min(p.n.1), p.n.0.max(p.n.1)))
        .collect();
    small.sort_unstable();
    small.dedup();
    if let Some(&(na, nb)) = small.first() {
        let _ = writeln!(
            o,
            "<p class=\"note small-samples\">Too few runs to test: with {na} and {nb} runs a side no pair can reach p &lt; {ALPHA} at all (the smallest p-value possible is {}), so the tests below cannot show a difference{}. Run more (4 a side is the least that can).</p>",
            fmt_p(super::stats::smallest_p(na, nb)),
            if small.len() > 1 {
                format!(" ({} such sample sizes in this table)", small.len())
            } else {
                String::new()
            }
        );
    }
    let _ = write!(
        o,
        "<table id=\"mwu-{}\" class=\"mann-whitney\">\n<caption>Two-sided Mann-Whitney U tests (normal approximation, tie and continuity correction) of every pair of treatments at each sampled generation: the p-value, the Holm-corrected p-value over the generation's pairs, and the Vargha–Delaney effect size Â12 of the first treatment over the second (0.5 none; small from 0.56, medium from 0.64, large from 0.71, or as far below 0.5); <strong>bold *</strong>: Holm-corrected p &lt; {ALPHA}, with the treatment of higher ranks. Data: <a href=\"mann-whitney.csv\">mann-whitney.csv</a>.</caption>\n<thead><tr><th class=\"name\">pair</th>",
        t.task.name()
    );
    for g in &t.samples {
        let _ = write!(o, "<th>generation {g}</th>");
    }
    o.push_str("</tr></thead>\n<tbody>\n");
    let k = t.samples.len();
    let pairs = t.tests.len() / k.max(1);
    for pi in 0..pairs {
        let first = &t.tests[pi];
        let _ = write!(
            o,
            "<tr><td class=\"name\">{} vs {}</td>",
            esc(&t.treatments[first.a].name),
            esc(&t.treatments[first.b].name)
        );
        for si in 0..k {
            let p = &t.tests[si * pairs + pi];
            match p.result {
                None => o.push_str("<td>–</td>"),
                Some(r) => {
                    let extra = format!(
                        "<span class=\"holm\">Holm {}</span><span class=\"a12\">Â12 {:.2} {}</span>",
                        p.p_holm.map_or("–".to_string(), fmt_p),
                        p.a12().unwrap_or(0.5),
                        p.a12().map_or("", super::stats::a12_magnitude)
                    );
                    if p.significant_holm() {
                        let mid = p.n.0 as f64 * p.n.1 as f64 / 2.0;
                        let higher = if r.u > mid { p.a } else { p.b };
                        let _ = write!(
                            o,
                            "<td class=\"sig\">{} *<span class=\"dir\">{} higher</span>{extra}</td>",
                            fmt_p(r.p),
                            esc(&t.treatments[higher].name)
                        );
                    } else {
                        let _ = write!(o, "<td>{}{extra}</td>", fmt_p(r.p));
                    }
                }
            }
        }
        o.push_str("</tr>\n");
    }
    if pairs == 0 {
        let _ = writeln!(
            o,
            "<tr><td class=\"name\" colspan=\"{}\">one treatment: nothing to compare</td></tr>",
            k + 1
        );
    }
    o.push_str("</tbody></table>\n");
    o
}

/// The state-count curves of one state-count treatment (the paper's Figure 3), as an SVG
/// element.
pub(super) fn state_count_svg(t: &TaskAnalysis, tr: &TreatmentAnalysis) -> String {
    let pts = |f: &dyn Fn(&super::analysis::StateCountMean) -> f64| -> Vec<(f64, f64)> {
        tr.state_counts
            .iter()
            .enumerate()
            .filter_map(|(g, s)| s.as_ref().map(|s| (g as f64, f(s))))
            .collect()
    };
    let series = vec![
        Series {
            name: "states visited".into(),
            colour: "#000000",
            dash: None,
            points: pts(&|s| s.states),
            band: Vec::new(),
        },
        Series {
            name: "shared with population".into(),
            colour: "#0072B2",
            dash: Some("7 4"),
            points: pts(&|s| s.shared_population),
            band: Vec::new(),
        },
        Series {
            name: "shared with archive".into(),
            colour: "#D55E00",
            dash: Some("2 3"),
            points: pts(&|s| s.shared_archive),
            band: Vec::new(),
        },
    ];
    let chart = LineChart {
        aria: format!(
            "{}, {}: mean number of states per individual over generations",
            task_title(t.task),
            tr.name
        ),
        x_label: "generation".into(),
        y_label: "mean number of states".into(),
        series,
        vlines: Vec::new(),
        x_range: (0.0, t.generations.saturating_sub(1).max(1) as f64),
        y_from_zero: true,
    };
    svg::line_chart(&chart)
}

fn state_count_block(t: &TaskAnalysis, i: usize, tr: &TreatmentAnalysis) -> String {
    let id = format!("fig-{}-{}-state-counts", t.task.name(), slug(&tr.name, i));
    let mut o = format!(
        "<h3>{} — {}</h3>\n<figure id=\"{id}\" class=\"state-counts\">\n{}<figcaption>Treatment {} ({}): per generation, the mean number of states an individual visits (its characterisation after filtering), and the mean number of them that at least one other individual of the population, or at least one member of the novelty archive, also visits; means over individuals, then over runs. Data: <a href=\"state-counts.csv\">state-counts.csv</a>, per run: <a href=\"state-counts-runs.csv\">state-counts-runs.csv</a>.</figcaption>\n</figure>\n",
        task_title(t.task),
        esc(&tr.name),
        state_count_svg(t, tr),
        esc(&tr.name),
        esc(&measure_desc(&tr.measure))
    );
    o.push_str("<table class=\"state-count-table\"><thead><tr><th>generation</th><th>runs</th><th>states visited</th><th>shared with population</th><th>shared with archive</th></tr></thead><tbody>\n");
    for &g in &t.samples {
        match tr.state_counts.get(g as usize).copied().flatten() {
            Some(s) => {
                let _ = writeln!(
                    o,
                    "<tr><td>{g}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    s.runs,
                    fmt_num(s.states),
                    fmt_num(s.shared_population),
                    fmt_num(s.shared_archive)
                );
            }
            None => {
                let _ = writeln!(
                    o,
                    "<tr><td>{g}</td><td>0</td><td colspan=\"3\" class=\"name\">no run reached this generation</td></tr>"
                );
            }
        }
    }
    o.push_str("</tbody></table>\n");
    o
}

/// An id-safe form of a treatment name (with its index, so distinct names stay distinct).
fn slug(name: &str, i: usize) -> String {
    let s: String = name
        .chars()
        .map(|ch| {
            if ch.is_ascii_alphanumeric() {
                ch.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    format!("{i}-{s}")
}

/// Renders the page.
pub fn page(e: &ExperimentData, a: &Analysis, csvs: &[CsvFile], software: &str) -> String {
    let mut o = String::new();
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>swarmtrace report: {}</title>\n<style>{CSS}{}</style>\n</head>\n<body>\n",
        esc(&e.name),
        svg::SVG_CSS
    );
    page_header(&mut o, e);
    contents(&mut o, a);
    for t in &a.tasks {
        task_section(&mut o, t, e.pipeline.runs);
    }
    state_count_section(&mut o, a);
    runs_section(&mut o, e);
    o.push_str(METHODS);
    provenance_section(&mut o, e, software);
    data_section(&mut o, csvs);
    o
}

/// The page's header: the experiment's name, and whether it is complete (naming the
/// incomplete runs and what they miss).
fn page_header(o: &mut String, e: &ExperimentData) {
    let _ = writeln!(
        o,
        "<header>\n<h1>Experiment <code>{}</code></h1>",
        esc(&e.name)
    );
    let incomplete: Vec<_> = e.runs.iter().filter(|r| !r.complete()).collect();
    if incomplete.is_empty() {
        let _ = writeln!(
            o,
            "<p class=\"status ok\" id=\"status\">Complete: all {} runs have all their generations.</p>",
            e.runs.len()
        );
    } else {
        let _ = writeln!(
            o,
            "<div class=\"status warn\" id=\"status\"><p><strong>Incomplete experiment: {} of {} runs are incomplete</strong>; the figures and tests use what the runs hold (a run counts at a generation only if it reached it). Incomplete runs:</p><ul id=\"incomplete-runs\">",
            incomplete.len(),
            e.runs.len()
        );
        for r in &incomplete {
            let _ = writeln!(
                o,
                "<li><code>{}</code> ({} of {} generations read): {}</li>",
                esc(&r.rel),
                r.post.len(),
                r.expected,
                esc(&r.missing.join("; "))
            );
        }
        o.push_str("</ul></div>\n");
    }
    o.push_str("</header>\n");
}

/// The table of contents: one entry per task, then the fixed sections.
fn contents(o: &mut String, a: &Analysis) {
    o.push_str("<nav><h2>Contents</h2><ol>\n");
    for t in &a.tasks {
        let _ = writeln!(
            o,
            "<li><a href=\"#task-{}\">{}</a></li>",
            t.task.name(),
            task_title(t.task)
        );
    }
    o.push_str("<li><a href=\"#state-counts\">State-count analysis</a></li>\n<li><a href=\"#runs\">Runs</a></li>\n<li><a href=\"#methods\">Methods</a></li>\n<li><a href=\"#provenance\">Provenance</a></li>\n<li><a href=\"#data\">Data files</a></li>\n</ol></nav>\n");
}

/// The section of one task (`runs` per treatment): its boxplots, summary table, tests and
/// curves.
fn task_section(o: &mut String, t: &TaskAnalysis, runs: u32) {
    let _ = writeln!(
        o,
        "<section id=\"task-{}\" class=\"task\">\n<h2>{}</h2>\n<p>{} generations per run, {} runs per treatment; {}.</p>",
        t.task.name(),
        task_title(t.task),
        t.generations,
        runs,
        esc(&samples_sentence(t))
    );
    o.push_str(&boxplot_figure(t));
    o.push_str(&summary_table(t));
    o.push_str(&tests_table(t));
    o.push_str(&curve_figure(t));
    o.push_str(&super::evolution::section(t));
    o.push_str("</section>\n");
}

/// The state-count section: one block per state-count treatment of every task.
fn state_count_section(o: &mut String, a: &Analysis) {
    o.push_str("<section id=\"state-counts\">\n<h2>State-count analysis</h2>\n<p>The analysis of the paper's Figure 3, for the state-count treatments: does the number of states individuals share grow with the number they visit?</p>\n");
    let mut any = false;
    for t in &a.tasks {
        for (i, tr) in t.treatments.iter().enumerate() {
            if matches!(tr.measure, Some(Measure::StateCount(_))) {
                any = true;
                o.push_str(&state_count_block(t, i, tr));
            }
        }
    }
    if !any {
        o.push_str("<p id=\"no-state-count\">This pipeline has no state-count treatment.</p>\n");
    }
    o.push_str("</section>\n");
}

/// The link to a run's explorer, when the experiment has one (`swarmtrace explore
/// --experiment`): ` · explorer`, to its panel of the run's treatment.
fn explorer_link(e: &ExperimentData, r: &crate::report::load::RunData) -> String {
    let rel = crate::store::layout::explorer_rel(r.task.name(), r.run);
    if e.explorers.contains(&rel) {
        format!(
            " · <a href=\"../{}/index.html#{}\">explorer</a>",
            esc(&rel),
            esc(&r.treatment)
        )
    } else {
        String::new()
    }
}

/// The runs section: one row per run of the pipeline.
fn runs_section(o: &mut String, e: &ExperimentData) {
    o.push_str("<section id=\"runs\">\n<h2>Runs</h2>\n<table class=\"runs\"><thead><tr><th class=\"name\">run directory</th><th>seed</th><th>generations</th><th class=\"name\">status</th><th class=\"name\">missing</th></tr></thead><tbody>\n");
    for r in &e.runs {
        let _ = writeln!(
            o,
            "<tr{}><td class=\"name\"><code>{}</code>{}</td><td>{}</td><td>{} / {}</td><td class=\"name\">{}</td><td class=\"name\">{}</td></tr>",
            if r.complete() {
                ""
            } else {
                " class=\"incomplete\""
            },
            esc(&r.rel),
            explorer_link(e, r),
            r.seed.map(|s| s.to_string()).unwrap_or_else(|| "–".into()),
            r.post.len(),
            r.expected,
            r.status(),
            esc(&r.missing.join("; "))
        );
    }
    o.push_str("</tbody></table>\n<p>Data: <a href=\"runs.csv\">runs.csv</a>.</p>\n</section>\n");
}

/// The provenance section: [`provenance_rows`] as a definition list, then the resolved
/// pipeline.
fn provenance_section(o: &mut String, e: &ExperimentData, software: &str) {
    o.push_str("<section id=\"provenance\">\n<h2>Provenance</h2>\n<dl>\n");
    for (k, v) in provenance_rows(e, software) {
        let _ = writeln!(o, "<dt>{k}</dt><dd>{v}</dd>");
    }
    let _ = writeln!(
        o,
        "</dl>\n<details><summary>The resolved pipeline (hash {})</summary><pre>{}</pre></details>\n</section>",
        short(&e.pipeline_hash),
        esc(&serde_json::to_string_pretty(&e.pipeline).expect("pipeline serialises"))
    );
}

/// The provenance of the experiment, (term, HTML) pairs: pipeline and hash, seeds, design,
/// the software of the experiment, its runs and the report, and the manifest.
fn provenance_rows(e: &ExperimentData, software: &str) -> Vec<(&'static str, String)> {
    let p = &e.pipeline;
    let seeds: BTreeSet<u64> = e.runs.iter().filter_map(|r| r.seed).collect();
    let run_software: BTreeSet<&str> = e
        .runs
        .iter()
        .filter_map(|r| r.software.as_deref())
        .collect();
    let tasks: Vec<String> = p
        .tasks
        .iter()
        .map(|t| {
            format!(
                "{} ({} generations of {} steps per simulation)",
                t.task.name(),
                t.generations,
                t.steps
            )
        })
        .collect();
    vec![
        ("pipeline", format!("<code>{}</code>", esc(&p.name))),
        ("pipeline hash", format!("<code>{}</code>", esc(&e.pipeline_hash))),
        ("experiment seed", p.seed.to_string()),
        (
            "run seeds",
            format!(
                "{} (every run's streams derive from the seed, the task, the run index and their purpose; run i of every treatment shares its initial population and conditions)",
                seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
            ),
        ),
        ("runs per treatment", p.runs.to_string()),
        ("tasks", esc(&tasks.join(", "))),
        (
            "evaluation",
            format!(
                "{} simulations per individual; post-evaluation on {} fixed conditions",
                p.evaluation.sims, p.evaluation.post_sims
            ),
        ),
        (
            "treatments",
            p.treatments
                .iter()
                .map(|t| format!("<code>{}</code>: {}", esc(&t.name), esc(&treatment_desc(t))))
                .collect::<Vec<_>>()
                .join("<br>"),
        ),
        ("experiment software", esc(&e.software)),
        ("run software", esc(&run_software.into_iter().collect::<Vec<_>>().join(", "))),
        ("report software", esc(software)),
        (
            "manifest blake3",
            match &e.manifest_blake3 {
                Some(h) => format!("<code>{h}</code> (of <code>manifest.json</code>; check with <code>swarmtrace verify</code>)"),
                None => "none: the experiment has no manifest.json (no <code>swarmtrace run</code> has finished on it)".into(),
            },
        ),
    ]
}

/// The data files section, and the end of the page.
fn data_section(o: &mut String, csvs: &[CsvFile]) {
    o.push_str("<section id=\"data\">\n<h2>Data files</h2>\n<p>Every number plotted or tabulated on this page, as CSV beside it:</p>\n<ul>\n");
    for f in csvs {
        let _ = writeln!(
            o,
            "<li><a href=\"{n}\">{n}</a>: {}</li>",
            esc(f.description),
            n = f.name
        );
    }
    o.push_str("</ul>\n</section>\n</body>\n</html>\n");
}

const METHODS: &str = "<section id=\"methods\">
<h2>Methods</h2>
<ul>
<li><strong>Generations</strong> are numbered from 0, as everywhere in swarmtrace (directories, progress lines, summaries, flags): generation <i>g</i> is directory <code>gen-NNNN</code> with NNNN = <i>g</i>, and a run of <i>G</i> generations ends at <i>G</i> − 1. The paper counts from 1: its generation 50 is generation 49 here.</li>
<li><strong>Fitness</strong> is the post-evaluated fitness of each generation's highest-fitness individual: the harmonic mean of its fitness on the fixed post-evaluation conditions (each floored at 1e−4). The <strong>best up to generation <i>g</i></strong> is a run's highest such value among generations 0 to <i>g</i>; a run that has not reached <i>g</i> is left out at <i>g</i>.</li>
<li><strong>Sampled generations</strong>: the paper's 20, 75, 150 (aggregation) and 50, 125, 250 (resource sharing), that is generations 19, 74, 149 and 49, 124, 249 here, when the pipeline has that many generations (and the last, when it has more); otherwise early, middle and last: max(1, round(<i>G</i>/5)) − 1, ceil(<i>G</i>/2) − 1 and <i>G</i> − 1.</li>
<li><strong>Quartiles and medians</strong> by linear interpolation between order statistics (position (<i>n</i>−1)·<i>p</i>; Hyndman and Fan type 7, numpy's default). Boxplot whiskers reach the furthest values within 1.5 IQR of the quartiles (Tukey).</li>
<li><strong>Mann-Whitney U</strong>: two-sided, normal approximation with tie correction and continuity correction, as SciPy's <code>mannwhitneyu(x, y, method='asymptotic')</code>: U of the first treatment, σ² = n₁n₂/12·((n+1) − Σ(t³−t)/(n(n−1))), z = (max(U₁, U₂) − n₁n₂/2 − 0.5)/σ, p = min(1, 2·(1−Φ(z))). Significant (the bold mark): the Holm-corrected p &lt; 0.05, Holm's step-down correction over the pairs of one sampled generation; the uncorrected p and the Vargha–Delaney Â12 are shown beside it.</li>
<li><strong>State counts</strong> (state-count treatments): per individual, the number of states in its characterisation (after filtering); a state is <em>shared with the population</em> when at least one other individual of the same generation visits it, and <em>shared with the archive</em> when at least one member of the novelty archive the generation's novelty was computed against (the archive at the start of the generation) visits it. Means over the individuals of a generation, then over runs.</li>
</ul>
</section>
";
