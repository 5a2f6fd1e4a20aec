//! `swarmtrace bench audit`: audit throughput on a fresh trace per task, wall and CPU time.

use crate::audit::*;
use crate::controller::genome::Genome;
use crate::model::task::Task;
use crate::trace::schema;
use anyhow::{Result, bail};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `swarmtrace bench audit`.
#[derive(Debug, clap::Args)]
pub struct BenchAuditArgs {
    /// Simulations per task in the benchmark trace.
    #[arg(long, default_value_t = 40)]
    pub sims: u32,
    /// Steps per simulation.
    #[arg(long, default_value_t = crate::model::world::DEFAULT_STEPS)]
    pub steps: u32,
    /// Timed repetitions (the best is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: u32,
    /// Directory for the benchmark traces (default: a temporary directory).
    #[arg(long)]
    pub dir: Option<PathBuf>,
}

/// CPU time of the calling thread, s.
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// `swarmtrace bench audit`: writes one trace per task with `simulate` (random genome),
/// then times `audit` (without replay) on it, printing robot-steps per second with the
/// conditions.
pub fn bench_cli(a: BenchAuditArgs) -> Result<()> {
    crate::bench::check_sizes(
        &[("--sims", a.sims as u64, 1), ("--steps", a.steps as u64, 1)],
        ("--steps", a.steps as u64),
        ("--sims", a.sims as u64),
        // simulate's chunks: at most 16 simulations in memory at once.
        (
            "--sims",
            (a.sims as u64).min(crate::model::bounds::SIMS_IN_FLIGHT),
        ),
        Some(("--repeat", a.repeat)),
    )?;
    keep_freed_memory();
    // Without --dir, a temporary directory removed when the benchmark ends, also on an
    // error.
    let scratch = match &a.dir {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("swarmtrace-bench-audit-")
                .tempdir()?,
        ),
    };
    let dir = a
        .dir
        .clone()
        .unwrap_or_else(|| scratch.as_ref().expect("made above").path().to_path_buf());
    // The directory receives `<task>.parquet` for each task: a directory holding anything
    // else is refused.
    crate::store::check_output_dir(
        &dir,
        &[],
        None,
        &[],
        "a bench audit directory (only <task>.parquet files)",
        |d| {
            crate::store::output::entries(d).is_ok_and(|names| {
                names.iter().all(|n| {
                    Task::ALL
                        .iter()
                        .any(|t| n.to_string_lossy() == format!("{}.parquet", t.name()))
                })
            })
        },
    )?;
    std::fs::create_dir_all(&dir)?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load = load.split_whitespace().next().unwrap_or("?").to_string();
    crate::outln!(
        "bench audit: {cpu}, {} cores, load average {load}; audit is single-threaded (one core); {} sims × {} steps per task; best of {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        a.sims,
        a.steps,
        a.repeat
    );
    for task in Task::ALL {
        let path = dir.join(format!("{}.parquet", task.name()));
        let cfg = crate::sim::simulate::SimulateConfig {
            task,
            genome: Genome::random(task, 1),
            genome_spec: "random:1".into(),
            sims: a.sims,
            seed: 7,
            steps: a.steps,
            setting: crate::model::setting::Setting::default(),
        };
        let sim = crate::sim::simulate::run(&cfg, &path)?;
        let opts = AuditOptions::default();
        let mut best = f64::INFINITY;
        let mut best_cpu = f64::INFINITY;
        let mut steps = 0;
        for _ in 0..a.repeat.max(1) {
            let (t0, c0) = (Instant::now(), thread_cpu_seconds());
            let r = audit_file(&path, &opts);
            let s = t0.elapsed().as_secs_f64();
            best_cpu = best_cpu.min(thread_cpu_seconds() - c0);
            if !r.ok() {
                bail!("the benchmark trace fails its audit: {}", r.findings[0]);
            }
            steps = r.robot_steps;
            best = best.min(s);
        }
        crate::outln!(
            "{:<17} {} robot-steps ({} rows × {} columns, {:.1} MB zstd): wall {:.3} s = {:.2} M robot-steps/s; CPU {:.3} s = {:.2} M robot-steps/s",
            task.name(),
            steps,
            sim.rows,
            schema(task).fields().len(),
            sim.bytes as f64 / 1e6,
            best,
            steps as f64 / best / 1e6,
            best_cpu,
            steps as f64 / best_cpu / 1e6
        );
        if a.dir.is_none() {
            let _ = std::fs::remove_file(&path);
        }
    }
    if a.dir.is_none() {
        let _ = std::fs::remove_dir(&dir);
    }
    Ok(())
}
