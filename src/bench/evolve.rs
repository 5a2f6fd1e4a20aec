//! `swarmtrace bench evolve`: one paper-scale generation, timed by stage.

use std::time::Instant;

use anyhow::Result;

use crate::characterise::{Measure, StateCountParams};
use crate::evolve::combine::Combine;
use crate::evolve::neat::{GenomeId, Individual, NeatParams, NeatState};
use crate::evolve::novelty::{Archive, NoveltyParams};
use crate::evolve::spec::{EvaluationParams, KeepTraces, RunSpec, Treatment};
use crate::evolve::{Member, RunState, StageTimes};
use crate::model::task::Task;

/// Arguments of `swarmtrace bench evolve`.
#[derive(Debug, clap::Args)]
pub struct BenchEvolveArgs {
    /// Population size.
    #[arg(long, default_value_t = 200)]
    pub population: u32,
    /// Simulations per individual.
    #[arg(long, default_value_t = 10)]
    pub sims: u32,
    /// Steps per simulation.
    #[arg(long, default_value_t = crate::model::world::DEFAULT_STEPS)]
    pub steps: u32,
    /// The task.
    #[arg(long, value_parser = crate::bench::task_parser(), default_value = "aggregation")]
    pub task: Task,
    /// Simulate in the setting of this pipeline file (default: the original setting);
    /// e.g. pipelines/paper/aggregation.toml for the paper's ray sensors.
    #[arg(long, value_name = "PIPELINE.toml")]
    pub setting: Option<std::path::PathBuf>,
    /// Keep (write) every individual's traces, as `traces = "all"` does, and time the
    /// generation both without and with them.
    #[arg(long)]
    pub keep_traces: bool,
    /// Time the next generation of this run directory instead: its spec (`run.json`) and
    /// its checkpoint (`state.json`: grown genomes, the archive as it stands), so that the
    /// figure is what a real run spends mid-run. The run directory is only read; the
    /// generation is written into a temporary directory. The other options are ignored.
    #[arg(long, value_name = "RUN_DIR")]
    pub from: Option<std::path::PathBuf>,
    /// Time the first generation of this pipeline's own run (run 0 of `--task`, every
    /// parameter from the file), as `evolve` runs it, and print its wall time: the rate
    /// `scripts/replicate.sh --dry-run` estimates from. The other options but `--task`
    /// and `--treatment` are ignored.
    #[arg(long, value_name = "PIPELINE.toml", conflicts_with = "from")]
    pub pipeline: Option<std::path::PathBuf>,
    /// With `--pipeline`: the treatment (default: the pipeline's first).
    #[arg(long, requires = "pipeline")]
    pub treatment: Option<String>,
    /// Time the generation of the grown population once with the blend (before) and once
    /// with each of these combinations (after), and print what each adds: a
    /// comma-separated list of pmcns, progressive-blend, nsga2, nsga2-genotypic, random
    /// (NSGA-II with a parent population of the same size, so its sort is over 2N).
    #[arg(long, value_name = "METHODS", conflicts_with_all = ["from", "pipeline"])]
    pub combine: Option<String>,
}

/// The combination `name` of `--combine` (PMCNS and the progressive blend at percentile
/// 0.5, smoothing 0.5).
fn combine_named(name: &str) -> Result<Combine> {
    use crate::evolve::combine::{Criterion, Diversity, Nsga2Params};
    let c = Criterion {
        percentile: 0.5,
        smoothing: 0.5,
    };
    Ok(match name {
        "blend" => Combine::Blend,
        "pmcns" => Combine::Pmcns(c),
        "progressive-blend" => Combine::ProgressiveBlend(c),
        "nsga2" => Combine::Nsga2(Nsga2Params::default()),
        "nsga2-genotypic" => Combine::Nsga2(Nsga2Params {
            diversity: Some(Diversity::Genotypic),
        }),
        "random" => Combine::Random,
        other => anyhow::bail!(
            "--combine: `{other}`: expected pmcns, progressive-blend, nsga2, nsga2-genotypic or random"
        ),
    })
}

