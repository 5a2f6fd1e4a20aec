//! The baseline of `swarmtrace bench sim`: a plain scalar loop of the same work as the
//! simulator ([`crate::sim`]), written the textbook way, used only to put the simulator's
//! speed in proportion (issue 15: "≥ 2× the plain scalar loop of the same work, per core").
//!
//! The same world: the same tasks, constants ([`crate::model::world`]), start poses
//! ([`crate::sim::initial_poses_with`]), sensor models (the authors' ray belts or the exact
//! sectors, the refresh rate, the obstacle targets, the `near` sensor, the input encoding),
//! network semantics, differential drive, collisions, energy and charging rules of the
//! setting. Written as a plain loop is:
//!
//! - the robots are an array of structs ([`Robot`]);
//! - every step, for each robot in turn, its sensors are computed one by one, by brute
//!   force: for the ray model every ray of every belt is tested against every wall and
//!   every other robot (or the station) with the analytic helpers of
//!   [`crate::sim::rays`], with no culling by distance and no batching; for the exact model
//!   every wall and every other robot is visited for every robot (each pair twice);
//! - then that robot's network is evaluated alone, node by node in a topological order,
//!   each node summing over a `Vec` of its incoming links ([`PlainNet`]);
//! - once every robot has acted, the robots are moved in index order (each move checked
//!   against the walls and every robot) and, in resource sharing, drained and charged.
//!
//! Sensing and acting come before any move, as in [`crate::sim::World::step`], so that it
//! is the same world (a loop that moved robot i before sensing robot i + 1 would simulate
//! another one). The arithmetic is written in the simulator's order, so its poses, energy
//! and fitness equal the simulator's bit for bit (tested below), which shows that it does
//! the same work.
//!
//! **It records nothing.** The simulator's in-memory figure records every robot-step's
//! trace row into a [`crate::trace::TraceBatch`] and computes the fitness from those rows;
//! the plain loop keeps only what the fitness needs (the energy sum on the way, the last
//! step's poses), which favours the baseline. Dead robots are skipped (the simulator's
//! batched network also computes their lanes), which favours it too.

use crate::controller::genome::{Activation, Genome, NodeKind};
use crate::controller::network::{SIGMOID_SLOPE, tanh};
use crate::model::geometry::{Point, Rotation, Vector, direction, norm2, rotation};
use crate::model::setting::{
    ChargeRule, InputEncoding, NearSensor, ObstacleTargets, SensorModel, Setting,
};
use crate::model::task::{N_OUTPUTS, SECTORS, Task, half_diagonal, mean_distance_to_centre};
use crate::model::world::*;
use crate::sim::rays::{Belt, belt_sectors, first_in_disc, first_in_walls};
use crate::sim::sector;
use crate::sim::sensors::proximity;

/// Where a link reads its value: a node's activation of this step, or of the previous
/// step (a recurrent link). Nodes by dense index: inputs, outputs, then hidden by id.
#[derive(Clone, Copy, Debug)]
enum Source {
    Now(usize),
    Prev(usize),
}

/// One hidden or output node: its incoming links, in the order they are summed.
#[derive(Clone, Debug)]
struct PlainNode {
    index: usize,
    bias: f64,
    /// The sigmoid's factor f of 1/(1 + e^(f·x)) (−4.9 by default).
    factor: f64,
    tanh: bool,
    links: Vec<(Source, f64)>,
}

/// A genome's network for one robot at a time: the nodes in a topological order of the
/// feed-forward links, each with its incoming links.
///
/// The links are classified as [`crate::controller::network::Network`] does (taking the
/// enabled links in innovation order, a link that closes a cycle is recurrent), and each
/// node sums `bias + Σ links from inputs + Σ from nodes + Σ recurrent`, each in
/// innovation order: the network's fold order, so the activations are the same bits.
#[derive(Clone, Debug)]
pub struct PlainNet {
    n_inputs: usize,
    n_nodes: usize,
    nodes: Vec<PlainNode>,
    recurrent: bool,
}

