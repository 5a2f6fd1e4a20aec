//! The report of a replication from its run summaries alone (issue 12): `swarmtrace
//! report data/replication --out docs/replication/`.
//!
//! A replication directory holds one run summary per completed run
//! (`<task>/<treatment>/run-<i>.parquet`, written by `swarmtrace summarise`) and an index,
//! [`INDEX_FILE`], naming the pipeline files whose runs they summarise (paths relative to
//! the index):
//!
//! ```toml
//! pipelines = ["../../pipelines/paper/resource-sharing.toml", "../../pipelines/paper/aggregation.toml"]
//! ```
//!
//! The pipelines give the design (tasks, generations, treatments, runs); the summaries give
//! every number. No trace, genome or run directory is read. A summary whose pipeline hash is
//! not the pipeline file's is *stale* (the pipeline changed after the run): it is listed and
//! left out of the numbers. A summary no pipeline names, or one whose metadata contradicts
//! its path, is refused.
//!
//! [`write_replication_report`] writes into the output directory: the paper's Figure 2 per
//! task (`figure2-<task>.svg`, boxplots at the paper's generations), the fitness curves
//! (`curves-<task>.svg`), the Figure 3 state-count curves (`figure3-<task>-<treatment>.svg`),
//! the report's CSV files ([`super::csv::CSV_NAMES`], every task in one file) plus
//! `claims.csv` and `summaries.csv`, and `tables.md` with every Markdown table. When the
//! Markdown file beside the output directory (`docs/replication.md` for
//! `docs/replication/`) exists, each block in it between `<!-- report:NAME -->` and
//! `<!-- /report:NAME -->` is replaced with the table of that name, so that the document's
//! tables are always what the summaries say.
//!
//! The paper's claims (a)–(g) are checked by fixed rules ([`claims`]): each gets the
//! evidence (n, medians, Mann-Whitney p-values, counts) and a verdict, *not yet testable*
//! while a treatment it needs has too few runs for a Mann-Whitney test at these sample sizes
//! to reach p < 0.05 even with complete separation (4 runs each, with this test). Beside
//! each verdict stand two robustness readings (issue 31 item 5): the verdict with every
//! between-treatment test a paired Wilcoxon signed-rank test over run indices (run i of
//! every treatment starts from the same initial population), and the verdict reading the
//! champions' arithmetic post-evaluation mean instead of the harmonic one.
//!
//! The files of this module, by responsibility:
//!
//! - `replication/summaries.rs`: reading the index, the pipelines and the run summaries
//!   ([`load`]);
//! - `replication/sampled.rs`: a task's numbers at one sampled generation, the
//!   between-treatment tests and their texts, the least runs a test can separate
//!   ([`min_runs`]);
//! - `replication/paper_claims.rs`: the rules of claims (a)–(g) and their verdicts
//!   ([`claims`]);
//! - `replication/markdown.rs`: the Markdown tables ([`tables`]) and the filling of a
//!   document's blocks ([`fill_blocks`]);
//! - `replication/figures.rs`: the SVG figures;
//! - `replication/csvs.rs`: the CSV files;
//! - `replication/writer.rs`: the report's files, in order ([`write_replication_report`]).

mod combinations;
mod csvs;
mod figures;
mod markdown;
mod paper_claims;
mod sampled;
mod summaries;
mod writer;

use std::path::Path;

pub use markdown::{fill_blocks, tables};
pub use paper_claims::{ALMOST_ALL, Claim, GOOD_SHARE, NEAR_004, NEAR_038, Verdict, claims};
pub use sampled::{min_runs, separable};
pub use summaries::{Replication, SummaryFile, load};
pub use writer::{ReplicationReport, doc_beside, write_replication_report};

use super::ReportError;

/// The index file of a replication directory.
pub const INDEX_FILE: &str = "replication.toml";

/// Whether `dir` is a replication directory (it holds [`INDEX_FILE`]).
pub fn is_replication(dir: &Path) -> bool {
    dir.join(INDEX_FILE).is_file()
}

/// A [`ReportError::Read`] of the file at `path`.
fn read_err(path: &Path, what: String) -> ReportError {
    ReportError::Read {
        path: path.to_path_buf(),
        what,
    }
}
