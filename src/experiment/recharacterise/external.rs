//! The external measures of `recharacterise`: a kept trace handed to the programs of
//! several external settings at once, read once for all of them
//! ([`crate::characterise::external::trace_file`], which `characterise --treatment`
//! shares); each program's characterisations checked and written in the external
//! characterisation form, which the batch `distances` pass reads like any other.

use std::path::Path;

use super::{RecharacteriseError, Result, io_err};
use crate::characterise::external::trace_file::{Caller, TraceFileError, characterise_trace};

pub(super) use crate::characterise::external::trace_file::Job;

/// The `spec` of the run's `run.json` (the experiment and run the programs are told of).
pub(super) fn run_spec(run_dir: &Path) -> Result<serde_json::Value> {
    let rj = run_dir.join("run.json");
    let text = crate::store::read_text(&rj).map_err(io_err(&rj))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| RecharacteriseError::Run {
            dir: run_dir.to_path_buf(),
            what: format!("run.json is not valid JSON: {e}"),
        })?;
    Ok(v["spec"].clone())
}

/// Hands `trace` (of generation directory `gen_name`, of the run whose spec is `spec`) to
/// the program of every job and writes each program's characterisations, checked, to its
/// job's file ([`characterise_trace`]).
pub(super) fn characterise(
    trace: &Path,
    gen_name: &str,
    jobs: &[Job<'_>],
    spec: &serde_json::Value,
) -> Result<()> {
    let caller = Caller {
        experiment: spec["experiment"].as_str().unwrap_or_default(),
        run: Some(spec["run"].as_u64().unwrap_or(0) as u32),
        generation: Some(
            gen_name
                .strip_prefix("gen-")
                .and_then(|n| n.parse().ok())
                .unwrap_or(0),
        ),
    };
    characterise_trace(trace, jobs, caller).map_err(|e| match e {
        TraceFileError::File { path, what } => RecharacteriseError::ExternalFile { path, what },
        TraceFileError::External(e) => RecharacteriseError::External(e),
        TraceFileError::Output(e) => RecharacteriseError::Characterise(e),
    })?;
    Ok(())
}
