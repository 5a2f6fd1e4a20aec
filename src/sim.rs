//! The simulation stage: the arena, differential-drive kinematics, collisions, sensors,
//! effectors and the energy model (DESIGN sections 2–4).
//!
//! The world state ([`World`]) is kept apart from the controllers ([`Controller`]); one
//! [`World::step`] reads every robot's sensors at the current pose, asks the controller
//! for its effectors, records the trace row of the step, then moves the robots in index
//! order (and updates energy).
//!
//! Stage layer, the lowest stage: imports the base and data layers only. Must not
//! characterise, evolve or write anything but traces through [`crate::trace`].

pub mod fitness;
pub mod rays;
pub mod sensors;
pub mod simulate;

use serde::Serialize;

use crate::controller::network::{NetBatch, NetState, Network};
use crate::model::geometry::{Point, Rotation, direction, norm2};
use crate::model::setting::{ChargeRule, InputEncoding, Setting};
use crate::model::task::{N_OUTPUTS, Task};
use crate::rng::{Purpose, stream};
pub use crate::sim::sensors::sector;
use crate::sim::sensors::{Scene, Sensors};
use crate::trace::TraceBatch;

use crate::model::world::*;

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
    /// The simulation setting (omitted when it is the default).
    #[serde(skip_serializing_if = "crate::model::setting::is_default")]
    pub setting: Setting,
}

impl WorldParams {
    /// The world's constants with `setting`.
    pub fn with_setting(setting: &Setting) -> WorldParams {
        WorldParams {
            station_range_m: setting.sensors.station_range,
            setting: *setting,
            ..WorldParams::default()
        }
    }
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
            setting: Setting::default(),
        }
    }
}

pub use crate::model::geometry::Pose;

/// Initial poses of one simulation, from its condition seed: positions uniform in
/// [0.1, 2.9]² (x then y per attempt), rejected while closer than 0.13 m to an earlier
/// robot; then the heading uniform in [0, 2π).
pub fn initial_poses(task: Task, condition_seed: u64) -> Vec<Pose> {
    initial_poses_with(
        task,
        condition_seed,
        &crate::model::setting::PlacementSetting::default(),
    )
}

/// [`initial_poses`] with the placement margin, separation and station separation of
/// `placement` (a candidate closer than the station separation to the arena centre is
/// rejected like one too close to an earlier robot).
pub fn initial_poses_with(
    task: Task,
    condition_seed: u64,
    placement: &crate::model::setting::PlacementSetting,
) -> Vec<Pose> {
    let (margin, sep) = (placement.margin, placement.separation);
    let station_sep = placement.station_separation;
    let mut rng = stream(condition_seed, Purpose::InitialConditions, &[]);
    let mut poses: Vec<Pose> = Vec::with_capacity(task.robots());
    while poses.len() < task.robots() {
        let x = rng.uniform(margin, ARENA - margin);
        let y = rng.uniform(margin, ARENA - margin);
        let q = Point::new(x, y);
        // At station separation 0 the first test always holds: the draws, and so the
        // poses, are those of the placement without it.
        let clear = norm2(&(STATION - q)) >= station_sep * station_sep
            && poses.iter().all(|p| norm2(&(p.position - q)) >= sep * sep);
        if clear {
            let heading = rng.uniform(0.0, std::f64::consts::TAU);
            poses.push(Pose::new(x, y, heading));
        }
    }
    poses
}

/// What drives the robots: given a robot's sensor values, set its three effectors.
pub trait Controller {
    /// Called once per alive robot per step, in robot order (by the default
    /// [`Controller::act_all`]).
    fn act(&mut self, robot: usize, inputs: &[f64], outputs: &mut [f64; N_OUTPUTS]);

