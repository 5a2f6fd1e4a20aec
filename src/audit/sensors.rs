//! Every sensor recomputed from the recorded poses with the simulator's own sensor model
//! ([`crate::sim::sensors`], issue 16, `docs/audit.md`), within the tolerance of f32
//! storage and the slack of a perturbed pose, and held bit for bit between refreshes.

use super::load::Cols;
use super::report::{RgCtx, Sink};
use crate::model::geometry::{point_f32, rotation};
use crate::model::task::Task;
use crate::model::world::ENERGY_MAX;

/// Tolerance on a sensor value recomputed from the recorded poses: the recorded f32 pose is
/// within half an f32 ulp (1.2e-7 m, 2.4e-7 rad) of the simulator's f64 pose, and every
/// proximity is continuous in the poses with a slope of at most 1/0.1 m (the wall range)
/// away from its discontinuities, so a recomputed value moves by at most 4e-6 there.
pub const SENSOR_TOLERANCE: f32 = 1e-5;
/// Perturbation of a robot's recorded position, m, under which a sensor value that differs
/// from the one recomputed at the recorded pose is accepted: more than the 2.4e-7 m by which
/// two robots' rounded positions can move relative to each other (per axis).
pub const SENSOR_SLACK_POSITION: f64 = 1e-6;
/// Perturbation of a robot's recorded heading, rad, likewise: more than the 2.4e-7 rad of
/// the heading's rounding plus the 4.3e-6 rad by which the direction of a touching robot
/// (0.08 m apart) can turn from the rounding of both positions.
pub const SENSOR_SLACK_HEADING: f64 = 1e-5;

/// Scratch of the sensor recomputation: the simulator's sensor model of the trace's
/// setting and one step's scene.
pub(super) struct Recompute {
    sensors: crate::sim::sensors::Sensors,
    task: Task,
    period: usize,
    authors: bool,
    position: Vec<crate::model::geometry::Point>,
    rotation: Vec<crate::model::geometry::Rotation>,
    alive: Vec<bool>,
    energy: Vec<f64>,
    /// Sensors at the recorded poses, sensor `k` of robot `i` at `k·n + i`.
    inp: Vec<f64>,
    /// Sensors at a perturbed pose.
    alt: Vec<f64>,
    /// Per sensor of the robot being examined: whether a perturbation accepts its value.
    accepted: Vec<bool>,
}

impl Recompute {
    /// The scratch of a `task` trace recorded with `setting`.
    pub(super) fn new(task: Task, setting: &crate::model::setting::Setting) -> Recompute {
        let n = task.robots();
        Recompute {
            sensors: crate::sim::sensors::Sensors::new(task, setting),
            task,
            period: setting.sensor_period() as usize,
            authors: setting.station.rule == crate::model::setting::ChargeRule::Authors,
            position: Vec::with_capacity(n),
            rotation: Vec::with_capacity(n),
            alive: Vec::with_capacity(n),
            energy: Vec::with_capacity(n),
            inp: vec![0.0; task.n_inputs() * n],
            alt: vec![0.0; task.n_inputs() * n],
            accepted: vec![false; task.n_inputs()],
        }
    }

    fn scene(&self, charger: Option<usize>) -> crate::sim::sensors::Scene<'_> {
        crate::sim::sensors::Scene {
            position: &self.position,
            rotation: &self.rotation,
            alive: &self.alive,
            energy: &self.energy,
            charger,
        }
    }
}

/// Whether a recorded sensor value is the recomputed one at the precision of the trace.
#[inline]
fn sensor_matches(recorded: f32, recomputed: f64) -> bool {
    (recorded - recomputed as f32).abs() <= SENSOR_TOLERANCE
}

