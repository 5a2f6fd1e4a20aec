//! `--replay`: every row group re-simulated from its stored genome and condition seed,
//! and compared with the recorded rows bit for bit.

use super::genomes::Genomes;
use super::load::Cols;
use super::metadata::Plan;
use super::report::{Finding, RgCtx, Sink};
use crate::controller::genome::Genome;
use crate::controller::network::Network;
use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Replays row group `ctx.rg` with the genome of its individual among the known
/// `genomes`, or lists that there is none.
pub(super) fn replay(
    c: &Cols,
    task: Task,
    genomes: &Genomes,
    plan: &Plan,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let Genomes::Known(gs) = genomes;
    let rg = ctx.rg;
    let i = rg / plan.sims;
    match gs.get(i).and_then(Option::as_ref) {
        Some(g) => {
            replay_row_group(c, task, g, plan, rg, ctx, sink);
            sink.report.replayed += 1;
        }
        None => sink.push(Finding::whole(
            ctx.file,
            Some(rg),
            format!(
                "cannot replay: no stored genome for individual {}",
                plan.individuals.get(i).copied().unwrap_or(0)
            ),
        )),
    }
}

/// Re-simulates the row group from the genome and its condition seed and compares
/// every column bit for bit, naming the first differing row of each column.
fn replay_row_group(
    c: &Cols,
    task: Task,
    genome: &Genome,
    plan: &Plan,
    rg: usize,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    let (i, k) = (rg / plan.sims, rg % plan.sims);
    let ind = plan.individuals[i];
    let Some(seed) = plan.condition_seed(rg) else {
        return;
    };
    // A capacity hint only: the steps are the trace's claim, which may be a lie the audit
    // reports elsewhere, so it never sizes a buffer beyond a million rows up front.
    let mut fresh = TraceBatch::with_capacity(task, (plan.steps * plan.robots).min(1 << 20));
    crate::sim::simulate_network(
        task,
        &plan.setting,
        &Network::new(genome),
        seed,
        plan.steps as u32,
        (ind, k as u32),
        &mut fresh,
    );
    let report = |name: &str, r: usize, got: String, want: String, sink: &mut Sink| {
        sink.push(ctx.at(
            Some(r),
            name,
            format!(
                "recorded {got}, re-simulated {want} (individual {ind}, sim {k}, condition seed {seed})"
            ),
        ));
    };
    let u32s: [(&str, &[u32], &[u32]); 4] = [
        ("individual", c.individual, &fresh.individual),
        ("sim", c.sim, &fresh.sim),
        ("step", c.step, &fresh.step),
        ("robot", c.robot, &fresh.robot),
    ];
    for (name, a, b) in u32s {
        if let Some(r) = first_diff(a, b, |x, y| x == y) {
            report(name, r, fmt_opt(a.get(r)), fmt_opt(b.get(r)), sink);
        }
    }
    let mut f32s: Vec<(&str, &[f32], &[f32])> = vec![
        ("x", c.x, &fresh.x),
        ("y", c.y, &fresh.y),
        ("heading", c.heading, &fresh.heading),
    ];
    if let Some(e) = c.energy {
        f32s.push(("energy", e, &fresh.energy));
    }
    for (k, (name, v)) in c.values.iter().enumerate() {
        let src: &[f32] = if k < c.first_effector {
            &fresh.sensors[k]
        } else {
            &fresh.effectors[k - c.first_effector]
        };
        f32s.push((name, v, src));
    }
    for (name, a, b) in f32s {
        if let Some(r) = first_diff(a, b, |x, y| x.to_bits() == y.to_bits()) {
            report(name, r, fmt_opt(a.get(r)), fmt_opt(b.get(r)), sink);
        }
    }
    if let Some(r) = first_diff(&c.alive, &fresh.alive, |x, y| x == y) {
        report(
            "alive",
            r,
            fmt_opt(c.alive.get(r)),
            fmt_opt(fresh.alive.get(r)),
            sink,
        );
    }
}

/// The value, or `no row`.
fn fmt_opt<T: std::fmt::Debug>(v: Option<&T>) -> String {
    match v {
        Some(v) => format!("{v:?}"),
        None => "no row".into(),
    }
}

/// First index where the slices differ (or where one ends).
fn first_diff<T: Copy>(a: &[T], b: &[T], eq: impl Fn(T, T) -> bool) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(&x, &y)| !eq(x, y))
        .or_else(|| (a.len() != b.len()).then(|| a.len().min(b.len())))
}
