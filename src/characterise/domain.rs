//! The domain measures ([`domain`]): the task's hand-made characterisation (DESIGN
//! section 4), cluster and centre-of-mass samples for aggregation, survival, energy,
//! movement and station distance for resource sharing.

use super::Measure;
use super::canonical::Canonical;
use super::input::{InputError, check_len, one_individual_sims, sim_spans};
use super::measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial, SimVector, merge_vectors, vectors,
};
use crate::model::geometry::{norm2, point_f32};
use crate::model::task::{EFFECTOR_NAMES, Task, half_diagonal, mean_distance_to_centre};
use crate::model::world::{ARENA, ENERGY_MAX, MAX_SPEED, RADIUS, ROBOT_RANGE, STATION};
use crate::trace::TraceBatch;

/// The domain measure's parameters: none. [`Measure::Domain`] carries nothing; this unit
/// type is what its [`MeasureDef`] is implemented on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DomainParams;

impl MeasureDef for DomainParams {
    fn name(&self) -> &'static str {
        "domain"
    }

    fn help(&self) -> &'static str {
        "The task's domain measures; Euclidean distance"
    }

    fn keys(&self) -> &'static [&'static str] {
        &[]
    }

    fn with_keys(&self, _keys: &ParamKeys) -> Measure {
        Measure::Domain
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::json!({})
    }

    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }

    fn setting_name(&self) -> String {
        "domain".to_string()
    }

    fn distance(&self) -> DistanceKind {
        DistanceKind::Euclidean
    }

    fn shape(&self) -> Shape {
        Shape::Vector
    }

    fn element_names(&self, task: Task) -> &'static [&'static str] {
        domain_names(task)
    }

    fn vector_len(&self, task: Task) -> Option<usize> {
        Some(domain_names(task).len())
    }

    fn columns(&self, task: Task) -> Vec<&'static str> {
        let mut cols = vec!["x", "y"];
        if task.has_energy() {
            cols.extend(["alive", "energy"]);
            cols.extend(EFFECTOR_NAMES);
        }
        cols
    }

    fn partial_kind(&self) -> PartialKind {
        PartialKind {
            pass: "domain",
            params: [0, 0],
        }
    }

    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError> {
        Ok(sim_domain_vectors(rows, canon.task)?
            .into_iter()
            .map(SimPartial::Vector)
            .collect())
    }

    fn merge_partials(&self, partials: &[SimPartial], _task: Task) -> Characterisation {
        Characterisation::Vector(merge_vectors(&vectors(partials)))
    }

    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError> {
        Ok(Characterisation::Vector(domain(rows, canon.task)?))
    }
}

/// Samples of the aggregation domain characterisation.
pub const DOMAIN_SAMPLES: u32 = 10;

const AGGREGATION_DOMAIN: [&str; 20] = [
    "cm_0", "cm_1", "cm_2", "cm_3", "cm_4", "cm_5", "cm_6", "cm_7", "cm_8", "cm_9", "cl_0", "cl_1",
    "cl_2", "cl_3", "cl_4", "cl_5", "cl_6", "cl_7", "cl_8", "cl_9",
];

const RESOURCE_SHARING_DOMAIN: [&str; 4] = ["alive", "energy", "movement", "station_distance"];

/// Names of the domain vector's elements of `task`, in order.
pub fn domain_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Aggregation => &AGGREGATION_DOMAIN,
        Task::ResourceSharing => &RESOURCE_SHARING_DOMAIN,
    }
}

/// Number of clusters of the discs at (xs, ys), by single linkage over surface gap
/// < [`ROBOT_RANGE`] (centre distance − 2·[`RADIUS`]).
pub fn cluster_count(xs: &[f32], ys: &[f32]) -> usize {
    let n = xs.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut clusters = n;
    for i in 0..n {
        for j in i + 1..n {
            let d = point_f32(xs[i], ys[i]) - point_f32(xs[j], ys[j]);
            if norm2(&d).sqrt() - 2.0 * RADIUS < ROBOT_RANGE {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                    clusters -= 1;
                }
            }
        }
    }
    clusters
}

