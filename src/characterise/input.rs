//! What every measure checks of its input: the errors of trace rows that do not have the
//! shape a characterisation needs ([`InputError`]), the row order of a batch
//! ([`sim_spans`]), column lengths, and that a per-individual function got one
//! individual's rows.
//!
//! Rows must be ordered by (individual, sim, step, robot), every step holding the task's
//! robots 0..N, every simulation starting at step 0; [`sim_spans`] checks this and the
//! measures return an [`InputError`] rather than panic on any other input. Values are not
//! checked for being finite here (the simulator only writes finite values); the
//! `characterise` command checks them when it reads a file.

use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Errors of the pure characterisation functions: the rows or ranges given do not have the
/// shape a characterisation needs. Row numbers are indices into the batch.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InputError {
    /// The batch has no rows.
    #[error("no trace rows")]
    Empty,
    /// A column the measure reads is missing or has the wrong length.
    #[error("column `{column}` has {len} values, expected {expected} (one per row)")]
    ColumnLength {
        /// Column name.
        column: String,
        /// Values found.
        len: usize,
        /// Rows of the batch.
        expected: usize,
    },
    /// The batch has a different number of sensor columns than the task.
    #[error("{found} sensor columns, expected the {expected} of task {task}")]
    SensorColumns {
        /// Columns found.
        found: usize,
        /// Columns of the task.
        expected: usize,
        /// The task.
        task: Task,
    },
    /// A sensor or effector column has no usable `min`/`max` range.
    #[error("column `{column}`: {what}")]
    Range {
        /// Column name.
        column: String,
        /// What is wrong with its range.
        what: String,
    },
    /// A row's step or robot breaks the (step, robot) order of its simulation.
    #[error(
        "row {row} (individual {individual}, sim {sim}): step {step} robot {robot}, expected \
         step {expected_step} robot {expected_robot} (rows ordered by step then robot, \
         {robots} robots per step, from step 0)"
    )]
    Order {
        /// Row index in the batch.
        row: usize,
        /// Individual of the row.
        individual: u32,
        /// Simulation of the row.
        sim: u32,
        /// Step found.
        step: u32,
        /// Robot found.
        robot: u32,
        /// Step expected.
        expected_step: u32,
        /// Robot expected.
        expected_robot: u32,
        /// Robots per step of the task.
        robots: usize,
    },
    /// A simulation ends in the middle of a step.
    #[error(
        "row {row}: simulation (individual {individual}, sim {sim}) ends inside step {step} \
         with {seen} of {robots} robots"
    )]
    Incomplete {
        /// Index of the simulation's last row.
        row: usize,
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// The incomplete step.
        step: u32,
        /// Robots seen in it.
        seen: usize,
        /// Robots per step of the task.
        robots: usize,
    },
    /// Simulations are not in increasing (individual, sim) order.
    #[error(
        "row {row}: (individual {individual}, sim {sim}) follows (individual \
         {prev_individual}, sim {prev_sim}); rows must be ordered by individual then sim, \
         each simulation contiguous"
    )]
    SimOrder {
        /// First row of the offending simulation.
        row: usize,
        /// Its individual.
        individual: u32,
        /// Its simulation.
        sim: u32,
        /// The previous simulation's individual.
        prev_individual: u32,
        /// The previous simulation's index.
        prev_sim: u32,
    },
    /// A per-individual function was given rows of several individuals.
    #[error("rows of individuals {first} and {other}: one individual's rows expected")]
    SeveralIndividuals {
        /// The first individual.
        first: u32,
        /// Another one.
        other: u32,
    },
    /// A simulation's steps do not divide into the requested windows.
    #[error(
        "simulation (individual {individual}, sim {sim}) has {steps} steps, not divisible \
         by the {windows} windows"
    )]
    Windows {
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// Its steps.
        steps: u32,
        /// Windows requested.
        windows: u32,
    },
    /// A simulation is shorter than the domain characterisation's samples.
    #[error(
        "simulation (individual {individual}, sim {sim}) has {steps} steps, fewer than the \
         {samples} samples of the domain characterisation"
    )]
    TooShort {
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// Its steps.
        steps: u32,
        /// Samples needed.
        samples: u32,
    },
}

pub(super) fn check_len(column: &str, len: usize, expected: usize) -> Result<(), InputError> {
    if len != expected {
        return Err(InputError::ColumnLength {
            column: column.to_string(),
            len,
            expected,
        });
    }
    Ok(())
}

/// The rows of one simulation in a batch: `steps · robots` rows from `start`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimSpan {
    /// The individual.
    pub individual: u32,
    /// The simulation index.
    pub sim: u32,
    /// First row.
    pub start: usize,
    /// Steps (rows = steps · robots).
    pub steps: u32,
}

