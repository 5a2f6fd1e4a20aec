//! `swarmtrace bench characterise`: throughput of the characterisation and distance stages.
//!
//! Figures: robot-steps per second of each measure on in-memory batches (the evolution
//! loop's path) and through the `characterise` command from a Parquet trace (decoding,
//! hashing the file and writing the output included), on one thread and on all; the
//! decoding alone as the ceiling; and the time of a 200 × 700 distance matrix of each kind.
//! The conditions are printed alongside.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use crate::characterise::batch::{CharacteriseConfig, TraceInput, run as characterise_run};
use crate::characterise::io::{ProjectedTrace, measure_columns};
use crate::characterise::{
    AverageStateParams, BitSeq, Canonical, HammingParams, Measure, SmoothedStateCountParams,
    StateCountParams, StateCounts, hamming_bit_names, merge_partials, sim_partials,
};
use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::distance::{DistanceKind, bits_matrix, state_count_matrix, vector_matrix};
use crate::model::task::Task;
use crate::rng::{Purpose, stream};
use crate::sim::simulate::condition_seed;
use crate::sim::simulate_network;
use crate::trace::{TraceBatch, TraceWriter, created_by};

/// Arguments of `swarmtrace bench characterise`.
#[derive(Debug, clap::Args)]
pub struct BenchCharacteriseArgs {
    /// Individuals in the benchmark trace.
    #[arg(long, default_value_t = 10)]
    pub individuals: u32,
    /// Simulations per individual.
    #[arg(long, default_value_t = 10)]
    pub sims: u32,
    /// Steps per simulation.
    #[arg(long, default_value_t = crate::model::world::DEFAULT_STEPS)]
    pub steps: u32,
    /// Repetitions of each timing (the best is reported).
    #[arg(long, default_value_t = 3)]
    pub reps: u32,
    /// Only this task (default: both).
    #[arg(long, value_parser = crate::bench::task_parser())]
    pub task: Option<Task>,
    /// Matrix rows (population).
    #[arg(long, default_value_t = 200)]
    pub population: u32,
    /// Extra matrix columns (archive).
    #[arg(long, default_value_t = 500)]
    pub archive: u32,
    /// States per synthetic state-count map (at T = 0.01 a map holds at most 99).
    #[arg(long, default_value_t = 99)]
    pub map_states: u32,
    /// Time only a sweep (state-count k=2,3,4 × filter=0.005,0.01,0.02 and average-state
    /// windows=1,5,10,25,50: 14 settings) read once for all settings against one read
    /// per setting, from the Parquet trace.
    #[arg(long)]
    pub sweep: bool,
    /// Time only the smoothed state count at R = 1, 2, 3 at the matrix's scale: simulate
    /// population + archive individuals (random initial genomes; --sims × --steps each,
    /// not timed), then per R the characterisation per individual (counting with level
    /// vectors, merge, smoothing), the smoothed map sizes and the population × (population
    /// + archive) Bray-Curtis matrix of the smoothed maps.
    #[arg(long, conflicts_with = "sweep")]
    pub smoothed: bool,
    /// Time only the distance matrices (no benchmark trace is simulated); the Hamming
    /// sequences are sized for --sims simulations of --steps steps.
    #[arg(long, conflicts_with_all = ["sweep", "smoothed"])]
    pub matrices: bool,
    /// Time only the external measures' costs (`docs/external-measures.md`): the handover
    /// (the traces written for a program that drains them, its output read and checked)
    /// and the numpy average state's whole stage (`pipelines/external/average_state.py`,
    /// run from the repository), each against the built-in average state W = 10 on one
    /// thread, and the same traces written as Parquet for comparison.
    #[arg(long, conflicts_with_all = ["sweep", "smoothed", "matrices"])]
    pub external: bool,
    /// The Python of `--external` (with numpy and pyarrow).
    #[arg(long, default_value = "python3")]
    pub python: String,
}

/// CPU time of the whole process (all threads, user + system), seconds.
fn process_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a pointer to a live timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Wall and CPU time of one measurement, seconds (each the best of the repetitions).
#[derive(Clone, Copy, Debug)]
struct Timing {
    wall: f64,
    cpu: f64,
}

