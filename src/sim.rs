//! The simulation stage: the arena, differential-drive kinematics, collisions, sensors,
//! effectors and the energy model (DESIGN sections 2–4).
//!
//! The world state ([`World`]) is kept apart from the controllers ([`Controller`]); one
//! [`World::step`] reads every robot's sensors at the current pose, asks the controller
//! for its effectors, records the trace row of the step, then moves the robots in index
//! order (and updates energy).

use serde::Serialize;

use crate::network::{NetState, Network};
use crate::rng::{Purpose, stream};
use crate::task::{N_OUTPUTS, SECTORS, Task};
use crate::trace::TraceBatch;

/// Side of the square arena, m.
pub const ARENA: f64 = 3.0;
/// Control step, s.
pub const DT: f64 = 0.1;
/// Default number of control steps of a simulation (250 s).
pub const DEFAULT_STEPS: u32 = 2500;
/// Robot body radius, m.
pub const RADIUS: f64 = 0.04;
/// Distance between the wheels, m.
pub const WHEEL_SEPARATION: f64 = 0.053;
/// Maximum wheel speed, m/s.
pub const MAX_SPEED: f64 = 0.12;
/// Range of the obstacle (`wall`) array, m of surface gap.
pub const WALL_RANGE: f64 = 0.10;
/// Range of the `robot` array and of `near`, m of surface gap.
pub const ROBOT_RANGE: f64 = 0.25;
/// Range of the `station` array, m from centre to station centre.
pub const STATION_RANGE: f64 = 1.0;
/// A robot whose centre is within this distance of the station centre is on it, m.
pub const STATION_RADIUS: f64 = 0.06;
/// Station centre (the arena centre), m.
pub const STATION: (f64, f64) = (ARENA / 2.0, ARENA / 2.0);
/// Initial and maximum energy, units.
pub const ENERGY_MAX: f64 = 1000.0;
/// Energy drained per second at rest, units/s.
pub const DRAIN_REST: f64 = 5.0;
/// Additional drain per second at full speed on both wheels, units/s.
pub const DRAIN_MOVE: f64 = 5.0;
/// Energy gained per second while charging, units/s.
pub const CHARGE_RATE: f64 = 100.0;
/// Initial positions are drawn from [margin, ARENA − margin]², m.
pub const START_MARGIN: f64 = 0.1;
/// Minimum distance between initial robot centres, m.
pub const START_SEPARATION: f64 = 0.13;

/// The world's constants, as recorded in file metadata.
#[derive(Clone, Debug, Serialize)]
pub struct WorldParams {
    /// [`ARENA`]
    pub arena_m: f64,
    /// [`DT`]
    pub dt_s: f64,
    /// [`RADIUS`]
    pub radius_m: f64,
    /// [`WHEEL_SEPARATION`]
    pub wheel_separation_m: f64,
    /// [`MAX_SPEED`]
    pub max_speed_m_s: f64,
    /// [`WALL_RANGE`]
    pub wall_range_m: f64,
    /// [`ROBOT_RANGE`]
    pub robot_range_m: f64,
    /// [`STATION_RANGE`]
    pub station_range_m: f64,
    /// [`STATION_RADIUS`]
    pub station_radius_m: f64,
    /// [`ENERGY_MAX`]
    pub energy_max: f64,
    /// [`DRAIN_REST`]
    pub drain_rest_per_s: f64,
    /// [`DRAIN_MOVE`]
    pub drain_move_per_s: f64,
    /// [`CHARGE_RATE`]
    pub charge_per_s: f64,
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            arena_m: ARENA,
            dt_s: DT,
            radius_m: RADIUS,
            wheel_separation_m: WHEEL_SEPARATION,
            max_speed_m_s: MAX_SPEED,
            wall_range_m: WALL_RANGE,
            robot_range_m: ROBOT_RANGE,
            station_range_m: STATION_RANGE,
            station_radius_m: STATION_RADIUS,
            energy_max: ENERGY_MAX,
            drain_rest_per_s: DRAIN_REST,
            drain_move_per_s: DRAIN_MOVE,
            charge_per_s: CHARGE_RATE,
        }
    }
}

