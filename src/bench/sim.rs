//! `swarmtrace bench sim`: throughput of the simulator and the trace writer.
//!
//! Figures are robot-steps per second, measured in this process against each other, with
//! the conditions printed alongside (threads, steps, genome shape). The in-memory figures
//! are set against a plain scalar loop of the same work ([`crate::bench::plain`]), run
//! here on the same simulations: their ratio of per-core rates is printed.

use std::time::Instant;

use anyhow::Result;
use rayon::prelude::*;

use crate::controller::genome::{Genome, LinkGene, NodeGene, NodeKind};
use crate::controller::network::Network;
use crate::model::task::Task;
use crate::rng::{Purpose, stream};
use crate::sim::simulate::{SimulateConfig, condition_seed};
use crate::sim::{simulate_network, simulate_networks};
use crate::trace::{TraceBatch, TraceWriter};
use parquet::file::properties::{WriterProperties, WriterPropertiesBuilder};
use parquet::schema::types::ColumnPath;

/// Arguments of `swarmtrace bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Simulations per measurement.
    #[arg(long, default_value_t = 16)]
    pub sims: u32,
    /// Steps per simulation.
    #[arg(long, default_value_t = crate::model::world::DEFAULT_STEPS)]
    pub steps: u32,
    /// Only this task (default: both).
    #[arg(long, value_parser = crate::bench::task_parser())]
    pub task: Option<Task>,
    /// Only this genome shape (default: both).
    #[arg(long, value_parser = ["initial", "grown"])]
    pub genome: Option<String>,
    /// Skip the Parquet-writing figures.
    #[arg(long)]
    pub no_parquet: bool,
    /// Runs per figure; the fastest is reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Also compare trace encodings (dictionary, byte-stream-split, ZSTD levels).
    #[arg(long)]
    pub encodings: bool,
    /// Simulate in the setting of this pipeline file (default: the original setting);
    /// e.g. pipelines/paper/resource-sharing.toml for the paper's ray sensors.
    #[arg(long, value_name = "PIPELINE.toml")]
    pub setting: Option<std::path::PathBuf>,
    /// Also time the ray belts alone: the analytic readings against 1 cm marching.
    #[arg(long)]
    pub rays: bool,
    /// Also time whole simulations with ray culling off and on, alternated in this process
    /// (same readings; give a ray setting, e.g. --setting pipelines/paper/resource-sharing.toml).
    #[arg(long)]
    pub culling: bool,
}

/// `bench sim --culling`: the in-memory simulation rate of one thread with every ray against
/// every target (off) and with culled belts (on), `repeat` rounds alternated, best of each,
/// and the fitness of both (which must agree to the bit).
fn bench_culling(task: Task, setting: &crate::model::setting::Setting, a: &BenchArgs) {
    let grown = grown_genome(task, 1, 10, 2);
    let net = Network::new(&grown);
    let rs = a.sims as u64 * a.steps as u64 * task.robots() as u64;
    let run = || {
        let mut bs = vec![TraceBatch::with_capacity(task, a.steps as usize * task.robots()); 1];
        let mut fit = Vec::new();
        for k in 0..a.sims {
            bs[0].clear();
            simulate_networks(
                task,
                setting,
                &net,
                &[condition_seed(9, k)],
                a.steps,
                &[(0, k)],
                &mut bs,
            );
            fit.push(crate::sim::fitness::fitness(task, &bs[0]).to_bits());
        }
        fit
    };
    let (mut off, mut on) = (f64::INFINITY, f64::INFINITY);
    let (mut f_off, mut f_on) = (Vec::new(), Vec::new());
    for _ in 0..a.repeat.max(1) {
        for cull in [false, true] {
            crate::sim::sensors::set_ray_culling(cull);
            let t = Instant::now();
            let f = std::hint::black_box(run());
            let dt = t.elapsed().as_secs_f64();
            if cull {
                on = on.min(dt);
                f_on = f;
            } else {
                off = off.min(dt);
                f_off = f;
            }
        }
    }
    crate::sim::sensors::set_ray_culling(true);
    crate::outln!(
        "{task}: grown genome, in memory, 1 thread, {} sims x {} steps, best of {} alternated: culling off {:.3} M robot-steps/s, on {:.3} M robot-steps/s: {:.2}x; fitness {}",
        a.sims,
        a.steps,
        a.repeat.max(1),
        rs as f64 / off / 1e6,
        rs as f64 / on / 1e6,
        off / on,
        if f_off == f_on {
            "identical"
        } else {
            "DIFFERS"
        }
    );
}