/// Best wall and best CPU time of `reps` runs of `f`. CPU time is what a busy machine
/// does not inflate (other processes' time is not counted).
fn best(reps: u32, mut f: impl FnMut()) -> Timing {
    let mut t = Timing {
        wall: f64::INFINITY,
        cpu: f64::INFINITY,
    };
    for _ in 0..reps.max(1) {
        let (w, c) = (Instant::now(), process_cpu());
        f();
        t.cpu = t.cpu.min(process_cpu() - c);
        t.wall = t.wall.min(w.elapsed().as_secs_f64());
    }
    t
}

fn rate_line(label: &str, robot_steps: u64, t: Timing) {
    crate::outln!(
        "{label:<58} {:>7.2} M robot-steps/s per CPU-second  (wall {:.1} ms: {:.2} M/s)",
        robot_steps as f64 / t.cpu / 1e6,
        t.wall * 1e3,
        robot_steps as f64 / t.wall / 1e6
    );
}

/// Simulates the benchmark population in memory, one batch per simulation.
fn simulate_batches(task: Task, a: &BenchCharacteriseArgs) -> Vec<TraceBatch> {
    use rayon::prelude::*;
    let jobs: Vec<(u32, u32)> = (0..a.individuals)
        .flat_map(|i| (0..a.sims).map(move |k| (i, k)))
        .collect();
    jobs.par_iter()
        .map(|&(i, k)| {
            let net = Network::new(&Genome::random(task, 100 + i as u64));
            let mut b = TraceBatch::with_capacity(task, a.steps as usize * task.robots());
            simulate_network(
                task,
                &crate::model::setting::Setting::default(),
                &net,
                condition_seed(7, k),
                a.steps,
                (i, k),
                &mut b,
            );
            b
        })
        .collect()
}

fn write_trace(
    path: &Path,
    task: Task,
    a: &BenchCharacteriseArgs,
    batches: &[TraceBatch],
) -> Result<u64> {
    let meta = serde_json::json!({
        "task": task.name(),
        "software": created_by(),
        "steps": a.steps,
        "sims": a.sims,
        "robots": task.robots(),
        "bench": "bench-characterise",
    });
    let mut w = TraceWriter::create(path, task, &meta)?;
    for b in batches {
        w.write(b.clone())?;
    }
    Ok(w.finish()?)
}

/// Checks the options: every simulation of the benchmark population is held in memory;
/// the average-state measures use 10 and 50 windows, which must divide the steps; the
/// matrix and the synthetic maps have their bounds.
fn check_args(a: &BenchCharacteriseArgs) -> Result<()> {
    crate::bench::check_sizes(
        &[
            ("--individuals", a.individuals as u64, 1),
            ("--sims", a.sims as u64, 1),
            ("--steps", a.steps as u64, 1),
            ("--population", a.population as u64, 1),
            ("--map-states", a.map_states as u64, 1),
        ],
        ("--steps", a.steps as u64),
        ("--sims", a.sims as u64),
        (
            "--individuals × --sims",
            a.individuals as u64 * a.sims as u64,
        ),
        Some(("--reps", a.reps)),
    )?;
    if !a.steps.is_multiple_of(50) {
        anyhow::bail!(
            "--steps {} must be a multiple of 50 (the benchmark's average-state measures have 10 and 50 windows, which must divide the steps)",
            a.steps
        );
    }
    crate::model::bounds::check_matrix(
        "--population",
        a.population as u64,
        a.population as u64 + a.archive as u64,
    )?;
    crate::model::bounds::check(
        "--map-states",
        a.map_states as u64,
        1 << 20,
        "a synthetic state-count map of more states than a million is not a benchmark of any measure",
    )?;
    Ok(())
}

