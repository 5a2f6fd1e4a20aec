//! The report stage: statistics, figures and a self-contained HTML page of an experiment
//! (issue 6; DESIGN section 9).
//!
//! [`write_report`] reads every run of an experiment directory ([`load`]), computes the
//! numbers ([`analysis`], with [`stats`]), and writes `index.html` (inline CSS and SVG
//! from [`svg`], no scripts, no external resources, no timestamps: the same experiment
//! gives a byte-identical report) and one CSV per table of numbers ([`csv`]). A partial
//! experiment is reported for what it holds, and the page names the incomplete runs.
//!
//! [`genome_export`] writes a genome as JSON or as a Graphviz graph of its network.
//!
//! Stage layer: imports [`crate::pipeline`] and below (not `experiment`: `tests/layers.rs`
//! refuses it); reads artefacts, never simulates.

pub mod analysis;
pub mod csv;
pub mod evolution;
pub mod html;
pub mod load;
pub mod replication;
pub mod sensitivity;
pub mod stats;
pub mod summary;
pub mod svg;

use std::path::{Path, PathBuf};

/// Errors of the report stage; each names the directory or file at fault.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// The directory is not an experiment directory.
    #[error("{dir}: {what}")]
    NotAnExperiment {
        /// The directory given.
        dir: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The experiment has no run with a complete generation.
    #[error(
        "{dir}: no runs to report: none of the {expected} runs of pipeline `{pipeline}` has a complete generation (looked for e.g. {example}); run `swarmtrace run` on the pipeline first"
    )]
    NoRuns {
        /// The experiment directory.
        dir: PathBuf,
        /// The pipeline name.
        pipeline: String,
        /// Runs the pipeline has.
        expected: usize,
        /// One path that was looked for, relative to the directory.
        example: String,
    },
    /// Runs of another pipeline are mixed into the directory.
    #[error(
        "{dir}: holds runs of another pipeline: the experiment is pipeline `{pipeline}` (hash {hash}), but {}; a report compares the runs of one pipeline: move them out or report them separately",
        runs.join("; ")
    )]
    OtherPipeline {
        /// The experiment directory.
        dir: PathBuf,
        /// The experiment's pipeline name.
        pipeline: String,
        /// Its hash (first 12 hex digits).
        hash: String,
        /// The foreign runs, one sentence each.
        runs: Vec<String>,
    },
    /// A file is unreadable or malformed.
    #[error("{path}: {what}")]
    Read {
        /// File at fault.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
}

/// What [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportSummary {
    /// The page.
    pub index: PathBuf,
    /// The CSV files, in page order.
    pub csv: Vec<PathBuf>,
    /// Runs of the pipeline.
    pub runs: usize,
    /// The incomplete runs: directory (relative) and what is missing.
    pub incomplete: Vec<(String, String)>,
}

/// The default report directory of an experiment: `DIR/report`.
pub fn default_out(dir: &Path) -> PathBuf {
    dir.join("report")
}

/// The file every report writes (both kinds), by which an existing directory is known as
/// a report directory.
const REPORT_MARK: &str = "runs.csv";

/// Whether `dir` holds a report: its `runs.csv`, and nothing but files of the kinds a
/// report writes (`.csv`, `.svg`, `.html`, `.md`) and the store's leftovers.
fn is_report_dir(dir: &Path) -> bool {
    dir.join(REPORT_MARK).is_file()
        && crate::store::output::entries(dir).is_ok_and(|names| {
            names.iter().all(|n| {
                let p = dir.join(n);
                p.is_file()
                    && p.extension()
                        .is_some_and(|e| ["csv", "svg", "html", "md"].iter().any(|k| e == *k))
            })
        })
}

/// Refuses a report directory `out` of the input `dir` that is `dir` itself, lies inside
/// it (but for `dir/report`, the default), or is a non-empty directory holding other than
/// a report ([`is_report_dir`]).
pub(crate) fn check_report_dir(dir: &Path, out: &Path) -> Result<(), ReportError> {
    crate::store::check_output_dir(
        out,
        &[dir],
        Some(&default_out(dir)),
        &[],
        "a report directory (runs.csv and other .csv, .svg, .html, .md files)",
        is_report_dir,
    )?;
    Ok(())
}

fn write_file(path: &Path, text: &str) -> Result<(), ReportError> {
    // A name unique to the writer: concurrent `run --only` tasks (a Slurm array) may write
    // the same report at once; each renames its own complete file into place.
    crate::store::write_atomic(path, text.as_bytes()).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The explorers of the experiment in `dir` that exist, when the report `out` is the
/// default `dir/report` (the links are relative to it): one per (task, run index).
fn explorers(
    dir: &Path,
    out: &Path,
    data: &load::ExperimentData,
) -> std::collections::BTreeSet<String> {
    let default = std::fs::canonicalize(dir).map(|d| d.join("report"));
    let here = out
        .parent()
        .map(|p| {
            if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            }
        })
        .and_then(|p| std::fs::canonicalize(p).ok())
        .zip(out.file_name())
        .map(|(p, n)| p.join(n));
    if default.ok() != here {
        return Default::default();
    }
    data.runs
        .iter()
        .map(|r| crate::store::layout::explorer_rel(r.task.name(), r.run))
        .filter(|rel| dir.join(rel).join("index.html").is_file())
        .collect()
}

/// Reads the experiment in `dir` and writes its report into `out` (created if needed):
/// `index.html` and the CSV files of [`csv::CSV_NAMES`].
pub fn write_report(dir: &Path, out: &Path) -> Result<ReportSummary, ReportError> {
    check_report_dir(dir, out)?;
    let mut data = load::load(dir)?;
    data.explorers = explorers(dir, out, &data);
    let a = analysis::analyse(&data);
    let csvs = csv::csv_files(&data, &a);
    let page = html::page(&data, &a, &csvs, &crate::trace::created_by());
    std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for f in &csvs {
        let path = out.join(f.name);
        write_file(&path, &f.text)?;
        written.push(path);
    }
    let index = out.join("index.html");
    write_file(&index, &page)?;
    Ok(ReportSummary {
        index,
        csv: written,
        runs: data.runs.len(),
        incomplete: data
            .runs
            .iter()
            .filter(|r| !r.complete())
            .map(|r| (r.rel.clone(), r.missing.join("; ")))
            .collect(),
    })
}
