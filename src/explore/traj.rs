//! The robots' paths behind a point of the map: read from a generation's kept traces, or
//! re-simulated from the stored genome and the generation's condition seeds (the pipeline
//! is deterministic, so these are the rows the run would have written), then downsampled.
//!
//! **Downsampling.** Each robot's path keeps its position at steps `0, s, 2s, …` with
//! `s = ⌈steps / MAX_POINTS⌉` (at most [`MAX_POINTS`] points a robot a simulation), rounded
//! to the millimetre (16-bit integers, base64 in the page); a robot that dies has its
//! path end at the exact step and position of its death. Nothing else of the trace (sensors,
//! effectors, headings) goes into the page.

use std::path::Path;

use arrow_array::Array;
use rayon::prelude::*;

use super::ExploreError;
use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::evolve::neat::GenomeId;
use crate::evolve::spec::RunSpec;
use crate::report::load::{read_batches, u32s};
use crate::trace::TraceBatch;

/// The most points of a robot's path in one simulation.
pub const MAX_POINTS: u32 = 80;

/// Where an individual's paths come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Its generation's `traces.parquet`.
    Recorded,
    /// Re-simulated from its genome and the generation's condition seeds.
    Resimulated,
}

/// One robot's downsampled path.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotPath {
    /// Positions in millimetres, at steps `0, stride, 2·stride, …` (and the death step).
    pub points: Vec<[i16; 2]>,
    /// The step it died at (its last point is there), if it did.
    pub death: Option<u32>,
}

/// One simulation's paths.
#[derive(Clone, Debug, PartialEq)]
pub struct SimPaths {
    /// Steps simulated.
    pub steps: u32,
    /// The sampling stride.
    pub stride: u32,
    /// One path per robot.
    pub robots: Vec<RobotPath>,
}

/// An individual's simulations.
#[derive(Clone, Debug, PartialEq)]
pub struct Paths {
    /// Genome id.
    pub id: u32,
    /// The generation it was evaluated in.
    pub generation: u32,
    /// Recorded or re-simulated.
    pub source: Source,
    /// Its simulations, in order.
    pub sims: Vec<SimPaths>,
}

/// The stride for `steps` steps.
pub fn stride(steps: u32) -> u32 {
    steps.div_ceil(MAX_POINTS).max(1)
}

