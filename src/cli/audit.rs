//! `swarmtrace audit PATH [--replay] [--json]`: the command line of the audit stage
//! ([`crate::audit`]): prints each file's verdict and every finding; exit status 1 when it
//! finds problems.

use crate::audit::*;
use crate::cli::{Outcome, say};
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `swarmtrace audit`.
#[derive(Debug, clap::Args)]
pub struct AuditArgs {
    /// A trace file, or a run or experiment directory (every trace file below it).
    pub path: PathBuf,
    /// Also re-simulate every row group from the stored genome and seed (bit for bit).
    #[arg(long)]
    pub replay: bool,
    /// Print the report as JSON on standard output: `files` (per trace file: `file`, `task`,
    /// `row_groups`, `robot_steps`, `replayed`, `findings`, `more_findings`),
    /// `robot_steps`, `seconds`, `ok`.
    #[arg(long)]
    pub json: bool,
    /// Findings listed per file (more are counted).
    #[arg(long, default_value_t = 20)]
    pub max_findings: usize,
}

/// `swarmtrace audit`.
pub fn cli(a: AuditArgs) -> Result<Outcome> {
    keep_freed_memory();
    let opts = AuditOptions {
        replay: a.replay,
        max_findings: a.max_findings,
    };
    let report = audit_path(&a.path, &opts)?;
    let problems: usize = report
        .files
        .iter()
        .map(|f| f.findings.len() + f.more_findings)
        .sum();
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        for f in &report.files {
            let replay = if opts.replay {
                format!(", {} replayed", f.replayed)
            } else {
                String::new()
            };
            let status = if f.ok() { "ok  " } else { "FAIL" };
            say!(
                "{status} {} ({} row groups, {} robot-steps{replay})",
                f.file,
                f.row_groups,
                f.robot_steps
            );
        }
        say!(
            "audited {} file(s), {} robot-steps in {:.3} s ({:.2} M robot-steps/s): {problems} problem(s)",
            report.files.len(),
            report.robot_steps,
            report.seconds,
            report.robot_steps as f64 / report.seconds.max(1e-9) / 1e6
        );
    }
    for f in &report.files {
        for x in &f.findings {
            crate::errln!("AUDIT FAILURE {x}");
        }
        if f.more_findings > 0 {
            crate::errln!(
                "AUDIT FAILURE {}: {} more problem(s) not listed",
                f.file,
                f.more_findings
            );
        }
    }
    if !report.ok {
        crate::errln!("audit failed: {problems} problem(s)");
        return Ok(Outcome::Problems);
    }
    Ok(Outcome::Clean)
}
