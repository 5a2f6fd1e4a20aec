//! One generation, as the paper's Algorithm runs it (DESIGN sections 7–10), in the order
//! [`generation`] calls its stages:
//!
//! 1–2. simulate the population and characterise its traces ([`simulate_and_characterise`],
//!      one parallel pass: each simulation is characterised as soon as it is done);
//! 3. distances against population and archive ([`distances`]);
//! 4. novelty ([`novelty_of`]) and its combination with fitness ([`combine::decide`]:
//!    the blend, PMCNS, the progressive blend, NSGA-II or the random baseline);
//! 5. the archive update ([`update_archive`]);
//! 6. NEAT's reproduction ([`reproduce`]);
//! 7. the champion's post-evaluation ([`post_evaluate`]);
//! 8. the generation's files ([`super::artefacts::write_generation`]), moved into place;
//! 9. the checkpoint ([`checkpoint`]).
//!
//! Each stage takes what it reads and returns what it makes. Reproduction comes before the
//! checkpoint because the checkpoint (`state.json`) holds the next generation's
//! population: a run killed at any point resumes from the last checkpoint and recomputes
//! the generation that was under way, byte for byte. Every stage draws its randomness from
//! its own seeded stream (conditions, archive, reproduction), so the order of the stages
//! fixes no random draw.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use super::artefacts::{self, GenerationTables};
use super::combine;
use super::evaluate::{Evaluation, evaluate};
use super::neat::{self, GenomeId, Individual, NeatState, Reproduction, SpeciesId};
use super::novelty::{self, Archive};
use super::spec::{Conditions, RunSpec};
use super::{
    EvolveError, GenerationSummary as Summary, ManifestEntry, Member, RunState, StageTimes,
    StoredChar, distance_matrix, generation_conditions, generation_dir, io_err, post_condition,
    stage,
};
use crate::characterise::external::process::{ExternalRun, RunContext};
use crate::characterise::{Characterisation, DistanceKind, ExternalMeasure, Measure};
use crate::controller::genome::Genome;
use crate::model::task::harmonic_mean;
use crate::rng::{Purpose, stream};
use crate::sim::WorldParams;
use crate::trace::{TraceWriter, created_by};

/// The stages' result type.
type Result<T, E = EvolveError> = std::result::Result<T, E>;

/// Evaluates, records and reproduces one generation; on return its directory is in place
/// and `state` (also saved) holds the next generation.
pub(crate) fn generation(spec: &RunSpec, dir: &Path, state: &mut RunState) -> Result<Summary> {
    let g = state.next_generation;
    let mut times = StageTimes::default();
    let out = GenerationDir::create(dir, g)?;
    let population = genomes_of(&state.population);
    // 1–2. Simulate the population and characterise its traces (one parallel pass).
    let t = Instant::now();
    let eval = simulate_and_characterise(spec, g, &population, &out)?;
    times.evaluated(eval.simulate, eval.characterise, t.elapsed());
    let fitness: Vec<f64> = eval.fitness_sims.iter().map(|f| harmonic_mean(f)).collect();
    let chars: Vec<Characterisation> = eval.chars.iter().flatten().cloned().collect();
    // 3–4a. Distances against population and archive; novelty.
    let t = Instant::now();
    let matrix = distances(spec.treatment.distance(), &chars, &state.archive)?;
    let novelty = novelty_of(spec, matrix.as_deref(), fitness.len())?;
    times.distances = t.elapsed();
    // 4b–6. The combination with fitness; the archive update; reproduction.
    let t = Instant::now();
    let (decision, breeders) = combine::decide(
        spec,
        g,
        &population,
        &fitness,
        novelty.as_deref(),
        &mut state.combine,
    )
    .map_err(EvolveError::Stage)?;
    times.combine = t.elapsed();
    let archive_before = update_archive(spec, g, &population, &chars, &mut state.archive)?;
    let (repro, neat_state, species) = match &breeders {
        None => {
            let individuals = individuals_of(&state.population);
            let (r, n) = reproduce(spec, g, &individuals, &state.neat, &decision.score)?;
            let species = r.species.iter().map(|&s| Some(s)).collect();
            (r, n, species)
        }
        Some(b) => {
            let (r, n) = reproduce(spec, g, &b.individuals, &state.neat, &b.score)?;
            let species = species_of_kept(&population, b, &r);
            (r, n, species)
        }
    };
    times.reproduce = t.elapsed();
    // 7. Post-evaluation of the champion (highest fitness, first on ties).
    let t = Instant::now();
    let best = champion_index(&fitness);
    let post = post_evaluate(spec, g, population[best], &out)?;
    times.post_evaluate = t.elapsed();
    // 8–9. The generation's files, moved into place; the next generation; the checkpoint.
    let t = Instant::now();
    let tables = GenerationTables {
        spec,
        g,
        state,
        population: &population,
        best,
        fitness_sims: &eval.fitness_sims,
        fitness: &fitness,
        novelty: novelty.as_deref(),
        decision: &decision,
        species: &species,
        post: &post,
        chars: &chars,
        matrix: matrix.as_deref(),
        archive_before: &archive_before,
    };
    artefacts::write_generation(&tables, &out.tmp, &out.name)?;
    out.commit(dir, &mut state.manifest)?;
    next_generation(state, &repro, neat_state);
    times.write = t.elapsed();
    checkpoint(dir, state, &mut times)?;
    Ok(summary(g, &fitness, best, &post, state, &repro, times))
}

