//! Upper bounds of the size parameters (issue 14 item 3), each derived from the memory
//! (or the index range) it costs, against one fixed budget ([`MEMORY_BUDGET`]). Every
//! validation of a size (pipeline keys, command-line options, files read) checks against
//! these before anything is written, and names the key in its error, so that no size makes
//! the process abort on a failed allocation. Each bound is far above every pipeline of
//! `pipelines/` (population 200, sims 10, post-sims 50, steps 2500, generations 250, runs
//! 10); docs/reliability.md tabulates them.

/// The memory one command may need for the data its sizes scale: 8 GiB. A size whose
/// data would need more is refused, however much memory the machine has.
pub const MEMORY_BUDGET: u64 = 8 << 30;

/// Bytes of one robot-step of a trace in memory (a `TraceBatch` row): four `u32` ids, four
/// `f32` (pose, energy), one `bool` and at most 29 `f32` sensor and effector values (26 + 3
/// in resource sharing) = 149, rounded up.
pub const ROBOT_STEP_BYTES: u64 = 160;

/// The most robots of any task (aggregation: 7).
pub const MAX_ROBOTS: u64 = 7;

/// Simulations whose traces a command holds in memory at once, at most: `simulate` writes
/// one chunk of 8 while it computes the next; `evolve` keeps 4 individuals' traces per
/// chunk (bounded separately, [`check_evaluation`]).
pub const SIMS_IN_FLIGHT: u64 = 16;

/// Control steps per simulation: [`SIMS_IN_FLIGHT`] traces of 400 000 steps of 7 robots
/// take 16 × 400 000 × 7 × 160 B = 7.2 GB, within [`MEMORY_BUDGET`]. (400 000 steps are
/// 11 hours of simulated time; the paper uses 2500.)
pub const MAX_STEPS: u64 = 400_000;

/// Simulations per individual (`sims`, `post_sims`, `--sims`): a trace's metadata lists one
/// condition seed and one fitness per simulation as JSON (about 40 bytes each), held in
/// memory and in the Parquet footer; 1 000 000 of them take 40 MB.
pub const MAX_SIMS: u64 = 1_000_000;

/// Generations per run: the directories `gen-NNNN` sort in generation order as text up to
/// 9999, and a run's manifest (rewritten after every generation, about 10 entries of 256
/// bytes per generation) stays under 26 MB.
pub const MAX_GENERATIONS: u64 = 10_000;

/// Runs per treatment: the experiment manifest holds every run's artefacts (bounded with the
/// generations, [`check_experiment`]); 100 000 runs of a pipeline is far beyond any study.
pub const MAX_RUNS: u64 = 100_000;

/// Individuals of a population or of a characterisation file: genome ids and trace
/// `individual` columns are `u32`; the distance matrix bounds them much lower
/// ([`check_matrix`]).
pub const MAX_INDIVIDUALS: u64 = u32::MAX as u64;

/// Worker threads (`-j`): each spawns at once with its own stack, and each holds one
/// simulation's trace while it evaluates (at the paper's 2500 steps, 2.8 MB); 1024 threads
/// of 2500 steps take 2.9 GB. (Threads × steps is not bounded jointly: 1024 threads of
/// [`MAX_STEPS`] steps would need 460 GB.)
pub const MAX_THREADS: u64 = 1024;

/// Replays of `verify --replay`: each re-simulates one sampled simulation (milliseconds to
/// a second) and keeps a report line; 100 000 take minutes to hours and a few MB.
pub const MAX_REPLAYS: u64 = 100_000;

/// Bytes of one distance matrix cell (`f64`).
pub const MATRIX_CELL_BYTES: u64 = 8;

/// Bytes per robot-step of an individual's characterisation partials while a generation is
/// evaluated without keeping traces (at most one state-count map entry per robot-step).
pub const PARTIAL_BYTES_PER_ROBOT_STEP: u64 = 16;

/// Bytes of one entry of a run or experiment manifest, in memory and as JSON (rounded up).
pub const MANIFEST_ENTRY_BYTES: u64 = 256;

/// Artefacts of one generation of a run in the manifest (at most).
pub const ARTEFACTS_PER_GENERATION: u64 = 10;

/// A size over its bound: the key (pipeline key or option), the value, the bound and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value} is over its bound {bound}: {why}")]
pub struct BoundError {
    /// The pipeline key or command-line option.
    pub key: String,
    /// The value given.
    pub value: u64,
    /// The largest value accepted (given the other sizes).
    pub bound: u64,
    /// What the bound protects.
    pub why: String,
}

/// Refuses `value` of `key` over `bound`.
pub fn check(key: &str, value: u64, bound: u64, why: &str) -> Result<(), BoundError> {
    if value > bound {
        return Err(BoundError {
            key: key.to_string(),
            value,
            bound,
            why: why.to_string(),
        });
    }
    Ok(())
}

fn gib() -> String {
    format!("{} GiB", MEMORY_BUDGET >> 30)
}

/// Checks `steps` (key `key`) against [`MAX_STEPS`].
pub fn check_steps(key: &str, steps: u64) -> Result<(), BoundError> {
    check(
        key,
        steps,
        MAX_STEPS,
        &format!(
            "{SIMS_IN_FLIGHT} simulations' traces in memory at once must fit the {} memory budget",
            gib()
        ),
    )
}

/// Checks a number of simulations (key `key`) against [`MAX_SIMS`].
pub fn check_sims(key: &str, sims: u64) -> Result<(), BoundError> {
    check(
        key,
        sims,
        MAX_SIMS,
        "the trace metadata lists a seed and a fitness per simulation",
    )
}