/// A robot's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Centre x, m.
    pub x: f64,
    /// Centre y, m.
    pub y: f64,
    /// Heading, rad, counter-clockwise from +x.
    pub heading: f64,
}

/// Initial poses of one simulation, from its condition seed: positions uniform in
/// [0.1, 2.9]² (x then y per attempt), rejected while closer than 0.13 m to an earlier
/// robot; then the heading uniform in [0, 2π).
pub fn initial_poses(task: Task, condition_seed: u64) -> Vec<Pose> {
    let mut rng = stream(condition_seed, Purpose::InitialConditions, &[]);
    let mut poses: Vec<Pose> = Vec::with_capacity(task.robots());
    while poses.len() < task.robots() {
        let x = rng.uniform(START_MARGIN, ARENA - START_MARGIN);
        let y = rng.uniform(START_MARGIN, ARENA - START_MARGIN);
        let clear = poses
            .iter()
            .all(|p| (p.x - x).powi(2) + (p.y - y).powi(2) >= START_SEPARATION * START_SEPARATION);
        if clear {
            let heading = rng.uniform(0.0, std::f64::consts::TAU);
            poses.push(Pose { x, y, heading });
        }
    }
    poses
}

/// What drives the robots: given a robot's sensor values, set its three effectors.
pub trait Controller {
    /// Called once per alive robot per step, in robot order.
    fn act(&mut self, robot: usize, inputs: &[f64], outputs: &mut [f64; N_OUTPUTS]);
}

/// One network, with its own activation state per robot.
pub struct NetController<'a> {
    net: &'a Network,
    states: Vec<NetState>,
}

impl<'a> NetController<'a> {
    /// Fresh (reset) states for `robots` robots.
    pub fn new(net: &'a Network, robots: usize) -> Self {
        NetController {
            net,
            states: (0..robots).map(|_| net.state()).collect(),
        }
    }
}

impl Controller for NetController<'_> {
    #[inline]
    fn act(&mut self, robot: usize, inputs: &[f64], outputs: &mut [f64; N_OUTPUTS]) {
        self.net.step(&mut self.states[robot], inputs, outputs);
    }
}

/// Any closure `(robot, inputs) -> [left, right, halt]` is a controller (used by tests).
impl<F: FnMut(usize, &[f64]) -> [f64; N_OUTPUTS]> Controller for F {
    fn act(&mut self, robot: usize, inputs: &[f64], outputs: &mut [f64; N_OUTPUTS]) {
        *outputs = self(robot, inputs);
    }
}

/// The state of the arena and its robots.
#[derive(Clone, Debug)]
pub struct World {
    /// The task being simulated.
    pub task: Task,
    /// Centre x per robot, m.
    pub x: Vec<f64>,
    /// Centre y per robot, m.
    pub y: Vec<f64>,
    /// Heading per robot, rad in [0, 2π).
    pub heading: Vec<f64>,
    cos: Vec<f64>,
    sin: Vec<f64>,
    /// Whether each robot is alive.
    pub alive: Vec<bool>,
    /// Energy per robot (resource sharing; stays at the maximum otherwise).
    pub energy: Vec<f64>,
    /// The robot holding the charging station, if any.
    pub charger: Option<usize>,
    /// Scratch: sensor values of every robot, `n × n_inputs`.
    inputs: Vec<f64>,
    /// Scratch: effectors of every robot.
    outputs: Vec<[f64; N_OUTPUTS]>,
}

/// Sector boundary rays, relative to the heading: boundary k is at k·45° − 22.5°.
const BOUNDARY: [(f64, f64); SECTORS] = {
    // cos, sin of (k·π/4 − π/8), k = 0..7, written out (const fn trig is unavailable).
    const C: f64 = 0.923_879_532_511_286_7; // cos(π/8)
    const S: f64 = 0.382_683_432_365_089_8; // sin(π/8)
    [
        (C, -S),
        (C, S),
        (S, C),
        (-S, C),
        (-C, S),
        (-C, -S),
        (-S, -C),
        (S, -C),
    ]
};

