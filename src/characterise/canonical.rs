//! The canonical state vector ([`Canonical`]): which trace columns each element reads and
//! how it is normalised, shared by the state counts, the average state and (its raw
//! columns) the Hamming measure.
//!
//! The vector compresses each 8-sector array to four values (the highest normalised
//! proximity of the overlapping triples front {7,0,1}, left {1,2,3}, back {3,4,5}, right
//! {5,6,7}) and normalises every value to [0, 1] with its field's `min`/`max`:
//! v' = clamp((v − min)/(max − min), 0, 1), in f64 from the stored f32. Sectors are
//! normalised before the maximum is taken (the two orders agree whenever the sectors of an
//! array share their range, as they do in every trace the simulator writes).

use std::collections::BTreeMap;

use super::input::{InputError, check_len};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::TraceBatch;

/// Sector triples of the compression, in element order: front, left, back, right.
pub const TRIPLES: [[usize; 3]; 4] = [[7, 0, 1], [1, 2, 3], [3, 4, 5], [5, 6, 7]];

const AGGREGATION_CANONICAL: [&str; 12] = [
    "wall_front",
    "wall_left",
    "wall_back",
    "wall_right",
    "robot_front",
    "robot_left",
    "robot_back",
    "robot_right",
    "near",
    "left",
    "right",
    "halt",
];

const RESOURCE_SHARING_CANONICAL: [&str; 17] = [
    "wall_front",
    "wall_left",
    "wall_back",
    "wall_right",
    "robot_front",
    "robot_left",
    "robot_back",
    "robot_right",
    "station_front",
    "station_left",
    "station_back",
    "station_right",
    "on_station",
    "energy",
    "left",
    "right",
    "halt",
];

/// Names of the canonical state vector's elements of `task`, in order.
pub fn canonical_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Aggregation => &AGGREGATION_CANONICAL,
        Task::ResourceSharing => &RESOURCE_SHARING_CANONICAL,
    }
}

/// A value column of a trace batch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Column {
    Sensor(usize),
    Effector(usize),
}

/// One source column of an element, with its normalisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Source {
    pub(super) column: Column,
    /// Field `min`.
    pub(super) lo: f64,
    /// Field `max − min` (> 0).
    pub(super) span: f64,
}

/// One element of the canonical vector: one column, the maximum of a sector triple, the
/// effective stop, or an applied wheel speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Element {
    One(Source),
    Max3([Source; 3]),
    /// `halt` as the effective binary stop: 1 when the raw output is > 0.5, else 0 (the
    /// authors' `isHardStopped() ? 1 : −1`, normalised).
    Stop(Column),
    /// A wheel as applied: the output, or its middle (speed 0) when halted, normalised with
    /// the wheel's range (the authors read the kinematics' velocities). The column is
    /// `halt`'s.
    Wheel(Source, Column),
}

/// Raw `halt` outputs above this stop the robot (DESIGN section 3).
pub(super) const HALT_THRESHOLD: f32 = 0.5;

/// The effector value of a halted robot's wheel: speed 0.
const WHEEL_AT_REST: f32 = 0.5;

/// The applied wheel output: `v`, or [`WHEEL_AT_REST`] when `halt` stops the robot.
#[inline(always)]
pub(super) fn applied(v: f32, halt: f32) -> f32 {
    if halt > HALT_THRESHOLD {
        WHEEL_AT_REST
    } else {
        v
    }
}

/// The effective stop, normalised: 1 halted, 0 moving.
#[inline(always)]
pub(super) fn stop(halt: f32) -> f64 {
    if halt > HALT_THRESHOLD { 1.0 } else { 0.0 }
}

/// The canonical state vector of a task with the value ranges of one trace: which columns
/// each element reads and how each is normalised.
#[derive(Clone, Debug, PartialEq)]
pub struct Canonical {
    pub(super) task: Task,
    pub(super) elements: Vec<Element>,
    /// Source column names, for error messages and projections.
    pub(super) columns: Vec<&'static str>,
    /// Every raw sensor then effector column, in trace schema order, with its range (the
    /// Hamming measure binarises these, not the compressed vector).
    pub(super) raw: Vec<Source>,
}

