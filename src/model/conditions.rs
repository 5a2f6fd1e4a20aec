//! The seeds of a run's evaluation conditions: the simulations of each generation and of
//! the champion's post-evaluation. They are a property of the pipeline's seed, the task,
//! the run and the generation, not of evolution, so the stages that re-create a
//! simulation (the audit's replay, `verify`) derive them here, below `evolve`.

use crate::model::task::Task;
use crate::rng::{Purpose, stream};

/// The condition seed of simulation `k` of generation `g` of run `run` (shared by every
/// treatment: a paired design).
pub fn generation_condition(seed: u64, task: Task, run: u32, g: u32, k: u32) -> u64 {
    stream(
        seed,
        Purpose::Conditions,
        &[task as u64, run as u64, g as u64, k as u64],
    )
    .next_u64()
}

/// The condition seed of simulation `k` of the individual with genome id `id` in
/// generation `g` of run `run`, under `conditions = "per-individual"` (one more index than
/// [`generation_condition`], so the two families never collide).
pub fn individual_condition(seed: u64, task: Task, run: u32, g: u32, k: u32, id: u32) -> u64 {
    stream(
        seed,
        Purpose::Conditions,
        &[task as u64, run as u64, g as u64, k as u64, id as u64],
    )
    .next_u64()
}

/// The condition seed of post-evaluation simulation `k` (the same for every generation,
/// run and treatment).
pub fn post_condition(seed: u64, task: Task, k: u32) -> u64 {
    stream(seed, Purpose::PostEvaluation, &[task as u64, k as u64]).next_u64()
}
