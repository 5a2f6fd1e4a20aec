//! The replication's Markdown tables, by block name ([`tables`]): the runs and their
//! provenance, per task the medians, the tests and the Figure 3 numbers, the claims and
//! their rules; and [`fill_blocks`], which puts them into a document's marked blocks.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::paper_claims::{Claim, Verdict};
use super::summaries::{Replication, SummaryFile};
use crate::characterise::Measure;
use crate::report::analysis::{Analysis, PairTest, TaskAnalysis, TreatmentAnalysis};
use crate::report::html::fmt_p;
use crate::report::load::short;

/// A Markdown table cell: `|` escaped, newlines as spaces.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// A Markdown table of `header` and `rows`, every cell escaped ([`cell`]).
pub(super) fn md_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "| {} |", header.join(" | "));
    let _ = writeln!(o, "|{}", "---|".repeat(header.len()));
    for r in rows {
        let cells: Vec<String> = r.iter().map(|c| cell(c)).collect();
        let _ = writeln!(o, "| {} |", cells.join(" | "));
    }
    o
}

/// The Markdown tables of the replication, by block name, in document order.
pub fn tables(r: &Replication, a: &Analysis, claims: &[Claim]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    out.push(("runs".to_string(), runs_table(r)));
    // Per task: medians at the sampled generations, and the tests.
    for t in &a.tasks {
        out.push((format!("medians-{}", t.task.name()), medians_table(t)));
        out.push((format!("tests-{}", t.task.name()), tests_table(t)));
        // Figure 3 at the sampled generations.
        for tr in t
            .treatments
            .iter()
            .filter(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))
        {
            out.push((
                format!("figure3-{}-{}", t.task.name(), tr.name),
                figure3_table(t, tr),
            ));
        }
    }
    out.push(("claims".into(), claims_table(claims)));
    out.push(("rules".into(), rules_table(claims)));
    out
}

/// Table `runs`: complete runs per task and treatment, then the provenance note
/// ([`runs_note`]).
fn runs_table(r: &Replication) -> String {
    let mut rows = Vec::new();
    for e in &r.experiments {
        for plan in &e.pipeline.tasks {
            let mut row = vec![plan.task.name().to_string()];
            let (mut have, mut want) = (0, 0);
            for t in &e.pipeline.treatments {
                let n = e
                    .runs
                    .iter()
                    .filter(|x| x.task == plan.task && x.treatment == t.name && x.complete())
                    .count();
                have += n;
                want += e.pipeline.runs as usize;
                row.push(format!("{n}/{}", e.pipeline.runs));
            }
            row.push(format!("{have}/{want}"));
            rows.push(row);
        }
    }
    let treat: Vec<String> = r
        .experiments
        .first()
        .map(|e| {
            e.pipeline
                .treatments
                .iter()
                .map(|t| t.name.clone())
                .collect()
        })
        .unwrap_or_default();
    let mut header = vec!["task".to_string()];
    header.extend(treat);
    header.push("total".into());
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut status = md_table(&hdr, &rows);
    let _ = writeln!(status, "{}", runs_note(r));
    status
}

