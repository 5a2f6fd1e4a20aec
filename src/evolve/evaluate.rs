//! Stages 1–2 of a generation: every (individual, simulation) simulated in parallel, in
//! lock-step groups of an individual's simulations, each simulation characterised as soon
//! as it is done, and the partial characterisations merged per individual.

use std::time::{Duration, Instant};

use rayon::prelude::*;

use super::neat::GenomeId;
use super::{EvolveError, stage};
use crate::characterise::external::process::ExternalRun;
use crate::characterise::{
    Canonical, Characterisation, Measure, SimPartial, merge_partials, sim_partials,
};
use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::model::task::Task;
use crate::sim::simulate_networks;
use crate::trace::{TraceBatch, TraceWriter};

/// Simulations of one individual run together (one parallel unit): the paper's 10
/// evaluations; the 50 post-evaluations of a champion are 5 units, so they use every
/// thread. Results do not depend on it.
const SIM_GROUP: usize = 10;

/// Individuals evaluated per parallel chunk when traces are written (bounds memory).
const TRACE_CHUNK: usize = 4;

/// The outcome of evaluating a population.
pub(super) struct Evaluation {
    /// Per individual, per simulation fitness.
    pub fitness_sims: Vec<Vec<f64>>,
    /// Per individual, its characterisation (when the treatment has a measure).
    pub chars: Vec<Option<Characterisation>>,
    /// Simulation time, summed over threads.
    pub simulate: Duration,
    /// Characterisation time, summed over threads.
    pub characterise: Duration,
}

/// One simulation's outcome: its fitness, its partial characterisation (with a measure),
/// its trace batch (when traces are kept), its share of its group's simulation time and
/// its characterisation time.
type Unit = (
    f64,
    Option<SimPartial>,
    Option<TraceBatch>,
    Duration,
    Duration,
);

impl Evaluation {
    /// An evaluation of no individual yet, with room for `n`.
    fn with_capacity(n: usize) -> Evaluation {
        Evaluation {
            fitness_sims: Vec::with_capacity(n),
            chars: Vec::with_capacity(n),
            simulate: Duration::ZERO,
            characterise: Duration::ZERO,
        }
    }
}

/// The simulations per genome: one condition list per genome, each as long (panics
/// otherwise).
fn simulations_per_genome(genomes: usize, conditions: &[Vec<u64>]) -> usize {
    assert_eq!(conditions.len(), genomes, "one condition list per genome");
    let sims = conditions.first().map_or(0, Vec::len);
    assert!(
        conditions.iter().all(|c| c.len() == sims),
        "every genome has the same number of simulations"
    );
    sims
}

/// Individuals per parallel chunk: [`TRACE_CHUNK`] when traces are kept (bounds memory),
/// else every one of the `individuals` (at least 1).
fn chunk_size(keep: bool, individuals: usize) -> usize {
    if keep {
        TRACE_CHUNK
    } else {
        individuals.max(1)
    }
}

/// Adds one chunk's units to `out`, in order (`individuals` individuals of `sims`
/// simulations each): the first error, or their times summed, each individual's fitness
/// per simulation and its partials merged into its characterisation; the kept trace
/// batches go to `pending`.
fn merge_chunk(
    out: &mut Evaluation,
    units: Vec<Result<Unit, EvolveError>>,
    individuals: usize,
    sims: usize,
    task: Task,
    measure: Option<&Measure>,
    pending: &mut Vec<TraceBatch>,
) -> Result<(), EvolveError> {
    let mut fitness = Vec::new();
    let mut partials = Vec::new();
    for u in units {
        let (f, p, b, ts, tc) = u?;
        out.simulate += ts;
        out.characterise += tc;
        fitness.push(f);
        partials.push(p);
        pending.extend(b);
    }
    for i in 0..individuals {
        out.fitness_sims
            .push(fitness[i * sims..(i + 1) * sims].to_vec());
        out.chars.push(match measure {
            Some(m) => {
                let ps: Vec<SimPartial> = partials[i * sims..(i + 1) * sims]
                    .iter()
                    .map(|p| p.clone().expect("partial present with a measure"))
                    .collect();
                Some(merge_partials(&ps, task, m))
            }
            None => None,
        });
    }
    Ok(())
}

/// Writes `batches` (in order) to the trace file and to the external measure's program,
/// either or both.
fn hand_over(
    batches: Vec<TraceBatch>,
    mut writer: Option<&mut TraceWriter>,
    mut program: Option<&mut ExternalRun>,
) -> Result<(), EvolveError> {
    for b in batches {
        match (writer.as_deref_mut(), program.as_deref_mut()) {
            (Some(w), Some(x)) => {
                x.write(&b.to_record_batch(x.schema()));
                w.write(b).map_err(stage)?;
            }
            (Some(w), None) => w.write(b).map_err(stage)?,
            (None, Some(x)) => {
                let schema = x.schema().clone();
                x.write(&b.into_record_batch(&schema));
            }
            (None, None) => {}
        }
    }
    Ok(())
}