/// Millimetres of a coordinate in metres, clamped to 16 bits.
fn mm(v: f32) -> i16 {
    let m = (f64::from(v) * 1000.0).round();
    m.clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// A robot's position (mm) at a step and whether it is alive.
type Sample = ([i16; 2], bool);

/// The downsampled paths of one simulation's rows (`robots` robots, any row order).
pub fn downsample(batch: &TraceBatch, robots: usize) -> SimPaths {
    let steps = batch.step.iter().map(|&s| s + 1).max().unwrap_or(0);
    let s = stride(steps);
    // Rows by (robot, step): the trace's rows are step-major, but nothing relies on it.
    let mut pos: Vec<Vec<Option<Sample>>> = vec![vec![None; steps as usize]; robots];
    for r in 0..batch.len() {
        let (rb, st) = (batch.robot[r] as usize, batch.step[r] as usize);
        if rb < robots && st < steps as usize {
            pos[rb][st] = Some(([mm(batch.x[r]), mm(batch.y[r])], batch.alive[r]));
        }
    }
    let paths = pos
        .iter()
        .map(|rows| {
            let death = rows
                .iter()
                .position(|p| matches!(p, Some((_, false))))
                .map(|d| d as u32);
            let end = death.unwrap_or(steps);
            let mut points: Vec<[i16; 2]> = (0..end)
                .step_by(s as usize)
                .filter_map(|t| rows[t as usize].map(|(p, _)| p))
                .collect();
            if let Some(d) = death
                && let Some((p, _)) = rows[d as usize]
            {
                points.push(p);
            }
            RobotPath { points, death }
        })
        .collect();
    SimPaths {
        steps,
        stride: s,
        robots: paths,
    }
}

/// The paths of the individuals at `rows` (indices into the population) of generation `g`
/// from its kept `traces` (one row group per individual and simulation, in population
/// order).
pub fn recorded(
    traces: &Path,
    spec: &RunSpec,
    g: u32,
    ids: &[u32],
    rows: &[usize],
) -> Result<Vec<Paths>, ExploreError> {
    let err = |what: String| ExploreError::Read {
        path: traces.to_path_buf(),
        what,
    };
    let reader = crate::trace::TraceReader::open(traces).map_err(|e| err(e.to_string()))?;
    let meta = reader.meta().map_err(|e| err(e.to_string()))?;
    let sims = meta.sims.unwrap_or(0) as usize;
    if meta.individuals.as_deref() != Some(ids) || sims == 0 {
        return Err(err(format!(
            "its metadata does not name the population of generation {g} (individuals and sims)"
        )));
    }
    let task = spec.task;
    let cols = ["individual", "sim", "step", "robot", "x", "y", "alive"];
    let projected = crate::characterise::io::trace::ProjectedTrace::open(traces, task, &cols)
        .map_err(|e| err(e.to_string()))?;
    if projected.num_row_groups() != ids.len() * sims {
        return Err(err(format!(
            "{} row groups, expected {} individuals × {sims} simulations",
            projected.num_row_groups(),
            ids.len()
        )));
    }
    rows.par_iter()
        .map(|&i| {
            let mut batch = TraceBatch::with_capacity(task, 0);
            let mut out = Vec::with_capacity(sims);
            for k in 0..sims {
                projected
                    .read_row_group(i * sims + k, &mut batch)
                    .map_err(|e| err(e.to_string()))?;
                if batch.individual.iter().any(|&v| v != ids[i]) {
                    return Err(err(format!(
                        "row group {} does not hold individual {}",
                        i * sims + k,
                        ids[i]
                    )));
                }
                out.push(downsample(&batch, task.robots()));
            }
            Ok(Paths {
                id: ids[i],
                generation: g,
                source: Source::Recorded,
                sims: out,
            })
        })
        .collect()
}

/// The genomes of `genomes.parquet` in `gd` with the ids `want`, in that order.
pub fn genomes(gd: &Path, want: &[u32]) -> Result<Vec<Genome>, ExploreError> {
    let path = gd.join("genomes.parquet");
    let err = |what: String| ExploreError::Read {
        path: path.clone(),
        what,
    };
    let b = read_batches(&path).map_err(err)?;
    let ids = u32s(&b, "genome_id").map_err(err)?;
    let mut texts: Vec<String> = Vec::with_capacity(ids.len());
    for rb in &b {
        let c = rb
            .column_by_name("genome")
            .and_then(|c| c.as_any().downcast_ref::<arrow_array::StringArray>())
            .ok_or_else(|| err("no string column `genome`".into()))?;
        texts.extend((0..c.len()).map(|i| c.value(i).to_string()));
    }
    want.iter()
        .map(|&id| {
            let i = ids
                .iter()
                .position(|&x| x == id)
                .ok_or_else(|| err(format!("no genome {id}")))?;
            Genome::from_json(&texts[i], &path.display().to_string())
                .map_err(|e| err(e.to_string()))
        })
        .collect()
}

/// Re-simulates the individuals `ids` (with their `genomes`) of generation `g` of the run
/// of `spec`, each in its generation's conditions.
pub fn resimulated(spec: &RunSpec, g: u32, ids: &[u32], genomes: &[Genome]) -> Vec<Paths> {
    let seeds = crate::evolve::generation_conditions(spec, g, ids.iter().map(|&i| GenomeId(i)));
    let task = spec.task;
    let steps = spec.evaluation.steps;
    ids.par_iter()
        .zip(genomes)
        .zip(seeds)
        .map(|((&id, genome), seeds)| {
            let net = Network::new(genome);
            let tags: Vec<(u32, u32)> = (0..seeds.len() as u32).map(|k| (id, k)).collect();
            let mut outs: Vec<TraceBatch> = (0..seeds.len())
                .map(|_| TraceBatch::with_capacity(task, 0))
                .collect();
            crate::sim::simulate_networks(
                task,
                &spec.setting,
                &net,
                &seeds,
                steps,
                &tags,
                &mut outs,
            );
            Paths {
                id,
                generation: g,
                source: Source::Resimulated,
                sims: outs.iter().map(|b| downsample(b, task.robots())).collect(),
            }
        })
        .collect()
}

/// Standard base64 (with padding) of `bytes`.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A robot's points as base64 of little-endian 16-bit `x, y` pairs.
pub fn encode_points(points: &[[i16; 2]]) -> String {
    let mut b = Vec::with_capacity(points.len() * 4);
    for p in points {
        b.extend_from_slice(&p[0].to_le_bytes());
        b.extend_from_slice(&p[1].to_le_bytes());
    }
    base64(&b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::task::Task;

    #[test]
    fn base64_is_the_standard_alphabet_with_padding() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
        assert_eq!(base64(&[0xff, 0xfe]), "//4=");
    }

    #[test]
    fn downsampling_keeps_every_stride_th_step_and_the_death() {
        let task = Task::ResourceSharing;
        let mut b = TraceBatch::with_capacity(task, 0);
        let steps = 200u32;
        for t in 0..steps {
            for r in 0..2u32 {
                b.individual.push(0);
                b.sim.push(0);
                b.step.push(t);
                b.robot.push(r);
                b.x.push(t as f32 * 0.001);
                b.y.push(r as f32);
                // Robot 1 dies at step 101.
                b.alive.push(!(r == 1 && t >= 101));
            }
        }
        let p = downsample(&b, 2);
        assert_eq!((p.steps, p.stride), (200, 3));
        assert_eq!(p.robots[0].death, None);
        assert_eq!(p.robots[0].points.len(), 67); // 0, 3, …, 198
        assert_eq!(p.robots[0].points[1], [3, 0]);
        assert_eq!(p.robots[1].death, Some(101));
        // 0, 3, …, 99 (34 points) and the death at 101.
        assert_eq!(p.robots[1].points.len(), 35);
        assert_eq!(*p.robots[1].points.last().unwrap(), [101, 1000]);
        assert!(p.robots[0].points.len() <= MAX_POINTS as usize);
    }
}