impl Canonical {
    /// The canonical vector of `task` with the `(min, max)` ranges of the trace's sensor
    /// and effector fields (as [`crate::trace::TraceReader::ranges`] gives them).
    pub fn new(task: Task, ranges: &BTreeMap<String, (f64, f64)>) -> Result<Self, InputError> {
        let sensors = task.sensor_names();
        let source = |name: &'static str| -> Result<Source, InputError> {
            let column = match sensors.iter().position(|&n| n == name) {
                Some(i) => Column::Sensor(i),
                None => Column::Effector(
                    EFFECTOR_NAMES
                        .iter()
                        .position(|&n| n == name)
                        .expect("canonical sources are task columns"),
                ),
            };
            let &(lo, hi) = ranges.get(name).ok_or_else(|| InputError::Range {
                column: name.to_string(),
                what: "no `min`/`max` range".into(),
            })?;
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(InputError::Range {
                    column: name.to_string(),
                    what: format!("range [{lo}, {hi}] is not a finite interval with max > min"),
                });
            }
            Ok(Source {
                column,
                lo,
                span: hi - lo,
            })
        };
        let find = |prefix: &str, sector: usize| -> &'static str {
            let name = format!("{prefix}{sector}");
            sensors
                .iter()
                .copied()
                .find(|&n| n == name)
                .expect("task has the sector column")
        };
        let mut arrays = vec!["s_wall_", "s_robot_"];
        if task.has_energy() {
            arrays.push("s_station_");
        }
        let mut names: Vec<&'static str> = Vec::new();
        let mut elements = Vec::new();
        for prefix in arrays {
            for t in TRIPLES {
                let cols = t.map(|s| find(prefix, s));
                names.extend(cols);
                elements.push(Element::Max3([
                    source(cols[0])?,
                    source(cols[1])?,
                    source(cols[2])?,
                ]));
            }
        }
        let singles: &[&'static str] = match task {
            Task::Aggregation => &["s_near", "e_left", "e_right", "e_halt"],
            Task::ResourceSharing => &["s_on_station", "s_energy", "e_left", "e_right", "e_halt"],
        };
        let halt = Column::Effector(2);
        for &n in singles {
            names.push(n);
            elements.push(match n {
                "e_halt" => {
                    source(n)?; // its range must still be present and valid
                    Element::Stop(halt)
                }
                "e_left" | "e_right" => {
                    names.push("e_halt");
                    Element::Wheel(source(n)?, halt)
                }
                _ => Element::One(source(n)?),
            });
        }
        debug_assert_eq!(elements.len(), canonical_names(task).len());
        let mut columns: Vec<&'static str> = Vec::new();
        for n in names {
            if !columns.contains(&n) {
                columns.push(n);
            }
        }
        let mut raw = Vec::with_capacity(sensors.len() + EFFECTOR_NAMES.len());
        for &n in sensors.iter().chain(&EFFECTOR_NAMES) {
            raw.push(source(n)?);
        }
        Ok(Canonical {
            task,
            elements,
            columns,
            raw,
        })
    }

    /// The canonical vector of `task` with the ranges the simulator writes in its trace
    /// schema ([`crate::trace::schema`]), for in-memory batches.
    pub fn for_task(task: Task) -> Self {
        let schema = crate::trace::schema(task);
        let mut ranges = BTreeMap::new();
        for f in schema.fields() {
            let md = f.metadata();
            if let (Some(lo), Some(hi)) = (md.get("min"), md.get("max")) {
                let lo: f64 = lo.parse().expect("schema min is numeric");
                let hi: f64 = hi.parse().expect("schema max is numeric");
                ranges.insert(f.name().to_string(), (lo, hi));
            }
        }
        Canonical::new(task, &ranges).expect("the trace schema has every range")
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Number of elements n (12 for aggregation, 17 for resource sharing).
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// Whether the vector has no elements (never, for a task).
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Element names, in order.
    pub fn names(&self) -> &'static [&'static str] {
        canonical_names(self.task)
    }

    /// The trace columns the vector reads (sensors and effectors), each once.
    pub fn columns(&self) -> &[&'static str] {
        &self.columns
    }

    /// The normalised canonical vector of row `row` (for tests and inspection; the
    /// measures compute it column-wise).
    pub fn vector(&self, rows: &TraceBatch, row: usize) -> Vec<f64> {
        self.elements
            .iter()
            .map(|e| match *e {
                Element::One(s) => norm(col(rows, s.column)[row], s),
                Element::Max3(s) => s
                    .iter()
                    .map(|s| norm(col(rows, s.column)[row], *s))
                    .fold(f64::NEG_INFINITY, f64::max),
                Element::Stop(h) => stop(col(rows, h)[row]),
                Element::Wheel(s, h) => {
                    norm(applied(col(rows, s.column)[row], col(rows, h)[row]), s)
                }
            })
            .collect()
    }

    /// Checks that the batch has the task's columns with one value per row.
    pub(super) fn check_columns(&self, rows: &TraceBatch) -> Result<(), InputError> {
        let n = rows.len();
        if rows.sensors.len() != self.task.n_inputs() {
            return Err(InputError::SensorColumns {
                found: rows.sensors.len(),
                expected: self.task.n_inputs(),
                task: self.task,
            });
        }
        for (name, c) in self.task.sensor_names().iter().zip(&rows.sensors) {
            check_len(name, c.len(), n)?;
        }
        for (name, c) in EFFECTOR_NAMES.iter().zip(&rows.effectors) {
            check_len(name, c.len(), n)?;
        }
        Ok(())
    }
}