/// Sector (0..8) of a direction given in the robot's frame: sector i spans
/// [i·45° − 22.5°, i·45° + 22.5°).
#[inline]
pub fn sector(lx: f64, ly: f64) -> usize {
    const C: f64 = 0.923_879_532_511_286_7;
    const S: f64 = 0.382_683_432_365_089_8;
    // Rotate by +22.5° so that sector boundaries fall on multiples of 45°.
    let x = lx * C - ly * S;
    let y = lx * S + ly * C;
    if y > 0.0 || (y == 0.0 && x >= 0.0) {
        if x > 0.0 {
            if y < x { 0 } else { 1 }
        } else if y > -x {
            2
        } else {
            3
        }
    } else if x < 0.0 {
        if y > x { 4 } else { 5 }
    } else if -y > x {
        6
    } else {
        7
    }
}

#[inline]
fn proximity(gap: f64, range: f64) -> f64 {
    (1.0 - gap / range).clamp(0.0, 1.0)
}

/// Wall readings of a robot at (cx, cy) with heading (c, s) against the wall segment
/// from `a` along unit `u` for [`ARENA`] metres: per sector, the nearest wall point inside
/// the sector.
#[inline]
fn wall_sectors(cx: f64, cy: f64, c: f64, s: f64, a: (f64, f64), u: (f64, f64), out: &mut [f64]) {
    let (ax, ay) = (a.0 - cx, a.1 - cy);
    let foot = -(ax * u.0 + ay * u.1);
    // g_k(t) = cross(b_k, A − C + t·u) = alpha_k + t·beta_k for each boundary ray b_k.
    let mut alpha = [0.0; SECTORS];
    let mut beta = [0.0; SECTORS];
    for k in 0..SECTORS {
        let (bc, bs) = BOUNDARY[k];
        let (bx, by) = (c * bc - s * bs, s * bc + c * bs);
        alpha[k] = bx * ay - by * ax;
        beta[k] = bx * u.1 - by * u.0;
    }
    for k in 0..SECTORS {
        let k1 = (k + 1) % SECTORS;
        let (mut lo, mut hi) = (0.0f64, ARENA);
        // Inside sector k: g_k ≥ 0 and g_{k+1} ≤ 0.
        for (al, be, sign) in [(alpha[k], beta[k], 1.0), (alpha[k1], beta[k1], -1.0)] {
            let (al, be) = (al * sign, be * sign);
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
        let (px, py) = (ax + t * u.0, ay + t * u.1);
        let gap = (px * px + py * py).sqrt() - RADIUS;
        if gap < WALL_RANGE {
            out[k] = out[k].max(proximity(gap, WALL_RANGE));
        }
    }
}

impl World {
    /// A world with robots at the given poses, full energy, all alive.
    pub fn new(task: Task, poses: &[Pose]) -> World {
        let n = poses.len();
        let heading: Vec<f64> = poses
            .iter()
            .map(|p| p.heading.rem_euclid(std::f64::consts::TAU))
            .collect();
        World {
            task,
            x: poses.iter().map(|p| p.x).collect(),
            y: poses.iter().map(|p| p.y).collect(),
            cos: heading
                .iter()
                .map(|&h| crate::fmath::sin_cos(h).1)
                .collect(),
            sin: heading
                .iter()
                .map(|&h| crate::fmath::sin_cos(h).0)
                .collect(),
            heading,
            alive: vec![true; n],
            energy: vec![ENERGY_MAX; n],
            charger: None,
            inputs: vec![0.0; n * task.n_inputs()],
            outputs: vec![[0.0; N_OUTPUTS]; n],
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the world has no robots.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Sensor values of robot `i` at the current poses, in the task's input order.
    pub fn sense(&self, i: usize, inp: &mut [f64]) {
        inp.fill(0.0);
        if !self.alive[i] {
            return;
        }
        let (cx, cy, c, s) = (self.x[i], self.y[i], self.cos[i], self.sin[i]);
        let reach = RADIUS + WALL_RANGE;
        let (wall, rest) = inp.split_at_mut(SECTORS);
        if cx < reach {
            wall_sectors(cx, cy, c, s, (0.0, 0.0), (0.0, 1.0), wall);
        }
        if ARENA - cx < reach {
            wall_sectors(cx, cy, c, s, (ARENA, 0.0), (0.0, 1.0), wall);
        }
        if cy < reach {
            wall_sectors(cx, cy, c, s, (0.0, 0.0), (1.0, 0.0), wall);
        }
        if ARENA - cy < reach {
            wall_sectors(cx, cy, c, s, (0.0, ARENA), (1.0, 0.0), wall);
        }
        let (robot, rest) = rest.split_at_mut(SECTORS);
        let far = 2.0 * RADIUS + ROBOT_RANGE;
        let mut near = 0usize;
        for j in 0..self.len() {
            if j == i {
                continue;
            }
            let (dx, dy) = (self.x[j] - cx, self.y[j] - cy);
            let d2 = dx * dx + dy * dy;
            if d2 >= far * far {
                continue;
            }
            let gap = d2.sqrt() - 2.0 * RADIUS;
            let k = sector(dx * c + dy * s, dy * c - dx * s);
            robot[k] = robot[k].max(proximity(gap, ROBOT_RANGE));
            near += 1;
            if gap < WALL_RANGE {
                wall[k] = wall[k].max(proximity(gap, WALL_RANGE));
            }
        }
        match self.task {
            Task::Aggregation => rest[0] = near as f64 / (self.len() - 1).max(1) as f64,
            Task::ResourceSharing => {
                let (dx, dy) = (STATION.0 - cx, STATION.1 - cy);
                let d = (dx * dx + dy * dy).sqrt();
                if d < STATION_RANGE {
                    let k = sector(dx * c + dy * s, dy * c - dx * s);
                    rest[k] = proximity(d, STATION_RANGE);
                }
                rest[SECTORS] = if d < STATION_RADIUS { 1.0 } else { 0.0 };
                rest[SECTORS + 1] = self.energy[i] / ENERGY_MAX;
            }
        }
    }

    /// Whether robot `i`'s centre is on the charging station.
    pub fn on_station(&self, i: usize) -> bool {
        let (dx, dy) = (STATION.0 - self.x[i], STATION.1 - self.y[i]);
        dx * dx + dy * dy < STATION_RADIUS * STATION_RADIUS
    }

    /// Whether a disc at (x, y) would overlap a wall or any robot other than `i`.
    fn blocked(&self, i: usize, x: f64, y: f64) -> bool {
        if x < RADIUS || y < RADIUS || x > ARENA - RADIUS || y > ARENA - RADIUS {
            return true;
        }
        let min2 = 4.0 * RADIUS * RADIUS;
        (0..self.len()).any(|j| {
            j != i && {
                let (dx, dy) = (self.x[j] - x, self.y[j] - y);
                dx * dx + dy * dy < min2
            }
        })
    }

    /// One control step: sense, act, record row `step` into `out`, then move.
    pub fn step<C: Controller>(
        &mut self,
        ctrl: &mut C,
        step: u32,
        ids: (u32, u32),
        out: &mut TraceBatch,
    ) {
        let n = self.len();
        let ni = self.task.n_inputs();
        let mut inputs = std::mem::take(&mut self.inputs);
        for i in 0..n {
            let inp = &mut inputs[i * ni..(i + 1) * ni];
            self.sense(i, inp);
            self.outputs[i] = if self.alive[i] {
                let mut o = [0.0; N_OUTPUTS];
                ctrl.act(i, inp, &mut o);
                o
            } else {
                [0.5, 0.5, 1.0]
            };
        }
        self.record(&inputs, step, ids, out);
        self.inputs = inputs;
        self.advance();
    }

    /// Appends the rows of this step, column by column (one pass per column over the
    /// robots, so each column's buffer is touched once per step).
    fn record(&self, inputs: &[f64], step: u32, ids: (u32, u32), out: &mut TraceBatch) {
        let n = self.len();
        let ni = self.task.n_inputs();
        out.individual.extend(std::iter::repeat_n(ids.0, n));
        out.sim.extend(std::iter::repeat_n(ids.1, n));
        out.step.extend(std::iter::repeat_n(step, n));
        out.robot.extend(0..n as u32);
        out.x.extend(self.x.iter().map(|&v| v as f32));
        out.y.extend(self.y.iter().map(|&v| v as f32));
        out.heading.extend(self.heading.iter().map(|&v| v as f32));
        if self.task.has_energy() {
            out.energy.extend(self.energy.iter().map(|&v| v as f32));
        }
        out.alive.extend_from_slice(&self.alive);
        for (c, col) in out.sensors.iter_mut().enumerate() {
            col.extend((0..n).map(|i| inputs[i * ni + c] as f32));
        }
        for (c, col) in out.effectors.iter_mut().enumerate() {
            col.extend(self.outputs.iter().map(|o| o[c] as f32));
        }
    }

    /// Applied wheel speeds (left, right) of robot `i` from its current effectors.
    pub fn wheel_speeds(&self, i: usize) -> (f64, f64) {
        let o = self.outputs[i];
        if !self.alive[i] || o[2] > 0.5 {
            (0.0, 0.0)
        } else {
            (
                (2.0 * o[0] - 1.0) * MAX_SPEED,
                (2.0 * o[1] - 1.0) * MAX_SPEED,
            )
        }
    }

    /// Moves every alive robot in index order (cancelling blocked translations), then
    /// drains, charges and kills (resource sharing).
    fn advance(&mut self) {
        let n = self.len();
        let energy = self.task.has_energy();
        if energy {
            self.update_charger();
        }
        for i in 0..n {
            if !self.alive[i] {
                continue;
            }
            let (vl, vr) = self.wheel_speeds(i);
            if vl != vr {
                // |Δθ| ≤ 2·MAX_SPEED/WHEEL_SEPARATION·DT < 2π: one wrap suffices.
                let mut h = self.heading[i] + (vr - vl) / WHEEL_SEPARATION * DT;
                if h >= std::f64::consts::TAU {
                    h -= std::f64::consts::TAU;
                } else if h < 0.0 {
                    h += std::f64::consts::TAU;
                }
                self.heading[i] = h;
                let (s, c) = crate::fmath::sin_cos(h);
                self.sin[i] = s;
                self.cos[i] = c;
            }
            let v = 0.5 * (vl + vr);
            if v != 0.0 {
                let nx = self.x[i] + v * self.cos[i] * DT;
                let ny = self.y[i] + v * self.sin[i] * DT;
                if !self.blocked(i, nx, ny) {
                    self.x[i] = nx;
                    self.y[i] = ny;
                }
            }
            if energy {
                let drain =
                    (DRAIN_REST + DRAIN_MOVE * (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED)) * DT;
                let mut e = self.energy[i] - drain;
                if self.charger == Some(i) {
                    e += CHARGE_RATE * DT;
                }
                e = e.min(ENERGY_MAX);
                if e <= 0.0 {
                    e = 0.0;
                    self.alive[i] = false;
                    if self.charger == Some(i) {
                        self.charger = None;
                    }
                }
                self.energy[i] = e;
            }
        }
    }

    /// The one-robot charging rule: the charger keeps the station while it stays on it and
    /// halted; otherwise the closest halted robot on the station (lowest index on ties).
    fn update_charger(&mut self) {
        let eligible = |w: &World, i: usize| w.alive[i] && w.outputs[i][2] > 0.5 && w.on_station(i);
        if let Some(c) = self.charger
            && eligible(self, c)
        {
            return;
        }
        self.charger = None;
        let mut best: Option<(f64, usize)> = None;
        for i in 0..self.len() {
            if eligible(self, i) {
                let d2 = (STATION.0 - self.x[i]).powi(2) + (STATION.1 - self.y[i]).powi(2);
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
        }
        self.charger = best.map(|(_, i)| i);
    }
}

/// Runs one simulation of `steps` steps from `poses`, appending its rows to `out`.
pub fn simulate<C: Controller>(
    task: Task,
    ctrl: &mut C,
    poses: &[Pose],
    steps: u32,
    ids: (u32, u32),
    out: &mut TraceBatch,
) -> World {
    let mut world = World::new(task, poses);
    for t in 0..steps {
        world.step(ctrl, t, ids, out);
    }
    world
}

/// Runs a network in one simulation: each robot gets its own (reset) network state.
pub fn simulate_network(
    task: Task,
    net: &Network,
    condition_seed: u64,
    steps: u32,
    ids: (u32, u32),
    out: &mut TraceBatch,
) {
    let poses = initial_poses(task, condition_seed);
    let mut ctrl = NetController::new(net, task.robots());
    simulate(task, &mut ctrl, &poses, steps, ids, out);
}