/// The ids and genomes of a population, in order.
fn genomes_of(members: &[Member]) -> Vec<(GenomeId, &Genome)> {
    members.iter().map(|m| (m.id, &m.genome)).collect()
}

/// The summary of generation `g` for progress lines and tests.
fn summary(
    g: u32,
    fitness: &[f64],
    best: usize,
    post: &PostEvaluation,
    state: &RunState,
    repro: &Reproduction,
    times: StageTimes,
) -> Summary {
    Summary {
        generation: g,
        best_fitness: fitness[best],
        mean_fitness: fitness.iter().sum::<f64>() / fitness.len() as f64,
        post_fitness: post.harmonic_mean,
        archive: state.archive.len(),
        species: repro.summary.len(),
        times,
    }
}

/// A generation's directory while it is written: `gen-NNNN.partial/`, renamed to
/// `gen-NNNN/` when complete.
struct GenerationDir {
    /// The generation.
    g: u32,
    /// `gen-NNNN`.
    name: String,
    /// The temporary directory the files are written into.
    tmp: PathBuf,
}

impl GenerationDir {
    /// Creates the temporary directory of generation `g` (a leftover one is removed).
    fn create(dir: &Path, g: u32) -> Result<GenerationDir, EvolveError> {
        let name = generation_dir(g);
        let tmp = dir.join(format!("{name}.partial"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        Ok(GenerationDir { g, name, tmp })
    }

    /// Adds every file of the generation to `manifest` (hashed, sorted by path) and moves
    /// the directory into place.
    fn commit(&self, dir: &Path, manifest: &mut Vec<ManifestEntry>) -> Result<(), EvolveError> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&self.tmp)
            .map_err(io_err(&self.tmp))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io_err(&self.tmp))?;
        files.sort();
        for f in files {
            let file_name = f
                .file_name()
                .expect("file name")
                .to_string_lossy()
                .into_owned();
            let (h, bytes) = super::hash_file(&f)?;
            manifest.push(ManifestEntry {
                path: format!("{}/{file_name}", self.name),
                kind: file_name
                    .trim_end_matches(".parquet")
                    .trim_end_matches(".json")
                    .to_string(),
                blake3: h,
                bytes,
                generation: Some(self.g),
            });
        }
        manifest.sort();
        let final_dir = dir.join(&self.name);
        std::fs::rename(&self.tmp, &final_dir).map_err(io_err(&final_dir))
    }
}