#[inline(always)]
pub(super) fn col(rows: &TraceBatch, c: Column) -> &[f32] {
    match c {
        Column::Sensor(i) => &rows.sensors[i],
        Column::Effector(i) => &rows.effectors[i],
    }
}

/// v' = clamp((v − min)/(max − min), 0, 1) in f64.
#[inline(always)]
pub(super) fn norm(v: f32, s: Source) -> f64 {
    ((v as f64 - s.lo) / s.span).clamp(0.0, 1.0)
}

/// round(x) half away from zero, for x ≥ 0 (x − trunc(x) is exact).
#[inline(always)]
pub(super) fn level(x: f64) -> u32 {
    let t = x as u32;
    t + ((x - t as f64) >= 0.5) as u32
}

/// The trace columns the canonical vector is made of besides the id columns: `alive`,
/// every sensor and every effector (the columns the state-count measures read).
pub(super) fn canonical_columns(task: Task) -> Vec<&'static str> {
    let mut cols = vec!["alive"];
    cols.extend(task.sensor_names());
    cols.extend(EFFECTOR_NAMES);
    cols
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::{blank, set};

    #[test]
    fn level_rounds_half_away_from_zero() {
        for x in [
            0.0,
            0.25,
            0.5,
            0.49999999999999994,
            1.5,
            2.5,
            1.0,
            253.5,
            254.0,
        ] {
            assert_eq!(level(x), x.round() as u32, "{x}");
        }
        let mut rng = crate::rng::stream(3, crate::rng::Purpose::Reproduction, &[77]);
        for _ in 0..100_000 {
            let x = rng.uniform(0.0, 254.0);
            assert_eq!(level(x), x.round() as u32, "{x}");
        }
        // Exact halves of the f32 grid scaled by K − 1.
        for k in 2..=255u32 {
            for i in 0..=64 {
                let x = (i as f32 / 64.0) as f64 * (k - 1) as f64;
                assert_eq!(level(x), x.round() as u32, "{x}");
            }
        }
    }

    #[test]
    fn canonical_compresses_triples_in_order() {
        let task = Task::Aggregation;
        let mut b = blank(task, 0, 1, 1);
        set(&mut b, task, 0, "s_wall_0", 0.2);
        set(&mut b, task, 0, "s_wall_7", 0.6); // front and right
        set(&mut b, task, 0, "s_wall_3", 0.9); // left and back
        set(&mut b, task, 0, "s_robot_5", 0.4); // back and right
        set(&mut b, task, 0, "s_robot_2", 0.3); // left
        set(&mut b, task, 0, "s_near", 0.5);
        set(&mut b, task, 0, "e_left", 0.1);
        set(&mut b, task, 0, "e_right", 0.7);
        set(&mut b, task, 0, "e_halt", 1.0);
        let c = Canonical::for_task(task);
        let v = c.vector(&b, 0);
        let f = |x: f32| x as f64;
        assert_eq!(
            v,
            vec![
                f(0.6),
                f(0.9),
                f(0.9),
                f(0.6),
                0.0,
                f(0.3),
                f(0.4),
                f(0.4),
                0.5,
                0.5, // halted: the wheels as applied (speed 0), not the outputs 0.1, 0.7
                0.5,
                1.0
            ]
        );
        // Moving (halt 0.5 is not > 0.5): the outputs, and the stop reads 0.
        set(&mut b, task, 0, "e_halt", 0.5);
        let v = c.vector(&b, 0);
        assert_eq!(&v[9..], &[f(0.1), f(0.7), 0.0]);
        assert_eq!(c.names().len(), 12);
        assert_eq!(c.columns().len(), 20);
        assert_eq!(
            Canonical::for_task(Task::ResourceSharing).columns().len(),
            29
        );
    }

    #[test]
    fn canonical_normalises_by_field_range() {
        let task = Task::Aggregation;
        let mut ranges = BTreeMap::new();
        for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
            ranges.insert(n.to_string(), (0.0, 1.0));
        }
        ranges.insert("s_near".into(), (-1.0, 3.0));
        ranges.insert("e_halt".into(), (0.5, 1.0));
        let c = Canonical::new(task, &ranges).unwrap();
        let mut b = blank(task, 0, 1, 1);
        set(&mut b, task, 0, "s_near", 1.0); // (1 + 1)/4
        set(&mut b, task, 0, "e_halt", 0.25); // below min: clamped to 0
        let v = c.vector(&b, 0);
        assert_eq!(v[8], 0.5);
        assert_eq!(v[11], 0.0);
        ranges.remove("s_robot_4");
        let e = Canonical::new(task, &ranges).unwrap_err();
        assert!(e.to_string().contains("s_robot_4"), "{e}");
        ranges.insert("s_robot_4".into(), (1.0, 1.0));
        assert!(Canonical::new(task, &ranges).is_err());
    }
}