/// NSGA-II's parent population for the benchmark: `pop` again under fresh ids, with
/// objectives spread over [0, 1) (no randomness needed), so that the sort is over 2N.
fn bench_parents(pop: &[Individual], combine: &Combine) -> Vec<crate::evolve::combine::Parent> {
    let n = pop.len() as u32;
    let m = match combine {
        Combine::Nsga2(p) => 2 + p.diversity.is_some() as u32,
        _ => return Vec::new(),
    };
    pop.iter()
        .enumerate()
        .map(|(i, ind)| crate::evolve::combine::Parent {
            id: GenomeId(ind.id.0 + n),
            generation: 0,
            genome: ind.genome.clone(),
            objectives: (0..m)
                .map(|o| ((i as u32 * (37 + 54 * o) + o) % n) as f64 / n as f64)
                .collect(),
        })
        .collect()
}

/// `bench evolve --combine LIST`: the grown population's generation with the blend, then
/// with each combination of the list, each time with its combination stage; the ratios.
fn time_combinations(
    a: &BenchEvolveArgs,
    setting: crate::model::setting::Setting,
    list: &str,
    pop: &[Individual],
) -> Result<()> {
    let methods: Vec<&str> = std::iter::once("blend")
        .chain(list.split(',').map(str::trim))
        .collect();
    let combines: Vec<Combine> = methods
        .iter()
        .map(|m| combine_named(m))
        .collect::<Result<_>>()?;
    let mut walls = Vec::new();
    for (name, combine) in methods.iter().zip(&combines) {
        let mut spec = spec(a, setting, KeepTraces::None);
        spec.treatment.combine = *combine;
        let mut state = initial_state(&spec, pop);
        state.combine.parents = bench_parents(pop, combine);
        let dir = tempfile::Builder::new()
            .prefix("swarmtrace-bench-evolve-combine-")
            .tempdir()?;
        let t = Instant::now();
        let s = crate::evolve::generation(&spec, dir.path(), &mut state)?;
        let wall = t.elapsed().as_secs_f64();
        // The combination stage, and for NSGA-II the larger checkpoint (its parents):
        // its size, since its write time is at the mercy of the shared disk.
        let stage = s.times.combine.as_secs_f64();
        let bytes = std::fs::metadata(dir.path().join("state.json"))?.len();
        crate::outln!(
            "  {name:<18} generation wall {wall:.3} s, combination stage {:.3} ms = {:.3}% of it; checkpoint {:.1} ms, {:.2} MB",
            stage * 1e3,
            stage / wall * 100.0,
            s.times.checkpoint.as_secs_f64() * 1e3,
            bytes as f64 / 1e6
        );
        walls.push((wall, stage));
    }
    let (blend_wall, blend_stage) = walls[0];
    for (name, (wall, stage)) in methods.iter().zip(&walls).skip(1) {
        crate::outln!(
            "{name}: adds {:.3}% of the blend's generation by its combination stage ({:.3} ms vs the blend's {:.3} ms); whole generation {:.3}x the blend's (machine noise included)",
            (stage - blend_stage) / blend_wall * 100.0,
            stage * 1e3,
            blend_stage * 1e3,
            wall / blend_wall
        );
    }
    Ok(())
}

