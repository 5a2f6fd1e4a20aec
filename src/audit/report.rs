//! What the audit reports: a [`Finding`] per problem, located as precisely as it can be,
//! the per-file and whole reports (their JSON is the `--json` output), the options, and
//! the collector that caps the findings of a file.

use serde::Serialize;

/// One problem found, located as precisely as it can be.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Finding {
    /// The file at fault.
    pub file: String,
    /// Row group (simulation) of the trace, when the problem is in one.
    pub row_group: Option<usize>,
    /// Row within the row group (or within `file` when there is no row group).
    pub row: Option<usize>,
    /// Row within the whole trace file.
    pub file_row: Option<u64>,
    /// Column at fault.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl Finding {
    /// A finding about the whole file `file`, or about its row group `row_group`, in no
    /// column.
    pub(super) fn whole(file: &str, row_group: Option<usize>, message: String) -> Finding {
        Finding {
            file: file.to_string(),
            row_group,
            row: None,
            file_row: None,
            column: None,
            message,
        }
    }
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if let Some(g) = self.row_group {
            parts.push(format!("row group {g}"));
        }
        if let Some(r) = self.row {
            parts.push(match self.file_row {
                Some(fr) => format!("row {r} (file row {fr})"),
                None => format!("row {r}"),
            });
        }
        if let Some(c) = &self.column {
            parts.push(format!("column `{c}`"));
        }
        write!(f, "{}: ", self.file)?;
        if !parts.is_empty() {
            write!(f, "{}: ", parts.join(", "))?;
        }
        f.write_str(&self.message)
    }
}

/// What was audited in one trace file.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FileReport {
    /// The trace file.
    pub file: String,
    /// Its task, when the file could be opened as a trace.
    pub task: Option<String>,
    /// Row groups (simulations) checked.
    pub row_groups: usize,
    /// Rows (robot-steps) checked.
    pub robot_steps: u64,
    /// Row groups re-simulated (`--replay`).
    pub replayed: usize,
    /// Problems found (at most the cap of [`AuditOptions::max_findings`]).
    pub findings: Vec<Finding>,
    /// Problems found beyond the cap (not listed).
    pub more_findings: usize,
}

impl FileReport {
    /// Whether the file passed every check.
    pub fn ok(&self) -> bool {
        self.findings.is_empty() && self.more_findings == 0
    }
}

/// The whole audit.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AuditReport {
    /// One report per trace file, in path order.
    pub files: Vec<FileReport>,
    /// Rows checked in all files.
    pub robot_steps: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Whether every file passed.
    pub ok: bool,
}

/// Options of an audit.
#[derive(Clone, Copy, Debug)]
pub struct AuditOptions {
    /// Re-simulate every row group and compare bit for bit.
    pub replay: bool,
    /// Findings listed per file; more are counted only.
    pub max_findings: usize,
}

impl Default for AuditOptions {
    fn default() -> Self {
        AuditOptions {
            replay: false,
            max_findings: 20,
        }
    }
}

/// Collector of findings for one file, with the cap.
pub(super) struct Sink<'a> {
    /// The report of the file, which receives the findings.
    pub(super) report: &'a mut FileReport,
    /// Findings listed; more are counted.
    pub(super) cap: usize,
}

impl Sink<'_> {
    /// Lists `f`, or counts it beyond the cap.
    pub(super) fn push(&mut self, f: Finding) {
        if self.report.findings.len() < self.cap {
            self.report.findings.push(f);
        } else {
            self.report.more_findings += 1;
        }
    }

    /// Whether the cap is reached.
    pub(super) fn full(&self) -> bool {
        self.report.findings.len() >= self.cap
    }
}

/// Location of a row group for findings.
pub(super) struct RgCtx<'a> {
    /// The file.
    pub(super) file: &'a str,
    /// The row group.
    pub(super) rg: usize,
    /// Row of the file where the row group starts.
    pub(super) first_row: u64,
}

impl RgCtx<'_> {
    /// A finding at `row` of the row group (or the whole row group), in `column`.
    pub(super) fn at(&self, row: Option<usize>, column: &str, message: String) -> Finding {
        Finding {
            file: self.file.to_string(),
            row_group: Some(self.rg),
            row,
            file_row: row.map(|r| self.first_row + r as u64),
            column: Some(column.to_string()),
            message,
        }
    }
}