impl PlainNet {
    /// The network of a (valid) genome.
    pub fn new(g: &Genome) -> PlainNet {
        let n_inputs = g.n_inputs();
        let mut genes: Vec<_> = g.nodes.iter().collect();
        genes.sort_by_key(|n| (n.kind == NodeKind::Hidden, n.id));
        let index = |id: u32| {
            genes
                .iter()
                .position(|n| n.id == id)
                .expect("a genome node")
        };
        let n = genes.len();
        let mut links: Vec<_> = g.links.iter().filter(|l| l.enabled).collect();
        links.sort_by_key(|l| l.innovation);
        let mut forward: Vec<(usize, usize)> = Vec::new();
        // (group: 0 from an input, 1 from a node, 2 recurrent; source; weight)
        let mut incoming: Vec<Vec<(u8, Source, f64)>> = vec![Vec::new(); n];
        let mut recurrent = false;
        for l in links {
            let (s, t) = (index(l.source), index(l.target));
            if s == t || reaches(&forward, n, t, s) {
                incoming[t].push((2, Source::Prev(s), l.weight));
                recurrent = true;
            } else {
                forward.push((s, t));
                let group = if s < n_inputs { 0 } else { 1 };
                incoming[t].push((group, Source::Now(s), l.weight));
            }
        }
        // Topological order: repeatedly the lowest node whose feed-forward sources are
        // all placed (inputs have no incoming links).
        let mut placed = vec![false; n];
        placed[..n_inputs].fill(true);
        let mut nodes = Vec::with_capacity(n - n_inputs);
        while nodes.len() < n - n_inputs {
            let i = (n_inputs..n)
                .find(|&i| !placed[i] && forward.iter().all(|&(s, t)| t != i || placed[s]))
                .expect("the feed-forward links are acyclic");
            placed[i] = true;
            let mut ls = std::mem::take(&mut incoming[i]);
            ls.sort_by_key(|l| l.0); // stable: innovation order within a group
            let (factor, tanh) = match genes[i].activation {
                None => (-SIGMOID_SLOPE, false),
                Some(Activation::Sigmoid(f)) => (f, false),
                Some(Activation::Tanh) => (0.0, true),
            };
            nodes.push(PlainNode {
                index: i,
                bias: genes[i].bias,
                factor,
                tanh,
                links: ls.into_iter().map(|(_, s, w)| (s, w)).collect(),
            });
        }
        PlainNet {
            n_inputs,
            n_nodes: n,
            nodes,
            recurrent,
        }
    }

    /// One update of one robot's network: `act` holds every node's activation (inputs
    /// first), `prev` the previous step's.
    fn step(&self, inputs: &[f64], act: &mut [f64], prev: &mut [f64]) -> [f64; N_OUTPUTS] {
        if self.recurrent {
            prev.copy_from_slice(act);
        }
        act[..self.n_inputs].copy_from_slice(inputs);
        for node in &self.nodes {
            let mut sum = node.bias;
            for &(src, w) in &node.links {
                let a = match src {
                    Source::Now(j) => act[j],
                    Source::Prev(j) => prev[j],
                };
                sum += w * a;
            }
            act[node.index] = if node.tanh {
                tanh(sum)
            } else {
                1.0 / (1.0 + crate::fmath::exp(node.factor * sum))
            };
        }
        let o = self.n_inputs;
        [act[o], act[o + 1], act[o + 2]]
    }
}

/// Whether `to` is reachable from `from` along the `edges` among `n` nodes.
fn reaches(edges: &[(usize, usize)], n: usize, from: usize, to: usize) -> bool {
    let mut stack = vec![from];
    let mut seen = vec![false; n];
    while let Some(v) = stack.pop() {
        if v == to {
            return true;
        }
        if !std::mem::replace(&mut seen[v], true) {
            stack.extend(edges.iter().filter(|e| e.0 == v).map(|e| e.1));
        }
    }
    false
}