/// Times the ray belts of the `rays` sensor model on random placements: every robot belt
/// (16 rays) against one robot disc and every station belt (24 rays) against the station,
/// analytic against marching, one thread; checks both give the same readings.
fn bench_rays(repeat: u32) {
    use crate::model::geometry::{Point, Rotation, Vector, norm2, rotation};
    use crate::sim::rays::{Belt, belt_sectors, first_in_disc, march};
    let mut rng = stream(5, Purpose::InitialConditions, &[7]);
    // (robot centre, heading, the other robot's centre)
    let worlds: Vec<(Point, Rotation, Point)> = (0..20_000)
        .map(|_| {
            let c = Point::new(rng.uniform(0.5, 2.5), rng.uniform(0.5, 2.5));
            let a = rng.uniform(0.0, std::f64::consts::TAU);
            let o = c + Vector::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3));
            (c, rotation(a), o)
        })
        .collect();
    let robot = Belt::new(
        16,
        crate::model::world::RADIUS,
        crate::model::world::ROBOT_RANGE,
    );
    let station = Belt::new(
        24,
        crate::model::world::RAY_STATION_START,
        crate::model::world::STATION_RANGE,
    );
    let st = crate::model::world::STATION;
    let r = crate::model::world::RAY_STATION_RADIUS;
    let run = |analytic: bool| {
        let mut sum = 0.0;
        for (c, h, o) in &worlds {
            let (c, o) = (*c, *o);
            let mut a = [0.0; 8];
            let mut b = [0.0; 8];
            if analytic {
                belt_sectors(&robot, c, h, &mut a, |s, u| {
                    first_in_disc(s, u, o, crate::model::world::RADIUS, robot.samples)
                });
                belt_sectors(&station, c, h, &mut b, |s, u| {
                    first_in_disc(s, u, st, r, station.samples)
                });
            } else {
                let rr = crate::model::world::RADIUS * crate::model::world::RADIUS;
                belt_sectors(&robot, c, h, &mut a, |s, u| {
                    march(s, u, robot.samples, |p| norm2(&(p - o)) <= rr)
                });
                belt_sectors(&station, c, h, &mut b, |s, u| {
                    march(s, u, station.samples, |p| norm2(&(p - st)) <= r * r)
                });
            }
            sum += a.iter().sum::<f64>() + b.iter().sum::<f64>();
        }
        sum
    };
    let time = |analytic: bool| {
        let mut best = f64::INFINITY;
        let mut sum = 0.0;
        for _ in 0..repeat.max(1) {
            let t = Instant::now();
            sum = std::hint::black_box(run(analytic));
            best = best.min(t.elapsed().as_secs_f64());
        }
        (best, sum)
    };
    let (ta, sa) = time(true);
    let (tm, sm) = time(false);
    let belts = 2.0 * worlds.len() as f64;
    crate::outln!(
        "
ray belts ({} placements x (16-ray robot belt + 24-ray station belt), 1 thread, best of {repeat}):",
        worlds.len()
    );
    crate::outln!("  analytic  {:>8.3} M belts/s", belts / ta / 1e6);
    crate::outln!(
        "  marching  {:>8.3} M belts/s (1 cm steps)",
        belts / tm / 1e6
    );
    crate::outln!(
        "  analytic / marching: {:.1}x; sum of readings {sa:.6} vs {sm:.6} ({})",
        tm / ta,
        if (sa - sm).abs() < 1e-9 {
            "same"
        } else {
            "DIFFER"
        }
    );
}