/// The measures timed on the benchmark trace.
fn bench_measures() -> [Measure; 7] {
    [
        Measure::StateCount(StateCountParams::default()),
        Measure::AverageState(AverageStateParams { windows: 10 }),
        Measure::AverageState(AverageStateParams { windows: 50 }),
        Measure::Domain,
        Measure::SmoothedStateCount(SmoothedStateCountParams::default()),
        Measure::Hamming(HammingParams::default()),
        Measure::Hamming(HammingParams {
            stride: 1,
            ..HammingParams::default()
        }),
    ]
}

/// A measure with its parameters, as the figures name it.
fn label(m: &Measure) -> String {
    match m {
        Measure::StateCount(p) => format!("state-count K={} T={}", p.k, p.filter),
        Measure::SmoothedStateCount(p) => format!(
            "smoothed-state-count K={} T={} R={}",
            p.k, p.filter, p.radius
        ),
        Measure::AverageState(p) => format!("average-state W={}", p.windows),
        Measure::Domain => "domain".to_string(),
        Measure::Hamming(p) => format!("hamming threshold={} stride={}", p.threshold, p.stride),
    }
}

/// Runs the benchmark and prints its figures.
pub fn run(a: BenchCharacteriseArgs) -> Result<()> {
    check_args(&a)?;
    let tasks: Vec<Task> = match a.task {
        Some(t) => vec![t],
        None => Task::ALL.to_vec(),
    };
    let threads = rayon::current_num_threads();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    crate::outln!(
        "swarmtrace bench characterise: {} individuals x {} sims x {} steps per task; best of {} \
         runs; rayon threads available: {threads}; {}",
        a.individuals,
        a.sims,
        a.steps,
        a.reps,
        created_by()
    );
    let dir = std::env::temp_dir().join(format!("swarmtrace-bench-char-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let measures = bench_measures();
    for &task in &tasks {
        if a.smoothed {
            bench_smoothed(&a, task, threads, &one);
            continue;
        }
        if a.matrices {
            bench_matrices(&a, task, threads, &one);
            continue;
        }
        let batches = simulate_batches(task, &a);
        let rs: u64 = batches.iter().map(|b| b.len() as u64).sum();
        if a.external {
            crate::outln!("\n{task}: {} robots, {rs} robot-steps", task.robots());
            super::external::bench_external(
                task,
                a.individuals,
                a.sims,
                a.steps,
                &a.python,
                a.reps,
                &batches,
            )?;
            continue;
        }
        let trace = dir.join(format!("{task}.parquet"));
        let bytes = write_trace(&trace, task, &a, &batches)?;
        let canon = Canonical::for_task(task);
        crate::outln!(
            "\n{task}: {} robots, {rs} robot-steps, canonical vector of {} from {} columns; \
             trace {bytes} bytes, {} row groups",
            task.robots(),
            canon.len(),
            canon.columns().len(),
            batches.len()
        );
        if a.sweep {
            bench_sweep(&a, &trace, task, rs, threads, &one)?;
            continue;
        }
        for m in &measures {
            let s = one.install(|| {
                best(a.reps, || {
                    for b in &batches {
                        std::hint::black_box(sim_partials(b, &canon, m).expect("valid batch"));
                    }
                })
            });
            rate_line(&format!("{}: in memory, 1 thread", label(m)), rs, s);
        }
        for m in &measures[..2] {
            bench_decoding(&a, &trace, task, m, rs, &one)?;
        }
        for m in &measures {
            bench_from_parquet(&a, &trace, &dir, m, rs, threads, &one)?;
        }
        if !a.sweep {
            bench_matrices(&a, task, threads, &one);
        }
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// The decoding of the columns `m` reads from the trace, alone, on one thread: the
/// ceiling of the measure from Parquet.
fn bench_decoding(
    a: &BenchCharacteriseArgs,
    trace: &Path,
    task: Task,
    m: &Measure,
    rs: u64,
    one: &rayon::ThreadPool,
) -> Result<()> {
    let cols = measure_columns(task, m);
    let pt = ProjectedTrace::open(trace, task, &cols)?;
    let s = one.install(|| {
        best(a.reps, || {
            let mut b = TraceBatch::default();
            for g in 0..pt.num_row_groups() {
                pt.read_row_group(g, &mut b).expect("readable trace");
                std::hint::black_box(&b);
            }
        })
    });
    rate_line(
        &format!(
            "{}: decoding the {} columns only, 1 thread",
            label(m),
            cols.len()
        ),
        rs,
        s,
    );
    Ok(())
}

/// Measure `m` streamed from the Parquet trace on one thread and on all, then the whole
/// `characterise` command (into `dir`) on one thread.
fn bench_from_parquet(
    a: &BenchCharacteriseArgs,
    trace: &Path,
    dir: &Path,
    m: &Measure,
    rs: u64,
    threads: usize,
    one: &rayon::ThreadPool,
) -> Result<()> {
    let t = Instant::now();
    let input = TraceInput::open(trace, m)?;
    let open_s = t.elapsed().as_secs_f64();
    let stream = || {
        input
            .for_each(m, |_, c| {
                std::hint::black_box(c);
                Ok(())
            })
            .expect("readable trace")
    };
    let s1 = one.install(|| {
        best(a.reps, || {
            stream();
        })
    });
    rate_line(&format!("{}: from Parquet, 1 thread", label(m)), rs, s1);
    let sn = best(a.reps, || {
        stream();
    });
    rate_line(
        &format!("{}: from Parquet, {threads} threads", label(m)),
        rs,
        sn,
    );
    let cfg = CharacteriseConfig {
        traces: trace.to_path_buf(),
        measure: *m,
        out: dir.join("chars.parquet"),
    };
    let sc = one.install(|| {
        best(a.reps, || {
            characterise_run(&cfg).expect("runs");
        })
    });
    crate::outln!(
        "{:<58} {:>7.1} ms CPU, {:.1} ms wall (open, validate and hash the trace {:.1} ms)",
        format!("{}: whole command, 1 thread", label(m)),
        sc.cpu * 1e3,
        sc.wall * 1e3,
        open_s * 1e3
    );
    Ok(())
}

/// The sweep figures: one read of the trace for 14 settings against 14 reads, and the
/// read + decode part alone (the union of the settings' columns), per CPU-second.
fn bench_sweep(
    a: &BenchCharacteriseArgs,
    trace: &Path,
    task: Task,
    rs: u64,
    threads: usize,
    one: &rayon::ThreadPool,
) -> Result<()> {
    let mut settings = Vec::new();
    for k in [2, 3, 4] {
        for filter in [0.005, 0.01, 0.02] {
            settings.push(Measure::StateCount(StateCountParams {
                k,
                filter,
                ..StateCountParams::default()
            }));
        }
    }
    for windows in [1, 5, 10, 25, 50] {
        settings.push(Measure::AverageState(AverageStateParams { windows }));
    }
    let n = settings.len() as u64;
    let input = TraceInput::open_many(trace, &settings)?;
    let once = || {
        input
            .for_each_many(&settings, |_, _, c| {
                std::hint::black_box(c);
                Ok(())
            })
            .expect("readable trace")
    };
    let singles: Vec<TraceInput> = settings
        .iter()
        .map(|m| TraceInput::open(trace, m))
        .collect::<Result<_, _>>()?;
    let separate = || {
        for (m, input) in settings.iter().zip(&singles) {
            input
                .for_each(m, |_, c| {
                    std::hint::black_box(c);
                    Ok(())
                })
                .expect("readable trace");
        }
    };
    let mut cols: Vec<&'static str> = Vec::new();
    for m in &settings {
        for c in measure_columns(task, m) {
            if !cols.contains(&c) {
                cols.push(c);
            }
        }
    }
    let pt = ProjectedTrace::open(trace, task, &cols)?;
    let read = one.install(|| {
        best(a.reps, || {
            let mut b = TraceBatch::default();
            for g in 0..pt.num_row_groups() {
                pt.read_row_group(g, &mut b).expect("readable trace");
                std::hint::black_box(&b);
            }
        })
    });
    crate::outln!(
        "sweep of {n} settings (state-count k=2,3,4 x filter=0.005,0.01,0.02; average-state \
         windows=1,5,10,25,50); {} columns read",
        cols.len()
    );
    rate_line("setting-free read (read + decode once), 1 thread", rs, read);
    let o1 = one.install(|| {
        best(a.reps, || {
            once();
        })
    });
    let s1 = one.install(|| best(a.reps, separate));
    rate_line("sweep, read once for all settings, 1 thread", rs, o1);
    rate_line(&format!("sweep, {n} separate reads, 1 thread"), rs, s1);
    let on = best(a.reps, || {
        once();
    });
    let sn = best(a.reps, separate);
    rate_line(&format!("sweep, read once, {threads} threads"), rs, on);
    rate_line(
        &format!("sweep, {n} separate reads, {threads} threads"),
        rs,
        sn,
    );
    crate::outln!(
        "  = {:.2} M robot-steps x settings per CPU-second read once ({:.2} separately); \
         read once takes {:.2}x less CPU than {n} reads ({:.2}x less wall on {threads} threads)",
        (rs * n) as f64 / o1.cpu / 1e6,
        (rs * n) as f64 / s1.cpu / 1e6,
        s1.cpu / o1.cpu,
        sn.wall / on.wall
    );
    crate::outln!(
        "  setting-free read = robot-steps of the trace / CPU-seconds of reading and decoding \
         its row groups (the union of the settings' columns) once, on one thread: {:.2} M \
         robot-steps/s per core",
        rs as f64 / read.cpu / 1e6
    );
    Ok(())
}

/// The smoothed state count at R = 1, 2, 3 on population + archive simulated individuals.
fn bench_smoothed(a: &BenchCharacteriseArgs, task: Task, threads: usize, one: &rayon::ThreadPool) {
    use crate::characterise::{Characterisation, SimPartial};
    use rayon::prelude::*;
    let (p, arch) = (a.population as usize, a.archive as usize);
    let canon = Canonical::for_task(task);
    let base = SmoothedStateCountParams::default();
    // One individual's partials at a time (its simulations in memory, then dropped).
    let t = Instant::now();
    let partials: Vec<Vec<SimPartial>> = (0..(p + arch) as u32)
        .into_par_iter()
        .map(|i| {
            let net = Network::new(&Genome::random(task, 100 + i as u64));
            let mut b = TraceBatch::with_capacity(task, a.steps as usize * task.robots());
            let mut out = Vec::new();
            for k in 0..a.sims {
                b.clear();
                simulate_network(
                    task,
                    &crate::model::setting::Setting::default(),
                    &net,
                    condition_seed(7, k),
                    a.steps,
                    (i, k),
                    &mut b,
                );
                out.extend(
                    sim_partials(&b, &canon, &Measure::SmoothedStateCount(base))
                        .expect("valid batch"),
                );
            }
            out
        })
        .collect();
    crate::outln!(
        "{task}: {} individuals x {} sims x {} steps simulated and counted in {:.1} s \
         (not timed below); canonical vector of {}",
        p + arch,
        a.sims,
        a.steps,
        t.elapsed().as_secs_f64(),
        canon.len()
    );
    let batches = simulate_batches(task, a);
    let per_ind = a.individuals.max(1) as f64;
    let rs: u64 = batches.iter().map(|b| b.len() as u64).sum();
    for radius in 1..=3 {
        let m = Measure::SmoothedStateCount(SmoothedStateCountParams { radius, ..base });
        let merge_all = || -> Vec<StateCounts> {
            partials
                .iter()
                .map(|ps| match merge_partials(ps, task, &m) {
                    Characterisation::StateCounts(s) => s,
                    Characterisation::Vector(_) | Characterisation::Bits(_) => {
                        unreachable!("a state map")
                    }
                })
                .collect()
        };
        let maps = merge_all();
        let sizes: Vec<usize> = maps.iter().map(|m| m.states.len()).collect();
        let mean = sizes.iter().sum::<usize>() as f64 / sizes.len().max(1) as f64;
        let max = sizes.iter().copied().max().unwrap_or(0);
        let merge = one.install(|| best(a.reps, || drop(std::hint::black_box(merge_all()))));
        let count = one.install(|| {
            best(a.reps, || {
                for b in &batches {
                    std::hint::black_box(sim_partials(b, &canon, &m).expect("valid batch"));
                }
            })
        });
        let s1 = one.install(|| {
            best(a.reps, || {
                drop(std::hint::black_box(state_count_matrix(
                    &maps[..p],
                    &maps[p..],
                )))
            })
        });
        let sn = best(a.reps, || {
            drop(std::hint::black_box(state_count_matrix(
                &maps[..p],
                &maps[p..],
            )))
        });
        crate::outln!(
            "R={radius}: smoothed map mean {mean:.1} states (max {max}); merge + smoothing \
             {:.3} ms per individual (CPU, 1 thread); counting with levels {:.2} ms per \
             individual of {} x {} steps ({:.1} M robot-steps/s per CPU-second); matrix {p} x \
             {}: {:.2} ms on 1 thread (CPU {:.2} ms), {:.2} ms wall on {threads}",
            merge.cpu * 1e3 / (p + arch) as f64,
            count.cpu * 1e3 / per_ind,
            a.sims,
            a.steps,
            rs as f64 / count.cpu / 1e6,
            p + arch,
            s1.wall * 1e3,
            s1.cpu * 1e3,
            sn.wall * 1e3
        );
    }
    let plain: Vec<StateCounts> = partials
        .iter()
        .map(|ps| {
            let sims: Vec<crate::characterise::SimStateCount> = ps
                .iter()
                .filter_map(|s| match s {
                    SimPartial::Levels(l) => Some(l.count.clone()),
                    _ => None,
                })
                .collect();
            crate::characterise::merge_state_counts(&sims, task.robots(), &base.state_count())
        })
        .collect();
    let mean = plain.iter().map(|m| m.states.len()).sum::<usize>() as f64 / plain.len() as f64;
    crate::outln!("  (the unsmoothed maps: mean {mean:.1} states)");
}

/// Wall and CPU time of a distance matrix, on one thread and on all.
struct MatrixTimer<'a> {
    a: &'a BenchCharacteriseArgs,
    threads: usize,
    one: &'a rayon::ThreadPool,
}

impl MatrixTimer<'_> {
    /// Times `f` on one thread and on all and prints its line, named `name`.
    fn report(&self, name: String, f: &(dyn Fn() + Sync)) {
        let s1 = self.one.install(|| best(self.a.reps, f));
        let sn = best(self.a.reps, f);
        let threads = self.threads;
        crate::outln!(
            "{name:<58} {:>7.2} ms on 1 thread (CPU {:.2} ms), {:>6.2} ms wall on {threads}",
            s1.wall * 1e3,
            s1.cpu * 1e3,
            sn.wall * 1e3
        );
    }
}

/// `n` synthetic state maps of `map_states` states each, drawn from a pool of
/// `pool` states; counts uniform.
fn synthetic_maps(
    n: usize,
    map_states: u32,
    pool: u64,
    r: &mut crate::rng::Stream,
) -> Vec<StateCounts> {
    (0..n)
        .map(|_| {
            let mut m = std::collections::BTreeMap::new();
            while m.len() < map_states as usize {
                m.insert(
                    r.below(pool) as u32 * 2_654_435_761u32,
                    r.uniform(0.01, 50.0),
                );
            }
            StateCounts {
                states: m.into_iter().collect(),
            }
        })
        .collect()
}

/// `n` random bit sequences of `len` bits each (the bits past `len` clear).
fn random_bits(n: usize, len: u64, r: &mut crate::rng::Stream) -> Vec<BitSeq> {
    (0..n)
        .map(|_| {
            let mut b = BitSeq::zeros(len);
            for w in b.words.iter_mut() {
                *w = r.next_u64();
            }
            if !len.is_multiple_of(64)
                && let Some(last) = b.words.last_mut()
            {
                *last &= (1u64 << (len % 64)) - 1;
            }
            b
        })
        .collect()
}

/// The time of a population × (population + archive) distance matrix of each kind, on
/// synthetic characterisations.
fn bench_matrices(a: &BenchCharacteriseArgs, task: Task, threads: usize, one: &rayon::ThreadPool) {
    let (p, arch) = (a.population as usize, a.archive as usize);
    let mut r = stream(1, Purpose::Reproduction, &[u64::MAX - 1]);
    // State maps: `map_states` states drawn from a pool of 4 · map_states, so that pairs
    // share about a quarter of their states; counts uniform.
    let pool = 4 * a.map_states as u64;
    let maps = synthetic_maps(p + arch, a.map_states, pool, &mut r);
    let vectors = |len: usize, r: &mut crate::rng::Stream| -> Vec<Vec<f64>> {
        (0..p + arch)
            .map(|_| (0..len).map(|_| r.unit()).collect())
            .collect()
    };
    let as50 = vectors(Canonical::for_task(task).len() * 50, &mut r);
    let dd = vectors(crate::characterise::domain_names(task).len(), &mut r);
    crate::outln!(
        "{task}: distance matrices {p} x {} (population x (population + archive))",
        p + arch
    );
    let timer = MatrixTimer { a, threads, one };
    timer.report(
        format!(
            "bray-curtis, maps of {} states (pool of {pool})",
            a.map_states
        ),
        &|| {
            drop(std::hint::black_box(state_count_matrix(
                &maps[..p],
                &maps[p..],
            )))
        },
    );
    // Worst case: every map holds the same states.
    let same: Vec<StateCounts> = maps
        .iter()
        .map(|m| StateCounts {
            states: m
                .states
                .iter()
                .zip(&maps[0].states)
                .map(|(&(_, v), &(s, _))| (s, v))
                .collect(),
        })
        .collect();
    timer.report(
        format!("bray-curtis, maps of {} states, all shared", a.map_states),
        &|| {
            drop(std::hint::black_box(state_count_matrix(
                &same[..p],
                &same[p..],
            )))
        },
    );
    timer.report(
        format!("manhattan, average-state W=50 ({} values)", as50[0].len()),
        &|| {
            drop(std::hint::black_box(
                vector_matrix(DistanceKind::Manhattan, &as50[..p], &as50[p..]).expect("lengths"),
            ))
        },
    );
    // Hamming: random sequences of the length --sims simulations of --steps steps give
    // (the cost does not depend on the bits).
    for stride in [10u32, 1] {
        bench_hamming(&timer, task, stride, &mut r);
    }
    timer.report(
        format!("euclidean, domain ({} values)", dd[0].len()),
        &|| {
            drop(std::hint::black_box(
                vector_matrix(DistanceKind::Euclidean, &dd[..p], &dd[p..]).expect("lengths"),
            ))
        },
    );
}

/// The Hamming matrix of random sequences of the length `--sims` simulations of
/// `--steps` steps sampled every `stride` steps give, with their sizes.
fn bench_hamming(timer: &MatrixTimer, task: Task, stride: u32, r: &mut crate::rng::Stream) {
    let a = timer.a;
    let (p, arch) = (a.population as usize, a.archive as usize);
    let per_step = hamming_bit_names(task).len() as u64;
    let len =
        a.sims as u64 * (a.steps as u64).div_ceil(stride as u64) * task.robots() as u64 * per_step;
    let seqs = random_bits(p + arch, len, r);
    crate::outln!(
        "hamming stride {stride}: {} sims x {} sampled steps x {} robots x {per_step} bits \
         = {len} bits per individual = {} bytes in the Parquet column ({} hex characters \
         per archive member in state.json); the {} sequences hold {:.1} MB",
        a.sims,
        (a.steps as u64).div_ceil(stride as u64),
        task.robots(),
        len.div_ceil(8),
        2 * len.div_ceil(8),
        p + arch,
        ((p + arch) as u64 * len.div_ceil(8)) as f64 / 1e6
    );
    timer.report(format!("hamming, stride {stride} ({len} bits)"), &|| {
        drop(std::hint::black_box(
            bits_matrix(&seqs[..p], &seqs[p..]).expect("lengths"),
        ))
    });
}