/// One robot of the plain loop.
#[derive(Clone, Debug)]
pub struct Robot {
    /// Centre, m.
    pub x: f64,
    /// Centre, m.
    pub y: f64,
    /// Heading, rad in [0, 2π).
    pub heading: f64,
    /// The rotation of the heading ([`rotation`] of it).
    rot: Rotation,
    /// Energy, units.
    pub energy: f64,
    /// Whether it is alive.
    pub alive: bool,
    /// The last sensor reading (proximities, in the task's input order).
    sensors: Vec<f64>,
    /// The network inputs (the encoded reading).
    inputs: Vec<f64>,
    /// Effectors: left, right, halt.
    outputs: [f64; N_OUTPUTS],
    /// Network activations of this step and of the previous one.
    act: Vec<f64>,
    prev: Vec<f64>,
}

impl Robot {
    fn position(&self) -> Point {
        Point::new(self.x, self.y)
    }
}

/// The world of the plain loop.
#[derive(Clone, Debug)]
pub struct PlainWorld {
    task: Task,
    setting: Setting,
    /// The robots.
    pub robots: Vec<Robot>,
    /// The robot holding the charging station.
    pub charger: Option<usize>,
    held: u32,
    charging_now: bool,
    /// Obstacle, robot and station belts (ray model).
    belts: [Belt; 3],
}

/// cos and sin of π/8 (the sector boundaries are at k·45° − 22.5°).
const COS_PI_8: f64 = 0.923_879_532_511_286_7;
const SIN_PI_8: f64 = 0.382_683_432_365_089_8;
/// Sector boundary rays relative to the heading, (cos, sin) of k·π/4 − π/8.
const BOUNDARY: [Vector; SECTORS] = [
    Vector::new(COS_PI_8, -SIN_PI_8),
    Vector::new(COS_PI_8, SIN_PI_8),
    Vector::new(SIN_PI_8, COS_PI_8),
    Vector::new(-SIN_PI_8, COS_PI_8),
    Vector::new(-COS_PI_8, SIN_PI_8),
    Vector::new(-COS_PI_8, -SIN_PI_8),
    Vector::new(-SIN_PI_8, -COS_PI_8),
    Vector::new(SIN_PI_8, -COS_PI_8),
];

impl PlainWorld {
    /// The robots of condition `condition_seed` at their start poses, full energy.
    pub fn new(task: Task, setting: &Setting, net: &PlainNet, condition_seed: u64) -> Self {
        let poses = crate::sim::initial_poses_with(task, condition_seed, &setting.placement);
        let robots = poses
            .iter()
            .map(|p| {
                let heading = p.heading.rem_euclid(std::f64::consts::TAU);
                Robot {
                    x: p.position.x,
                    y: p.position.y,
                    heading,
                    rot: rotation(heading),
                    energy: ENERGY_MAX,
                    alive: true,
                    sensors: vec![0.0; task.n_inputs()],
                    inputs: vec![0.0; task.n_inputs()],
                    outputs: [0.0; N_OUTPUTS],
                    act: vec![0.0; net.n_nodes],
                    prev: vec![0.0; net.n_nodes],
                }
            })
            .collect();
        PlainWorld {
            task,
            setting: *setting,
            robots,
            charger: None,
            held: 0,
            charging_now: false,
            belts: [
                Belt::new(8, RADIUS, WALL_RANGE),
                Belt::new(16, RADIUS, ROBOT_RANGE),
                Belt::new(24, RAY_STATION_START, STATION_RANGE),
            ],
        }
    }