/// Simulates every (individual, simulation) in parallel, characterises each simulation
/// as soon as it is done, and merges per individual; streams traces to `traces` when
/// given (one row group per simulation, in order), and to an external measure's program
/// when given (one record batch per simulation, in order; it characterises them).
#[allow(clippy::too_many_arguments)]
pub(super) fn evaluate(
    task: Task,
    setting: &crate::model::setting::Setting,
    genomes: &[(GenomeId, &Genome)],
    conditions: &[Vec<u64>],
    steps: u32,
    measure: Option<&Measure>,
    mut traces: Option<&mut TraceWriter>,
    mut external: Option<&mut ExternalRun>,
) -> Result<Evaluation, EvolveError> {
    let canon = Canonical::for_task(task);
    let nets: Vec<Network> = genomes.iter().map(|(_, g)| Network::new(g)).collect();
    let sims = simulations_per_genome(genomes.len(), conditions);
    let keep = traces.is_some() || external.is_some();
    let chunk = chunk_size(keep, genomes.len());
    let mut out = Evaluation::with_capacity(genomes.len());
    let simulate_chunk = |start: usize, end: usize| {
        // One unit per individual and group of up to SIM_GROUP of its simulations: they
        // run together (their robots share the network's evaluation,
        // `simulate_networks`), each then characterised. Each worker reuses its trace
        // batches when they are not kept (cleared, not freed).
        let groups: Vec<(usize, usize, usize)> = (start..end)
            .flat_map(|i| {
                (0..sims)
                    .step_by(SIM_GROUP)
                    .map(move |a| (i, a, (a + SIM_GROUP).min(sims)))
            })
            .collect();
        let units: Vec<Result<Vec<Unit>, EvolveError>> = groups
            .into_par_iter()
            .map_init(Vec::new, |spare: &mut Vec<TraceBatch>, (i, a, z)| {
                let t0 = Instant::now();
                let mut batches: Vec<TraceBatch> = (a..z)
                    .map(|_| match spare.pop() {
                        Some(mut b) => {
                            b.clear();
                            b
                        }
                        None => TraceBatch::with_capacity(task, steps as usize * task.robots()),
                    })
                    .collect();
                let ids: Vec<(u32, u32)> = (a..z).map(|k| (genomes[i].0.0, k as u32)).collect();
                simulate_networks(
                    task,
                    setting,
                    &nets[i],
                    &conditions[i][a..z],
                    steps,
                    &ids,
                    &mut batches,
                );
                let sim_time = t0.elapsed() / (z - a).max(1) as u32;
                let mut done = Vec::with_capacity(z - a);
                for b in batches {
                    let t1 = Instant::now();
                    let f = crate::sim::fitness::fitness(task, &b);
                    let partial = match measure {
                        Some(m) => Some(
                            sim_partials(&b, &canon, m)
                                .map_err(stage)?
                                .pop()
                                .expect("one simulation gives one partial"),
                        ),
                        None => None,
                    };
                    let tc = t1.elapsed();
                    let kept = if keep {
                        Some(b)
                    } else {
                        spare.push(b);
                        None
                    };
                    done.push((f, partial, kept, sim_time, tc));
                }
                Ok(done)
            })
            .collect();
        units
            .into_iter()
            .flat_map(|u| match u {
                Ok(v) => v.into_iter().map(Ok).collect::<Vec<_>>(),
                Err(e) => vec![Err(e)],
            })
            .collect::<Vec<Result<Unit, EvolveError>>>()
    };
    // While one chunk's traces are written (in order), the next chunk simulates.
    let mut pending: Vec<TraceBatch> = Vec::new();
    let starts: Vec<usize> = (0..genomes.len()).step_by(chunk).collect();
    for &start in starts.iter().chain(std::iter::once(&genomes.len())) {
        let end = (start + chunk).min(genomes.len());
        let to_write = std::mem::take(&mut pending);
        let writer = traces.as_deref_mut();
        let program = external.as_deref_mut();
        let (written, units) = rayon::join(
            move || hand_over(to_write, writer, program),
            || simulate_chunk(start, end),
        );
        written?;
        merge_chunk(
            &mut out,
            units,
            end - start,
            sims,
            task,
            measure,
            &mut pending,
        )?;
    }
    Ok(out)
}