/// `bench evolve --pipeline P`: the first generation of run 0 of the pipeline's run
/// spec for the task, run by `evolve` itself into a temporary directory.
fn from_pipeline(path: &std::path::Path, task: Task, treatment: Option<&str>) -> Result<()> {
    let p = crate::pipeline::Pipeline::read(path)?;
    let treatment = match treatment {
        Some(t) => t.to_string(),
        None => p
            .treatments
            .first()
            .map(|t| t.name.clone())
            .ok_or_else(|| anyhow::anyhow!("{}: no treatments", path.display()))?,
    };
    let mut spec = p
        .run_spec(task, &treatment, 0)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let generations = spec.generations;
    spec.generations = 1;
    let ev = spec.evaluation;
    let robot_steps =
        spec.neat.population as u64 * ev.sims as u64 * ev.steps as u64 * task.robots() as u64;
    let tmp = tempfile::Builder::new()
        .prefix("swarmtrace-bench-evolve-pipeline-")
        .tempdir()?;
    let t = Instant::now();
    crate::evolve::run(&spec, tmp.path(), false, &mut crate::evolve::Quiet)?;
    let wall = t.elapsed().as_secs_f64();
    crate::outln!(
        "bench evolve --pipeline {}: {task} {treatment} run 0, generation 0 of {generations} ({} individuals x {} sims x {} steps, {} post-evaluations), rayon threads {}",
        path.display(),
        spec.neat.population,
        ev.sims,
        ev.steps,
        ev.post_sims,
        rayon::current_num_threads()
    );
    crate::outln!(
        "generation wall {wall:.3} s for {:.1} M robot-steps; whole run at this rate {:.0} s",
        robot_steps as f64 / 1e6,
        wall * generations as f64
    );
    Ok(())
}

/// `bench evolve --from RUN_DIR`: the next generation of a run, from its checkpoint.
fn from_run(dir: &std::path::Path) -> Result<()> {
    use anyhow::Context;
    let rj = dir.join("run.json");
    let text = crate::store::read_text(&rj).with_context(|| rj.display().to_string())?;
    let found: crate::store::layout::RunJson<RunSpec> =
        serde_json::from_str(&text).with_context(|| format!("{}: not a run.json", rj.display()))?;
    let sp = dir.join("state.json");
    let text = crate::store::read_text(&sp).with_context(|| sp.display().to_string())?;
    let mut state: RunState = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a run checkpoint", sp.display()))?;
    let mut spec = found.spec;
    if state.spec_hash != spec.hash() {
        anyhow::bail!("{}: state.json belongs to another run", dir.display());
    }
    // One more generation than the checkpoint holds, whatever the run's length.
    spec.generations = spec.generations.max(state.next_generation + 1);
    state.spec_hash = spec.hash();
    let robot_steps = state.population.len() as u64
        * spec.evaluation.sims as u64
        * spec.evaluation.steps as u64
        * spec.task.robots() as u64;
    crate::outln!(
        "bench evolve --from {}: generation {} of {} {} run {} ({} individuals, archive {}, {} x {} steps), rayon threads {}",
        dir.display(),
        state.next_generation,
        spec.task,
        spec.treatment.name,
        spec.run,
        state.population.len(),
        state.archive.len(),
        spec.evaluation.sims,
        spec.evaluation.steps,
        rayon::current_num_threads()
    );
    let tmp = tempfile::Builder::new()
        .prefix("swarmtrace-bench-evolve-from-")
        .tempdir()?;
    let t = Instant::now();
    let s = crate::evolve::generation(&spec, tmp.path(), &mut state)?;
    let wall = t.elapsed().as_secs_f64();
    report("mid-run generation", &s.times, wall, robot_steps);
    Ok(())
}

fn spec(
    a: &BenchEvolveArgs,
    setting: crate::model::setting::Setting,
    traces: KeepTraces,
) -> RunSpec {
    RunSpec {
        experiment: "bench".into(),
        pipeline_hash: String::new(),
        task: a.task,
        generations: 1,
        treatment: Treatment {
            name: "SC".into(),
            measure: Some(Measure::StateCount(StateCountParams::default())),
            combine: Combine::Blend,
            external: None,
        },
        run: 0,
        seed: 1,
        traces,
        post_traces: KeepTraces::All,
        evaluation: EvaluationParams {
            sims: a.sims,
            steps: a.steps,
            post_sims: 50,
            ..EvaluationParams::default()
        },
        neat: NeatParams {
            population: a.population,
            ..NeatParams::default()
        },
        novelty: NoveltyParams::default(),
        setting,
        software: crate::trace::created_by(),
    }
}

