//! Resource sharing's energy and charging station: the energy from step to step (drain,
//! charge, death at zero), the `s_energy` and `s_on_station` sensors, and the rows of the
//! dead.

use super::kinematics::POSITION_TOLERANCE;
use super::load::Cols;
use super::report::{RgCtx, Sink};
use crate::model::geometry::{norm2, point_f32};
use crate::model::task::Task;
use crate::model::world::{
    CHARGE_RATE, DRAIN_MOVE, DRAIN_REST, DT, ENERGY_MAX, MAX_SPEED, STATION,
};

/// Tolerance on energy changes for f32 storage, energy units.
pub const ENERGY_TOLERANCE: f64 = 1e-3;

/// Dead rows hold the dead values (sensors 0, wheels 0.5, halt 1, energy 0) and the dead
/// stay dead. Returns `false` when the findings reached the cap (the energy is then not
/// checked).
pub(super) fn check_dead_rows(c: &Cols, n: usize, ctx: &RgCtx, sink: &mut Sink) -> bool {
    for (r, _) in c.alive.iter().enumerate().filter(|(_, a)| !**a) {
        let mut wrong: Option<(&str, f32, f32)> = None;
        for (k, (name, v)) in c.values.iter().enumerate() {
            let want = match k.checked_sub(c.first_effector) {
                None => 0.0,
                Some(0) | Some(1) => 0.5,
                Some(_) => 1.0,
            };
            if v[r] != want {
                wrong = Some((name, v[r], want));
                break;
            }
        }
        if let Some(e) = c.energy
            && wrong.is_none()
            && e[r] != 0.0
        {
            wrong = Some(("energy", e[r], 0.0));
        }
        if let Some((name, got, want)) = wrong {
            sink.push(ctx.at(
                Some(r),
                name,
                format!("{got} in the row of a dead robot, which holds {want}"),
            ));
            if sink.full() {
                return false;
            }
        }
        if r + n < c.len() && c.alive[r + n] {
            sink.push(ctx.at(
                Some(r + n),
                "alive",
                format!("robot {} comes back to life", r % n),
            ));
        }
    }
    true
}

/// What the energy model reads of one row group: its columns, the sensor period and the
/// station's rule.
struct Model<'a> {
    n: usize,
    energy: &'a [f32],
    left: &'a [f32],
    right: &'a [f32],
    halt: &'a [f32],
    on_station: &'a [f32],
    s_energy: &'a [f32],
    /// The authors' charging rule.
    authors: bool,
    /// Steps between sensor refreshes.
    period: usize,
    /// The charge distance, its square, and the tolerance on the square.
    cd: f64,
    r2: f64,
    tol2: f64,
}

/// Resource sharing: energy from step t to t + 1 is the drain of the recorded effectors
/// (zero speed when halted), plus the charge for at most one robot on the station and
/// halted (whenever one is), capped at the maximum; a robot dies when it reaches zero.
/// Also the `s_energy` and `s_on_station` sensors against the energy and position at the
/// last sensor refresh (every step at 10 Hz). Under the authors' charging rule
/// (`station.rule = "authors"`) `s_on_station` is the charging flag (0 or 1), a charge
/// needs a halted robot within the charge distance, and the delay makes a missing charge
/// legitimate.
pub(super) fn check_energy(
    c: &Cols,
    setting: &crate::model::setting::Setting,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let authors = setting.station.rule == crate::model::setting::ChargeRule::Authors;
    let period = setting.sensor_period() as usize;
    let n = Task::ResourceSharing.robots();
    if c.len() < n {
        return;
    }
    let energy = c.energy.expect("resource sharing");
    let (left, right, halt) = (c.value("e_left"), c.value("e_right"), c.value("e_halt"));
    let on_station = c.value("s_on_station");
    let s_energy = c.value("s_energy");
    let steps = c.len() / n;
    check_initial_energy(c, energy, n, ctx, sink);
    let cd = setting.station.charge_distance;
    let m = Model {
        n,
        energy,
        left,
        right,
        halt,
        on_station,
        s_energy,
        authors,
        period,
        cd,
        r2: cd * cd,
        tol2: 2.0 * cd * POSITION_TOLERANCE,
    };
    for t in 0..steps {
        let b = t * n;
        let mut charged: Option<usize> = None;
        let mut eligible: Option<usize> = None;
        let mut ambiguous = false;
        for i in 0..n {
            let r = b + i;
            if !c.alive[r] {
                continue;
            }
            let on = check_station_sensors(c, &m, t, i, ctx, sink);
            let halted = halt[r] > 0.5;
            if on && (halted || halt[r] == 0.5) {
                eligible = Some(i);
            }
            if t + 1 == steps {
                continue;
            }
            let (plain, charge) = energy_matches(c, &m, r, on, halted);
            if charge && plain {
                ambiguous = true;
            } else if charge {
                if let Some(other) = charged {
                    sink.push(ctx.at(
                        Some(r),
                        "energy",
                        format!(
                            "robots {other} and {i} both charge at step {t} (one robot at a time)"
                        ),
                    ));
                }
                charged = Some(i);
            } else if !plain {
                let (e, next) = (energy[r] as f64, energy[r + n] as f64);
                let next_alive = c.alive[r + n];
                let base = (e - drain(left[r], right[r], halted)).min(ENERGY_MAX);
                sink.push(ctx.at(
                    Some(r + n),
                    "energy",
                    format!(
                        "robot {i} goes from {e} at step {t} to {next} (alive {next_alive}) at step {}; the model gives {base:.4}{} from the recorded effectors",
                        t + 1,
                        if on && halted {
                            format!(", or {:.4} charging", (base + CHARGE_RATE * DT).min(ENERGY_MAX))
                        } else {
                            String::new()
                        }
                    ),
                ));
                if sink.full() {
                    return;
                }
            }
        }
        if t + 1 < steps
            && !authors
            && charged.is_none()
            && !ambiguous
            && let Some(i) = eligible
            && halt[b + i] > 0.5
        {
            sink.push(ctx.at(
                Some(b + n + i),
                "energy",
                format!(
                    "no robot charges at step {t} while robot {i} is on the station and halted"
                ),
            ));
            if sink.full() {
                return;
            }
        }
    }
}