/// A ZSTD compression of level `l`.
fn zstd(l: i32) -> parquet::basic::Compression {
    use parquet::basic::{Compression, ZstdLevel};
    Compression::ZSTD(ZstdLevel::try_new(l).expect("zstd level"))
}

/// The writer's defaults, with the trace's `created_by` and no row-group row limit.
fn base_properties() -> WriterPropertiesBuilder {
    WriterProperties::builder()
        .set_created_by(crate::trace::created_by())
        .set_max_row_group_row_count(None)
}

/// The float columns of the task's trace schema.
fn float_columns(task: Task) -> Vec<ColumnPath> {
    crate::trace::schema(task)
        .fields()
        .iter()
        .filter(|f| matches!(f.data_type(), arrow_schema::DataType::Float32))
        .map(|f| ColumnPath::from(f.name().as_str()))
        .collect()
}

/// `b` with every float column's dictionary `dict` and, when given, its encoding `enc`.
fn per_float(
    mut b: WriterPropertiesBuilder,
    floats: &[ColumnPath],
    dict: bool,
    enc: Option<parquet::basic::Encoding>,
) -> WriterPropertiesBuilder {
    for c in floats {
        b = b.set_column_dictionary_enabled(c.clone(), dict);
        if let Some(e) = enc {
            b = b.set_column_encoding(c.clone(), e);
        }
    }
    b
}

/// The encoding variants compared by `bench --encodings`: [`toward_chosen_variants`],
/// [`chosen_variants`], then [`split_variants`].
fn encoding_variants(task: Task) -> Vec<(&'static str, WriterProperties)> {
    let floats = float_columns(task);
    let mut v = toward_chosen_variants(task, &floats);
    v.extend(chosen_variants(task, &floats));
    v.extend(split_variants(&floats));
    v
}

/// The writer's defaults, then the steps from them to the chosen trace properties.
fn toward_chosen_variants(
    task: Task,
    floats: &[ColumnPath],
) -> Vec<(&'static str, WriterProperties)> {
    use parquet::basic::Encoding;
    vec![
        (
            "defaults (dictionary everywhere), zstd 1",
            base_properties().set_compression(zstd(1)).build(),
        ),
        (
            "floats PLAIN, no dictionary, zstd 1",
            per_float(
                base_properties().set_compression(zstd(1)),
                floats,
                false,
                Some(Encoding::PLAIN),
            )
            .build(),
        ),
        (
            "floats PLAIN, no dictionary, stats on ids only, ids dictionary, zstd 1",
            chosen_with(task, |mut b| {
                for id in crate::trace::ID_COLUMNS {
                    b = b
                        .set_column_dictionary_enabled(ColumnPath::from(id), true)
                        .set_column_encoding(ColumnPath::from(id), Encoding::PLAIN);
                }
                b
            }),
        ),
        (
            "as above, ids DELTA_BINARY_PACKED, no dictionary (chosen)",
            crate::trace::writer_properties(task, Vec::new()),
        ),
    ]
}

/// The chosen trace properties with one change each.
fn chosen_variants(task: Task, floats: &[ColumnPath]) -> Vec<(&'static str, WriterProperties)> {
    use parquet::basic::{Compression, Encoding};
    vec![
        (
            "as chosen, zstd 3",
            chosen_with(task, |b| b.set_compression(zstd(3))),
        ),
        (
            "as chosen, floats BYTE_STREAM_SPLIT",
            chosen_with(task, |mut b| {
                for c in floats {
                    b = b.set_column_encoding(c.clone(), Encoding::BYTE_STREAM_SPLIT);
                }
                b
            }),
        ),
        (
            "as chosen, data pages of 4096 rows",
            chosen_with(task, |b| b.set_data_page_row_count_limit(4096)),
        ),
        (
            "as chosen, LZ4_RAW",
            chosen_with(task, |b| b.set_compression(Compression::LZ4_RAW)),
        ),
        (
            "as chosen, SNAPPY",
            chosen_with(task, |b| b.set_compression(Compression::SNAPPY)),
        ),
        (
            "as chosen, uncompressed",
            chosen_with(task, |b| b.set_compression(Compression::UNCOMPRESSED)),
        ),
    ]
}

