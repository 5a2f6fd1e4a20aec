//! External measures over a trace file ([`characterise_trace`]): the file's simulations
//! handed to the programs of one or more external measures at once, as `evolve` hands a
//! generation's traces to one (one record batch per row group, in file order, read once
//! for all of them), each program's characterisations checked and written as an external
//! measure's characterisation file ([`crate::characterise::io::write_external`]). Shared
//! by `recharacterise` (a run's kept traces, its `--treatment` and its sweeps) and
//! `characterise --treatment` (any trace, such as one `simulate` wrote:
//! [`write_characterisations`]).

use std::path::{Path, PathBuf};

use super::ExternalMeasure;
use super::process::{ExternalError, ExternalRun, RunContext};
use crate::characterise::io::{CharacteriseError, ProjectedTrace, SourceInfo};
use crate::model::task::Task;
use crate::trace::{TraceBatch, TraceReader};

/// One program to run on a trace: the treatment it is (a setting of), its measure, and
/// the characterisation file to write.
pub struct Job<'a> {
    /// The treatment (the program's `SWARMTRACE_TREATMENT`).
    pub treatment: &'a str,
    /// The measure.
    pub measure: &'a ExternalMeasure,
    /// The characterisation file.
    pub out: PathBuf,
}

/// What the programs are told besides their treatment: the experiment, the run and the
/// generation.
#[derive(Clone, Copy, Debug)]
pub struct Caller<'a> {
    /// The experiment's name.
    pub experiment: &'a str,
    /// The run index (`None`: the trace's `run` provenance, else 0).
    pub run: Option<u32>,
    /// The generation of the trace (`None`: the trace's `generation` provenance, else 0).
    pub generation: Option<u32>,
}

/// What one job wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Written {
    /// Individuals characterised.
    pub individuals: usize,
    /// Rows written.
    pub rows: u64,
    /// Bytes of the file.
    pub bytes: u64,
}

/// Errors of [`characterise_trace`] and [`write_characterisations`].
#[derive(Debug, thiserror::Error)]
pub enum TraceFileError {
    /// The trace cannot be read, or a job's file written.
    #[error("{path}: {what}")]
    File {
        /// The trace or the output at fault.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
    /// A program failed or wrote what its contract refuses.
    #[error(transparent)]
    External(#[from] ExternalError),
    /// The output path is refused.
    #[error(transparent)]
    Output(#[from] CharacteriseError),
}

/// Hands `trace` to the program of every job, each simulation's batch to each program in
/// turn, and writes each program's characterisations, checked, to its job's file (its
/// source the trace's file name, blake3 and provenance as handed over). The individuals
/// are the trace's `individuals` provenance when it has one (a trace `evolve` wrote),
/// else those of its row groups, in order. The first failure (in the order of the jobs) is
/// the error; the programs still running are then killed.
pub fn characterise_trace(
    trace: &Path,
    jobs: &[Job<'_>],
    caller: Caller<'_>,
) -> Result<Vec<Written>, TraceFileError> {
    if jobs.is_empty() {
        return Ok(Vec::new());
    }
    let file_err = |path: &Path, what: String| TraceFileError::File {
        path: path.to_path_buf(),
        what,
    };
    let reader = TraceReader::open(trace).map_err(|e| file_err(trace, e.to_string()))?;
    let meta = reader.meta().map_err(|e| file_err(trace, e.to_string()))?;
    let individuals = match meta.individuals.clone() {
        Some(ids) => ids,
        None => row_group_individuals(trace, reader.task())?,
    };
    let provenance = |key: &str| {
        reader.metadata()[key]
            .as_u64()
            .and_then(|v| u32::try_from(v).ok())
            .unwrap_or(0)
    };
    let (generation, run) = (
        caller
            .generation
            .unwrap_or_else(|| provenance("generation")),
        caller.run.unwrap_or_else(|| provenance("run")),
    );
    let mut trace_metadata = reader.metadata().clone();
    if let Some(o) = trace_metadata.as_object_mut() {
        // As `evolve` hands a generation over: no genomes (`simulate` inlines them).
        o.remove("genome_hashes");
        o.remove("genomes");
    }
    let ctx = |treatment: &str| RunContext {
        task: reader.task(),
        generation,
        treatment: treatment.to_string(),
        experiment: caller.experiment.to_string(),
        run,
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
    let blake3 = crate::store::hash_file(trace)
        .map_err(|e| file_err(trace, e.to_string()))?
        .0;
    let mut written = Vec::with_capacity(jobs.len());
    for (run, job) in runs.into_iter().zip(jobs) {
        let chars = run.finish()?;
        let source = SourceInfo {
            file: crate::characterise::batch::file_name(trace),
            blake3: blake3.clone(),
            metadata: trace_metadata.clone(),
        };
        let (rows, bytes) = crate::characterise::io::write_external(
            &job.out,
            job.measure,
            reader.task(),
            &individuals,
            &chars,
            source,
        )
        .map_err(|e| file_err(&job.out, e.to_string()))?;
        written.push(Written {
            individuals: individuals.len(),
            rows,
            bytes,
        });
    }
    Ok(written)
}

/// The individuals of `trace`'s row groups (one simulation each), in order, each once: a
/// trace without `individuals` provenance (`simulate`'s). Only the `individual` column
/// is read.
fn row_group_individuals(trace: &Path, task: Task) -> Result<Vec<u32>, TraceFileError> {
    let err = |what: String| TraceFileError::File {
        path: trace.to_path_buf(),
        what,
    };
    let t = ProjectedTrace::open(trace, task, &["individual"]).map_err(|e| err(e.to_string()))?;
    let mut ids: Vec<u32> = Vec::new();
    let mut b = TraceBatch::with_capacity(task, 0);
    for g in 0..t.num_row_groups() {
        t.read_row_group(g, &mut b)
            .map_err(|e| err(e.to_string()))?;
        let Some(&id) = b.individual.first() else {
            return Err(err(format!("row group {g} has no rows")));
        };
        match ids.last() {
            Some(&last) if last == id => {}
            Some(&last) if last > id => {
                return Err(err(format!(
                    "row group {g}: individual {id} follows individual {last}; a \
                     characterisation file lists its individuals in increasing order"
                )));
            }
            _ => ids.push(id),
        }
    }
    Ok(ids)
}

/// `characterise --treatment` of an external measure: `m`'s (treatment `treatment` of
/// experiment `experiment`) characterisations of every individual of `trace`, run and
/// generation from the trace's provenance, written to `out` ([`characterise_trace`]).
/// `out` is checked first, as the built-in `characterise` checks it (not a directory, its
/// directory there, not the trace).
pub fn write_characterisations(
    m: &ExternalMeasure,
    trace: &Path,
    out: &Path,
    treatment: &str,
    experiment: &str,
) -> Result<Written, TraceFileError> {
    crate::characterise::io::check_output_path(out)?;
    crate::store::output::check_output_file_in(out, &[trace], None)
        .map_err(CharacteriseError::from)?;
    let job = Job {
        treatment,
        measure: m,
        out: out.to_path_buf(),
    };
    let caller = Caller {
        experiment,
        run: None,
        generation: None,
    };
    let mut w = characterise_trace(trace, &[job], caller)?;
    Ok(w.remove(0))
}