    /// One control step: every alive robot senses (on refresh steps) and acts, then every
    /// robot moves.
    pub fn step(&mut self, net: &PlainNet, t: u32) {
        let refresh = t.is_multiple_of(self.setting.sensor_period());
        let authors = self.setting.network.inputs == InputEncoding::Authors;
        // The range sensors (wall, robot, station arrays) come first in the input order.
        let ranges = 2 * SECTORS + if self.task.has_energy() { SECTORS } else { 0 };
        for i in 0..self.robots.len() {
            if !self.robots[i].alive {
                self.robots[i].outputs = [0.5, 0.5, 1.0];
                continue;
            }
            if refresh {
                let mut s = std::mem::take(&mut self.robots[i].sensors);
                self.sense(i, &mut s);
                self.robots[i].sensors = s;
            }
            let r = &mut self.robots[i];
            for (k, (x, &v)) in r.inputs.iter_mut().zip(&r.sensors).enumerate() {
                *x = match (authors, k < ranges) {
                    (false, _) => v,
                    (true, true) => -2.0 * v + 1.0,
                    (true, false) => 2.0 * v + -1.0,
                };
            }
            r.outputs = net.step(&r.inputs, &mut r.act, &mut r.prev);
        }
        self.advance();
    }

    /// Robot `i`'s sensor values, in the task's input order.
    fn sense(&self, i: usize, out: &mut [f64]) {
        out.fill(0.0);
        let me = &self.robots[i];
        let (c, rot) = (me.position(), &me.rot);
        let (wall, rest) = out.split_at_mut(SECTORS);
        let (rob, rest) = rest.split_at_mut(SECTORS);
        let wall: &mut [f64; SECTORS] = wall.try_into().expect("8 sectors");
        let rob: &mut [f64; SECTORS] = rob.try_into().expect("8 sectors");
        let with_robots = self.setting.sensors.obstacles == ObstacleTargets::WallsAndRobots;
        match self.setting.sensors.model {
            SensorModel::Rays => {
                let [obstacle, robot, _] = &self.belts;
                belt_sectors(obstacle, c, rot, wall, |s, u| {
                    let mut k = first_in_walls(s, u, ARENA, obstacle.samples);
                    if with_robots {
                        for (j, o) in self.robots.iter().enumerate() {
                            if j != i {
                                let hit =
                                    first_in_disc(s, u, o.position(), RADIUS, obstacle.samples);
                                k = min_hit(k, hit);
                            }
                        }
                    }
                    k
                });
                belt_sectors(robot, c, rot, rob, |s, u| {
                    let mut k = None;
                    for (j, o) in self.robots.iter().enumerate() {
                        if j != i {
                            let hit = first_in_disc(s, u, o.position(), RADIUS, robot.samples);
                            k = min_hit(k, hit);
                        }
                    }
                    k
                });
            }
            SensorModel::Exact => {
                let (origin, up, right) = (Point::origin(), Vector::y(), Vector::x());
                wall_sectors(c, rot, origin, up, wall);
                wall_sectors(c, rot, Point::new(ARENA, 0.0), up, wall);
                wall_sectors(c, rot, origin, right, wall);
                wall_sectors(c, rot, Point::new(0.0, ARENA), right, wall);
                for (j, o) in self.robots.iter().enumerate() {
                    if j != i {
                        let d = o.position() - c;
                        let gap = norm2(&d).sqrt() - 2.0 * RADIUS;
                        let k = sector(rot.inverse_transform_vector(&d));
                        rob[k] = rob[k].max(proximity(gap, ROBOT_RANGE));
                        if with_robots {
                            wall[k] = wall[k].max(proximity(gap, WALL_RANGE));
                        }
                    }
                }
            }
        }
        match self.task {
            Task::Aggregation => {
                let far2 = (2.0 * RADIUS + ROBOT_RANGE) * (2.0 * RADIUS + ROBOT_RANGE);
                let mut count = 0.0;
                for (j, o) in self.robots.iter().enumerate() {
                    if j != i && norm2(&(o.position() - c)) < far2 {
                        count += 1.0;
                    }
                }
                let denom = (self.robots.len() - 1).max(1) as f64;
                rest[0] = match self.setting.sensors.near {
                    NearSensor::AllOrNone if count >= denom => 1.0,
                    NearSensor::AllOrNone => 0.0,
                    NearSensor::Fraction => count / denom,
                };
            }
            Task::ResourceSharing => {
                let (station, rest) = rest.split_at_mut(SECTORS);
                let station: &mut [f64; SECTORS] = station.try_into().expect("8 sectors");
                let to_station = STATION - c;
                let d = norm2(&to_station).sqrt();
                match self.setting.sensors.model {
                    SensorModel::Rays => {
                        let belt = &self.belts[2];
                        belt_sectors(belt, c, rot, station, |s, u| {
                            first_in_disc(s, u, STATION, RAY_STATION_RADIUS, belt.samples)
                        });
                    }
                    SensorModel::Exact => {
                        if d < STATION_RANGE {
                            let k = sector(rot.inverse_transform_vector(&to_station));
                            station[k] = proximity(d, STATION_RANGE);
                        }
                    }
                }
                let on = match self.setting.station.rule {
                    ChargeRule::Authors => self.charger == Some(i),
                    ChargeRule::HaltedOnStation => d < self.setting.station.charge_distance,
                };
                rest[0] = if on { 1.0 } else { 0.0 };
                rest[1] = me.energy / ENERGY_MAX;
            }
        }
    }