    /// Sets the effectors of every alive robot of one step. `inputs` holds
    /// `n_inputs · stride` values, sensor `k` of robot `i` at `inputs[k·stride + i]`; `outputs[i]` of dead robots is ignored (the world sets the
    /// dead values), and a dead robot never comes back to life, so a controller may
    /// compute it anyway. The default calls [`Controller::act`] for each alive robot in
    /// robot order.
    fn act_all(
        &mut self,
        alive: &[bool],
        inputs: &[f64],
        stride: usize,
        outputs: &mut [[f64; N_OUTPUTS]],
    ) {
        let mut buf = vec![0.0; inputs.len() / stride.max(1)];
        for (i, o) in outputs.iter_mut().enumerate() {
            if alive[i] {
                for (k, v) in buf.iter_mut().enumerate() {
                    *v = inputs[k * stride + i];
                }
                self.act(i, &buf, o);
            }
        }
    }
}

/// One network driving all robots, with its own activation state per robot; the robots
/// of a step are evaluated together ([`Network::step_batch`]).
pub struct NetController<'a> {
    net: &'a Network,
    batch: NetBatch,
    /// Per-robot states, used only by [`Controller::act`].
    states: Vec<NetState>,
}

impl<'a> NetController<'a> {
    /// Fresh (reset) states for `robots` robots.
    pub fn new(net: &'a Network, robots: usize) -> Self {
        NetController {
            net,
            batch: net.batch(robots),
            states: Vec::new(),
        }
    }
}

impl Controller for NetController<'_> {
    /// One robot on its own state (independent of [`Controller::act_all`]'s states; a
    /// controller should be driven by one or the other).
    fn act(&mut self, robot: usize, inputs: &[f64], outputs: &mut [f64; N_OUTPUTS]) {
        if self.states.len() <= robot {
            self.states.resize_with(robot + 1, || self.net.state());
        }
        self.net.step(&mut self.states[robot], inputs, outputs);
    }

    fn act_all(
        &mut self,
        alive: &[bool],
        inputs: &[f64],
        stride: usize,
        outputs: &mut [[f64; N_OUTPUTS]],
    ) {
        assert_eq!(stride, self.batch.lanes(), "input stride of the world");
        self.net.step_batch(&mut self.batch, inputs);
        let (l, r, h) = (
            self.batch.output(0),
            self.batch.output(1),
            self.batch.output(2),
        );
        for (i, o) in outputs.iter_mut().enumerate() {
            if alive[i] {
                *o = [l[i], r[i], h[i]];
            }
        }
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
    /// Centre per robot, m.
    pub position: Vec<Point>,
    /// Heading per robot, rad in [0, 2π).
    pub heading: Vec<f64>,
    /// The rotation of each heading (from [`crate::fmath::sin_cos`]).
    rotation: Vec<Rotation>,
    /// Whether each robot is alive.
    pub alive: Vec<bool>,
    /// Energy per robot (resource sharing; stays at the maximum otherwise).
    pub energy: Vec<f64>,
    /// The robot holding the charging station, if any.
    pub charger: Option<usize>,
    /// Steps the charger has held the station (authors rule).
    held: u32,
    /// Whether the charger receives energy this step.
    charging_now: bool,
    /// The simulation setting (sensor model, input encoding, charging rule).
    setting: Setting,
    /// The sensor model of the task and setting.
    sensors: Sensors,
    /// The network input encoding a·v + b, per value of the input buffer (each input's
    /// (a, b) repeated over its lanes, so that one flat loop applies it).
    encoding: (Vec<f64>, Vec<f64>),
    /// Scratch: encoded network inputs (authors encoding only).
    net_inputs: Vec<f64>,
    /// Scratch: sensor values of every robot, sensor `k` of robot `i` at `k·stride + i`;
    /// between sensor refreshes, the last reading.
    inputs: Vec<f64>,
    /// Row stride of `inputs` ([`crate::controller::network::lanes`] of the robot count).
    stride: usize,
    /// Whether `inputs` changed (a sensor refresh, a death) since
    /// [`simulate_networks`] last encoded them.
    changed: bool,
    /// Scratch: effectors of every robot.
    outputs: Vec<[f64; N_OUTPUTS]>,
}

