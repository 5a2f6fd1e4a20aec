//! The fitness of one simulation, from its trace rows (DESIGN section 4): aggregation
//! rewards a compact group at the end, resource sharing the robots alive at the end and the
//! energy kept on the way.

use crate::model::task::{Task, half_diagonal, mean_distance_to_centre};
use crate::trace::TraceBatch;

/// Fitness of one simulation of `task`, from its trace rows.
///
/// `rows` must hold exactly one simulation, ordered by (step, robot), as the simulator
/// writes it. Values are read as the stored f32 and computed in f64.
pub fn fitness(task: Task, rows: &TraceBatch) -> f64 {
    match task {
        Task::Aggregation => aggregation_fitness(rows, task.robots()),
        Task::ResourceSharing => resource_sharing_fitness(rows, task.robots()),
    }
}

fn aggregation_fitness(rows: &TraceBatch, n: usize) -> f64 {
    let len = rows.len();
    assert!(
        len >= n && len.is_multiple_of(n),
        "trace of one simulation expected"
    );
    let last = len - n;
    let md = mean_distance_to_centre(&rows.x[last..], &rows.y[last..]);
    1.0 - md / half_diagonal(crate::model::world::ARENA)
}

fn resource_sharing_fitness(rows: &TraceBatch, n: usize) -> f64 {
    let len = rows.len();
    assert!(
        len >= n && len.is_multiple_of(n),
        "trace of one simulation expected"
    );
    let steps = (len / n) as f64;
    let alive_t = rows.alive[len - n..].iter().filter(|&&a| a).count() as f64;
    let energy: f64 = rows.energy.iter().map(|&e| e as f64).sum();
    0.9 * alive_t / n as f64 + 0.1 * energy / (steps * n as f64 * crate::model::world::ENERGY_MAX)
}
