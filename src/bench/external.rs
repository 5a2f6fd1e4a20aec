//! `swarmtrace bench characterise --external`: what an external measure costs
//! (`docs/external-measures.md`), on the benchmark population held in memory.
//!
//! Figures, each on the same batches: the built-in sampled average state (W = 10) on one
//! thread, the reference; the handover, with a program that only drains its input and
//! writes a valid output (the time swarmtrace spends encoding and writing the traces into
//! the pipe, then reading and checking the output; the program's own time is not in it);
//! the numpy average state's whole stage (`pipelines/external/average_state.py`, from
//! starting it to its output checked, wall); and, for the choice of format, the cost of
//! writing the same traces as the Parquet file the program would otherwise read.

use std::time::Instant;

use anyhow::{Context, Result};

use crate::characterise::external::process::{ExternalRun, RunContext};
use crate::characterise::{
    AverageStateParams, Canonical, DistanceKind, ExternalInput, ExternalMeasure, ExternalOutput,
    FileDigest, Measure, merge_partials, sim_partials,
};
use crate::model::task::Task;
use crate::trace::{TraceBatch, TraceWriter};

/// The program of the handover figure: drains its input (before importing pyarrow, so
/// that its start-up is not in the handover), writes one zero vector per
/// individual of `SWARMTRACE_INDIVIDUALS` (ids 0..n, the benchmark's).
const DRAIN: &str = "import os, sys, shutil
if 'SWARMTRACE_TRACES' not in os.environ:
    shutil.copyfileobj(sys.stdin.buffer, open(os.devnull, 'wb'), 1 << 20)
import pyarrow as pa
n = int(os.environ['SWARMTRACE_INDIVIDUALS'])
t = pa.table({'individual': pa.array(range(n), pa.uint32()),
              'values': pa.array([[0.0]] * n, pa.list_(pa.float64()))})
with pa.ipc.new_stream(sys.stdout.buffer, t.schema) as w:
    w.write_table(t)
";

/// The columns `pipelines/measures.toml` hands the numpy average state.
const AS_COLUMNS: [&str; 2] = ["s_*", "e_*"];

/// The numpy average state's script.
const SCRIPT: &str = "pipelines/external/average_state.py";

/// Runs `m` on `batches` (the individuals `0..individuals`); returns the stage's wall
/// seconds and its handover seconds.
fn run_program(
    m: &ExternalMeasure,
    task: Task,
    individuals: u32,
    sims: u32,
    steps: u32,
    batches: &[TraceBatch],
) -> Result<(f64, f64)> {
    let ctx = RunContext {
        task,
        generation: 0,
        treatment: "bench".into(),
        experiment: "bench".into(),
        run: 0,
        sims: sims as usize,
        steps,
        individuals: (0..individuals).collect(),
        trace_metadata: serde_json::json!({"task": task.name(), "bench": true}),
    };
    let t = Instant::now();
    let mut run = ExternalRun::start(m, &ctx)?;
    let schema = run.schema().clone();
    for b in batches {
        let rb = b.to_record_batch(&schema);
        run.write(&rb);
    }
    // `to_record_batch` copies the columns (outside the handover's time): the evolution
    // loop moves them instead unless the traces are also kept.
    let mut handed = 0.0;
    run.finish_timed(&mut handed)?;
    Ok((t.elapsed().as_secs_f64(), handed))
}

/// CPU seconds of this process and of its children that have ended (user + system).
fn cpu_with_children() -> f64 {
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let mut total = 0.0;
    for who in [libc::RUSAGE_SELF, libc::RUSAGE_CHILDREN] {
        // SAFETY: a zeroed rusage is valid, and getrusage only writes into it.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: a valid `who` and a pointer to a live rusage.
        unsafe { libc::getrusage(who, &mut u) };
        total += tv(u.ru_utime) + tv(u.ru_stime);
    }
    total
}

/// The external-measure figures for `task` (see the module's comment).
pub(super) fn bench_external(
    task: Task,
    individuals: u32,
    sims: u32,
    steps: u32,
    python: &str,
    reps: u32,
    batches: &[TraceBatch],
) -> Result<()> {
    let canon = Canonical::for_task(task);
    let m = Measure::AverageState(AverageStateParams { windows: 10 });
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut builtin = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        one.install(|| -> Result<()> {
            for chunk in batches.chunks(sims as usize) {
                let ps: Vec<_> = chunk
                    .iter()
                    .map(|b| sim_partials(b, &canon, &m).map(|mut p| p.remove(0)))
                    .collect::<Result<_, _>>()?;
                std::hint::black_box(merge_partials(&ps, task, &m));
            }
            Ok(())
        })?;
        builtin = builtin.min(t.elapsed().as_secs_f64());
    }
    let measure =
        |command: Vec<String>, files, (input, columns): (_, Option<&[&str]>)| ExternalMeasure {
            command,
            output: ExternalOutput::Vector,
            distance: DistanceKind::Manhattan,
            files,
            timeout_s: 3600,
            input,
            columns: columns.map(|c| c.iter().map(|s| s.to_string()).collect()),
        };
    let script =
        FileDigest::of(SCRIPT).with_context(|| format!("{SCRIPT} (run from the repository)"))?;
    crate::outln!(
        "built-in average-state W=10, 1 thread                       {:>9.1} ms",
        builtin * 1e3
    );
    let the_as: &[&str] = &AS_COLUMNS;
    for way in [
        (ExternalInput::Stdin, None),
        (ExternalInput::File, None),
        (ExternalInput::File, Some(the_as)),
    ] {
        let drain = measure(vec![python.into(), "-c".into(), DRAIN.into()], vec![], way);
        let numpy = measure(
            vec![
                python.into(),
                SCRIPT.into(),
                "--windows".into(),
                "10".into(),
            ],
            vec![script.clone()],
            way,
        );
        let (mut handover, mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for _ in 0..reps.max(1) {
            let h = run_program(&drain, task, individuals, sims, steps, batches)?.1;
            handover = handover.min(h);
            let c = cpu_with_children();
            wall = wall.min(run_program(&numpy, task, individuals, sims, steps, batches)?.0);
            cpu = cpu.min(cpu_with_children() - c);
        }
        let label = format!(
            "input = {}, {}",
            way.0.name(),
            if way.1.is_some() {
                "s_*, e_*"
            } else {
                "all columns"
            }
        );
        crate::outln!(
            "{label:<28} handover (to a draining program) {:>9.1} ms = {:.0} % of the built-in's (target ≤ 25 %)",
            handover * 1e3,
            100.0 * handover / builtin
        );
        crate::outln!(
            "{label:<28} numpy average state, whole stage {:>9.1} ms wall = {:.2} × the built-in's (target ≤ 3); CPU {:.1} ms = {:.2} ×",
            wall * 1e3,
            wall / builtin,
            cpu * 1e3,
            cpu / builtin
        );
    }
    let dir = tempfile::tempdir()?;
    let t = Instant::now();
    let mut w = TraceWriter::create(
        &dir.path().join("t.parquet"),
        task,
        &serde_json::json!({"task": task.name()}),
    )?;
    for b in batches {
        w.write(b.clone())?;
    }
    let bytes = w.finish()?;
    let parquet = t.elapsed().as_secs_f64();
    crate::outln!(
        "for comparison: the same traces as a Parquet file      {:>9.1} ms ({bytes} bytes), {:.0} % of the built-in's",
        parquet * 1e3,
        100.0 * parquet / builtin
    );
    Ok(())
}
