//! Positions and headings: robots never overlap, the poses of step 0 are those of the
//! condition seed, and every later pose follows from the previous one, the recorded
//! effectors and the collision rule.

use super::load::Cols;
use super::report::{RgCtx, Sink};
use crate::model::geometry::{direction, norm2, point_f32, rotation};
use crate::model::task::Task;
use crate::model::world::{ARENA, DT, MAX_SPEED, RADIUS};

/// Tolerance on positions and distances for f32 storage, m.
pub const POSITION_TOLERANCE: f64 = 1e-4;

/// Robots never overlap: their centres at least two radii apart (within the tolerance) at
/// every step.
pub(super) fn check_overlaps(c: &Cols, n: usize, ctx: &RgCtx, sink: &mut Sink) {
    let steps = c.len() / n;
    let min_d = 2.0 * RADIUS - POSITION_TOLERANCE;
    let min2 = min_d * min_d;
    'overlap: for t in 0..steps {
        let b = t * n;
        for i in 0..n {
            let pi = point_f32(c.x[b + i], c.y[b + i]);
            for j in i + 1..n {
                let d2 = norm2(&(point_f32(c.x[b + j], c.y[b + j]) - pi));
                if d2 < min2 {
                    sink.push(ctx.at(
                        Some(b + j),
                        "x",
                        format!(
                            "robots {i} and {j} overlap at step {t}: centres {:.6} m apart, at least {min_d} expected",
                            d2.sqrt()
                        ),
                    ));
                    if sink.full() {
                        break 'overlap;
                    }
                }
            }
        }
    }
}

/// Motion from step t to t + 1 as the model says: the heading turns by
/// (vr − vl)/0.053·dt, then the robot translates by v·(cos θ, sin θ)·dt at the new heading
/// θ, or stays where it is when that translation would overlap a wall or a robot (the
/// collision rule, [`may_be_blocked`]); speeds from the recorded effectors (zero when
/// halted); dead robots do not move.
pub(super) fn check_kinematics(c: &Cols, n: usize, ctx: &RgCtx, sink: &mut Sink) {
    use crate::model::world::WHEEL_SEPARATION;
    use std::f64::consts::TAU;
    const HEADING_TOL: f64 = 1e-4;
    const MOVE_TOL: f64 = 1e-5;
    let (left, right, halt) = (c.value("e_left"), c.value("e_right"), c.value("e_halt"));
    let steps = c.len() / n;
    for r in 0..steps.saturating_sub(1) * n {
        let s = r + n;
        let (x0, y0, h0) = (c.x[r], c.y[r], c.heading[r]);
        let (x1, y1, h1) = (c.x[s], c.y[s], c.heading[s]);
        let still = x0 == x1 && y0 == y1;
        if !c.alive[r] {
            if !still || h0 != h1 {
                sink.push(ctx.at(
                    Some(s),
                    if still { "heading" } else { "x" },
                    format!("dead robot {} moves", r % n),
                ));
                if sink.full() {
                    return;
                }
            }
            continue;
        }
        let halted_cases: &[bool] = if halt[r] == 0.5 {
            &[false, true]
        } else if halt[r] > 0.5 {
            &[true]
        } else {
            &[false]
        };
        let mut ok = false;
        let mut turn_ok = false;
        for &halted in halted_cases {
            let (vl, vr) = if halted {
                (0.0, 0.0)
            } else {
                (
                    (2.0 * left[r] as f64 - 1.0) * MAX_SPEED,
                    (2.0 * right[r] as f64 - 1.0) * MAX_SPEED,
                )
            };
            let want_h = h0 as f64 + (vr - vl) / WHEEL_SEPARATION * DT;
            let dh = (h1 as f64 - want_h).rem_euclid(TAU);
            if dh.min(TAU - dh) > HEADING_TOL {
                continue;
            }
            turn_ok = true;
            let v = 0.5 * (vl + vr);
            let want = point_f32(x0, y0) + direction(&rotation(h1 as f64)) * v * DT;
            if still {
                // Standing still: no translation, or a cancelled one (the collision rule).
                if (v * DT).abs() <= MOVE_TOL || may_be_blocked(c, n, r, want, MOVE_TOL) {
                    ok = true;
                    break;
                }
                continue;
            }
            let miss = point_f32(x1, y1) - want;
            if miss.x.abs() <= MOVE_TOL && miss.y.abs() <= MOVE_TOL {
                ok = true;
                break;
            }
        }
        if !ok {
            let (column, what) = if turn_ok && still {
                (
                    "x",
                    format!(
                        "robot {} stays at ({x0}, {y0}) after step {}, but its recorded effectors move it to a free place (no wall or robot in the way)",
                        r % n,
                        r / n
                    ),
                )
            } else if turn_ok {
                (
                    "x",
                    format!(
                        "robot {} moves from ({x0}, {y0}) at step {} to ({x1}, {y1}), neither the translation of its recorded effectors nor a cancelled one",
                        r % n,
                        r / n
                    ),
                )
            } else {
                (
                    "heading",
                    format!(
                        "robot {} turns from {h0} at step {} to {h1}, not as its recorded effectors say",
                        r % n,
                        r / n
                    ),
                )
            };
            sink.push(ctx.at(Some(s), column, what));
            if sink.full() {
                return;
            }
        }
    }
}

/// The poses of step 0 are the initial poses of the row group's condition seed and the
/// setting's placement ([`crate::sim::initial_poses_with`]), bit for bit.
pub(super) fn check_initial_poses(
    c: &Cols,
    task: Task,
    setting: &crate::model::setting::Setting,
    seed: u64,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let poses = crate::sim::initial_poses_with(task, seed, &setting.placement);
    for (i, p) in poses.iter().enumerate().take(c.len()) {
        let want = [
            ("x", p.position.x as f32, c.x[i]),
            ("y", p.position.y as f32, c.y[i]),
            ("heading", p.heading as f32, c.heading[i]),
        ];
        for (name, want, got) in want {
            if want.to_bits() != got.to_bits() {
                sink.push(ctx.at(
                    Some(i),
                    name,
                    format!(
                        "recorded {got} at step 0, the initial pose of condition seed {seed} has {want} (robot {i})"
                    ),
                ));
            }
        }
    }
}

/// Whether the translation of the robot of row `r` to `q` may have been cancelled: `q`
/// overlapping, or within `tol` of overlapping, a wall, or a robot at its position of the moment (the
/// robots move in index order: those before it at the next step's pose, the others at this
/// step's), as [`crate::sim::World`]'s collision rule says.
fn may_be_blocked(
    c: &Cols,
    n: usize,
    r: usize,
    q: crate::model::geometry::Point,
    tol: f64,
) -> bool {
    let (i, b) = (r % n, r - r % n);
    let lo = RADIUS + tol;
    let hi = ARENA - RADIUS - tol;
    if q.x < lo || q.y < lo || q.x > hi || q.y > hi {
        return true;
    }
    let min = 2.0 * RADIUS + tol;
    (0..n).filter(|&j| j != i).any(|j| {
        let row = if j < i { b + n + j } else { b + j };
        norm2(&(point_f32(c.x[row], c.y[row]) - q)) < min * min
    })
}
