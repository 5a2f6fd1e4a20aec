//! `swarmtrace bench explore RUN_DIR`: the explorer of a real run, timed by stage (reading,
//! maps, paths, page), with its conditions: the run's size (generations, population,
//! archive, simulations and steps), the threads, the machine and its load.

use std::time::Instant;

use anyhow::Result;

use crate::explore::{Resimulate, page, traj::Source};

/// Arguments of `swarmtrace bench explore`.
#[derive(Debug, clap::Args)]
pub struct BenchExploreArgs {
    /// The run directory to explore (e.g. a paper-scale run: 250 generations, population
    /// 200, archive 500).
    pub run_dir: std::path::PathBuf,
    /// As `explore --resimulate`: N fittest and N most novel of each generation without
    /// kept traces, or `all`.
    #[arg(long, default_value_t = 1)]
    pub resimulate: u32,
}

/// `swarmtrace bench explore`.
pub fn run(a: BenchExploreArgs) -> Result<()> {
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
    let t0 = Instant::now();
    let run = crate::explore::load::read_run(&a.run_dir)?;
    let t_read = t0.elapsed();
    let t1 = Instant::now();
    let maps = crate::explore::maps(&run);
    let t_maps = t1.elapsed();
    let t2 = Instant::now();
    let paths = crate::explore::paths(&run, Resimulate::Top(a.resimulate))?;
    let t_paths = t2.elapsed();
    let archive = maps.iter().map(|m| m.archive.len()).max().unwrap_or(0);
    let pop = run.generations.first().map_or(0, |g| g.pop.len());
    let spec = run.spec.clone();
    let count = |s: Source| paths.values().filter(|p| p.source == s).count();
    let (recorded, resimulated) = (count(Source::Recorded), count(Source::Resimulated));
    let t3 = Instant::now();
    let v = crate::explore::RunView { run, maps, paths };
    let html = page::page(
        &crate::explore::run_label(&v.run),
        std::slice::from_ref(&v),
        None,
    );
    let dir = tempfile::tempdir()?;
    crate::store::write_atomic(&dir.path().join("index.html"), html.as_bytes())?;
    let t_page = t3.elapsed();
    let total = t0.elapsed();
    crate::outln!(
        "bench explore: {cpu}, {} threads, load average {load}; {} ({} / {} / run {}): {} generations, population {pop}, archive up to {archive}, {} sims × {} steps; --resimulate {}",
        rayon::current_num_threads(),
        a.run_dir.display(),
        spec.task.name(),
        spec.treatment.name,
        spec.run,
        v.maps.len(),
        spec.evaluation.sims,
        spec.evaluation.steps,
        a.resimulate
    );
    crate::outln!(
        "  read {:.2} s, maps (MDS + Procrustes) {:.2} s, paths {:.2} s ({recorded} recorded, {resimulated} re-simulated), page {:.2} s",
        t_read.as_secs_f64(),
        t_maps.as_secs_f64(),
        t_paths.as_secs_f64(),
        t_page.as_secs_f64()
    );
    crate::outln!(
        "  explorer: {:.1} s in all, index.html {:.1} MB; peak RSS {} MB",
        total.as_secs_f64(),
        html.len() as f64 / 1e6,
        crate::bench::peak_rss_kb().map_or_else(|| "?".into(), |k| (k / 1024).to_string())
    );
    Ok(())
}