fn report(label: &str, t: &StageTimes, wall: f64, robot_steps: u64) {
    let evaluate = t.evaluate_wall.as_secs_f64();
    let threads = (t.simulate + t.characterise).as_secs_f64().max(1e-9);
    // Split the parallel evaluation's wall time by the threads' time shares.
    let sim_wall = evaluate * t.simulate.as_secs_f64() / threads;
    let char_wall = evaluate * t.characterise.as_secs_f64() / threads;
    let rest = (char_wall + t.distances.as_secs_f64() + t.reproduce.as_secs_f64()) / wall;
    crate::outln!("{label}");
    crate::outln!(
        "  generation wall {wall:.2} s for {:.1} M robot-steps ({:.2} M robot-steps/s)",
        robot_steps as f64 / 1e6,
        robot_steps as f64 / wall / 1e6
    );
    crate::outln!(
        "  simulate     {sim_wall:>7.3} s (share of the evaluation's wall time; thread time {:.2} s)",
        t.simulate.as_secs_f64()
    );
    crate::outln!(
        "  characterise {char_wall:>7.3} s (share; thread time {:.2} s)",
        t.characterise.as_secs_f64()
    );
    crate::outln!("  distances    {:>7.3} s", t.distances.as_secs_f64());
    crate::outln!(
        "  reproduce    {:>7.3} s (novelty, score, archive, NEAT)",
        t.reproduce.as_secs_f64()
    );
    crate::outln!(
        "  post-evaluate{:>7.3} s (50 simulations of the best, traces written)",
        t.post_evaluate.as_secs_f64()
    );
    crate::outln!(
        "  write        {:>7.3} s (artefacts, hashes)",
        t.write.as_secs_f64()
    );
    crate::outln!(
        "  checkpoint   {:>7.3} s (state.json); manifest {:.3} s",
        t.checkpoint.as_secs_f64(),
        t.manifest.as_secs_f64()
    );
    crate::outln!(
        "  characterise + distances + reproduce = {:.1}% of the generation",
        rest * 100.0
    );
}

/// Checks the options: their minimums, then the bounds of the keys of the one-generation
/// pipeline they make, under the options' names.
fn check_args(a: &BenchEvolveArgs) -> Result<()> {
    for (key, v, min) in [
        ("--population", a.population, 2),
        ("--sims", a.sims, 1),
        ("--steps", a.steps, 1),
    ] {
        if v < min {
            anyhow::bail!("{key} must be at least {min} (got {v})");
        }
    }
    // One generation of the pipeline these options make: the bounds of its keys, under
    // the options' names.
    crate::model::bounds::check_evaluation(
        a.population as u64,
        NoveltyParams::default().archive_max as u64,
        a.sims as u64,
        50,
        a.steps as u64,
        7,
    )
    .map_err(|e| {
        let key = match e.key.as_str() {
            "neat.population" => "--population",
            "evaluation.sims" => "--sims",
            "evaluation.steps" => "--steps",
            k => k,
        };
        anyhow::anyhow!(crate::model::bounds::BoundError {
            key: key.into(),
            ..e
        })
    })?;
    Ok(())
}