/// The provenance of a trace file of generation `g` (`what`: `population` or
/// `post-evaluation`). Shared conditions are recorded once (`sims` seeds); per-individual
/// ones as every individual's list in row-group order, marked so (`conditions`).
fn trace_meta(
    spec: &RunSpec,
    g: u32,
    what: &str,
    conditions: &[Vec<u64>],
    genomes: &[(GenomeId, &Genome)],
) -> serde_json::Value {
    let task = spec.task;
    let per_individual = spec.evaluation.conditions == Conditions::PerIndividual;
    let shared = what != "population" || !per_individual;
    let seeds: Vec<u64> = if shared {
        conditions.first().cloned().unwrap_or_default()
    } else {
        conditions.concat()
    };
    let mut md = json!({
        "task": task.name(),
        "software": created_by(),
        "experiment": spec.experiment,
        "treatment": spec.treatment.name,
        "run": spec.run,
        "generation": g,
        "what": what,
        "seed": spec.seed,
        "sims": conditions.first().map_or(0, Vec::len),
        "steps": spec.evaluation.steps,
        "robots": task.robots(),
        "condition_seeds": seeds,
        "individuals": genomes.iter().map(|(id, _)| id.0).collect::<Vec<_>>(),
        "genome_hashes": genomes.iter().map(|(_, g)| g.hash()).collect::<Vec<_>>(),
        "params": serde_json::to_value(WorldParams::with_setting(&spec.setting)).expect("params serialise"),
    });
    if !shared {
        md["conditions"] = json!(crate::trace::PER_INDIVIDUAL);
    }
    md
}