/// Per-simulation domain vectors of every simulation in `rows` (DESIGN section 4).
///
/// Aggregation (reads `x`, `y`): at steps t_k = ⌊(k+1)·T/10⌋ − 1, k = 0..10, cm_k = mean
/// distance to the centre of mass / half diagonal and cl_k = clusters / N; the vector is
/// [cm_0..cm_9, cl_0..cl_9]. Simulations need at least 10 steps.
///
/// Resource sharing (reads `x`, `y`, `alive`, `energy`, the effectors): alive robots at
/// the last step / N; mean energy / 1000 over alive robot-steps; mean movement
/// (|vl| + |vr|)/(2·0.12) of the applied wheel speeds (0 when halted) over alive
/// robot-steps; mean distance to the station / half diagonal over alive robot-steps
/// (the three means are 0 when no robot-step is alive).
pub fn sim_domain_vectors(rows: &TraceBatch, task: Task) -> Result<Vec<SimVector>, InputError> {
    let robots = task.robots();
    let spans = sim_spans(rows, robots)?;
    let n = rows.len();
    check_len("x", rows.x.len(), n)?;
    check_len("y", rows.y.len(), n)?;
    let hd = half_diagonal(ARENA);
    let mut out = Vec::with_capacity(spans.len());
    match task {
        Task::Aggregation => {
            for sp in spans {
                if sp.steps < DOMAIN_SAMPLES {
                    return Err(InputError::TooShort {
                        individual: sp.individual,
                        sim: sp.sim,
                        steps: sp.steps,
                        samples: DOMAIN_SAMPLES,
                    });
                }
                let s = DOMAIN_SAMPLES as usize;
                let mut values = vec![0.0; 2 * s];
                for k in 0..s {
                    let t = ((k as u64 + 1) * sp.steps as u64 / DOMAIN_SAMPLES as u64 - 1) as usize;
                    let a = sp.start + t * robots;
                    let (xs, ys) = (&rows.x[a..a + robots], &rows.y[a..a + robots]);
                    values[k] = mean_distance_to_centre(xs, ys) / hd;
                    values[s + k] = cluster_count(xs, ys) as f64 / robots as f64;
                }
                out.push(SimVector {
                    individual: sp.individual,
                    sim: sp.sim,
                    values,
                });
            }
        }
        Task::ResourceSharing => {
            check_len("alive", rows.alive.len(), n)?;
            check_len("energy", rows.energy.len(), n)?;
            for (name, c) in EFFECTOR_NAMES.iter().zip(&rows.effectors) {
                check_len(name, c.len(), n)?;
            }
            let [left, right, halt] = &rows.effectors;
            for sp in spans {
                let end = sp.start + sp.steps as usize * robots;
                let alive_t = rows.alive[end - robots..end].iter().filter(|&&a| a).count();
                let (mut count, mut energy, mut movement, mut dist) = (0u64, 0.0, 0.0, 0.0);
                for r in sp.start..end {
                    if !rows.alive[r] {
                        continue;
                    }
                    count += 1;
                    energy += rows.energy[r] as f64 / ENERGY_MAX;
                    if halt[r] as f64 <= 0.5 {
                        let vl = (2.0 * left[r] as f64 - 1.0) * MAX_SPEED;
                        let vr = (2.0 * right[r] as f64 - 1.0) * MAX_SPEED;
                        movement += (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED);
                    }
                    let d = point_f32(rows.x[r], rows.y[r]) - STATION;
                    dist += norm2(&d).sqrt() / hd;
                }
                let mean = |s: f64| if count == 0 { 0.0 } else { s / count as f64 };
                out.push(SimVector {
                    individual: sp.individual,
                    sim: sp.sim,
                    values: vec![
                        alive_t as f64 / robots as f64,
                        mean(energy),
                        mean(movement),
                        mean(dist),
                    ],
                });
            }
        }
    }
    Ok(out)
}