impl World {
    /// A world with robots at the given poses, full energy, all alive, in the default
    /// setting.
    pub fn new(task: Task, poses: &[Pose]) -> World {
        World::with_setting(task, poses, &Setting::default())
    }

    /// A world with robots at the given poses, full energy, all alive, in `setting`.
    pub fn with_setting(task: Task, poses: &[Pose], setting: &Setting) -> World {
        let n = poses.len();
        let lanes = crate::controller::network::lanes(n);
        let (mut enc_a, mut enc_b) = (Vec::new(), Vec::new());
        for (a, b) in input_encoding(task, setting.network.inputs) {
            enc_a.extend(std::iter::repeat_n(a, lanes));
            enc_b.extend(std::iter::repeat_n(b, lanes));
        }
        let encoding = (enc_a, enc_b);
        let heading: Vec<f64> = poses
            .iter()
            .map(|p| p.heading.rem_euclid(std::f64::consts::TAU))
            .collect();
        World {
            task,
            position: poses.iter().map(|p| p.position).collect(),
            rotation: heading
                .iter()
                .map(|&h| crate::model::geometry::rotation(h))
                .collect(),
            heading,
            alive: vec![true; n],
            energy: vec![ENERGY_MAX; n],
            charger: None,
            held: 0,
            charging_now: false,
            setting: *setting,
            sensors: Sensors::new(task, setting),
            net_inputs: if setting.network.inputs == InputEncoding::Proximity {
                Vec::new()
            } else {
                vec![0.0; crate::controller::network::lanes(n) * task.n_inputs()]
            },
            encoding,
            inputs: vec![0.0; crate::controller::network::lanes(n) * task.n_inputs()],
            stride: crate::controller::network::lanes(n),
            changed: true,
            outputs: vec![[0.0; N_OUTPUTS]; n],
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// Whether the world has no robots.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Sensor values of robot `i` at the current poses, in the task's input order.
    pub fn sense(&self, i: usize, inp: &mut [f64]) {
        let mut all = vec![0.0; self.inputs.len()];
        self.sense_all(&mut all);
        for (k, v) in inp.iter_mut().enumerate() {
            *v = all[k * self.stride + i];
        }
    }

    /// The robots as the sensors read them at this step.
    fn scene(&self) -> Scene<'_> {
        Scene {
            position: &self.position,
            rotation: &self.rotation,
            alive: &self.alive,
            energy: &self.energy,
            charger: self.charger,
        }
    }

    /// Sensor values of every robot at the current poses: sensor `k` of robot `i` at
    /// `inp[k·stride + i]` ([`Sensors::sense`]).
    #[inline]
    fn sense_all(&self, inp: &mut [f64]) {
        self.sensors.sense(&self.scene(), inp, self.stride);
    }

    /// Whether robot `i`'s centre is on the charging station.
    pub fn on_station(&self, i: usize) -> bool {
        let cd = self.setting.station.charge_distance;
        norm2(&(STATION - self.position[i])) < cd * cd
    }

    /// Whether a disc at `p` would overlap a wall or any robot other than `i`.
    fn blocked(&self, i: usize, p: Point) -> bool {
        if p.x < RADIUS || p.y < RADIUS || p.x > ARENA - RADIUS || p.y > ARENA - RADIUS {
            return true;
        }
        let min2 = 4.0 * RADIUS * RADIUS;
        self.position
            .iter()
            .enumerate()
            .any(|(j, q)| j != i && norm2(&(q - p)) < min2)
    }

    /// One control step: sense, act, record row `step` into `out`, then move.
    pub fn step<C: Controller>(
        &mut self,
        ctrl: &mut C,
        step: u32,
        ids: (u32, u32),
        out: &mut TraceBatch,
    ) {
        self.refresh(step);
        let inputs = if self.net_inputs.is_empty() {
            &self.inputs
        } else {
            let (a, b) = &self.encoding;
            for (((e, &v), &a), &b) in self.net_inputs.iter_mut().zip(&self.inputs).zip(a).zip(b) {
                *e = a * v + b;
            }
            &self.net_inputs
        };
        ctrl.act_all(&self.alive, inputs, self.stride, &mut self.outputs);
        self.finish_step::<true, true>(step, ids, out);
    }

    /// The first half of step `step`: reads the sensors when they refresh at this step.
    #[inline]
    fn refresh(&mut self, step: u32) {
        if step.is_multiple_of(self.setting.sensor_period()) {
            let mut inputs = std::mem::take(&mut self.inputs);
            self.sense_all(&mut inputs);
            self.inputs = inputs;
            self.changed = true;
        }
    }

    /// Writes the network inputs of this step's robots (encoded as [`World::step`]
    /// encodes them) into lanes `base..base + robots` of `dst`, a
    /// buffer of rows of `lanes` values, one row per input.
    #[inline]
    fn encode_into(&self, dst: &mut [f64], lanes: usize, base: usize) {
        let (n, st) = (self.len(), self.stride);
        let rows = dst
            .chunks_exact_mut(lanes)
            .zip(self.inputs.chunks_exact(st));
        if self.net_inputs.is_empty() {
            for (d, row) in rows {
                copy_robots(&mut d[base..base + n], &row[..n]);
            }
        } else {
            let (a, b) = &self.encoding;
            for (k, (d, row)) in rows.enumerate() {
                let (a, b) = (a[k * st], b[k * st]);
                for (e, &v) in d[base..base + n].iter_mut().zip(&row[..n]) {
                    *e = a * v + b;
                }
            }
        }
    }

    /// The second half of step `step`, once the alive robots' effectors are set: dead
    /// robots' effectors, the trace rows, the move.
    #[inline]
    fn finish_step<const RESERVE: bool, const SENSORS: bool>(
        &mut self,
        step: u32,
        ids: (u32, u32),
        out: &mut TraceBatch,
    ) {
        for (o, &alive) in self.outputs.iter_mut().zip(&self.alive) {
            if !alive {
                *o = [0.5, 0.5, 1.0];
            }
        }
        debug_assert_eq!(self.outputs.len(), self.len());
        self.record::<RESERVE, SENSORS>(&self.inputs, step, ids, out);
        self.advance();
    }

    /// Appends the rows of this step, column by column (one pass per column over the
    /// robots, so each column's buffer is touched once per step).
    ///
    /// With `SENSORS` false the sensor columns are left to the caller ([`SensorStage`]).
    /// With `RESERVE` false the columns must already have room for the rows (plus three
    /// values of padding in the sensor columns, [`append_lanes`]): a column without it
    /// panics rather than grows. The simulation loop reserves a whole simulation's rows
    /// once ([`TraceBatch::reserve`]), which saves a capacity check per column and step.
    #[inline]
    fn record<const RESERVE: bool, const SENSORS: bool>(
        &self,
        inputs: &[f64],
        step: u32,
        ids: (u32, u32),
        out: &mut TraceBatch,
    ) {
        let n = self.len();
        let st = self.stride;
        append::<_, RESERVE>(&mut out.individual, n, |_| ids.0);
        append::<_, RESERVE>(&mut out.sim, n, |_| ids.1);
        append::<_, RESERVE>(&mut out.step, n, |_| step);
        append::<_, RESERVE>(&mut out.robot, n, |i| i as u32);
        append::<_, RESERVE>(&mut out.x, n, |i| self.position[i].x as f32);
        append::<_, RESERVE>(&mut out.y, n, |i| self.position[i].y as f32);
        append::<_, RESERVE>(&mut out.heading, n, |i| self.heading[i] as f32);
        if self.task.has_energy() {
            append::<_, RESERVE>(&mut out.energy, n, |i| self.energy[i] as f32);
        }
        append::<_, RESERVE>(&mut out.alive, n, |i| self.alive[i]);
        if SENSORS {
            for (col, row) in out.sensors.iter_mut().zip(inputs.chunks_exact(st)) {
                append_lanes::<RESERVE>(col, n, row);
            }
        }
        for (c, col) in out.effectors.iter_mut().enumerate() {
            append::<_, RESERVE>(col, n, |i| self.outputs[i][c] as f32);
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
                self.rotation[i] = crate::model::geometry::rotation(h);
            }
            let v = 0.5 * (vl + vr);
            if v != 0.0 {
                let next = self.position[i] + direction(&self.rotation[i]) * v * DT;
                if !self.blocked(i, next) {
                    self.position[i] = next;
                }
            }
            if energy {
                let drain =
                    (DRAIN_REST + DRAIN_MOVE * (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED)) * DT;
                let mut e = self.energy[i] - drain;
                if self.charger == Some(i) && self.charging_now {
                    e += CHARGE_RATE * DT;
                }
                e = e.min(ENERGY_MAX);
                if e <= 0.0 {
                    e = 0.0;
                    self.alive[i] = false;
                    self.changed = true;
                    if self.charger == Some(i) {
                        self.charger = None;
                    }
                    // A dead robot's rows hold sensors 0, also between sensor refreshes.
                    let st = self.stride;
                    for row in self.inputs.chunks_exact_mut(st) {
                        row[i] = 0.0;
                    }
                }
                self.energy[i] = e;
            }
        }
    }