    /// Whether a disc at `p` would overlap a wall or any robot other than `i`.
    fn blocked(&self, i: usize, p: Point) -> bool {
        if p.x < RADIUS || p.y < RADIUS || p.x > ARENA - RADIUS || p.y > ARENA - RADIUS {
            return true;
        }
        let min2 = 4.0 * RADIUS * RADIUS;
        for (j, o) in self.robots.iter().enumerate() {
            if j != i && norm2(&(o.position() - p)) < min2 {
                return true;
            }
        }
        false
    }

    /// Applied wheel speeds of robot `i`.
    fn wheel_speeds(&self, i: usize) -> (f64, f64) {
        let r = &self.robots[i];
        if !r.alive || r.outputs[2] > 0.5 {
            (0.0, 0.0)
        } else {
            (
                (2.0 * r.outputs[0] - 1.0) * MAX_SPEED,
                (2.0 * r.outputs[1] - 1.0) * MAX_SPEED,
            )
        }
    }

    /// Moves the alive robots in index order, then drains, charges and kills.
    fn advance(&mut self) {
        let energy = self.task.has_energy();
        if energy {
            match self.setting.station.rule {
                ChargeRule::Authors => self.update_charger_authors(),
                ChargeRule::HaltedOnStation => self.update_charger_halted(),
            }
        }
        for i in 0..self.robots.len() {
            if !self.robots[i].alive {
                continue;
            }
            let (vl, vr) = self.wheel_speeds(i);
            if vl != vr {
                let mut h = self.robots[i].heading + (vr - vl) / WHEEL_SEPARATION * DT;
                if h >= std::f64::consts::TAU {
                    h -= std::f64::consts::TAU;
                } else if h < 0.0 {
                    h += std::f64::consts::TAU;
                }
                self.robots[i].heading = h;
                self.robots[i].rot = rotation(h);
            }
            let v = 0.5 * (vl + vr);
            if v != 0.0 {
                let next = self.robots[i].position() + direction(&self.robots[i].rot) * v * DT;
                if !self.blocked(i, next) {
                    self.robots[i].x = next.x;
                    self.robots[i].y = next.y;
                }
            }
            if energy {
                let drain =
                    (DRAIN_REST + DRAIN_MOVE * (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED)) * DT;
                let mut e = self.robots[i].energy - drain;
                if self.charger == Some(i) && self.charging_now {
                    e += CHARGE_RATE * DT;
                }
                e = e.min(ENERGY_MAX);
                if e <= 0.0 {
                    e = 0.0;
                    self.robots[i].alive = false;
                    if self.charger == Some(i) {
                        self.charger = None;
                    }
                }
                self.robots[i].energy = e;
            }
        }
    }