/// The note under the runs table (with its leading newline): what a complete run is, the
/// golden digest sets the runs were computed under and this binary's, and the stale
/// summaries.
fn runs_note(r: &Replication) -> String {
    let stale: Vec<&SummaryFile> = r.files.iter().filter(|f| f.stale.is_some()).collect();
    let golden: BTreeMap<&str, usize> =
        r.files
            .iter()
            .filter(|f| f.stale.is_none())
            .fold(BTreeMap::new(), |mut m, f| {
                *m.entry(f.golden.as_str()).or_default() += 1;
                m
            });
    let current = crate::report::summary::golden_digest_set().blake3;
    let current = current.as_str();
    format!(
        "\nComplete runs: the summary covers every generation. Golden digest sets the runs were computed under: {}; this binary's: `{}`.{}",
        if golden.is_empty() {
            "none yet".to_string()
        } else {
            golden
                .iter()
                .map(|(g, n)| format!("`{}` ({n} runs)", short(g)))
                .collect::<Vec<_>>()
                .join(", ")
        },
        short(current),
        if stale.is_empty() {
            String::new()
        } else {
            format!(
                " Stale (left out, to recompute): {}.",
                stale
                    .iter()
                    .map(|f| f.rel.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    )
}

/// Table `medians-TASK`: per treatment, n, median and quartiles at each sampled
/// generation.
fn medians_table(t: &TaskAnalysis) -> String {
    let mut header = vec!["treatment".to_string()];
    for g in &t.samples {
        header.push(format!("generation {g}: n, median [Q1, Q3]"));
    }
    let rows: Vec<Vec<String>> = t
        .treatments
        .iter()
        .map(|tr| {
            let mut row = vec![tr.name.clone()];
            for sv in &tr.samples {
                row.push(match &sv.summary {
                    Some(s) => {
                        format!("{}, {:.3} [{:.3}, {:.3}]", s.n, s.median, s.q1, s.q3)
                    }
                    None => "0, –".into(),
                });
            }
            row
        })
        .collect();
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    md_table(&hdr, &rows)
}

/// Table `tests-TASK`: per pair of treatments, the test at each sampled generation
/// ([`test_cell`]).
fn tests_table(t: &TaskAnalysis) -> String {
    let mut header = vec!["pair".to_string()];
    for g in &t.samples {
        header.push(format!("generation {g}"));
    }
    let k = t.samples.len();
    let pairs = t.tests.len() / k.max(1);
    let mut rows = Vec::new();
    for pi in 0..pairs {
        let first = &t.tests[pi];
        let mut row = vec![format!(
            "{} vs {}",
            t.treatments[first.a].name, t.treatments[first.b].name
        )];
        for si in 0..k {
            row.push(test_cell(t, &t.tests[si * pairs + pi]));
        }
        rows.push(row);
    }
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    md_table(&hdr, &rows)
}

/// One cell of a tests table: p, then the Holm-corrected p over the generation's pairs and
/// the Vargha–Delaney Â12 of the first over the second; bold when the corrected p < α
/// (issue 35 item 7).
fn test_cell(t: &TaskAnalysis, p: &PairTest) -> String {
    let extra = |p: &PairTest| {
        format!(
            "; Holm {}; Â12 {:.2} {}",
            p.p_holm.map_or("–".to_string(), fmt_p),
            p.a12().unwrap_or(0.5),
            p.a12().map_or("", crate::report::stats::a12_magnitude)
        )
    };
    match p.result {
        None => "–".into(),
        Some(res) if p.significant_holm() => {
            let mid = p.n.0 as f64 * p.n.1 as f64 / 2.0;
            let higher = if res.u > mid { p.a } else { p.b };
            format!(
                "**{}** ({} higher{})",
                fmt_p(res.p),
                t.treatments[higher].name,
                extra(p)
            )
        }
        Some(res) => format!("{} ({})", fmt_p(res.p), &extra(p)[2..]),
    }
}

/// Table `figure3-TASK-TREATMENT`: a state-count treatment's means at generation 0 and the
/// sampled generations.
fn figure3_table(t: &TaskAnalysis, tr: &TreatmentAnalysis) -> String {
    let mut gens = vec![0];
    gens.extend(t.samples.iter().copied());
    gens.dedup();
    let rows: Vec<Vec<String>> = gens
        .iter()
        .map(
            |&g| match tr.state_counts.get(g as usize).copied().flatten() {
                Some(s) => vec![
                    g.to_string(),
                    s.runs.to_string(),
                    format!("{:.2}", s.states),
                    format!("{:.2}", s.shared_population),
                    format!("{:.2}", s.shared_archive),
                ],
                None => vec![
                    g.to_string(),
                    "0".into(),
                    "–".into(),
                    "–".into(),
                    "–".into(),
                ],
            },
        )
        .collect();
    md_table(
        &[
            "generation",
            "runs",
            "states per individual",
            "shared with population",
            "shared with archive",
        ],
        &rows,
    )
}

/// Table `claims`: each claim, the paper's words, the evidence here, the verdict and the
/// two robustness readings.
fn claims_table(claims: &[Claim]) -> String {
    let rows: Vec<Vec<String>> = claims
        .iter()
        .map(|c| {
            vec![
                format!("({})", c.id),
                c.claim.clone(),
                c.evidence.clone(),
                format!("**{}**", c.verdict.words()),
                c.paired.map_or("–", Verdict::words).to_string(),
                c.arithmetic.map_or("–", Verdict::words).to_string(),
            ]
        })
        .collect();
    md_table(
        &[
            "claim",
            "the paper",
            "here",
            "verdict",
            "paired Wilcoxon",
            "arithmetic mean",
        ],
        &rows,
    )
}

/// Table `rules`: the rule each claim is checked by.
fn rules_table(claims: &[Claim]) -> String {
    let rows: Vec<Vec<String>> = claims
        .iter()
        .map(|c| vec![format!("({})", c.id), c.rule.clone()])
        .collect();
    md_table(&["claim", "rule"], &rows)
}

/// Replaces every `<!-- report:NAME -->` … `<!-- /report:NAME -->` block of `doc` (markers
/// at the start of a line) with the table of that name. A block naming no table, or an unclosed block, is an error (the
/// message names it).
pub fn fill_blocks(doc: &str, tables: &[(String, String)]) -> Result<String, String> {
    let mut out = String::with_capacity(doc.len());
    let mut rest = doc;
    while let Some(i) = rest.find("<!-- report:") {
        // Only a marker that starts a line opens a block (one quoted in prose does not).
        let at_line_start = if i > 0 {
            rest[..i].ends_with('\n')
        } else {
            out.is_empty() || out.ends_with('\n')
        };
        if !at_line_start {
            let skip = i + "<!-- report:".len();
            out.push_str(&rest[..skip]);
            rest = &rest[skip..];
            continue;
        }
        let after = &rest[i + "<!-- report:".len()..];
        let end = after
            .find(" -->")
            .ok_or_else(|| "a `<!-- report:` marker is not closed by ` -->`".to_string())?;
        let name = &after[..end];
        let close = format!("<!-- /report:{name} -->");
        let body_start = i + "<!-- report:".len() + end + " -->".len();
        let j = rest[body_start..]
            .find(&close)
            .ok_or_else(|| format!("block `{name}` has no closing `{close}`"))?;
        let table = tables.iter().find(|(n, _)| n == name).ok_or_else(|| {
            format!(
                "block `{name}` names no table of the report (tables: {})",
                tables
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        out.push_str(&rest[..body_start]);
        out.push('\n');
        out.push_str(&table.1);
        out.push_str(&close);
        rest = &rest[body_start + j + close.len()..];
    }
    out.push_str(rest);
    Ok(out)
}

/// `tables.md`: every table of [`tables`] under a heading of its name.
pub(super) fn tables_md(tables: &[(String, String)]) -> String {
    let mut md = String::from(
        "# Replication tables\n\nWritten by `swarmtrace report` from the run summaries; `docs/replication.md` shows the same tables between `<!-- report:NAME -->` markers.\n",
    );
    for (name, t) in tables {
        let _ = write!(md, "\n## {name}\n\n{t}");
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_filled_and_bad_blocks_named() {
        let t = vec![("runs".to_string(), "| a |\n|---|\n| 1 |\n".to_string())];
        let doc = "intro\n<!-- report:runs -->\nold\n<!-- /report:runs -->\nend\n";
        let filled = fill_blocks(doc, &t).unwrap();
        assert_eq!(
            filled,
            "intro\n<!-- report:runs -->\n| a |\n|---|\n| 1 |\n<!-- /report:runs -->\nend\n"
        );
        assert_eq!(fill_blocks(&filled, &t).unwrap(), filled, "idempotent");
        let e = fill_blocks("<!-- report:nope -->\n<!-- /report:nope -->", &t).unwrap_err();
        assert!(e.contains("`nope`") && e.contains("runs"), "{e}");
        let quoted = "see `<!-- report:NAME -->` blocks\n";
        assert_eq!(
            fill_blocks(quoted, &t).unwrap(),
            quoted,
            "a quoted marker is prose"
        );
        let e = fill_blocks("<!-- report:runs -->\n", &t).unwrap_err();
        assert!(e.contains("no closing"), "{e}");
    }

    #[test]
    fn markdown_cells_escape_pipes() {
        assert_eq!(cell("a|b\nc"), "a\\|b c");
    }
}
