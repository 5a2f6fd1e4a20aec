//! The sensor model: every sensor of every robot of one step, from the poses of all
//! robots (and their energy, aliveness and the charger), in the exact or the authors' ray
//! model of the setting (DESIGN section 3).
//!
//! One implementation, used both by the simulator ([`crate::sim::World`]) and by the audit,
//! which recomputes the sensors of a recorded trace from its poses ([`crate::audit`]).
//! Owns the sensor geometry only: it must not move robots, change energy or the charger,
//! nor know of controllers or traces.

use crate::model::geometry::{Point, Rotation, Vector, norm2};
use crate::model::setting::{ChargeRule, NearSensor, ObstacleTargets, SensorModel, Setting};
use crate::model::task::{SECTORS, Task};
use crate::model::world::*;
use crate::sim::rays::{Belt, belt_sectors, belt_sectors_culled, first_in_disc, first_in_walls};

/// The robots of one step as the sensors see them (all slices one entry per robot).
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// Centre per robot, m.
    pub position: &'a [Point],
    /// Rotation of each robot's heading ([`crate::model::geometry::rotation`] of it).
    pub rotation: &'a [Rotation],
    /// Whether each robot is alive.
    pub alive: &'a [bool],
    /// Energy per robot (read by resource sharing's `energy` sensor only).
    pub energy: &'a [f64],
    /// The robot holding the station (read by the authors' charging rule only).
    pub charger: Option<usize>,
}

/// The sensor model of one task and setting.
#[derive(Clone, Debug)]
pub struct Sensors {
    task: Task,
    setting: Setting,
    /// Ray belts of the `rays` sensor model (obstacle, robot, station).
    belts: Option<Box<[Belt; 3]>>,
    /// Whether each belt tests only the rays that can reach a target
    /// ([`belt_sectors_culled`]); off, every ray meets every target (the reference the
    /// culling is tested and benchmarked against). Same readings either way.
    cull: bool,
}

/// cos(π/8), written out (const fn trigonometry is unavailable).
const COS_PI_8: f64 = 0.923_879_532_511_286_7;
/// sin(π/8).
const SIN_PI_8: f64 = 0.382_683_432_365_089_8;

/// Sector boundary rays, relative to the heading: boundary k is at k·45° − 22.5°.
const BOUNDARY: [Vector; SECTORS] = {
    // (cos, sin) of (k·π/4 − π/8), k = 0..7.
    const C: f64 = COS_PI_8;
    const S: f64 = SIN_PI_8;
    [
        Vector::new(C, -S),
        Vector::new(C, S),
        Vector::new(S, C),
        Vector::new(-S, C),
        Vector::new(-C, S),
        Vector::new(-C, -S),
        Vector::new(-S, -C),
        Vector::new(S, -C),
    ]
};

/// The rotation by +22.5° that puts the sector boundaries on multiples of 45°.
const HALF_SECTOR: Rotation = Rotation::from_cos_sin_unchecked(COS_PI_8, SIN_PI_8);

