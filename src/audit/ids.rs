//! The row ids: one simulation per row group, in the metadata's (individual, sim) order,
//! rows in (step, robot) order, every pair once.

use super::load::Cols;
use super::metadata::Plan;
use super::report::{RgCtx, Sink};

/// Ids: one simulation per row group, in (individual, sim) order of the metadata, rows
/// in (step, robot) order, every pair once. Returns whether the row group has the shape
/// the physical checks need.
pub(super) fn check_ids(c: &Cols, plan: &Plan, ctx: &RgCtx, sink: &mut Sink) -> bool {
    let n = plan.robots;
    let rg = ctx.rg;
    let (i, k) = (rg / plan.sims.max(1), rg % plan.sims.max(1));
    let mut ok = true;
    if let Some(&want) = plan.individuals.get(i)
        && let Some(r) = c.individual.iter().position(|&v| v != want)
    {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "individual",
            format!(
                "{}, expected {want} (row group {rg} is simulation {k} of individual {want} in the metadata's order)",
                c.individual[r]
            ),
        ));
    }
    if let Some(r) = c.sim.iter().position(|&v| v != k as u32) {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "sim",
            format!(
                "{}, expected {k} (row group {rg} is simulation {k} of its individual)",
                c.sim[r]
            ),
        ));
    }
    // Step and robot of row j are j / n and j % n.
    let mut bad_step = None;
    let mut bad_robot = None;
    for (t, (steps, robots)) in c.step.chunks(n).zip(c.robot.chunks(n)).enumerate() {
        if bad_step.is_none()
            && let Some(j) = steps.iter().position(|&s| s != t as u32)
        {
            bad_step = Some(t * n + j);
        }
        if bad_robot.is_none()
            && let Some(j) = robots.iter().enumerate().position(|(r, &v)| v != r as u32)
        {
            bad_robot = Some(t * n + j);
        }
        if bad_step.is_some() && bad_robot.is_some() {
            break;
        }
    }
    if let Some(r) = bad_step {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "step",
            format!(
                "{}, expected {} (rows in step order, {n} robots per step; a row missing, repeated or out of order)",
                c.step[r],
                r / n
            ),
        ));
    }
    if let Some(r) = bad_robot {
        ok = false;
        sink.push(ctx.at(
            Some(r),
            "robot",
            format!(
                "{}, expected {} (robots 0..{n} once per step; a row missing, repeated or out of order)",
                c.robot[r],
                r % n
            ),
        ));
    }
    let want_rows = plan.steps * n;
    if c.len() != want_rows {
        ok = false;
        let r = c.len().min(want_rows);
        sink.push(ctx.at(
            Some(r),
            "step",
            format!(
                "the row group has {} rows, {} steps × {n} robots = {want_rows} expected",
                c.len(),
                plan.steps
            ),
        ));
    }
    ok
}