/// The domain vector of one individual's simulations in `rows`.
pub fn domain(rows: &TraceBatch, task: Task) -> Result<Vec<f64>, InputError> {
    let sims = sim_domain_vectors(rows, task)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_vectors(&sims))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::{blank, set};

    #[test]
    fn aggregation_domain_vector() {
        let task = Task::Aggregation;
        // 10 steps: samples at t_k = k. At every step robots 0..3 sit in a tight row and
        // robots 3..7 far apart, except at step 9, where all are at one point's ring.
        let steps = 10;
        let mut b = blank(task, 0, 1, steps);
        let pos = |t: u32, r: usize| -> (f32, f32) {
            if t == 9 {
                return (1.0 + 0.09 * r as f32, 1.0);
            }
            match r {
                0..=2 => (0.5 + 0.1 * r as f32, 0.5),
                _ => (0.5 + 0.6 * (r - 2) as f32, 2.5),
            }
        };
        for t in 0..steps {
            for r in 0..7 {
                let (x, y) = pos(t, r);
                b.x[t as usize * 7 + r] = x;
                b.y[t as usize * 7 + r] = y;
            }
        }
        let v = domain(&b, task).unwrap();
        assert_eq!(v.len(), 20);
        let hd = 3.0 * 2f64.sqrt() / 2.0;
        for k in 0..10 {
            let a = k * 7;
            let md = mean_distance_to_centre(&b.x[a..a + 7], &b.y[a..a + 7]);
            assert_eq!(v[k], md / hd);
            // Steps 0..9: one cluster of 3 (gaps 0.02) and 4 singletons (gaps 0.52).
            let cl = if k == 9 { 1.0 / 7.0 } else { 5.0 / 7.0 };
            assert_eq!(v[10 + k], cl, "k {k}");
        }
        // 25 steps: samples at ⌊(k+1)·2.5⌋ − 1 = 1, 4, 6, 9, 11, 14, 16, 19, 21, 24. Robot
        // 0 moves away with t; the others stay in one cluster (gaps 0.22 < 0.25).
        let mut b = blank(task, 0, 1, 25);
        for t in 0..25 {
            b.x[t * 7] = 0.5 - 0.3 + 0.01 * t as f32;
            b.y[t * 7] = 2.0;
        }
        let v = domain(&b, task).unwrap();
        for (k, t) in [1, 4, 6, 9, 11, 14, 16, 19, 21, 24].into_iter().enumerate() {
            let a = t * 7;
            let md = mean_distance_to_centre(&b.x[a..a + 7], &b.y[a..a + 7]);
            assert_eq!(v[k], md / hd, "k {k}");
            assert_eq!(v[10 + k], 2.0 / 7.0);
        }
        let short = blank(task, 0, 1, 9);
        assert!(matches!(
            domain(&short, task),
            Err(InputError::TooShort { .. })
        ));
    }

    #[test]
    fn resource_sharing_domain_vector_with_a_dead_robot() {
        let task = Task::ResourceSharing;
        // 2 steps, 3 robots. Robot 2 is dead at step 1 (and so at the end).
        let mut b = blank(task, 0, 1, 2);
        // Robot 0: full speed forward (left = right = 1), energy 800, at the station.
        // Robot 1: halted, energy 500, at (1.5, 0.5). Robot 2: left 0.75 right 0.5,
        // energy 200 at step 0, at (0, 0); dead at step 1.
        for t in 0..2 {
            let a = t * 3;
            set(&mut b, task, a, "e_left", 1.0);
            set(&mut b, task, a, "e_right", 1.0);
            b.energy[a] = 800.0;
            b.x[a] = 1.5;
            b.y[a] = 1.5;
            set(&mut b, task, a + 1, "e_halt", 1.0);
            set(&mut b, task, a + 1, "e_left", 1.0);
            b.energy[a + 1] = 500.0;
            b.x[a + 1] = 1.5;
            b.y[a + 1] = 0.5;
            b.x[a + 2] = 0.0;
            b.y[a + 2] = 0.0;
        }
        set(&mut b, task, 2, "e_left", 0.75);
        set(&mut b, task, 2, "e_right", 0.5);
        b.energy[2] = 200.0;
        b.alive[5] = false;
        b.energy[5] = 0.0;
        let v = domain(&b, task).unwrap();
        let hd = 3.0 * 2f64.sqrt() / 2.0;
        let want = [
            2.0 / 3.0,
            (0.8 * 2.0 + 0.5 * 2.0 + 0.2) / 5.0,
            (1.0 * 2.0 + 0.0 * 2.0 + 0.25) / 5.0,
            (0.0 + 1.0 * 2.0 / hd + hd / hd) / 5.0,
        ];
        for (a, e) in v.iter().zip(want) {
            assert!((a - e).abs() < 1e-12, "{v:?} vs {want:?}");
        }
    }
}