/// Runs the benchmark.
pub fn run(a: BenchEvolveArgs) -> Result<()> {
    if let Some(dir) = &a.from {
        return from_run(dir);
    }
    if let Some(p) = &a.pipeline {
        return from_pipeline(p, a.task, a.treatment.as_deref());
    }
    check_args(&a)?;
    let setting = match &a.setting {
        Some(p) => crate::pipeline::Pipeline::read(p)?.setting,
        None => crate::model::setting::Setting::default(),
    };
    let task = a.task;
    let robots = task.robots() as u64;
    crate::outln!(
        "bench evolve: one {task} generation, {} individuals x {} sims x {} steps x {robots} robots, state count (K 3, T 0.01), 50 post-evaluations; rayon threads {}; setting {}",
        a.population,
        a.sims,
        a.steps,
        rayon::current_num_threads(),
        match &a.setting {
            Some(p) => format!("of {} ({})", p.display(), serde_json::to_string(&setting)?),
            None => "original (default)".into(),
        }
    );
    let keeps: &[KeepTraces] = if a.keep_traces {
        &[KeepTraces::None, KeepTraces::All]
    } else {
        &[KeepTraces::None]
    };
    let seed_spec = spec(&a, setting, KeepTraces::None);
    let initial = crate::evolve::neat::initial_population(task, &seed_spec.neat, 1, 0);
    let grown: Vec<Individual> = (0..a.population)
        .map(|i| Individual {
            id: GenomeId(i),
            genome: crate::bench::sim::grown_genome(task, i as u64 + 1, 10, 2),
        })
        .collect();
    if let Some(list) = &a.combine {
        crate::outln!(
            "grown genomes (10 hidden nodes), traces not kept: the blend, then each combination"
        );
        return time_combinations(&a, setting, list, &grown);
    }
    for (label, pop) in [
        ("initial population", initial),
        ("grown genomes (10 hidden nodes)", grown),
    ] {
        let mut walls = Vec::new();
        for &keep in keeps {
            walls.push(time_generation(&a, setting, keep, label, &pop)?);
        }
        if let [none, all] = walls[..] {
            crate::outln!(
                "{label}: keeping every trace costs {:.2}x the generation without",
                all / none
            );
        }
    }
    if let Some(kb) = crate::bench::peak_rss_kb() {
        crate::outln!("peak RSS {:.1} MB", kb as f64 / 1024.0);
    }
    Ok(())
}

/// The first state of a run of `spec` whose population is `pop`.
fn initial_state(spec: &RunSpec, pop: &[Individual]) -> RunState {
    RunState {
        spec_hash: spec.hash(),
        next_generation: 0,
        neat: NeatState::new(pop, &spec.neat),
        population: pop
            .iter()
            .map(|i| Member {
                id: i.id,
                genome: i.genome.clone(),
                origin: None,
                parent: None,
                mate: None,
            })
            .collect(),
        archive: Archive::new(),
        combine: crate::evolve::combine::CombineState::default(),
        manifest: Vec::new(),
    }
}

/// Times one generation of population `pop`, keeping traces as `keep` says, in a
/// temporary directory removed after; prints its [`report`] and returns its wall time.
fn time_generation(
    a: &BenchEvolveArgs,
    setting: crate::model::setting::Setting,
    keep: KeepTraces,
    label: &str,
    pop: &[Individual],
) -> Result<f64> {
    let robot_steps = a.population as u64 * a.sims as u64 * a.steps as u64 * a.task.robots() as u64;
    let spec = spec(a, setting, keep);
    let dir = std::env::temp_dir().join(format!("swarmtrace-bench-evolve-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let mut state = initial_state(&spec, pop);
    let t = Instant::now();
    let s = crate::evolve::generation(&spec, &dir, &mut state)?;
    let wall = t.elapsed().as_secs_f64();
    let traces = match keep {
        KeepTraces::None => "traces not kept".to_string(),
        _ => {
            let bytes = std::fs::metadata(dir.join("gen-0000").join("traces.parquet"))
                .map(|m| m.len())
                .unwrap_or(0);
            format!(
                "every trace kept: {bytes} bytes, {:.2} bytes per robot-step",
                bytes as f64 / robot_steps as f64
            )
        }
    };
    report(&format!("{label}, {traces}"), &s.times, wall, robot_steps);
    std::fs::remove_dir_all(&dir)?;
    Ok(wall)
}