/// Checks a distance matrix of `rows` × `cols` cells against [`MEMORY_BUDGET`]; `key`
/// names the rows (e.g. `neat.population`).
pub fn check_matrix(key: &str, rows: u64, cols: u64) -> Result<(), BoundError> {
    check(key, rows, MAX_INDIVIDUALS, "individual ids are u32")?;
    let cells = MEMORY_BUDGET / MATRIX_CELL_BYTES;
    // The largest row count whose matrix fits, given the other columns.
    let extra = cols.saturating_sub(rows);
    let mut bound = isqrt(cells);
    while bound > 0 && bound.saturating_mul(bound.saturating_add(extra)) > cells {
        bound -= 1;
    }
    if rows.saturating_mul(cols) > cells {
        return Err(BoundError {
            key: key.to_string(),
            value: rows,
            bound,
            why: format!(
                "the distance matrix of {rows} × {cols} f64 cells must fit the {} memory budget",
                gib()
            ),
        });
    }
    Ok(())
}

fn isqrt(n: u64) -> u64 {
    let mut x = (n as f64).sqrt() as u64;
    while x.saturating_mul(x) > n {
        x -= 1;
    }
    while (x + 1).saturating_mul(x + 1) <= n {
        x += 1;
    }
    x
}

/// Checks what one generation of evolution holds: the population's distance matrix
/// (population × (population + archive)), the characterisation partials of every
/// simulation of the generation, the traces of 4 individuals (when kept) and of the
/// champion's post-evaluation. Keys are the pipeline's.
pub fn check_evaluation(
    population: u64,
    archive_max: u64,
    sims: u64,
    post_sims: u64,
    steps: u64,
    robots: u64,
) -> Result<(), BoundError> {
    check_sims("evaluation.sims", sims)?;
    check_sims("evaluation.post_sims", post_sims)?;
    check_steps("evaluation.steps", steps)?;
    let budget = MEMORY_BUDGET;
    check(
        "novelty.archive_max",
        archive_max,
        MAX_INDIVIDUALS,
        "archive members are indexed by u32",
    )?;
    check_matrix(
        "neat.population",
        population,
        population.saturating_add(archive_max),
    )?;
    let sim_bytes = steps * robots * ROBOT_STEP_BYTES;
    check(
        "evaluation.sims",
        sims,
        budget / (4 * sim_bytes),
        &format!(
            "the kept traces of 4 individuals × sims simulations of {steps} steps must fit the {} memory budget",
            gib()
        ),
    )?;
    check(
        "evaluation.post_sims",
        post_sims,
        budget / sim_bytes,
        &format!(
            "the post-evaluation's traces (post_sims simulations of {steps} steps) must fit the {} memory budget",
            gib()
        ),
    )?;
    let per_individual = sims * steps * robots * PARTIAL_BYTES_PER_ROBOT_STEP;
    check(
        "neat.population",
        population,
        budget / per_individual,
        &format!(
            "the characterisation partials of population × {sims} simulations of {steps} steps must fit the {} memory budget",
            gib()
        ),
    )
}

/// Checks an experiment's manifest: `run_generations` (runs × treatments × generations,
/// summed over tasks) entries of [`ARTEFACTS_PER_GENERATION`] artefacts.
pub fn check_experiment(runs: u64, run_generations: u64) -> Result<(), BoundError> {
    check("runs", runs, MAX_RUNS, "see MAX_RUNS")?;
    let bound = MEMORY_BUDGET / (ARTEFACTS_PER_GENERATION * MANIFEST_ENTRY_BYTES);
    check(
        "runs",
        run_generations,
        bound,
        &format!(
            "runs × treatments × generations = {run_generations} run-generations; the experiment manifest ({ARTEFACTS_PER_GENERATION} entries of {MANIFEST_ENTRY_BYTES} B each) must fit the {} memory budget",
            gib()
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_is_far_within_every_bound() {
        // pipelines/paper: population 200, archive 500, sims 10, post-sims 50, 2500 steps.
        check_evaluation(200, 500, 10, 50, 2500, 7).unwrap();
        check_evaluation(2000, 500, 10, 50, 2500, 7).unwrap();
        check_experiment(10, 10 * 6 * 250).unwrap();
        check_steps("s", 2500 * 100).unwrap();
    }

    #[test]
    fn huge_sizes_are_refused_naming_their_key() {
        let e = check_evaluation(1_000_000_000, 500, 10, 50, 2500, 7).unwrap_err();
        assert_eq!(e.key, "neat.population");
        assert!(e.bound > 20_000 && e.bound < 40_000, "{e}");
        let e = check_evaluation(200, 500, 4_000_000_000, 50, 2500, 7).unwrap_err();
        assert_eq!(e.key, "evaluation.sims");
        let e = check_evaluation(200, 500, 10, 50, u32::MAX as u64, 7).unwrap_err();
        assert_eq!(e.key, "evaluation.steps");
        let e = check_evaluation(200, 500, 10_000, 50, 2500, 7).unwrap_err();
        assert_eq!(e.key, "evaluation.sims", "{e}");
        let e = check_evaluation(200, u32::MAX as u64, 10, 50, 2500, 7).unwrap_err();
        assert_eq!(e.key, "neat.population", "{e}");
        assert!(check_matrix("m", 1 << 20, 1 << 20).is_err());
        assert!(check_matrix("m", 1 << 10, 1 << 10).is_ok());
        let e = check_matrix("m", 40_000, 40_000).unwrap_err();
        assert!(e.bound * (e.bound) <= MEMORY_BUDGET / 8, "{e}");
        assert!((e.bound + 1) * (e.bound + 1) > MEMORY_BUDGET / 8, "{e}");
    }
}
