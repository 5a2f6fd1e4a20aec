//! Every value finite and within its range: positions in the arena, headings in
//! [0, 2π), energy in [0, max], sensors and effectors within their `min`/`max` field
//! metadata.

use super::kinematics::POSITION_TOLERANCE;
use super::load::Cols;
use super::report::{RgCtx, Sink};
use crate::model::world::{ARENA, ENERGY_MAX, RADIUS};

/// Every f32 column finite and within its range: one branch-free pass per column, and a
/// second pass only to locate a failure.
pub(super) fn check_values(c: &Cols, ranges: &[(f32, f32)], ctx: &RgCtx, sink: &mut Sink) {
    let lo_pos = (RADIUS - POSITION_TOLERANCE) as f32;
    let hi_pos = (ARENA - RADIUS + POSITION_TOLERANCE) as f32;
    let mut cols: Vec<(&str, &[f32], f32, f32)> = vec![
        ("x", c.x, lo_pos, hi_pos),
        ("y", c.y, lo_pos, hi_pos),
        ("heading", c.heading, 0.0, std::f64::consts::TAU as f32),
    ];
    if let Some(e) = c.energy {
        cols.push(("energy", e, 0.0, ENERGY_MAX as f32));
    }
    for ((name, v), &(lo, hi)) in c.values.iter().zip(ranges) {
        cols.push((name, v, lo, hi));
    }
    for (name, v, lo, hi) in cols {
        if in_range(v, lo, hi) {
            continue;
        }
        let r = v
            .iter()
            .position(|&x| !(x >= lo && x <= hi))
            .expect("a value out of range");
        let bad = v.iter().filter(|&&x| !(x >= lo && x <= hi)).count();
        let what = if v[r].is_nan() {
            "is NaN".to_string()
        } else if v[r].is_infinite() {
            format!("is {}", v[r])
        } else {
            format!("{} is outside [{lo}, {hi}]", v[r])
        };
        let what = if name == "x" || name == "y" {
            format!("{what}: the robot leaves the arena")
        } else {
            what
        };
        sink.push(ctx.at(
            Some(r),
            name,
            format!("{what} ({bad} such row(s) in the row group)"),
        ));
    }
}

/// Whether every value is in [lo, hi] (NaN is not): a branch-free fold the compiler
/// vectorises.
#[inline]
fn in_range(v: &[f32], lo: f32, hi: f32) -> bool {
    let (chunks, rest) = v.as_chunks::<16>();
    let mut ok = true;
    for ch in chunks {
        let mut m = true;
        for &x in ch {
            m &= (x >= lo) & (x <= hi);
        }
        ok &= m;
    }
    for &x in rest {
        ok &= (x >= lo) & (x <= hi);
    }
    ok
}
