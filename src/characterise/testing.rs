//! Helpers of the unit tests of the measures: hand-built batches and simulated ones, and
//! an external measure.

use super::{Canonical, DistanceKind, ExternalInput, ExternalMeasure, ExternalOutput, FileDigest};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::TraceBatch;

/// Two simulations of `steps` steps of random genome `genome_seed` (individual 0,
/// simulations 0 and 1, condition seeds `seed` and `seed + 1`), in one batch.
pub(super) fn two_simulations(task: Task, genome_seed: u64, seed: u64, steps: u32) -> TraceBatch {
    let net = crate::controller::network::Network::new(&crate::controller::genome::Genome::random(
        task,
        genome_seed,
    ));
    let mut b = TraceBatch::with_capacity(task, 0);
    for k in 0..2 {
        crate::sim::simulate_network(
            task,
            &crate::model::setting::Setting::default(),
            &net,
            seed + k as u64,
            steps,
            (0, k),
            &mut b,
        );
    }
    b
}

/// A batch of `task` with `steps` steps of every robot, all values 0, all alive, for
/// individual `ind` and sims `0..sims`.
pub(super) fn blank(task: Task, ind: u32, sims: u32, steps: u32) -> TraceBatch {
    let n = task.robots();
    let mut b = TraceBatch::with_capacity(task, 0);
    for s in 0..sims {
        for t in 0..steps {
            for r in 0..n {
                b.individual.push(ind);
                b.sim.push(s);
                b.step.push(t);
                b.robot.push(r as u32);
                b.x.push(0.5 + r as f32 * 0.3);
                b.y.push(1.0);
                b.heading.push(0.0);
                if task.has_energy() {
                    b.energy.push(1000.0);
                }
                b.alive.push(true);
                b.sensors.iter_mut().for_each(|c| c.push(0.0));
                b.effectors.iter_mut().for_each(|c| c.push(0.0));
            }
        }
    }
    b
}

pub(super) fn set(b: &mut TraceBatch, task: Task, row: usize, name: &str, v: f32) {
    if let Some(i) = task.sensor_names().iter().position(|&n| n == name) {
        b.sensors[i][row] = v;
    } else {
        let i = EFFECTOR_NAMES.iter().position(|&n| n == name).unwrap();
        b.effectors[i][row] = v;
    }
}

/// Discretised canonical bytes of a row, computed directly from the definition.
pub(super) fn bytes_of(c: &Canonical, b: &TraceBatch, row: usize, k: u32) -> Vec<u8> {
    c.vector(b, row)
        .iter()
        .map(|v| (v * (k - 1) as f64).round() as u8)
        .collect()
}

/// The external measure `python3 g.py ARGS…` of the unit tests: a vector compared by the
/// Manhattan distance, depending on `g.py` (digest `00`), a 5 s timeout, the traces in a
/// file, every column.
pub(crate) fn grid_measure(args: &[&str]) -> ExternalMeasure {
    ExternalMeasure {
        command: ["python3", "g.py"]
            .iter()
            .chain(args)
            .map(|s| s.to_string())
            .collect(),
        output: ExternalOutput::Vector,
        distance: DistanceKind::Manhattan,
        files: vec![FileDigest {
            path: "g.py".into(),
            blake3: "00".into(),
        }],
        timeout_s: 5,
        input: ExternalInput::File,
        columns: None,
    }
}
