//! The replication's CSV files: the report's own ([`CSV_NAMES`], every experiment's rows
//! under one header), `claims.csv` (each claim's verdicts, rule and evidence) and
//! `summaries.csv` (each summary file and its provenance).

use std::fmt::Write;

use super::paper_claims::{Claim, Verdict};
use super::summaries::{Replication, SummaryFile};
use crate::report::analysis::Analysis;
use crate::report::csv::{CSV_NAMES, csv_files};

/// The report's CSV files of every experiment of `r` (with its analysis in `analyses`), in
/// the order of [`CSV_NAMES`]: one per kind, every experiment's rows under one header.
pub(super) fn merged_csvs(r: &Replication, analyses: &[Analysis]) -> Vec<String> {
    let mut csv: Vec<String> = vec![String::new(); CSV_NAMES.len()];
    for (e, a) in r.experiments.iter().zip(analyses) {
        for (k, f) in csv_files(e, a).into_iter().enumerate() {
            if csv[k].is_empty() {
                csv[k] = f.text;
            } else {
                let body = f.text.split_once('\n').map(|x| x.1).unwrap_or("");
                csv[k].push_str(body);
            }
        }
    }
    csv
}

/// One field of `claims.csv`, quoted when it holds a comma, a quote or a newline.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `claims.csv`: one row per claim.
pub(super) fn claims_csv(claims: &[Claim]) -> String {
    let mut c =
        String::from("claim,verdict,paired_wilcoxon,arithmetic_mean,claim_text,rule,evidence\n");
    for cl in claims {
        let _ = writeln!(
            c,
            "{},{},{},{},{},{},{}",
            field(&cl.id),
            cl.verdict.words(),
            cl.paired.map_or("", Verdict::words),
            cl.arithmetic.map_or("", Verdict::words),
            field(&cl.claim),
            field(&cl.rule),
            field(&cl.evidence)
        );
    }
    c
}

/// `summaries.csv`: one row per summary file found.
pub(super) fn summaries_csv(files: &[SummaryFile]) -> String {
    let mut s = String::from(
        "task,treatment,run,file,blake3,manifest_blake3,golden_blake3,run_software,complete,stale\n",
    );
    for f in files {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            f.task.name(),
            f.treatment,
            f.run,
            f.rel,
            f.blake3,
            f.manifest_blake3,
            f.golden,
            f.run_software,
            f.complete,
            f.stale.as_deref().unwrap_or("")
        );
    }
    s
}