/// The writer's defaults with the floats BYTE_STREAM_SPLIT (no dictionary), under
/// several compressions.
fn split_variants(floats: &[ColumnPath]) -> Vec<(&'static str, WriterProperties)> {
    use parquet::basic::{Compression, Encoding};
    use parquet::file::properties::EnabledStatistics;
    let split = |b| per_float(b, floats, false, Some(Encoding::BYTE_STREAM_SPLIT)).build();
    vec![
        (
            "floats BYTE_STREAM_SPLIT, zstd 1",
            split(base_properties().set_compression(zstd(1))),
        ),
        (
            "floats BYTE_STREAM_SPLIT, zstd 3",
            split(base_properties().set_compression(zstd(3))),
        ),
        (
            "floats BYTE_STREAM_SPLIT, zstd 1, no statistics",
            split(
                base_properties()
                    .set_compression(zstd(1))
                    .set_statistics_enabled(EnabledStatistics::None),
            ),
        ),
        (
            "floats BYTE_STREAM_SPLIT, uncompressed",
            split(base_properties().set_compression(Compression::UNCOMPRESSED)),
        ),
    ]
}

/// The chosen trace properties with one change.
fn chosen_with(
    task: Task,
    change: impl FnOnce(WriterPropertiesBuilder) -> WriterPropertiesBuilder,
) -> WriterProperties {
    change(crate::trace::writer_properties(task, Vec::new()).into_builder()).build()
}

/// Encodes the same simulated batches with each variant on one thread (best of
/// `repeat`); prints rows/s of encoding alone and bytes per row.
fn encodings(
    task: Task,
    setting: &crate::model::setting::Setting,
    sims: u32,
    steps: u32,
    repeat: u32,
    dir: &std::path::Path,
) -> Result<()> {
    let net = Network::new(&Genome::random(task, 1));
    let batches: Vec<TraceBatch> = (0..sims)
        .into_par_iter()
        .map(|k| {
            let mut b = TraceBatch::with_capacity(task, steps as usize * task.robots());
            simulate_network(
                task,
                setting,
                &net,
                condition_seed(9, k),
                steps,
                (0, k),
                &mut b,
            );
            b
        })
        .collect();
    let rows: usize = batches.iter().map(TraceBatch::len).sum();
    let pool1 = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    crate::outln!(
        "\n{task}: encodings, {rows} rows, 1 thread, best of {repeat} (encoding and writing only)"
    );
    crate::outln!(
        "  {:<64} {:>7.3} M rows/s",
        "(copying the batches, subtracted from nothing)",
        {
            let t = Instant::now();
            let c = std::hint::black_box(batches.clone());
            let r = rows as f64 / t.elapsed().as_secs_f64() / 1e6;
            drop(c);
            r
        }
    );
    for (name, props) in encoding_variants(task) {
        let path = dir.join("enc.parquet");
        let (mut secs, mut cpu, mut bytes) = (f64::INFINITY, f64::INFINITY, 0);
        for _ in 0..repeat.max(1) {
            let copies = batches.clone();
            let (t, c) = (Instant::now(), process_cpu_seconds());
            bytes = pool1.install(|| -> Result<u64> {
                let mut w = TraceWriter::create_with(
                    &path,
                    task,
                    &serde_json::json!({"task": task.name()}),
                    props.clone(),
                )?;
                for b in copies {
                    w.write(b)?;
                }
                Ok(w.finish()?)
            })?;
            secs = secs.min(t.elapsed().as_secs_f64());
            cpu = cpu.min(process_cpu_seconds() - c);
        }
        crate::outln!(
            "  {name:<64} {:>6.2} M rows/s wall {:>6.2} M per CPU-s {:>6.2} bytes/row",
            rows as f64 / secs / 1e6,
            rows as f64 / cpu / 1e6,
            bytes as f64 / rows as f64
        );
    }
    Ok(())
}

