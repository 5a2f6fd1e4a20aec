//! The two tasks of the paper: their robot counts and sensor layouts (their fitness
//! functions, which read traces, are in [`crate::sim::fitness`]).
//!
//! Fitness is computed from trace rows alone (DESIGN section 4), so that it can be
//! recomputed and audited from a recorded trace.

use serde::{Deserialize, Serialize};

use crate::model::geometry::{centre_of_mass, norm2, point_f32};

/// Number of sectors in every sensor array.
pub const SECTORS: usize = 8;
/// Number of network outputs (effectors): `left`, `right`, `halt`.
pub const N_OUTPUTS: usize = 3;
/// Effector column names, in network output order.
pub const EFFECTOR_NAMES: [&str; N_OUTPUTS] = ["e_left", "e_right", "e_halt"];
/// Floor applied to each simulation's fitness before the harmonic mean (DESIGN section 9).
pub const FITNESS_FLOOR: f64 = 1e-4;

const AGGREGATION_SENSORS: [&str; 17] = [
    "s_wall_0",
    "s_wall_1",
    "s_wall_2",
    "s_wall_3",
    "s_wall_4",
    "s_wall_5",
    "s_wall_6",
    "s_wall_7",
    "s_robot_0",
    "s_robot_1",
    "s_robot_2",
    "s_robot_3",
    "s_robot_4",
    "s_robot_5",
    "s_robot_6",
    "s_robot_7",
    "s_near",
];

const RESOURCE_SHARING_SENSORS: [&str; 26] = [
    "s_wall_0",
    "s_wall_1",
    "s_wall_2",
    "s_wall_3",
    "s_wall_4",
    "s_wall_5",
    "s_wall_6",
    "s_wall_7",
    "s_robot_0",
    "s_robot_1",
    "s_robot_2",
    "s_robot_3",
    "s_robot_4",
    "s_robot_5",
    "s_robot_6",
    "s_robot_7",
    "s_station_0",
    "s_station_1",
    "s_station_2",
    "s_station_3",
    "s_station_4",
    "s_station_5",
    "s_station_6",
    "s_station_7",
    "s_on_station",
    "s_energy",
];

/// A task of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// Seven robots must gather in one cluster.
    Aggregation,
    /// Three robots must share one charging station to survive.
    ResourceSharing,
}

impl Task {
    /// All tasks, in a fixed order.
    pub const ALL: [Task; 2] = [Task::Aggregation, Task::ResourceSharing];

    /// The task's name as written on the command line and in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            Task::Aggregation => "aggregation",
            Task::ResourceSharing => "resource-sharing",
        }
    }

    /// Parses a task name (`aggregation` or `resource-sharing`).
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Number of robots in the arena.
    pub fn robots(self) -> usize {
        match self {
            Task::Aggregation => 7,
            Task::ResourceSharing => 3,
        }
    }

    /// Sensor column names, in network input order.
    pub const fn sensor_names(self) -> &'static [&'static str] {
        match self {
            Task::Aggregation => &AGGREGATION_SENSORS,
            Task::ResourceSharing => &RESOURCE_SHARING_SENSORS,
        }
    }

    /// Number of network inputs (one per sensor value).
    pub const fn n_inputs(self) -> usize {
        self.sensor_names().len()
    }

    /// Whether robots carry energy (and can die).
    pub const fn has_energy(self) -> bool {
        matches!(self, Task::ResourceSharing)
    }
}

impl std::str::FromStr for Task {
    type Err = String;

    /// A task by name; the error lists the names.
    fn from_str(name: &str) -> Result<Task, String> {
        Task::from_name(name).ok_or_else(|| {
            format!("unknown task `{name}`: expected one of aggregation, resource-sharing")
        })
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Half the arena diagonal, the normalisation of distances in fitness.
pub fn half_diagonal(arena: f64) -> f64 {
    arena * std::f64::consts::SQRT_2 / 2.0
}

/// Mean distance of the given points to their centre of mass.
pub fn mean_distance_to_centre(xs: &[f32], ys: &[f32]) -> f64 {
    let points = || xs.iter().zip(ys).map(|(&x, &y)| point_f32(x, y));
    let n = xs.len() as f64;
    let centre = centre_of_mass(points());
    points().map(|p| norm2(&(p - centre)).sqrt()).sum::<f64>() / n
}

/// Harmonic mean of per-simulation fitnesses, each floored at [`FITNESS_FLOOR`].
pub fn harmonic_mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let inv: f64 = values.iter().map(|&f| 1.0 / f.max(FITNESS_FLOOR)).sum();
    values.len() as f64 / inv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_mean_floors_and_averages() {
        assert!((harmonic_mean(&[0.5, 0.5]) - 0.5).abs() < 1e-15);
        assert!((harmonic_mean(&[1.0, 0.0]) - 2.0 / (1.0 + 1e4)).abs() < 1e-15);
        assert_eq!(harmonic_mean(&[]), 0.0);
    }

    #[test]
    fn task_names_round_trip() {
        for t in Task::ALL {
            assert_eq!(Task::from_name(t.name()), Some(t));
        }
        assert_eq!(Task::from_name("foraging"), None);
        assert_eq!(Task::Aggregation.n_inputs(), 17);
        assert_eq!(Task::ResourceSharing.n_inputs(), 26);
    }
}