    /// The halted-on-station rule (the default setting).
    fn update_charger_halted(&mut self) {
        self.charging_now = true;
        let cd = self.setting.station.charge_distance;
        let eligible =
            |r: &Robot| r.alive && r.outputs[2] > 0.5 && norm2(&(STATION - r.position())) < cd * cd;
        if let Some(c) = self.charger
            && eligible(&self.robots[c])
        {
            return;
        }
        self.charger = None;
        let mut best: Option<(f64, usize)> = None;
        for (i, r) in self.robots.iter().enumerate() {
            if eligible(r) {
                let d2 = norm2(&(STATION - r.position()));
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
        }
        self.charger = best.map(|(_, i)| i);
    }

    /// The authors' rule (`StaticPointOfCharge2`).
    fn update_charger_authors(&mut self) {
        if let Some(c) = self.charger
            && !(self.robots[c].alive && self.robots[c].outputs[2] > 0.5)
        {
            self.charger = None;
            self.held = 0;
        }
        if self.charger.is_none() {
            let cd2 = self.setting.station.charge_distance.powi(2);
            let mut best: Option<(f64, usize)> = None;
            for (i, r) in self.robots.iter().enumerate() {
                if !r.alive {
                    continue;
                }
                let d2 = norm2(&(STATION - r.position()));
                if d2 <= cd2 && best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
            self.charger = best.map(|(_, i)| i);
            self.held = 0;
        }
        self.charging_now = false;
        if self.charger.is_some() {
            if self.held > self.setting.station.delay {
                self.charging_now = true;
            } else {
                self.held += 1;
            }
        }
    }
}

/// The nearer of two first hits.
fn min_hit(a: Option<u32>, b: Option<u32>) -> Option<u32> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        _ => a.or(b),
    }
}

/// Exact wall readings of a robot at `centre` with heading `rot` against the wall from `a`
/// along unit `u` for [`ARENA`] m: per sector, the nearest wall point inside it (the
/// simulator's geometry, `sim::sensors`).
fn wall_sectors(centre: Point, rot: &Rotation, a: Point, u: Vector, out: &mut [f64; SECTORS]) {
    let ac = a - centre;
    let foot = -ac.dot(&u);
    for k in 0..SECTORS {
        let (b0, b1) = (rot * BOUNDARY[k], rot * BOUNDARY[(k + 1) % SECTORS]);
        let (mut lo, mut hi) = (0.0f64, ARENA);
        // Inside sector k: cross(b0, ·) ≥ 0 and cross(b1, ·) ≤ 0 along the wall.
        for (al, be) in [(b0.perp(&ac), b0.perp(&u)), (-b1.perp(&ac), -b1.perp(&u))] {
            if be > 0.0 {
                lo = lo.max(-al / be);
            } else if be < 0.0 {
                hi = hi.min(-al / be);
            } else if al < 0.0 {
                hi = -1.0;
            }
        }
        if lo > hi {
            continue;
        }
        let t = foot.clamp(lo, hi);
        let gap = norm2(&(ac + u * t)).sqrt() - RADIUS;
        out[k] = out[k].max(proximity(gap, WALL_RANGE));
    }
}

/// What one plain simulation ends with.
#[derive(Clone, Debug)]
pub struct PlainOutcome {
    /// The world after the last step.
    pub world: PlainWorld,
    /// The fitness, as [`crate::sim::fitness::fitness`] computes it from the trace rows
    /// (which hold each step's state before its move, in f32).
    pub fitness: f64,
}