/// A grown genome: the initial genome plus `hidden` hidden nodes, each fed by
/// `fan_in` inputs and feeding every output, one self link each and a few recurrent links
/// from outputs back to hidden nodes. With hidden = 10 this is about 100 extra links.
pub fn grown_genome(task: Task, seed: u64, hidden: u32, fan_in: u32) -> Genome {
    let mut g = Genome::random(task, seed);
    let mut rng = stream(seed, Purpose::Reproduction, &[u64::MAX]);
    let n_in = task.n_inputs() as u32;
    let mut innov = g.links.iter().map(|l| l.innovation).max().unwrap_or(0) + 1;
    let mut link = |g: &mut Genome, source: u32, target: u32, w: f64| {
        g.links.push(LinkGene {
            innovation: innov,
            source,
            target,
            weight: w,
            enabled: true,
        });
        innov += 1;
    };
    for h in 0..hidden {
        let id = n_in + 3 + h;
        g.nodes.push(NodeGene {
            id,
            kind: NodeKind::Hidden,
            bias: rng.uniform(-1.0, 1.0),
            activation: None,
        });
        for k in 0..fan_in {
            let src = (h * 7 + k * 3) % n_in;
            link(&mut g, src, id, rng.uniform(-1.0, 1.0));
        }
        for o in 0..3 {
            link(&mut g, id, n_in + o, rng.uniform(-1.0, 1.0));
        }
        link(&mut g, id, id, rng.uniform(-1.0, 1.0));
        if h % 3 == 0 {
            link(&mut g, n_in + (h % 3), id, rng.uniform(-1.0, 1.0));
        }
    }
    g
}

/// CPU time of this process (all threads), seconds.
pub fn process_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Runs `f` `repeat` times, prints robot-steps per second of the shortest wall time and
/// of the least process CPU time (the CPU figure is the per-core rate; the best of
/// several runs is robust to other load on a shared machine), and returns both rates
/// (wall, CPU).
fn measure(label: &str, robot_steps: u64, repeat: u32, mut f: impl FnMut()) -> (f64, f64) {
    let mut best = (f64::INFINITY, f64::INFINITY);
    for _ in 0..repeat.max(1) {
        let (t, c) = (Instant::now(), process_cpu_seconds());
        f();
        let (s, cpu) = (t.elapsed().as_secs_f64(), process_cpu_seconds() - c);
        best = (best.0.min(s), best.1.min(cpu));
    }
    let (s, cpu) = best;
    let rate = robot_steps as f64 / s;
    crate::outln!(
        "{label:<46} {:>7.3} M robot-steps/s wall ({s:.3} s), {:>7.3} M per CPU-second",
        rate / 1e6,
        robot_steps as f64 / cpu / 1e6
    );
    (rate, robot_steps as f64 / cpu)
}

/// Simulations per group in the in-memory figures: the paper's simulations per individual,
/// which evolution runs together.
const GROUP: u32 = 10;

/// What every figure of one task is measured under: the task, the setting, the options
/// and the threads available.
#[derive(Clone, Copy)]
struct Conditions<'a> {
    task: Task,
    setting: &'a crate::model::setting::Setting,
    a: &'a BenchArgs,
    threads: usize,
}

/// The genomes of one task's figures, by name: the initial and the grown genome, or only
/// the one `--genome` names.
fn chosen_genomes<'g>(
    a: &BenchArgs,
    initial: &'g Genome,
    grown: &'g Genome,
) -> Vec<(&'static str, &'g Genome)> {
    [("initial", initial), ("grown", grown)]
        .into_iter()
        .filter(|(name, _)| a.genome.as_deref().is_none_or(|only| only == *name))
        .collect()
}

