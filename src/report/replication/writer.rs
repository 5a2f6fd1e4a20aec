//! [`write_replication_report`]: reads the replication, analyses it, checks the claims,
//! and writes the figures, the CSV files and `tables.md` (in that order), then fills the
//! Markdown document beside the output directory.

use std::path::{Path, PathBuf};

use super::combinations::combinations;
use super::csvs::{claims_csv, merged_csvs, summaries_csv};
use super::figures::write_figures;
use super::markdown::{fill_blocks, tables, tables_md};
use super::paper_claims::{Claim, claims};
use super::read_err;
use super::summaries::{Replication, load};
use crate::report::ReportError;
use crate::report::analysis::{Analysis, PostStatistic, TaskAnalysis, analyse, analyse_with};
use crate::report::csv::CSV_NAMES;
use crate::report::load::ExperimentData;

/// What [`write_replication_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReplicationReport {
    /// Every file written into the output directory, in order.
    pub files: Vec<PathBuf>,
    /// The Markdown document whose blocks were filled, if any.
    pub doc: Option<PathBuf>,
    /// Complete runs, and runs the pipelines have.
    pub runs: (usize, usize),
    /// The claims with their verdicts.
    pub claims: Vec<Claim>,
}

/// The Markdown document beside an output directory: `docs/replication.md` for
/// `docs/replication/`.
pub fn doc_beside(out: &Path) -> Option<PathBuf> {
    let name = out.file_name()?.to_str()?;
    Some(out.with_file_name(format!("{name}.md")))
}

/// The output directory, and every file written into it so far, in order.
pub(super) struct Out<'a> {
    /// The output directory.
    dir: &'a Path,
    /// The files written.
    files: Vec<PathBuf>,
}

impl Out<'_> {
    /// Writes `text` (atomically) as the file `name` of the directory, and records it.
    pub(super) fn put(&mut self, name: String, text: &str) -> Result<(), ReportError> {
        let path = self.dir.join(name);
        crate::report::write_file(&path, text)?;
        self.files.push(path);
        Ok(())
    }
}

/// The analyses of a replication.
struct Analyses {
    /// One per experiment, in index order.
    each: Vec<Analysis>,
    /// Every experiment's tasks in one analysis.
    all: Analysis,
    /// The same, reading the champions' arithmetic post-evaluation mean.
    arithmetic: Analysis,
}

/// Analyses every experiment of `r`, under the harmonic and the arithmetic mean.
fn analyses(r: &Replication) -> Analyses {
    let each: Vec<Analysis> = r.experiments.iter().map(analyse).collect();
    let all = Analysis {
        tasks: each.iter().flat_map(|a| a.tasks.clone()).collect(),
    };
    let arithmetic = Analysis {
        tasks: r
            .experiments
            .iter()
            .flat_map(|e| analyse_with(e, PostStatistic::Arithmetic).tasks)
            .collect(),
    };
    Analyses {
        each,
        all,
        arithmetic,
    }
}

/// Fills the blocks of the Markdown document beside `out` with `tables`, when the document
/// exists (rewritten only when that changes it); the document, if any.
fn fill_doc(out: &Path, tables: &[(String, String)]) -> Result<Option<PathBuf>, ReportError> {
    let doc = doc_beside(out).filter(|d| d.is_file());
    if let Some(d) = &doc {
        let text = crate::store::read_text(d).map_err(|source| ReportError::Io {
            path: d.clone(),
            source,
        })?;
        let filled = fill_blocks(&text, tables).map_err(|what| read_err(d, what))?;
        if filled != text {
            crate::report::write_file(d, &filled)?;
        }
    }
    Ok(doc)
}

/// Complete runs of `r`, and runs its pipelines have.
fn run_counts(r: &Replication) -> (usize, usize) {
    r.experiments
        .iter()
        .flat_map(|e| &e.runs)
        .fold((0, 0), |(c, n), x| (c + usize::from(x.complete()), n + 1))
}

/// Reads the replication in `dir` and writes its figures, CSV files and tables into `out`,
/// and fills the blocks of the Markdown document beside `out` when it exists.
pub fn write_replication_report(dir: &Path, out: &Path) -> Result<ReplicationReport, ReportError> {
    crate::report::check_report_dir(dir, out)?;
    let r = load(dir)?;
    let a = analyses(&r);
    let claims = claims(&a.all, &a.arithmetic);
    std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut o = Out {
        dir: out,
        files: Vec::new(),
    };
    write_figures(&mut o, &a.all)?;
    for (name, text) in CSV_NAMES.iter().zip(&merged_csvs(&r, &a.each)) {
        o.put(name.to_string(), text)?;
    }
    o.put("claims.csv".into(), &claims_csv(&claims))?;
    o.put("summaries.csv".into(), &summaries_csv(&r.files))?;
    let mut tables = tables(&r, &a.all, &claims);
    let each: Vec<(&ExperimentData, &[TaskAnalysis])> = r
        .experiments
        .iter()
        .zip(&a.each)
        .map(|(e, an)| (e, an.tasks.as_slice()))
        .collect();
    if let Some((blocks, csv)) = combinations(&each) {
        o.put("combinations.csv".into(), &csv)?;
        tables.extend(blocks);
    }
    o.put("tables.md".into(), &tables_md(&tables))?;
    let doc = fill_doc(out, &tables)?;
    Ok(ReplicationReport {
        files: o.files,
        doc,
        runs: run_counts(&r),
        claims,
    })
}
