//! The combinations study (`docs/combinations.md`): for a task whose treatments combine
//! novelty and fitness in more than one way, per treatment its combination, the best
//! post-evaluated fitness found so far at generations 19 and 49 (the paper's 20 and 50)
//! and at the last, how many runs are still at or below 0.1 at generation 49, and
//! two-sided Mann-Whitney U tests with the Vargha–Delaney Â12 against fitness-only and
//! against the blend of the same measure, at generation 49 and at the last.
//!
//! The block `combinations-<task>` of the Markdown document and `combinations.csv` hold
//! them; both are written only for a task with a treatment that is not the blend.

use std::fmt::Write;

use super::markdown::md_table;
use crate::evolve::spec::Treatment;
use crate::report::analysis::{TaskAnalysis, TreatmentAnalysis};
use crate::report::load::ExperimentData;
use crate::report::stats::{a12_magnitude, mann_whitney_u, summarise};

/// The fitness a run "still stalls" at or below by generation 49 (resource sharing's
/// robots that never move score about 0.04; claim (a) of the replication uses the same bar).
const STALL: f64 = 0.1;

/// The early generations of the study (the paper's 20 and 50, counted from 0).
const EARLY: [u32; 2] = [19, 49];

/// The runs' best post-evaluated fitness so far at generation `g`.
fn at(tr: &TreatmentAnalysis, g: u32) -> Vec<f64> {
    tr.runs
        .iter()
        .filter_map(|r| r.best.get(g as usize).copied())
        .collect()
}

/// "n, median [Q1, Q3]" of `v`.
fn median_cell(v: &[f64]) -> String {
    match summarise(v) {
        Some(s) => format!("{}, {:.3} [{:.3}, {:.3}]", s.n, s.median, s.q1, s.q3),
        None => "0, –".into(),
    }
}

/// The test of `a` against `b` at `g`: (p, Â12 of `a` over `b`), if both have runs there.
fn test(a: &TreatmentAnalysis, b: &TreatmentAnalysis, g: u32) -> Option<(f64, f64)> {
    let (va, vb) = (at(a, g), at(b, g));
    let r = mann_whitney_u(&va, &vb)?;
    Some((r.p, r.u / (va.len() as f64 * vb.len() as f64)))
}

/// "p = …, Â12 … magnitude" of a test, or a dash.
fn test_cell(t: Option<(f64, f64)>) -> String {
    match t {
        Some((p, a)) => format!(
            "p = {}, Â12 {a:.2} {}",
            crate::report::html::fmt_p(p),
            a12_magnitude(a)
        ),
        None => "–".into(),
    }
}

/// One treatment's row: the cells of the table (and of the CSV, in the same order).
struct Row {
    cells: Vec<String>,
}

/// The comparison treatments of `tr` (spec `spec`) in task `t`: fitness-only (a treatment
/// without a measure, under the blend) and the blend of the same measure, when `tr` is
/// neither.
fn baselines<'a>(
    t: &'a TaskAnalysis,
    specs: &[Treatment],
    spec: &Treatment,
) -> (Option<&'a TreatmentAnalysis>, Option<&'a TreatmentAnalysis>) {
    let find = |pred: &dyn Fn(&Treatment) -> bool| {
        specs
            .iter()
            .find(|s| pred(s) && s.name != spec.name)
            .and_then(|s| t.treatments.iter().find(|x| x.name == s.name))
    };
    let fit = find(&|s| s.measure.is_none() && s.combine.is_blend());
    let blend = if spec.measure.is_some() && !spec.combine.is_blend() {
        find(&|s| s.measure == spec.measure && s.combine.is_blend())
    } else {
        None
    };
    (fit, blend)
}

/// The rows of task `t` (the treatments of `specs`, in the task's order).
fn rows(t: &TaskAnalysis, specs: &[Treatment]) -> Vec<Row> {
    let last = t.generations.saturating_sub(1);
    t.treatments
        .iter()
        .filter_map(|tr| {
            let spec = specs.iter().find(|s| s.name == tr.name)?;
            let (fit, blend) = baselines(t, specs, spec);
            let stalled = at(tr, EARLY[1]);
            let low = stalled.iter().filter(|&&v| v <= STALL).count();
            let mut cells = vec![
                tr.name.clone(),
                spec.combine.name().to_string(),
                spec.measure
                    .map_or("fitness-only".to_string(), |m| m.name().to_string()),
            ];
            for g in [EARLY[0], EARLY[1], last] {
                cells.push(median_cell(&at(tr, g)));
            }
            cells.push(format!("{low} of {}", stalled.len()));
            for base in [fit, blend] {
                for g in [EARLY[1], last] {
                    cells.push(test_cell(base.and_then(|b| test(tr, b, g))));
                }
            }
            Some(Row { cells })
        })
        .collect()
}

/// The column heads, for the task's last generation `last`.
fn header(last: u32) -> Vec<String> {
    let [e0, e1] = EARLY;
    vec![
        "treatment".into(),
        "combine".into(),
        "measure".into(),
        format!("generation {e0}: n, median [Q1, Q3]"),
        format!("generation {e1}"),
        format!("generation {last}"),
        format!("runs ≤ {STALL} at {e1}"),
        format!("vs fitness-only at {e1}"),
        format!("vs fitness-only at {last}"),
        format!("vs the blend of its measure at {e1}"),
        format!("vs the blend of its measure at {last}"),
    ]
}

/// Whether task `t` of an experiment with treatments `specs` is a combinations study: one
/// of its treatments is not the blend.
fn is_study(t: &TaskAnalysis, specs: &[Treatment]) -> bool {
    t.treatments.iter().any(|tr| {
        specs
            .iter()
            .any(|s| s.name == tr.name && !s.combine.is_blend())
    })
}

/// The Markdown blocks (`combinations-<task>`) and `combinations.csv` of the tasks of
/// `experiments` (each with its analysis) that are combinations studies; `None` when none
/// is.
pub(super) fn combinations(
    experiments: &[(&ExperimentData, &[TaskAnalysis])],
) -> Option<(Vec<(String, String)>, String)> {
    let mut blocks = Vec::new();
    let mut csv = String::from(
        "task,treatment,combine,measure,best_g19,best_g49,best_last,stalled_g49,vs_fit_g49,vs_fit_last,vs_blend_g49,vs_blend_last\n",
    );
    for (e, tasks) in experiments {
        let specs = &e.pipeline.treatments;
        for t in tasks.iter().filter(|t| is_study(t, specs)) {
            let rows = rows(t, specs);
            let head = header(t.generations.saturating_sub(1));
            let head: Vec<&str> = head.iter().map(String::as_str).collect();
            let cells: Vec<Vec<String>> = rows.iter().map(|r| r.cells.clone()).collect();
            blocks.push((
                format!("combinations-{}", t.task.name()),
                md_table(&head, &cells),
            ));
            for r in &rows {
                let quoted: Vec<String> = r
                    .cells
                    .iter()
                    .map(|c| {
                        if c.contains(',') {
                            format!("\"{c}\"")
                        } else {
                            c.clone()
                        }
                    })
                    .collect();
                let _ = writeln!(csv, "{},{}", t.task.name(), quoted.join(","));
            }
        }
    }
    (!blocks.is_empty()).then_some((blocks, csv))
}