/// Sector (0..8) of a direction given in the robot's frame: sector i spans
/// [i·45° − 22.5°, i·45° + 22.5°).
#[inline]
pub fn sector(local: Vector) -> usize {
    // Rotate by +22.5° so that sector boundaries fall on multiples of 45°.
    let v = HALF_SECTOR * local;
    let (x, y) = (v.x, v.y);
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

/// The proximity reading of a surface gap: 1 touching, falling to 0 at `range`.
#[inline]
pub fn proximity(gap: f64, range: f64) -> f64 {
    (1.0 - gap / range).clamp(0.0, 1.0)
}

/// Wall readings of a robot at `centre` with heading `rot` against the wall segment from
/// `a` along unit `u` for [`ARENA`] metres: per sector, the nearest wall point inside the
/// sector.
#[inline]
fn wall_sectors(centre: Point, rot: &Rotation, a: Point, u: Vector, out: &mut [f64]) {
    let ac = a - centre;
    let foot = -ac.dot(&u);
    // g_k(t) = cross(b_k, A − C + t·u) = alpha_k + t·beta_k for each boundary ray b_k.
    let mut alpha = [0.0; SECTORS];
    let mut beta = [0.0; SECTORS];
    for k in 0..SECTORS {
        let b = rot * BOUNDARY[k];
        alpha[k] = b.perp(&ac);
        beta[k] = b.perp(&u);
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
        let gap = norm2(&(ac + u * t)).sqrt() - RADIUS;
        if gap < WALL_RANGE {
            out[k] = out[k].max(proximity(gap, WALL_RANGE));
        }
    }
}

/// Whether new [`Sensors`] cull their ray belts (on unless a benchmark turns it off).
static CULLING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Turns ray culling on or off for the [`Sensors`] made from now on, process-wide: for
/// `bench sim --culling`, which times the simulator both ways in one process. The readings,
/// and so every artefact, are the same bit for bit either way.
pub fn set_ray_culling(on: bool) {
    CULLING.store(on, std::sync::atomic::Ordering::Relaxed);
}

impl Sensors {
    /// The sensors of `task` in `setting`.
    pub fn new(task: Task, setting: &Setting) -> Sensors {
        let belts = (setting.sensors.model == SensorModel::Rays).then(|| {
            Box::new([
                Belt::new(8, RADIUS, WALL_RANGE),
                Belt::new(16, RADIUS, ROBOT_RANGE),
                Belt::new(24, RAY_STATION_START, setting.sensors.station_range),
            ])
        });
        Sensors {
            task,
            setting: *setting,
            belts,
            cull: CULLING.load(std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// These sensors with ray culling on or off (on by default; the readings are the same
    /// bit for bit, only the time differs): for tests and `bench sim`.
    pub fn with_culling(mut self, on: bool) -> Sensors {
        self.cull = on;
        self
    }

    /// Sensor values of every robot of `sc`: sensor `k` of robot `i` at
    /// `inp[k·stride + i]`. Each pair of robots is visited once; the values are exactly
    /// those of a robot-by-robot computation (negating a difference is exact).
    ///
    /// `inp` holds at least `task.n_inputs() · stride` values, `stride` ≥ the robot count;
    /// the lanes past the robot count are left 0. A dead robot reads 0 everywhere, but is
    /// still an obstacle to the others.
    #[inline]
    pub fn sense(&self, sc: &Scene, inp: &mut [f64], stride: usize) {
        debug_assert!(stride >= sc.position.len());
        inp.fill(0.0);
        match self.belts.as_deref() {
            None => self.sense_exact(sc, inp, stride),
            Some(belts) => self.sense_rays(sc, belts, inp, stride),
        }
        self.sense_singles(sc, inp, stride);
    }

    /// The wall and robot arrays (and aggregation's neighbour counts) of the exact model.
    fn sense_exact(&self, sc: &Scene, inp: &mut [f64], st: usize) {
        let n = sc.position.len();
        let reach = RADIUS + WALL_RANGE;
        for i in 0..n {
            let p = sc.position[i];
            if !sc.alive[i]
                || (p.x >= reach && p.y >= reach && ARENA - p.x >= reach && ARENA - p.y >= reach)
            {
                continue;
            }
            let rot = &sc.rotation[i];
            let mut wall = [0.0; SECTORS];
            let (origin, up, right) = (Point::origin(), Vector::y(), Vector::x());
            if p.x < reach {
                wall_sectors(p, rot, origin, up, &mut wall);
            }
            if ARENA - p.x < reach {
                wall_sectors(p, rot, Point::new(ARENA, 0.0), up, &mut wall);
            }
            if p.y < reach {
                wall_sectors(p, rot, origin, right, &mut wall);
            }
            if ARENA - p.y < reach {
                wall_sectors(p, rot, Point::new(0.0, ARENA), right, &mut wall);
            }
            for (k, &v) in wall.iter().enumerate() {
                inp[k * st + i] = v;
            }
        }
        let far2 = (2.0 * RADIUS + ROBOT_RANGE) * (2.0 * RADIUS + ROBOT_RANGE);
        let rest = 2 * SECTORS * st;
        // Aggregation counts each robot's neighbours in its `near` slot (exact in f64).
        let count_near = self.task == Task::Aggregation;
        let robots_are_obstacles =
            self.setting.sensors.obstacles == ObstacleTargets::WallsAndRobots;
        // Robot i sees robot j at d = p_j − p_i, turned into its frame; j sees i at −d.
        let see = |inp: &mut [f64], i: usize, d: Vector, pr: f64, pw: f64| {
            let k = sector(sc.rotation[i].inverse_transform_vector(&d));
            let r = &mut inp[(SECTORS + k) * st + i];
            *r = r.max(pr);
            if robots_are_obstacles {
                let w = &mut inp[k * st + i];
                *w = w.max(pw);
            }
        };
        for i in 0..n {
            let p = sc.position[i];
            for j in i + 1..n {
                let d = sc.position[j] - p;
                let d2 = norm2(&d);
                if d2 >= far2 {
                    continue;
                }
                let gap = d2.sqrt() - 2.0 * RADIUS;
                // proximity(gap, WALL_RANGE) is 0 beyond the wall range, so the max is a
                // no-op there: no branch needed.
                let (pr, pw) = (proximity(gap, ROBOT_RANGE), proximity(gap, WALL_RANGE));
                if sc.alive[i] {
                    see(inp, i, d, pr, pw);
                }
                if sc.alive[j] {
                    see(inp, j, -d, pr, pw);
                }
                if count_near {
                    inp[rest + i] += 1.0;
                    inp[rest + j] += 1.0;
                }
            }
        }
    }

    /// The wall and robot arrays (and aggregation's neighbour counts) of the ray model.
    fn sense_rays(&self, sc: &Scene, belts: &[Belt; 3], inp: &mut [f64], st: usize) {
        let n = sc.position.len();
        let [obstacle, robot, _] = belts;
        let robots_are_obstacles =
            self.setting.sensors.obstacles == ObstacleTargets::WallsAndRobots;
        // A ray from the body surface reaches range − 1 cm; a disc is hit within that
        // plus its radius of the ray's start.
        let wall_reach = RADIUS + WALL_RANGE;
        let robot_reach = 2.0 * RADIUS + ROBOT_RANGE;
        // Scratch lists, reused for every robot of the step.
        let mut near: Vec<Point> = Vec::with_capacity(n);
        let mut close: Vec<Point> = Vec::with_capacity(n);
        for i in 0..n {
            if !sc.alive[i] {
                continue;
            }
            let c = sc.position[i];
            let h = &sc.rotation[i];
            near.clear();
            for j in 0..n {
                if j != i && norm2(&(sc.position[j] - c)) < robot_reach * robot_reach {
                    near.push(sc.position[j]);
                }
            }
            let by_wall = c.x < wall_reach
                || c.y < wall_reach
                || ARENA - c.x < wall_reach
                || ARENA - c.y < wall_reach;
            let mut wall = [0.0; SECTORS];
            // Obstacle rays reach 0.09 m beyond the surface: a disc is hit only within
            // 2·RADIUS + WALL_RANGE centre to centre.
            let obstacle_reach2 = (2.0 * RADIUS + WALL_RANGE).powi(2);
            close.clear();
            if robots_are_obstacles {
                close.extend(
                    near.iter()
                        .copied()
                        .filter(|&o| norm2(&(o - c)) < obstacle_reach2),
                );
            }
            if self.cull {
                if by_wall || !close.is_empty() {
                    let walls = by_wall.then_some((ARENA, wall_reach));
                    belt_sectors_culled(obstacle, c, h, &mut wall, walls, &close, RADIUS);
                }
            } else if by_wall || !close.is_empty() {
                let m = obstacle.samples;
                belt_sectors(obstacle, c, h, &mut wall, |s, u| {
                    let mut k = if by_wall {
                        first_in_walls(s, u, ARENA, m)
                    } else {
                        None
                    };
                    for &o in &close {
                        let hit = first_in_disc(s, u, o, RADIUS, k.map_or(m, |k| k));
                        k = hit.or(k);
                    }
                    k
                });
            }
            let mut rob = [0.0; SECTORS];
            if self.cull {
                if !near.is_empty() {
                    belt_sectors_culled(robot, c, h, &mut rob, None, &near, RADIUS);
                }
            } else if !near.is_empty() {
                let m = robot.samples;
                belt_sectors(robot, c, h, &mut rob, |s, u| {
                    let mut k = None;
                    for &o in &near {
                        let hit = first_in_disc(s, u, o, RADIUS, k.map_or(m, |k| k));
                        k = hit.or(k);
                    }
                    k
                });
            }
            for sec in 0..SECTORS {
                inp[sec * st + i] = wall[sec];
                inp[(SECTORS + sec) * st + i] = rob[sec];
            }
        }
        if self.task == Task::Aggregation {
            let rest = 2 * SECTORS * st;
            let far2 = (2.0 * RADIUS + ROBOT_RANGE) * (2.0 * RADIUS + ROBOT_RANGE);
            for i in 0..n {
                for j in i + 1..n {
                    if norm2(&(sc.position[j] - sc.position[i])) < far2 {
                        inp[rest + i] += 1.0;
                        inp[rest + j] += 1.0;
                    }
                }
            }
        }
    }

    /// `near` (from the neighbour counts), or the station array, `on_station` and
    /// `energy`.
    fn sense_singles(&self, sc: &Scene, inp: &mut [f64], st: usize) {
        let n = sc.position.len();
        let rest = 2 * SECTORS * st;
        match self.task {
            Task::Aggregation => {
                let denom = (n - 1).max(1) as f64;
                let all_or_none = self.setting.sensors.near == NearSensor::AllOrNone;
                for (v, &alive) in inp[rest..rest + n].iter_mut().zip(sc.alive) {
                    *v = if !alive {
                        0.0
                    } else if all_or_none {
                        if *v >= denom { 1.0 } else { 0.0 }
                    } else {
                        *v / denom
                    };
                }
            }
            Task::ResourceSharing => {
                let authors = self.setting.station.rule == ChargeRule::Authors;
                let cd = self.setting.station.charge_distance;
                let station_range = self.setting.sensors.station_range;
                for i in 0..n {
                    if !sc.alive[i] {
                        continue;
                    }
                    let rot = &sc.rotation[i];
                    let to_station = STATION - sc.position[i];
                    let d = norm2(&to_station).sqrt();
                    match self.belts.as_deref() {
                        None => {
                            if d < station_range {
                                let k = sector(rot.inverse_transform_vector(&to_station));
                                inp[rest + k * st + i] = proximity(d, station_range);
                            }
                        }
                        Some([_, _, belt]) => {
                            if d < RAY_STATION_START + station_range + RAY_STATION_RADIUS {
                                let mut arr = [0.0; SECTORS];
                                if self.cull {
                                    belt_sectors_culled(
                                        belt,
                                        sc.position[i],
                                        rot,
                                        &mut arr,
                                        None,
                                        &[STATION],
                                        RAY_STATION_RADIUS,
                                    );
                                } else {
                                    let m = belt.samples;
                                    belt_sectors(belt, sc.position[i], rot, &mut arr, |p, u| {
                                        first_in_disc(p, u, STATION, RAY_STATION_RADIUS, m)
                                    });
                                }
                                for (sec, v) in arr.into_iter().enumerate() {
                                    inp[rest + sec * st + i] = v;
                                }
                            }
                        }
                    }
                    let on = if authors {
                        sc.charger == Some(i)
                    } else {
                        d < cd
                    };
                    inp[rest + SECTORS * st + i] = if on { 1.0 } else { 0.0 };
                    inp[rest + (SECTORS + 1) * st + i] = sc.energy[i] / ENERGY_MAX;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::geometry::rotation;

    /// A small deterministic stream of uniforms in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Readings of `sc` with culling on and off.
    fn both(s: &Sensors, sc: &Scene, task: Task) -> (Vec<u64>, Vec<u64>) {
        let n = sc.position.len();
        let mut a = vec![0.0; task.n_inputs() * n];
        let mut b = a.clone();
        s.clone().with_culling(true).sense(sc, &mut a, n);
        s.clone().with_culling(false).sense(sc, &mut b, n);
        let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect();
        (bits(a), bits(b))
    }

    #[test]
    fn culled_belts_read_the_same_bits_as_every_ray_against_every_target() {
        let mut rng = Lcg(7);
        let mut checked = 0;
        for task in Task::ALL {
            for obstacles in [ObstacleTargets::WallsAndRobots, ObstacleTargets::Walls] {
                let mut setting = Setting::default();
                setting.sensors.model = SensorModel::Rays;
                setting.sensors.obstacles = obstacles;
                let sensors = Sensors::new(task, &setting);
                for scene in 0..3000 {
                    let n = task.robots();
                    let mut pos: Vec<Point> = Vec::new();
                    // Random scenes, clusters (robots touching or nearly), robots touching
                    // a wall or a corner, and robots around the station.
                    let kind = scene % 4;
                    for i in 0..n {
                        let p = match kind {
                            0 => Point::new(
                                RADIUS + rng.next() * (ARENA - 2.0 * RADIUS),
                                RADIUS + rng.next() * (ARENA - 2.0 * RADIUS),
                            ),
                            1 if i > 0 => {
                                let prev = pos[i - 1];
                                let a = rng.next() * std::f64::consts::TAU;
                                let d = 2.0 * RADIUS * (1.0 + rng.next() * 0.6);
                                let (sn, cs) = crate::fmath::sin_cos(a);
                                let q = prev + Vector::new(cs, sn) * d;
                                Point::new(
                                    q.x.clamp(RADIUS, ARENA - RADIUS),
                                    q.y.clamp(RADIUS, ARENA - RADIUS),
                                )
                            }
                            2 => {
                                let t = RADIUS + rng.next() * 0.15;
                                match i % 4 {
                                    0 => Point::new(RADIUS, t + rng.next() * 2.5),
                                    1 => Point::new(ARENA - RADIUS, t + rng.next() * 2.5),
                                    2 => Point::new(RADIUS + rng.next() * 0.02, RADIUS),
                                    _ => Point::new(t + rng.next() * 2.5, ARENA - t),
                                }
                            }
                            _ => {
                                let a = rng.next() * std::f64::consts::TAU;
                                let d = rng.next() * 0.4;
                                let (sn, cs) = crate::fmath::sin_cos(a);
                                STATION + Vector::new(cs, sn) * d
                            }
                        };
                        pos.push(p);
                    }
                    // Headings at exact multiples of the ray spacing now and then, so that
                    // rays run along walls and graze discs.
                    let rot: Vec<Rotation> = (0..n)
                        .map(|_| {
                            let a = if rng.next() < 0.2 {
                                (rng.next() * 48.0).floor() * std::f64::consts::TAU / 48.0
                            } else {
                                rng.next() * std::f64::consts::TAU
                            };
                            rotation(a)
                        })
                        .collect();
                    let alive: Vec<bool> = (0..n).map(|_| rng.next() < 0.9).collect();
                    let energy: Vec<f64> = (0..n).map(|_| rng.next() * ENERGY_MAX).collect();
                    let sc = Scene {
                        position: &pos,
                        rotation: &rot,
                        alive: &alive,
                        energy: &energy,
                        charger: None,
                    };
                    let (a, b) = both(&sensors, &sc, task);
                    assert_eq!(a, b, "{task:?} {obstacles:?} scene {scene}: {pos:?}");
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 12_000);
    }

    #[test]
    fn a_ray_grazing_a_disc_reads_the_same_culled() {
        // A robot whose robot-belt ray 0 passes at exactly the disc's radius (tangent) and
        // just inside and outside it.
        let setting = Setting {
            sensors: crate::model::setting::SensorSetting {
                model: SensorModel::Rays,
                ..Default::default()
            },
            ..Default::default()
        };
        let sensors = Sensors::new(Task::Aggregation, &setting);
        for off in [-1e-12, 0.0, 1e-12, 1e-9, -1e-9] {
            let mut pos = vec![Point::new(1.0, 1.0); 7];
            pos[1] = Point::new(1.2, 1.0 + RADIUS + off);
            for (k, p) in pos.iter_mut().enumerate().skip(2) {
                *p = Point::new(0.3 * k as f64, 2.5);
            }
            let rot = vec![rotation(0.0); 7];
            let alive = vec![true; 7];
            let energy = vec![ENERGY_MAX; 7];
            let sc = Scene {
                position: &pos,
                rotation: &rot,
                alive: &alive,
                energy: &energy,
                charger: None,
            };
            let (a, b) = both(&sensors, &sc, Task::Aggregation);
            assert_eq!(a, b, "offset {off}");
        }
    }
}