/// Runs the benchmark and prints its figures.
pub fn run(a: BenchArgs) -> Result<()> {
    // Each figure's simulations are held in memory (one batch per simulation).
    crate::bench::check_sizes(
        &[("--sims", a.sims as u64, 1), ("--steps", a.steps as u64, 1)],
        ("--steps", a.steps as u64),
        ("--sims", a.sims as u64),
        ("--sims", a.sims as u64),
        Some(("--repeat", a.repeat)),
    )?;
    let tasks: Vec<Task> = match a.task {
        Some(t) => vec![t],
        None => Task::ALL.to_vec(),
    };
    let threads = rayon::current_num_threads();
    let setting = match &a.setting {
        Some(p) => crate::pipeline::Pipeline::read(p)?.setting,
        None => crate::model::setting::Setting::default(),
    };
    crate::outln!(
        "swarmtrace bench: {} sims x {} steps per figure, best of {}; in memory in groups of {GROUP} simulations run together; rayon threads available: {threads}; setting {}",
        a.sims,
        a.steps,
        a.repeat,
        match &a.setting {
            Some(p) => format!("of {} ({})", p.display(), serde_json::to_string(&setting)?),
            None => "original (default)".into(),
        }
    );
    if a.rays {
        bench_rays(a.repeat);
    }
    if a.culling {
        crate::outln!();
        for &task in &tasks {
            bench_culling(task, &setting, &a);
        }
    }
    for task in tasks {
        let initial = Genome::random(task, 1);
        let grown = grown_genome(task, 1, 10, 2);
        crate::outln!(
            "\n{task}: {} robots; initial genome {} links, grown genome {} hidden / {} links",
            task.robots(),
            initial.links.len(),
            grown.nodes.len() - task.n_inputs() - 3,
            grown.links.len()
        );
        let c = Conditions {
            task,
            setting: &setting,
            a: &a,
            threads,
        };
        let genomes = chosen_genomes(&a, &initial, &grown);
        for &(name, g) in &genomes {
            in_memory_figures(&c, name, g);
        }
        if a.no_parquet {
            continue;
        }
        parquet_figures(&c, &genomes)?;
    }
    Ok(())
}

/// The in-memory figures of one genome: its simulations in groups of [`GROUP`] on one
/// thread and on all, then the plain scalar loop of the same simulations on one thread,
/// each with its ratio.
fn in_memory_figures(c: &Conditions, name: &str, g: &Genome) {
    let Conditions {
        task,
        setting,
        a,
        threads,
    } = *c;
    let rs = a.sims as u64 * a.steps as u64 * task.robots() as u64;
    let net = Network::new(g);
    // Simulations run in groups of GROUP, as evolution runs an individual's
    // (`simulate_networks`), each worker recording into reused batches (cleared,
    // so their buffers are not freed and faulted in again for every group).
    let groups: Vec<(u32, u32)> = (0..a.sims)
        .step_by(GROUP as usize)
        .map(|s| (s, (s + GROUP).min(a.sims)))
        .collect();
    let fresh =
        || vec![TraceBatch::with_capacity(task, a.steps as usize * task.robots()); GROUP as usize];
    let one = |bs: &mut Vec<TraceBatch>, &(s, e): &(u32, u32)| {
        let bs = &mut bs[..(e - s) as usize];
        bs.iter_mut().for_each(TraceBatch::clear);
        let seeds: Vec<u64> = (s..e).map(|k| condition_seed(9, k)).collect();
        let ids: Vec<(u32, u32)> = (s..e).map(|k| (0, k)).collect();
        simulate_networks(task, setting, &net, &seeds, a.steps, &ids, bs);
        for b in bs.iter() {
            std::hint::black_box(crate::sim::fitness::fitness(task, b));
        }
    };
    let r1 = measure(
        &format!("{name}: in memory, 1 thread"),
        rs,
        a.repeat,
        || {
            let mut bs = fresh();
            groups.iter().for_each(|g| one(&mut bs, g))
        },
    );
    let rn = measure(
        &format!("{name}: in memory, {threads} threads"),
        rs,
        a.repeat,
        || groups.par_iter().for_each_init(fresh, one),
    );
    crate::outln!(
        "{name}: parallel speed-up {:.2}x on {threads} threads",
        rn.0 / r1.0
    );
    // The baseline: the same simulations by the plain scalar loop, which records
    // nothing (see crate::bench::plain).
    let plain = crate::bench::plain::PlainNet::new(g);
    let p1 = measure(
        &format!("{name}: plain scalar loop, 1 thread"),
        rs,
        a.repeat,
        || {
            for k in 0..a.sims {
                let sim = crate::bench::plain::simulate(
                    task,
                    setting,
                    &plain,
                    condition_seed(9, k),
                    a.steps,
                );
                std::hint::black_box(sim.fitness);
            }
        },
    );
    crate::outln!(
        "{name}: swarmtrace / plain loop = {:.2}x per core (1-thread CPU-second rates; the plain loop records no trace)",
        r1.1 / p1.1
    );
}