/// Every robot starts with the maximum energy, alive.
fn check_initial_energy(c: &Cols, energy: &[f32], n: usize, ctx: &RgCtx, sink: &mut Sink) {
    for (i, (&e0, &a0)) in energy[..n].iter().zip(&c.alive[..n]).enumerate() {
        if e0 != ENERGY_MAX as f32 || !a0 {
            sink.push(ctx.at(
                Some(i),
                "energy",
                format!(
                    "robot {i} starts with energy {} (alive {}), the model starts at {ENERGY_MAX}, alive",
                    e0, a0
                ),
            ));
        }
    }
}

/// The `s_energy` and `s_on_station` sensors of (alive) robot `i` at step `t`, as of the
/// last refresh. Returns whether the robot may charge at this step.
#[inline]
fn check_station_sensors(
    c: &Cols,
    m: &Model,
    t: usize,
    i: usize,
    ctx: &RgCtx,
    sink: &mut Sink,
) -> bool {
    let Model {
        n,
        energy,
        on_station,
        s_energy,
        authors,
        period,
        cd,
        r2,
        tol2,
        ..
    } = *m;
    let r = t * n + i;
    // Sensors of the energy and the station, as of the last refresh.
    let rr = (t - t % period) * n + i;
    let want_s = (energy[rr] as f64 / ENERGY_MAX) as f32;
    if (s_energy[r] - want_s).abs() > 1e-6 {
        sink.push(ctx.at(
            Some(r),
            "s_energy",
            format!(
                "{} while the energy is {} (energy / {ENERGY_MAX} expected)",
                s_energy[r], energy[rr]
            ),
        ));
    }
    let dist2 = |row: usize| norm2(&(point_f32(c.x[row], c.y[row]) - STATION));
    let d2 = dist2(rr);
    let flag = on_station[r] == 1.0;
    // 1 on the station, 0 off it (either within the f32 tolerance of its edge); the
    // authors' charging flag is 0 or 1.
    let wrong = if authors {
        !(flag || on_station[r] == 0.0)
    } else if flag {
        d2 > r2 + tol2
    } else {
        on_station[r] != 0.0 || d2 < r2 - tol2
    };
    if wrong {
        sink.push(ctx.at(
            Some(r),
            "s_on_station",
            format!(
                "{} while the robot centre is {:.6} m from the station (on it below {cd})",
                on_station[r],
                d2.sqrt()
            ),
        ));
    }
    // Whether the robot may charge at this step. The authors' rule gives the station
    // to a moving robot too, which keeps it once halted: it may have moved one step
    // (≤ MAX_SPEED·DT) since it took it within the charge distance.
    if authors {
        dist2(r).sqrt() <= cd + MAX_SPEED * DT + POSITION_TOLERANCE
    } else {
        flag
    }
}

/// Drain over one step from the applied wheel speeds of the recorded effectors `left` and
/// `right` (zero when halted).
#[inline]
fn drain(left: f32, right: f32, halted: bool) -> f64 {
    let (vl, vr) = if halted {
        (0.0, 0.0)
    } else {
        (
            (2.0 * left as f64 - 1.0) * MAX_SPEED,
            (2.0 * right as f64 - 1.0) * MAX_SPEED,
        )
    };
    (DRAIN_REST + DRAIN_MOVE * (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED)) * DT
}

/// Whether the energy of row `r` at the next step is the drain alone (`plain`) and
/// whether it is the drain plus a charge (`charge`, only for a robot halted and `on` the
/// station), under either reading of a halt of exactly 0.5.
#[inline]
fn energy_matches(c: &Cols, m: &Model, r: usize, on: bool, halted: bool) -> (bool, bool) {
    let (n, energy, halt) = (m.n, m.energy, m.halt);
    let e = energy[r] as f64;
    let next = energy[r + n] as f64;
    let next_alive = c.alive[r + n];
    let halt_cases: &[bool] = if halt[r] == 0.5 {
        &[false, true]
    } else {
        std::slice::from_ref(&halted)
    };
    let mut plain = false;
    let mut charge = false;
    for &h in halt_cases {
        let base = e - drain(m.left[r], m.right[r], h);
        let matches = |v: f64| {
            let v = v.min(ENERGY_MAX);
            if v <= ENERGY_TOLERANCE {
                // Death at zero (or within the tolerance of it).
                (!next_alive && next == 0.0) || (next_alive && (next - v).abs() <= ENERGY_TOLERANCE)
            } else {
                next_alive && (next - v).abs() <= ENERGY_TOLERANCE
            }
        };
        plain |= matches(base);
        charge |= h && on && matches(base + CHARGE_RATE * DT);
    }
    (plain, charge)
}