/// How a simulated batch of individuals is characterised: by a measure of the table, by
/// an external measure's program, or not at all.
#[derive(Clone, Copy)]
enum Characterise<'a> {
    /// Not characterised (fitness-only, post-evaluation).
    None,
    /// By a measure of the table, each simulation as it is done.
    Measure(&'a Measure),
    /// By an external program, handed every simulation's traces.
    External(&'a ExternalMeasure),
}

/// Simulates `genomes` in `sims` simulations each under `conditions` and characterises
/// them as `how` says, writing the traces to `path` when given (with the fitness of every
/// simulation in the file metadata).
#[allow(clippy::too_many_arguments)]
fn simulate_recorded(
    spec: &RunSpec,
    g: u32,
    what: &str,
    genomes: &[(GenomeId, &Genome)],
    conditions: &[Vec<u64>],
    how: Characterise<'_>,
    path: Option<PathBuf>,
) -> Result<Evaluation, EvolveError> {
    let meta = trace_meta(spec, g, what, conditions, genomes);
    let mut writer = match path {
        Some(p) => Some(TraceWriter::create(&p, spec.task, &meta).map_err(stage)?),
        None => None,
    };
    let mut program = match how {
        Characterise::External(m) => {
            let ctx = RunContext {
                task: spec.task,
                generation: g,
                treatment: spec.treatment.name.clone(),
                experiment: spec.experiment.clone(),
                run: spec.run,
                sims: conditions.first().map_or(0, Vec::len),
                steps: spec.evaluation.steps,
                individuals: genomes.iter().map(|(id, _)| id.0).collect(),
                trace_metadata: without_genomes(meta),
            };
            Some(ExternalRun::start(m, &ctx).map_err(stage)?)
        }
        _ => None,
    };
    let measure = match how {
        Characterise::Measure(m) => Some(m),
        _ => None,
    };
    let mut eval = evaluate(
        spec.task,
        &spec.setting,
        genomes,
        conditions,
        spec.evaluation.steps,
        measure,
        writer.as_mut(),
        program.as_mut(),
    )?;
    if let Some(mut w) = writer {
        w.append_metadata(
            crate::sim::simulate::FITNESS_KEY,
            serde_json::to_string(&eval.fitness_sims.concat()).expect("floats"),
        );
        w.finish().map_err(stage)?;
    }
    if let Some(p) = program {
        let t = Instant::now();
        let handed = p.handover;
        eval.chars = p.finish().map_err(stage)?.into_iter().map(Some).collect();
        eval.characterise += handed + t.elapsed();
    }
    Ok(eval)
}

/// A trace's provenance without the genome hashes (the program is handed the ids).
fn without_genomes(mut meta: serde_json::Value) -> serde_json::Value {
    if let Some(m) = meta.as_object_mut() {
        m.remove("genome_hashes");
    }
    meta
}

/// Stages 1–2: the population simulated under the generation's conditions and each
/// individual characterised by the treatment's measure; the traces kept when the run keeps
/// this generation's (`traces.parquet`).
fn simulate_and_characterise(
    spec: &RunSpec,
    g: u32,
    population: &[(GenomeId, &Genome)],
    out: &GenerationDir,
) -> Result<Evaluation, EvolveError> {
    let conditions = generation_conditions(spec, g, population.iter().map(|(id, _)| *id));
    let path = spec.traces.keeps(g).then(|| out.tmp.join("traces.parquet"));
    let how = match (&spec.treatment.measure, &spec.treatment.external) {
        (Some(m), _) => Characterise::Measure(m),
        (None, Some(x)) => Characterise::External(x),
        (None, None) => Characterise::None,
    };
    simulate_recorded(spec, g, "population", population, &conditions, how, path)
}

/// Stage 3: the distance matrix of the population against population ∪ archive (row-major,
/// one row per individual), by the measure's distance; `None` for fitness-only.
fn distances(
    distance: Option<DistanceKind>,
    chars: &[Characterisation],
    archive: &Archive<StoredChar>,
) -> Result<Option<Vec<f64>>, EvolveError> {
    let Some(d) = distance else {
        return Ok(None);
    };
    let archive_chars: Vec<Characterisation> = archive
        .characterisations()
        .map(StoredChar::try_to_char)
        .collect::<Result<_, _>>()?;
    Ok(Some(distance_matrix(d, chars, &archive_chars)))
}

/// Stage 4a: each individual's novelty, the mean distance to its k nearest in its row of
/// the `n`-row matrix (`None` for fitness-only).
fn novelty_of(
    spec: &RunSpec,
    matrix: Option<&[f64]>,
    n: usize,
) -> Result<Option<Vec<f64>>, EvolveError> {
    let Some(d) = matrix else {
        return Ok(None);
    };
    let cols = d.len().checked_div(n).unwrap_or(0);
    novelty::novelty(d, n, cols, spec.novelty.k)
        .map(Some)
        .map_err(stage)
}

/// The individuals of a population, in order (what NEAT breeds).
fn individuals_of(members: &[Member]) -> Vec<Individual> {
    members
        .iter()
        .map(|m| Individual {
            id: m.id,
            genome: m.genome.clone(),
        })
        .collect()
}

/// NSGA-II: each evaluated individual's species in the reproduction of the kept parents
/// `b`, `None` for one not kept.
fn species_of_kept(
    population: &[(GenomeId, &Genome)],
    b: &combine::Breeders,
    r: &Reproduction,
) -> Vec<Option<SpeciesId>> {
    let by_id: std::collections::BTreeMap<GenomeId, SpeciesId> = b
        .individuals
        .iter()
        .zip(&r.species)
        .map(|(i, s)| (i.id, *s))
        .collect();
    population
        .iter()
        .map(|(id, _)| by_id.get(id).copied())
        .collect()
}

/// Stage 5: the archive update from the population's characterisations (nothing for
/// fitness-only). Returns the archive's members before the update: the columns of the
/// distance matrix after the population's.
fn update_archive(
    spec: &RunSpec,
    g: u32,
    population: &[(GenomeId, &Genome)],
    chars: &[Characterisation],
    archive: &mut Archive<StoredChar>,
) -> Result<Vec<GenomeId>, EvolveError> {
    let before: Vec<GenomeId> = archive.members().iter().map(|m| m.id).collect();
    if spec.treatment.characterises() {
        let ids: Vec<GenomeId> = population.iter().map(|(id, _)| *id).collect();
        let stored: Vec<StoredChar> = chars.iter().map(StoredChar::from).collect();
        let mut rng = stream(
            spec.seed,
            Purpose::Archive,
            &[spec.task as u64, spec.run as u64, g as u64],
        );
        archive
            .update(&ids, &stored, g, &spec.novelty, &mut rng)
            .map_err(stage)?;
    }
    Ok(before)
}

/// Stage 6: NEAT's speciation, selection by `score` and reproduction of `individuals`;
/// returns the offspring (with each parent's species) and NEAT's state after it.
fn reproduce(
    spec: &RunSpec,
    g: u32,
    individuals: &[Individual],
    neat: &NeatState,
    score: &[f64],
) -> Result<(Reproduction, NeatState), EvolveError> {
    let mut rng = stream(
        spec.seed,
        Purpose::Reproduction,
        &[spec.task as u64, spec.run as u64, g as u64],
    );
    let mut state = neat.clone();
    let repro =
        neat::reproduce(individuals, score, &mut state, &spec.neat, &mut rng).map_err(stage)?;
    Ok((repro, state))
}

/// The index of the highest fitness, the first on ties.
fn champion_index(fitness: &[f64]) -> usize {
    (0..fitness.len()).fold(0, |b, i| if fitness[i] > fitness[b] { i } else { b })
}

/// The champion's post-evaluation: its fitness in `post_sims` simulations of their own.
pub(crate) struct PostEvaluation {
    /// The simulations' condition seeds.
    pub conditions: Vec<u64>,
    /// The champion's fitness in each (one list: the champion's).
    pub fitness_sims: Vec<Vec<f64>>,
    /// Their harmonic mean.
    pub harmonic_mean: f64,
    /// Their arithmetic mean.
    pub arithmetic_mean: f64,
}

/// Stage 7: the champion post-evaluated on the run's post-evaluation conditions; its
/// traces written when the run keeps this generation's (`post_traces`), and always in the
/// last generation.
fn post_evaluate(
    spec: &RunSpec,
    g: u32,
    champion: (GenomeId, &Genome),
    out: &GenerationDir,
) -> Result<PostEvaluation, EvolveError> {
    let conditions: Vec<Vec<u64>> = vec![
        (0..spec.evaluation.post_sims)
            .map(|k| post_condition(spec.seed, spec.task, k))
            .collect(),
    ];
    let keep = spec.post_traces.keeps(g) || g + 1 >= spec.generations;
    let path = keep.then(|| out.tmp.join("post-evaluation-traces.parquet"));
    let eval = simulate_recorded(
        spec,
        g,
        "post-evaluation",
        &[champion],
        &conditions,
        Characterise::None,
        path,
    )?;
    let f = &eval.fitness_sims[0];
    Ok(PostEvaluation {
        harmonic_mean: harmonic_mean(f),
        arithmetic_mean: f.iter().sum::<f64>() / f.len() as f64,
        conditions: conditions.into_iter().next().expect("one list"),
        fitness_sims: eval.fitness_sims,
    })
}

/// The state of the next generation: the offspring as the population, NEAT's new state.
fn next_generation(state: &mut RunState, repro: &Reproduction, neat: NeatState) {
    state.neat = neat;
    state.population = repro
        .children
        .iter()
        .map(|c| Member {
            id: c.id,
            genome: c.genome.clone(),
            origin: Some(c.origin),
            parent: Some(c.parent),
            mate: c.mate,
        })
        .collect();
    state.next_generation += 1;
}

/// Stage 9: the checkpoint (`state.json`) and the run's manifest.
fn checkpoint(dir: &Path, state: &RunState, times: &mut StageTimes) -> Result<(), EvolveError> {
    let t = Instant::now();
    super::write_json(&dir.join("state.json"), state)?;
    times.checkpoint = t.elapsed();
    let t = Instant::now();
    super::write_manifest(dir, state)?;
    times.manifest = t.elapsed();
    Ok(())
}