/// The Parquet figures of one task, in a temporary directory removed after: the
/// encodings (with `--encodings`), then each genome's [`parquet_figure`].
fn parquet_figures(c: &Conditions, genomes: &[(&str, &Genome)]) -> Result<()> {
    let Conditions {
        task, setting, a, ..
    } = *c;
    let dir = std::env::temp_dir().join(format!("swarmtrace-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    if a.encodings {
        encodings(task, setting, a.sims, a.steps, a.repeat, &dir)?;
    }
    let out = dir.join("bench.parquet");
    for &(name, g) in genomes {
        parquet_figure(c, name, g, &out)?;
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// Recording against the in-memory rate of the same simulations: `simulate` (lock-step
/// groups, encoding overlapped with the next chunk) into `out` and the grouped in-memory
/// loop, alternated `repeat` times on all threads, for one genome.
fn parquet_figure(c: &Conditions, name: &str, g: &Genome, out: &std::path::Path) -> Result<()> {
    let Conditions {
        task,
        setting,
        a,
        threads,
    } = *c;
    let rs = a.sims as u64 * a.steps as u64 * task.robots() as u64;
    let cfg = SimulateConfig {
        task,
        genome: g.clone(),
        genome_spec: format!("bench:{name}"),
        sims: a.sims,
        seed: 9,
        steps: a.steps,
        setting: *setting,
    };
    let net = Network::new(g);
    let in_memory = || {
        let groups: Vec<(u32, u32)> = (0..a.sims)
            .step_by(GROUP as usize)
            .map(|s| (s, (s + GROUP).min(a.sims)))
            .collect();
        groups.par_iter().for_each(|&(s, e)| {
            let mut bs = vec![
                TraceBatch::with_capacity(task, a.steps as usize * task.robots());
                (e - s) as usize
            ];
            let seeds: Vec<u64> = (s..e).map(|k| condition_seed(9, k)).collect();
            let ids: Vec<(u32, u32)> = (s..e).map(|k| (0, k)).collect();
            simulate_networks(task, setting, &net, &seeds, a.steps, &ids, &mut bs);
            for b in &bs {
                std::hint::black_box(crate::sim::fitness::fitness(task, b));
            }
        })
    };
    let (mut mem, mut pq, mut bytes) = (f64::INFINITY, f64::INFINITY, 0);
    for _ in 0..a.repeat.max(1) {
        let t = Instant::now();
        in_memory();
        mem = mem.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        bytes = crate::sim::simulate::run(&cfg, out)?.bytes;
        pq = pq.min(t.elapsed().as_secs_f64());
    }
    crate::outln!(
        "{name}: in memory {:.3} M robot-steps/s, `simulate` to Parquet {:.3} M robot-steps/s \
         ({threads} threads, best of {} alternated): Parquet / in memory = {:.2}x; \
         {bytes} bytes on disk, {:.2} bytes per robot-step",
        rs as f64 / mem / 1e6,
        rs as f64 / pq / 1e6,
        a.repeat.max(1),
        mem / pq,
        bytes as f64 / rs as f64
    );
    Ok(())
}