/// Splits a batch into its simulations, checking the row order: (individual, sim)
/// strictly increasing from one simulation to the next, and within a simulation every
/// step from 0 holding robots 0..`robots` in order.
pub fn sim_spans(rows: &TraceBatch, robots: usize) -> Result<Vec<SimSpan>, InputError> {
    let n = rows.len();
    if n == 0 {
        return Err(InputError::Empty);
    }
    for (name, len) in [
        ("individual", rows.individual.len()),
        ("sim", rows.sim.len()),
        ("robot", rows.robot.len()),
    ] {
        check_len(name, len, n)?;
    }
    let (ind, sim, step, robot) = (&rows.individual, &rows.sim, &rows.step, &rows.robot);
    let mut spans = Vec::new();
    let mut i = 0;
    while i < n {
        let (a, s) = (ind[i], sim[i]);
        if let Some(p) = spans.last().map(|p: &SimSpan| (p.individual, p.sim))
            && (a, s) <= p
        {
            return Err(InputError::SimOrder {
                row: i,
                individual: a,
                sim: s,
                prev_individual: p.0,
                prev_sim: p.1,
            });
        }
        let start = i;
        let mut end = i;
        while end < n && ind[end] == a && sim[end] == s {
            end += 1;
        }
        let len = end - start;
        // Fast check, branch-free per step; the slow loop below finds the exact fault.
        let mut bad = robots == 0 || len % robots != 0;
        if !bad {
            let steps = step[start..end].chunks_exact(robots);
            let bots = robot[start..end].chunks_exact(robots);
            for (t, (sc, rc)) in steps.zip(bots).enumerate() {
                let mut b = false;
                for (r, (&st, &ro)) in sc.iter().zip(rc).enumerate() {
                    b |= (st != t as u32) | (ro != r as u32);
                }
                bad |= b;
            }
        }
        if bad {
            return Err(layout_fault(rows, start, end, robots));
        }
        let t = (len / robots) as u32;
        i = end;
        spans.push(SimSpan {
            individual: a,
            sim: s,
            start,
            steps: t,
        });
    }
    Ok(spans)
}

/// The exact ordering fault of the simulation in rows `start..end` (which the fast check
/// found faulty).
fn layout_fault(rows: &TraceBatch, start: usize, end: usize, robots: usize) -> InputError {
    let (a, s) = (rows.individual[start], rows.sim[start]);
    let nr = robots as u32;
    let (mut t, mut r) = (0u32, 0u32);
    for i in start..end {
        if rows.step[i] != t || rows.robot[i] != r {
            return InputError::Order {
                row: i,
                individual: a,
                sim: s,
                step: rows.step[i],
                robot: rows.robot[i],
                expected_step: t,
                expected_robot: r,
                robots,
            };
        }
        r += 1;
        if r == nr {
            r = 0;
            t += 1;
        }
    }
    InputError::Incomplete {
        row: end - 1,
        individual: a,
        sim: s,
        step: t,
        seen: r as usize,
        robots,
    }
}

pub(super) fn one_individual_sims(individuals: &[u32]) -> Result<(), InputError> {
    let first = individuals[0];
    match individuals.iter().find(|&&i| i != first) {
        Some(&other) => Err(InputError::SeveralIndividuals { first, other }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::blank;
    use crate::characterise::{Canonical, StateCountParams, sim_state_counts, state_count};

    #[test]
    fn layout_errors_are_reported_not_panicked() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        let p = StateCountParams::default();
        assert_eq!(
            state_count(&TraceBatch::with_capacity(task, 0), &c, &p),
            Err(InputError::Empty)
        );
        let mut b = blank(task, 0, 1, 2);
        b.robot.swap(1, 2);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::Order { row: 1, .. })
        ));
        let mut b = blank(task, 0, 1, 2);
        truncate(&mut b, 10);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::Incomplete { seen: 3, .. })
        ));
        let mut b = blank(task, 0, 2, 2);
        b.sensors[4].pop();
        let e = state_count(&b, &c, &p).unwrap_err();
        assert!(e.to_string().contains("s_wall_4"), "{e}");
        let mut b = blank(task, 0, 2, 2);
        b.individual[14..].iter_mut().for_each(|i| *i = 1);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::SeveralIndividuals { first: 0, other: 1 })
        ));
        assert_eq!(sim_state_counts(&b, &c, 3).unwrap().len(), 2);
        let mut b = blank(task, 0, 2, 2);
        b.sim[14..].iter_mut().for_each(|i| *i = 0);
        b.sim[..14].iter_mut().for_each(|i| *i = 1);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::SimOrder { .. })
        ));
        let rs = blank(Task::ResourceSharing, 0, 1, 2);
        assert!(state_count(&rs, &c, &p).is_err());
    }

    fn truncate(b: &mut TraceBatch, n: usize) {
        for c in [&mut b.individual, &mut b.sim, &mut b.step, &mut b.robot] {
            c.truncate(n);
        }
        for c in [&mut b.x, &mut b.y, &mut b.heading, &mut b.energy] {
            c.truncate(n);
        }
        b.alive.truncate(n);
        b.sensors.iter_mut().for_each(|c| c.truncate(n));
        b.effectors.iter_mut().for_each(|c| c.truncate(n));
    }
}
