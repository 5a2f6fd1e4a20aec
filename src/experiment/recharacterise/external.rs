//! The external measures of `recharacterise`: a kept trace handed to the programs of
//! several external settings at once, as `evolve` hands a generation's traces to one (one
//! record batch per simulation, in population order), read once for all of them; each
//! program's characterisations checked and written in the external characterisation form
//! ([`crate::evolve::artefacts::write_external_chars`]), which the batch `distances` pass
//! reads like any other.

use std::path::{Path, PathBuf};

use super::{RecharacteriseError, Result, hash_bytes, io_err};
use crate::characterise::ExternalMeasure;
use crate::characterise::external::process::{ExternalRun, RunContext};

/// One program to run on a trace: the treatment it is a setting of, its measure, and the
/// characterisation file to write.
pub(super) struct Job<'a> {
    /// The treatment (the program's `SWARMTRACE_TREATMENT`).
    pub treatment: &'a str,
    /// The measure.
    pub measure: &'a ExternalMeasure,
    /// The characterisation file.
    pub out: PathBuf,
}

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
/// the program of every job, each simulation's batch to each program in turn, and writes
/// each program's characterisations, checked, to its job's file. The first failure (in
/// the order of the jobs) is the error; the programs still running are then killed.
pub(super) fn characterise(
    trace: &Path,
    gen_name: &str,
    jobs: &[Job<'_>],
    spec: &serde_json::Value,
) -> Result<()> {
    if jobs.is_empty() {
        return Ok(());
    }
    let file_err = |path: &Path, what: String| RecharacteriseError::ExternalFile {
        path: path.to_path_buf(),
        what,
    };
    let reader =
        crate::trace::TraceReader::open(trace).map_err(|e| file_err(trace, e.to_string()))?;
    let meta = reader.meta().map_err(|e| file_err(trace, e.to_string()))?;
    let individuals = meta.individuals.clone().unwrap_or_default();
    let mut trace_metadata = reader.metadata().clone();
    if let Some(o) = trace_metadata.as_object_mut() {
        o.remove("genome_hashes");
    }
    let generation = gen_name
        .strip_prefix("gen-")
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    let ctx = |treatment: &str| RunContext {
        task: reader.task(),
        generation,
        treatment: treatment.to_string(),
        experiment: spec["experiment"].as_str().unwrap_or_default().to_string(),
        run: spec["run"].as_u64().unwrap_or(0) as u32,
        sims: meta.sims.unwrap_or(0) as usize,
        steps: meta.steps.unwrap_or(0) as u32,
        individuals: individuals.clone(),
        trace_metadata: trace_metadata.clone(),
    };
    let mut runs = jobs
        .iter()
        .map(|j| ExternalRun::start(j.measure, &ctx(j.treatment)))
        .collect::<Result<Vec<_>, _>>()?;
    for i in 0..reader.num_row_groups() {
        let b = reader
            .read_row_group(i)
            .map_err(|e| file_err(trace, e.to_string()))?;
        // Every program's stream has the one schema of the trace's task and provenance.
        let batch = b.into_record_batch(runs[0].schema());
        for run in &mut runs {
            run.write(&batch);
        }
    }
    let blake3 = hash_bytes(trace)?;
    for (run, job) in runs.into_iter().zip(jobs) {
        let chars = run.finish()?;
        let source = crate::characterise::io::SourceInfo {
            file: "traces.parquet".into(),
            blake3: blake3.clone(),
            metadata: trace_metadata.clone(),
        };
        crate::evolve::artefacts::write_external_chars(
            &job.out,
            job.measure,
            reader.task(),
            &individuals,
            &chars,
            source,
        )
        .map_err(|e| file_err(&job.out, e.to_string()))?;
    }
    Ok(())
}