/// Every sensor of every alive robot recomputed from the recorded poses of all robots at
/// its step, with the simulator's own sensor model ([`crate::sim::sensors::Sensors`]) of
/// the trace's setting, and compared with the recorded value within
/// [`SENSOR_TOLERANCE`]. A value that differs is accepted when the sensors of its robot
/// with its pose perturbed by [`SENSOR_SLACK_POSITION`] along ±x or ±y, or by
/// [`SENSOR_SLACK_HEADING`], give it: near a discontinuity (a sector boundary, the `near`
/// or charge distance, a ray's 1 cm sample) the f64 pose the simulator read may lie on
/// either side. Between sensor refreshes (`sensors.update_hz` below 10) a value must be
/// the one recorded at the last refresh, bit for bit. Under the authors' charging rule
/// the charger the sensors read is the robot whose recorded `s_on_station` flag is set.
/// Dead rows are left to the dead-row check.
pub(super) fn check_sensors(c: &Cols, rc: &mut Recompute, ctx: &RgCtx, sink: &mut Sink) {
    let task = rc.task;
    let n = task.robots();
    let ns = c.first_effector;
    let steps = c.len() / n;
    let on_col = (task == Task::ResourceSharing && rc.authors)
        .then(|| {
            c.values
                .iter()
                .position(|(name, _)| *name == "s_on_station")
        })
        .flatten();
    let report = |sink: &mut Sink, r: usize, k: usize, what: String| {
        sink.push(ctx.at(Some(r), c.values[k].0, what));
    };
    for t in 0..steps {
        let b = t * n;
        let last = t - t % rc.period;
        if last != t {
            // Held readings: the values of the last refresh.
            let lb = last * n;
            for (k, (_, col)) in c.values[..ns].iter().enumerate() {
                for i in 0..n {
                    if c.alive[b + i] && col[b + i].to_bits() != col[lb + i].to_bits() {
                        report(
                            sink,
                            b + i,
                            k,
                            format!(
                                "recorded {}, but the sensors of robot {i} were last read at step {last} (every {} steps), which recorded {}",
                                col[b + i],
                                rc.period,
                                col[lb + i]
                            ),
                        );
                        if sink.full() {
                            return;
                        }
                    }
                }
            }
            continue;
        }
        rc.position.clear();
        rc.rotation.clear();
        rc.alive.clear();
        rc.energy.clear();
        for i in b..b + n {
            rc.position.push(point_f32(c.x[i], c.y[i]));
            rc.rotation.push(rotation(c.heading[i] as f64));
            rc.alive.push(c.alive[i]);
            rc.energy.push(c.energy.map_or(ENERGY_MAX, |e| e[i] as f64));
        }
        let charger =
            on_col.and_then(|k| (0..n).find(|&i| c.alive[b + i] && c.values[k].1[b + i] == 1.0));
        let mut inp = std::mem::take(&mut rc.inp);
        rc.sensors.sense(&rc.scene(charger), &mut inp, n);
        // One branch-free pass over the step's sensors; the robots are examined only when
        // a value differs.
        let mut bad = false;
        let alive = &c.alive[b..b + n];
        for ((_, col), want) in c.values[..ns].iter().zip(inp.chunks_exact(n)) {
            for ((&a, &got), &want) in alive.iter().zip(&col[b..b + n]).zip(want) {
                bad |= a & !sensor_matches(got, want);
            }
        }
        if bad {
            for i in (0..n).filter(|&i| c.alive[b + i]) {
                let wrong = |k: usize| !sensor_matches(c.values[k].1[b + i], inp[k * n + i]);
                if !(0..ns).any(wrong) {
                    continue;
                }
                perturbed(rc, i, charger, b, c);
                for k in (0..ns).filter(|&k| wrong(k) && !rc.accepted[k]) {
                    report(
                        sink,
                        b + i,
                        k,
                        format!(
                            "recorded {}, recomputed {} from the recorded poses of step {t} (robot {i})",
                            c.values[k].1[b + i],
                            inp[k * n + i] as f32
                        ),
                    );
                    if sink.full() {
                        rc.inp = inp;
                        return;
                    }
                }
            }
        }
        rc.inp = inp;
    }
}

/// Sets `rc.accepted[k]` for each sensor `k` of robot `i` (rows from `b`) whose recorded
/// value the sensors give with the robot's pose perturbed by the slack (±x, ±y, ±heading).
fn perturbed(rc: &mut Recompute, i: usize, charger: Option<usize>, b: usize, c: &Cols) {
    use crate::model::geometry::Vector;
    rc.accepted.fill(false);
    let (p, h) = (rc.position[i], c.heading[b + i] as f64);
    let (dp, dh) = (SENSOR_SLACK_POSITION, SENSOR_SLACK_HEADING);
    let moves = [
        (Vector::new(dp, 0.0), 0.0),
        (Vector::new(-dp, 0.0), 0.0),
        (Vector::new(0.0, dp), 0.0),
        (Vector::new(0.0, -dp), 0.0),
        (Vector::zeros(), dh),
        (Vector::zeros(), -dh),
    ];
    let n = rc.position.len();
    let mut alt = std::mem::take(&mut rc.alt);
    for (dpos, dhead) in moves {
        rc.position[i] = p + dpos;
        rc.rotation[i] = rotation(h + dhead);
        rc.sensors.sense(&rc.scene(charger), &mut alt, n);
        for (k, ok) in rc.accepted.iter_mut().enumerate() {
            *ok |= sensor_matches(c.values[k].1[b + i], alt[k * n + i]);
        }
    }
    rc.position[i] = p;
    rc.rotation[i] = rotation(h);
    rc.alt = alt;
}