    /// The one-robot charging rule: the charger keeps the station while it stays on it and
    /// halted; otherwise the closest halted robot on the station (lowest index on ties).
    fn update_charger(&mut self) {
        if self.setting.station.rule == ChargeRule::Authors {
            self.update_charger_authors();
            return;
        }
        self.charging_now = true;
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
                let d2 = norm2(&(STATION - self.position[i]));
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
        }
        self.charger = best.map(|(_, i)| i);
    }

    /// The authors' rule (`StaticPointOfCharge2`): the charger keeps the station while it
    /// is halted; a free station goes to the alive robot closest to it within the charge
    /// distance (lowest index on ties), halted or not; energy flows once the charger has
    /// held it for more than `delay` steps.
    fn update_charger_authors(&mut self) {
        if let Some(c) = self.charger
            && !(self.alive[c] && self.outputs[c][2] > 0.5)
        {
            self.charger = None;
            self.held = 0;
        }
        if self.charger.is_none() {
            let cd2 = self.setting.station.charge_distance.powi(2);
            let mut best: Option<(f64, usize)> = None;
            for i in 0..self.len() {
                if !self.alive[i] {
                    continue;
                }
                let d2 = norm2(&(STATION - self.position[i]));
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

/// The affine map (a, b) per network input of an encoding: input = a·value + b.
fn input_encoding(task: Task, enc: InputEncoding) -> Vec<(f64, f64)> {
    task.sensor_names()
        .iter()
        .map(|name| match enc {
            InputEncoding::Proximity => (1.0, 0.0),
            InputEncoding::Authors => {
                if name.starts_with("s_wall_")
                    || name.starts_with("s_robot_")
                    || name.starts_with("s_station_")
                {
                    // Distance k/range normalised to [−1, 1]: 2·(1 − proximity) − 1.
                    (-2.0, 1.0)
                } else {
                    // near, on_station (the charging flag), energy: [0, 1] → [−1, 1].
                    (2.0, -1.0)
                }
            }
        })
        .collect()
}

/// Appends `f(0), …, f(n − 1)` to `col`: one capacity check (with `RESERVE`, growing the
/// column if needed; without, a panic if it has no room), then plain stores.
#[inline(always)]
fn append<T, const RESERVE: bool>(col: &mut Vec<T>, n: usize, f: impl Fn(usize) -> T) {
    if RESERVE {
        col.reserve(n);
    }
    let spare = &mut col.spare_capacity_mut()[..n];
    for (i, v) in spare.iter_mut().enumerate() {
        v.write(f(i));
    }
    // SAFETY: the n values past the old length were just initialised.
    unsafe { col.set_len(col.len() + n) };
}

/// Appends the first `n` values of `row` (a whole number of 4-lane chunks, `n` ≤ its
/// length) to `col` as f32. Whole chunks are converted into the spare capacity, so up to
/// three values past the new end are written there too (and stay uninitialised as far as
/// the vector is concerned); without `RESERVE` the column must have room for them.
#[inline(always)]
fn append_lanes<const RESERVE: bool>(col: &mut Vec<f32>, n: usize, row: &[f64]) {
    assert!(n <= row.len() && row.len().is_multiple_of(4));
    let padded = n.next_multiple_of(4);
    if RESERVE {
        col.reserve(padded);
    }
    let spare = &mut col.spare_capacity_mut()[..padded];
    let (dst, _) = spare.as_chunks_mut::<4>();
    let (src, _) = row.as_chunks::<4>();
    for (d, s) in dst.iter_mut().zip(src) {
        for j in 0..4 {
            d[j].write(s[j] as f32);
        }
    }
    // SAFETY: the first n ≤ padded spare values were just initialised (padded ≤
    // row.len(), so every chunk up to `padded` had a source chunk).
    unsafe { col.set_len(col.len() + n) };
}

/// Runs one simulation of `steps` steps from `poses`, appending its rows to `out`.
pub fn simulate<C: Controller>(
    task: Task,
    setting: &Setting,
    ctrl: &mut C,
    poses: &[Pose],
    steps: u32,
    ids: (u32, u32),
    out: &mut TraceBatch,
) -> World {
    let mut world = World::with_setting(task, poses, setting);
    for t in 0..steps {
        world.step(ctrl, t, ids, out);
    }
    world
}

/// Runs a network in one simulation of `setting`: each robot gets its own (reset) network
/// state.
pub fn simulate_network(
    task: Task,
    setting: &Setting,
    net: &Network,
    condition_seed: u64,
    steps: u32,
    ids: (u32, u32),
    out: &mut TraceBatch,
) {
    simulate_networks(
        task,
        setting,
        net,
        &[condition_seed],
        steps,
        &[ids],
        std::slice::from_mut(out),
    );
}

/// Runs one network in several simulations of `setting` at once, simulation `k` from
/// `condition_seeds[k]` with trace ids `ids[k]`, appending its rows to `outs[k]`.
///
/// The simulations advance in lock step, and every step evaluates the network for the
/// robots of all of them together (one [`NetBatch`] lane per robot: robot `i` of
/// simulation `k` in lane `k·robots + i`), so the network's per-link work is shared by
/// many lanes. Each lane computes exactly what it computes alone, so every simulation's
/// rows are those of [`simulate_network`] of its seed, whatever the grouping.
pub fn simulate_networks(
    task: Task,
    setting: &Setting,
    net: &Network,
    condition_seeds: &[u64],
    steps: u32,
    ids: &[(u32, u32)],
    outs: &mut [TraceBatch],
) {
    assert_eq!(
        condition_seeds.len(),
        ids.len(),
        "one id pair per simulation"
    );
    assert_eq!(
        condition_seeds.len(),
        outs.len(),
        "one batch per simulation"
    );
    let n = task.robots();
    let mut worlds: Vec<World> = condition_seeds
        .iter()
        .map(|&seed| {
            let poses = initial_poses_with(task, seed, &setting.placement);
            World::with_setting(task, &poses, setting)
        })
        .collect();
    let mut batch = net.batch(worlds.len() * n);
    let lanes = batch.lanes();
    let n_in = net.n_inputs();
    let mut inputs = vec![0.0; n_in * lanes];
    for out in outs.iter_mut() {
        // Every row of the simulation, and the padding of `append_lanes`.
        out.reserve(task, steps as usize * n + 3);
    }
    let mut stages: Vec<SensorStage> = worlds.iter().map(SensorStage::new).collect();
    for t in 0..steps {
        for (k, w) in worlds.iter_mut().enumerate() {
            w.refresh(t);
            // Inputs change only at a sensor refresh or a death: encode them then.
            if w.changed {
                w.encode_into(&mut inputs, lanes, k * n);
                w.changed = false;
            }
        }
        net.step_batch(&mut batch, &inputs);
        let (l, r, h) = (batch.output(0), batch.output(1), batch.output(2));
        for (k, (w, out)) in worlds.iter_mut().zip(outs.iter_mut()).enumerate() {
            for (i, o) in w.outputs.iter_mut().enumerate() {
                if w.alive[i] {
                    let lane = k * n + i;
                    *o = [l[lane], r[lane], h[lane]];
                }
            }
            let stage = &mut stages[k];
            stage.push(&w.inputs);
            if stage.is_full() {
                stage.flush(n, out);
            }
            w.finish_step::<false, false>(t, ids[k], out);
        }
    }
    for (stage, out) in stages.iter_mut().zip(outs.iter_mut()) {
        stage.flush(n, out);
    }
}

/// The sensor rows of a few steps of one world, kept as the world's input buffer holds
/// them (sensor `k` of robot `i` at `k·stride + i`) and written to the trace's sensor
/// columns in one pass per column every [`SensorStage::STEPS`] steps: a tight conversion
/// loop per column instead of a column switch per value. The values written are those of
/// [`World::record`] (the same f64 → f32 conversions).
struct SensorStage {
    /// `STEPS` copies of the input buffer, oldest first.
    rows: Vec<f64>,
    /// Length of one copy (inputs × stride).
    len: usize,
    /// Row stride of the input buffer (a multiple of 4).
    stride: usize,
    /// Steps held.
    held: usize,
}

impl SensorStage {
    /// Steps held before a flush.
    const STEPS: usize = 16;

    fn new(w: &World) -> SensorStage {
        let len = w.inputs.len();
        SensorStage {
            rows: vec![0.0; len * Self::STEPS],
            len,
            stride: w.stride,
            held: 0,
        }
    }

    #[inline]
    fn push(&mut self, inputs: &[f64]) {
        let at = self.held * self.len;
        self.rows[at..at + self.len].copy_from_slice(inputs);
        self.held += 1;
    }

    #[inline]
    fn is_full(&self) -> bool {
        self.held == Self::STEPS
    }

    /// Appends the held steps' `n` robots to every sensor column of `out`, which must
    /// have room for them and three values more.
    fn flush(&mut self, n: usize, out: &mut TraceBatch) {
        let (held, st) = (self.held, self.stride);
        if held == 0 {
            return;
        }
        for (k, col) in out.sensors.iter_mut().enumerate() {
            // Each step's first 4-lane chunks are converted whole into the spare
            // capacity (as `append_lanes` does); the values past a step's n robots are
            // overwritten by the next step's, and the last step's stay past the length.
            let padded = n.next_multiple_of(4);
            let spare = &mut col.spare_capacity_mut()[..(held - 1) * n + padded];
            for s in 0..held {
                let src = &self.rows[s * self.len + k * st..][..padded];
                let dst = &mut spare[s * n..s * n + padded];
                for (d, &v) in dst.iter_mut().zip(src) {
                    d.write(v as f32);
                }
            }
            // SAFETY: the first held·n spare values were written above (each step's n).
            unsafe { col.set_len(col.len() + held * n) };
        }
        self.held = 0;
    }
}

/// `dst.copy_from_slice(src)`, inlined as fixed-size moves for the tasks' robot counts (a
/// `memcpy` call per three values costs more than the copy).
#[inline(always)]
fn copy_robots(dst: &mut [f64], src: &[f64]) {
    fn fixed<const N: usize>(dst: &mut [f64], src: &[f64]) {
        let d: &mut [f64; N] = dst.try_into().expect("N values");
        *d = *<&[f64; N]>::try_from(src).expect("N values");
    }
    match dst.len() {
        3 => fixed::<3>(dst, src),
        7 => fixed::<7>(dst, src),
        _ => dst.copy_from_slice(src),
    }
}