/// Runs one plain simulation of `steps` ≥ 1 steps of `net` from condition `condition_seed`.
pub fn simulate(
    task: Task,
    setting: &Setting,
    net: &PlainNet,
    condition_seed: u64,
    steps: u32,
) -> PlainOutcome {
    assert!(steps >= 1, "at least one step");
    let mut w = PlainWorld::new(task, setting, net, condition_seed);
    let mut energy_sum = 0.0;
    let mut fitness = 0.0;
    for t in 0..steps {
        if task.has_energy() {
            for r in &w.robots {
                energy_sum += r.energy as f32 as f64;
            }
        }
        if t + 1 == steps {
            let n = w.robots.len() as f64;
            fitness = match task {
                Task::Aggregation => {
                    let xs: Vec<f32> = w.robots.iter().map(|r| r.x as f32).collect();
                    let ys: Vec<f32> = w.robots.iter().map(|r| r.y as f32).collect();
                    1.0 - mean_distance_to_centre(&xs, &ys) / half_diagonal(ARENA)
                }
                Task::ResourceSharing => {
                    let alive = w.robots.iter().filter(|r| r.alive).count() as f64;
                    0.9 * alive / n + 0.1 * energy_sum / (steps as f64 * n * ENERGY_MAX)
                }
            };
        }
        w.step(net, t);
    }
    PlainOutcome { world: w, fitness }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::sim::grown_genome;
    use crate::controller::network::Network;
    use crate::sim::NetController;
    use crate::trace::TraceBatch;

    fn paper(task: Task) -> Setting {
        let path = format!(
            "{}/pipelines/paper/{}.toml",
            env!("CARGO_MANIFEST_DIR"),
            task.name()
        );
        crate::pipeline::Pipeline::read(std::path::Path::new(&path))
            .expect("the paper's pipeline")
            .setting
    }

    /// The plain loop is the same world: with the same genome and condition, its poses,
    /// energy, aliveness, charger and fitness equal the simulator's, bit for bit, after
    /// whole simulations (2500 steps), in the paper's setting and the default one, both
    /// tasks, both genomes, three conditions each.
    #[test]
    fn the_plain_loop_simulates_the_same_world_bit_for_bit() {
        let steps = 2500;
        let (mut deaths, mut charges) = (0, 0);
        for task in Task::ALL {
            for setting in [paper(task), Setting::default()] {
                for g in [Genome::random(task, 1), grown_genome(task, 1, 10, 2)] {
                    let (net, plain) = (Network::new(&g), PlainNet::new(&g));
                    for k in 0..3u32 {
                        let seed = crate::sim::simulate::condition_seed(9, k);
                        let poses = crate::sim::initial_poses_with(task, seed, &setting.placement);
                        let mut ctrl = NetController::new(&net, task.robots());
                        let mut b = TraceBatch::with_capacity(task, 0);
                        let real = crate::sim::simulate(
                            task,
                            &setting,
                            &mut ctrl,
                            &poses,
                            steps,
                            (0, k),
                            &mut b,
                        );
                        let got = simulate(task, &setting, &plain, seed, steps);
                        let what = format!("{task} {setting:?} sim {k}");
                        for (i, r) in got.world.robots.iter().enumerate() {
                            assert_eq!((r.x, r.y), (real.position[i].x, real.position[i].y));
                            assert_eq!(r.heading, real.heading[i], "{what}");
                            assert_eq!(r.energy, real.energy[i], "{what}");
                            assert_eq!(r.alive, real.alive[i], "{what}");
                        }
                        assert_eq!(got.world.charger, real.charger, "{what}");
                        deaths += got.world.robots.iter().filter(|r| !r.alive).count();
                        let n = task.robots();
                        charges += b
                            .energy
                            .windows(2 * n)
                            .step_by(n)
                            .filter(|w| (0..n).any(|i| w[n + i] > w[i]))
                            .count();
                        let f = crate::sim::fitness::fitness(task, &b);
                        assert_eq!(got.fitness, f, "{what}");
                    }
                }
            }
        }
        // The comparison covers deaths and charging (resource sharing).
        assert!(
            deaths > 0 && charges > 0,
            "{deaths} deaths, {charges} charges"
        );
    }

    /// The robots do move (the comparison above is not of a still world).
    #[test]
    fn the_robots_move() {
        let task = Task::Aggregation;
        let g = Genome::random(task, 1);
        let start = crate::sim::initial_poses_with(task, 5, &paper(task).placement);
        let end = simulate(task, &paper(task), &PlainNet::new(&g), 5, 200).world;
        let moved = end
            .robots
            .iter()
            .zip(&start)
            .filter(|(r, p)| (r.x, r.y) != (p.position.x, p.position.y))
            .count();
        assert!(moved > 0);
    }
}
