//! The authors' ray-belt sensors (Simbad's `IRBeltSensorBounds`), computed analytically.
//!
//! A belt of `n` rays leaves the robot at angles r·2π/n from its heading (counter-clockwise
//! here), each starting `start` m from the centre. Their code marches each ray in 1 cm
//! steps (sample points at k·1 cm, k = 0 … N−1, N = range / 1 cm) and reads the distance
//! k·1 cm of the first sample inside a target (a wall's half-plane or a robot's or the
//! station's disc); a sector reads the nearest hit of the rays whose angle lies in it, its
//! bounds included (so with 16 rays the rays on a sector boundary serve both sectors).
//!
//! Here the first sample inside a convex target is found without marching: the ray is
//! inside the target for t in [t_in, t_out], so the first sample is k = ⌈t_in / 1 cm⌉ if
//! k·1 cm ≤ t_out and k < N. This gives the marching readings exactly, up to the rounding
//! of a sample that lies on a target's boundary (within 1 cm in the worst case); a thin
//! chord of a disc that falls between two samples is missed, as by marching.
//!
//! The proximity recorded in the trace is 1 − k·1 cm / range (1 touching, 0 when no ray
//! hits), so the authors' network input 2·k·1 cm / range − 1 is 1 − 2·proximity.

use crate::model::geometry::{Point, Rotation, Vector, direction, norm2, rotation};
use crate::model::task::SECTORS;

/// Sampling step along a ray, m (Simbad's `distanceSteps`, 0.01f).
pub const STEP: f64 = 0.01;

/// A belt of rays: their directions relative to the heading and the sectors each serves.
#[derive(Clone, Debug, PartialEq)]
pub struct Belt {
    /// Each ray's direction relative to the heading (a unit vector in the robot's frame).
    pub dirs: Vec<Vector>,
    /// For each ray, the sectors (one or two) whose bounds hold its angle: a bit mask.
    pub sectors: Vec<u8>,
    /// Distance of each ray's start from the robot centre, m.
    pub start: f64,
    /// Range, m: samples at k·STEP for k < `samples`.
    pub range: f64,
    /// Number of samples per ray: Simbad's `i < maxRange / distanceSteps`, the ratio taken
    /// in float ([`samples`]): 100, 50, 25, 10 for 1, 0.5, 0.25, 0.1 m; 1 for 0.001 m.
    pub samples: u32,
}

impl Belt {
    /// A belt of `n` rays starting `start` m from the centre, sampled out to `range` m.
    pub fn new(n: usize, start: f64, range: f64) -> Belt {
        assert!(n > 0 && range > 0.0);
        let mut dirs = Vec::with_capacity(n);
        let mut sectors = Vec::with_capacity(n);
        for r in 0..n {
            let a = r as f64 * std::f64::consts::TAU / n as f64;
            dirs.push(direction(&rotation(a)));
            // Ray r is at 360·r/n degrees; sector k spans [45k − 22.5, 45k + 22.5] (mod
            // 360), both bounds included. In units of 1/(2n) degree: ray 720·r, bound
            // n·(90k ± 45): exact integer comparisons.
            let ray = 720 * r as i64;
            let full = 720 * n as i64;
            let mut mask = 0u8;
            for k in 0..SECTORS as i64 {
                let lo = n as i64 * (90 * k - 45);
                let hi = n as i64 * (90 * k + 45);
                let inside = |x: i64| x >= lo && x <= hi;
                if inside(ray) || inside(ray - full) || inside(ray + full) {
                    mask |= 1 << k;
                }
            }
            sectors.push(mask);
        }
        Belt {
            dirs,
            sectors,
            start,
            range,
            samples: samples(range),
        }
    }

    /// The proximity 1 − k·STEP / range of a first hit at sample k.
    pub fn proximity(&self, k: u32) -> f64 {
        1.0 - k as f64 * STEP / self.range
    }
}

/// The number of samples of a ray of `range` m: the count of i ≥ 0 with
/// `(float) i < (float) range / (float) STEP`, as Simbad's loop runs, in exact integer and
/// f32 arithmetic (no libm): the ceiling of the f32 ratio.
pub fn samples(range: f64) -> u32 {
    let ratio = range as f32 / STEP as f32;
    let t = ratio as u32;
    if (t as f32) < ratio { t + 1 } else { t }
}

/// First sample index k at which a ray from `s` (unit direction `u`) is inside the disc of
/// centre `c` and radius `r`, if any below `samples`.
#[inline]
pub fn first_in_disc(s: Point, u: Vector, c: Point, r: f64, samples: u32) -> Option<u32> {
    let o = s - c;
    let b = o.dot(&u);
    let cc = norm2(&o) - r * r;
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let (t_in, t_out) = (-b - root, -b + root);
    if t_out < 0.0 {
        return None;
    }
    first_sample(t_in, t_out, samples)
}

/// First sample index k with k·STEP in [t_in, t_out], k < `samples`.
#[inline]
fn first_sample(t_in: f64, t_out: f64, samples: u32) -> Option<u32> {
    let k = if t_in <= 0.0 {
        0.0
    } else {
        // A sample exactly on the entry point counts (Java3D's intersect is inclusive);
        // the small slack absorbs the rounding of t_in for such a sample.
        ceil(t_in / STEP - 1e-9)
    };
    if k >= samples as f64 || k * STEP > t_out + 1e-12 {
        return None;
    }
    Some(k as u32)
}

/// `x.ceil()` without a call into libm (baseline x86-64 has no rounding instruction):
/// for |x| < 2^52 the ceiling, up to the sign of a zero result (which [`first_sample`]
/// does not see); beyond, and for NaN, `x.ceil()` itself.
#[inline(always)]
fn ceil(x: f64) -> f64 {
    if x.abs() >= 4_503_599_627_370_496.0 || x.is_nan() {
        return x.ceil();
    }
    let t = x as i64 as f64;
    if t < x { t + 1.0 } else { t }
}

/// First sample index k at which a ray from `s` (unit direction `u`) is outside the open
/// square (0, side)², i.e. in or beyond a wall, if any below `samples`.
#[inline]
pub fn first_in_walls(s: Point, u: Vector, side: f64, samples: u32) -> Option<u32> {
    // The ray is inside the square for t < t_exit; the first sample at or beyond it hits.
    let exit = |p: f64, d: f64| -> f64 {
        if d > 0.0 {
            (side - p) / d
        } else if d < 0.0 {
            p / -d
        } else {
            f64::INFINITY
        }
    };
    let t = exit(s.x, u.x).min(exit(s.y, u.y));
    first_sample(t, f64::INFINITY, samples)
}

/// The first sample inside a target by marching, as `IRBeltSensorBounds.update` does: the
/// reference the analytic functions are tested and benchmarked against.
pub fn march(s: Point, u: Vector, samples: u32, inside: impl Fn(Point) -> bool) -> Option<u32> {
    (0..samples).find(|&k| {
        let t = k as f64 * STEP;
        inside(s + u * t)
    })
}

/// The sector proximities of one belt for a robot at `c` with heading `h`:
/// each sector the nearest hit over its rays, `hit(start, dir)` giving a ray's first
/// sample index. Sectors with no hit keep their value in `out`; others take the maximum.
#[inline]
pub fn belt_sectors(
    belt: &Belt,
    c: Point,
    h: &Rotation,
    out: &mut [f64; SECTORS],
    mut hit: impl FnMut(Point, Vector) -> Option<u32>,
) {
    for (r, d) in belt.dirs.iter().enumerate() {
        let u = h * d;
        let s = c + u * belt.start;
        if let Some(k) = hit(s, u) {
            let p = belt.proximity(k);
            let mut mask = belt.sectors[r];
            while mask != 0 {
                let sec = mask.trailing_zeros() as usize;
                out[sec] = out[sec].max(p);
                mask &= mask - 1;
            }
        }
    }
}

/// The most rays of a belt [`belt_sectors_culled`] takes (the belts have 8, 16 and 24).
pub const MAX_RAYS: usize = 32;

/// Angular slack added to every culling interval, rad: far above the error of
/// [`atan2_approx`] (below 2e-5 rad) and of the rounding of a reading, so that culling
/// never drops a ray that could hit.
const CULL_SLACK: f64 = 1e-3;

/// atan2(y, x) in (−π, π] within 2e-5 rad, in plain arithmetic (no libm): octant
/// reduction and a degree-9 odd polynomial for atan on [0, 1]. Used only to choose which
/// rays to test (with [`CULL_SLACK`] to spare), never in a reading.
#[inline]
pub fn atan2_approx(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    let (a, swap) = if ay > ax {
        (ax / ay, true)
    } else {
        (ay / ax, false)
    };
    let a2 = a * a;
    let mut r = a
        * (0.999_866_0
            + a2 * (-0.330_299_5 + a2 * (0.180_141_0 + a2 * (-0.085_133_0 + a2 * 0.020_835_1))));
    if swap {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// The rays of an `n`-ray belt (ray r at r·2π/n from the heading) whose half-line from the
/// robot's centre can meet a disc of radius `r` whose centre is at `v` in the robot's
/// frame: a circular range `(first, count)` of ray indices (`first` in 0..n). The
/// half-line meets the disc only within asin(r/d) of the disc's bearing (d = |v|);
/// asin(x) ≤ x/√(1 − x²) bounds it without libm, and [`CULL_SLACK`] widens it. A disc
/// holding the centre, or one so near that the interval covers the belt, gives every ray.
#[inline]
pub fn rays_toward(n: usize, v: Vector, r: f64) -> (usize, usize) {
    let d2 = norm2(&v);
    // Within 1 % of touching centre to centre, test every ray (the bound grows steep).
    if d2 <= (1.01 * r) * (1.01 * r) {
        return (0, n);
    }
    let x2 = r * r / d2;
    let half = (x2 / (1.0 - x2)).sqrt() + CULL_SLACK;
    let step = std::f64::consts::TAU / n as f64;
    let b = atan2_approx(v.y, v.x);
    let lo = ((b - half) / step).floor() as i64;
    let hi = ((b + half) / step).ceil() as i64;
    let count = hi - lo + 1;
    if count >= n as i64 {
        return (0, n);
    }
    (lo.rem_euclid(n as i64) as usize, count as usize)
}

/// [`belt_sectors`] for targets that are the arena's walls (when `walls` gives the side,
/// for a robot within `wall_reach` of some wall) and discs of radius `r` at `discs`, testing
/// each ray only against the targets it can reach: a wall only by the rays facing it, a
/// disc only by the rays of [`rays_toward`]. The readings are those of [`belt_sectors`]
/// with the first hit over every target, bit for bit: each ray's reading is the least
/// first sample over the targets, whatever their order, and a culled pair has none.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn belt_sectors_culled(
    belt: &Belt,
    c: Point,
    h: &Rotation,
    out: &mut [f64; SECTORS],
    walls: Option<(f64, f64)>,
    discs: &[Point],
    r: f64,
) {
    let n = belt.dirs.len();
    debug_assert!(n <= MAX_RAYS);
    let m = belt.samples;
    // A ray's direction and start, computed only for the rays tested (the arithmetic of
    // `belt_sectors`, so a ray computed twice is the same ray).
    let ray = |k: usize| {
        let u = h * belt.dirs[k];
        (c + u * belt.start, u)
    };
    let mut best: [Option<u32>; MAX_RAYS] = [None; MAX_RAYS];
    if let Some((side, reach)) = walls {
        let (left, right) = (c.x < reach, side - c.x < reach);
        let (bottom, top) = (c.y < reach, side - c.y < reach);
        for (k, b) in best.iter_mut().enumerate().take(n) {
            let (s, u) = ray(k);
            let faces = (left && u.x < 0.0)
                || (right && u.x > 0.0)
                || (bottom && u.y < 0.0)
                || (top && u.y > 0.0);
            if faces {
                *b = first_in_walls(s, u, side, m);
            }
        }
    }
    for &o in discs {
        let v = h.inverse_transform_vector(&(o - c));
        let (first, count) = rays_toward(n, v, r);
        for j in 0..count {
            let k = (first + j) % n;
            let cap = best[k].unwrap_or(m);
            let (s, u) = ray(k);
            if let Some(hit) = first_in_disc(s, u, o, r, cap) {
                best[k] = Some(hit);
            }
        }
    }
    for (k, b) in best.iter().enumerate().take(n) {
        if let Some(hit) = *b {
            let p = belt.proximity(hit);
            let mut mask = belt.sectors[k];
            while mask != 0 {
                let sec = mask.trailing_zeros() as usize;
                out[sec] = out[sec].max(p);
                mask &= mask - 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_sectors_follow_the_inclusive_bounds() {
        let b8 = Belt::new(8, 0.04, 0.1);
        assert_eq!(b8.sectors, (0..8).map(|k| 1u8 << k).collect::<Vec<_>>());
        assert_eq!(b8.samples, 10);
        // 16 rays: even rays at sector centres, odd rays on boundaries serve two sectors.
        let b16 = Belt::new(16, 0.04, 0.25);
        assert_eq!(b16.sectors[0], 1);
        assert_eq!(b16.sectors[1], 0b11);
        assert_eq!(b16.sectors[15], 0b1000_0001);
        assert_eq!(b16.samples, 25);
        // 24 rays: three per sector, none shared.
        let b24 = Belt::new(24, 0.01, 1.0);
        assert_eq!(b24.sectors[23], 1);
        assert_eq!(b24.sectors[1], 1);
        assert_eq!(b24.sectors[2], 2);
        assert_eq!(b24.samples, 100);
        for k in 0..8 {
            assert_eq!(
                b24.sectors.iter().filter(|&&m| m & (1 << k) != 0).count(),
                3
            );
        }
    }

    #[test]
    fn sample_counts_are_simbads_float_loop() {
        // The ranges of the paper setting keep the rounded ratio they always had.
        for (range, n) in [(0.1, 10), (0.25, 25), (0.5, 50), (1.0, 100)] {
            assert_eq!(samples(range), n, "{range}");
            assert_eq!(
                samples(range),
                (range / STEP + 0.5).floor() as u32,
                "{range}"
            );
        }
        // Below one step: Simbad's loop still runs once (0 < 0.1f).
        assert_eq!(samples(0.001), 1);
        assert_eq!(samples(0.015), 2);
        // By the loop itself, in float, for a sweep of ranges.
        for mm in 1..=1500u32 {
            let range = mm as f64 / 1000.0;
            let limit = range as f32 / STEP as f32;
            let mut i = 0u32;
            while (i as f32) < limit {
                i += 1;
            }
            assert_eq!(samples(range), i, "{range}");
        }
    }

    #[test]
    fn a_wall_reading_by_hand() {
        // Robot at x = 0.09 facing the wall x = 0 (heading π): the front ray starts at
        // x = 0.05, samples at 0.05 − k·0.01: the first with x ≤ 0 is k = 5, proximity
        // 1 − 0.05/0.1 = 0.5. A ray 45° off reaches the wall after 0.09·√2 − 0.04 =
        // 0.0873 m: k = 9, proximity 0.1. (From x = 0.1 it would need 0.1014 m: no hit.)
        let b = Belt::new(8, 0.04, 0.1);
        let mut out = [0.0; SECTORS];
        let west = Rotation::from_cos_sin_unchecked(-1.0, 0.0);
        belt_sectors(&b, Point::new(0.09, 1.5), &west, &mut out, |s, u| {
            first_in_walls(s, u, 3.0, b.samples)
        });
        assert!((out[0] - 0.5).abs() < 1e-12, "{out:?}");
        assert!((out[1] - 0.1).abs() < 1e-12, "{out:?}");
        assert!((out[7] - 0.1).abs() < 1e-12, "{out:?}");
        assert_eq!(out[2], 0.0);
    }

    #[test]
    fn a_disc_reading_by_hand() {
        // A robot 0.2 m ahead (centres): the ray from the body surface (0.04) meets the
        // other disc (radius 0.04) at t = 0.12: k = 12, proximity 1 − 0.12/0.25 = 0.52.
        let b = Belt::new(16, 0.04, 0.25);
        let mut out = [0.0; SECTORS];
        belt_sectors(
            &b,
            Point::new(1.0, 1.0),
            &Rotation::identity(),
            &mut out,
            |s, u| first_in_disc(s, u, Point::new(1.2, 1.0), 0.04, b.samples),
        );
        assert!((out[0] - 0.52).abs() < 1e-12, "{out:?}");
        // The 22.5° rays pass 0.2·sin 22.5° = 0.0765 from its centre: miss.
        assert_eq!(out[1], 0.0);
        assert_eq!(out[7], 0.0);
    }

    #[test]
    fn ceil_equals_the_platform_up_to_the_sign_of_zero() {
        let mut rng = crate::rng::stream(4, crate::rng::Purpose::InitialConditions, &[1]);
        let specials = [0.0, -0.0, 1.0, -1.0, 2.5, -2.5, 1e-300, 4.5e15, 1e20, -1e20];
        let random = (0..10_000).map(|_| rng.uniform(-300.0, 300.0));
        for x in specials.into_iter().chain(random) {
            assert_eq!(ceil(x), x.ceil(), "{x}");
        }
        assert!(ceil(f64::NAN).is_nan());
        assert_eq!(ceil(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn analytic_hits_equal_marching() {
        let mut rng = crate::rng::stream(3, crate::rng::Purpose::InitialConditions, &[99]);
        let mut checked = 0;
        for _ in 0..20_000 {
            let s = Point::new(rng.uniform(0.01, 2.99), rng.uniform(0.01, 2.99));
            let a = rng.uniform(0.0, std::f64::consts::TAU);
            let u = direction(&rotation(a));
            let c = s + Vector::new(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6));
            let r = 0.04;
            let want = march(s, u, 100, |p| norm2(&(p - c)) <= r * r);
            let got = first_in_disc(s, u, c, r, 100);
            assert_eq!(got, want, "disc s={s:?} u={u:?} c={c:?}");
            let want = march(s, u, 10, |p| {
                p.x <= 0.0 || p.y <= 0.0 || p.x >= 3.0 || p.y >= 3.0
            });
            assert_eq!(first_in_walls(s, u, 3.0, 10), want, "walls s={s:?} u={u:?}");
            checked += 1;
        }
        assert_eq!(checked, 20_000);
    }

    #[allow(clippy::disallowed_methods)] // the platform's atan2 as the reference
    #[test]
    fn the_culling_bearing_is_within_its_slack_of_atan2() {
        // The platform's atan2 only as the reference of a test.
        let mut worst: f64 = 0.0;
        for i in 0..20_000 {
            let a = i as f64 * std::f64::consts::TAU / 20_000.0 - std::f64::consts::PI;
            let (sn, cs) = crate::fmath::sin_cos(a);
            let (x, y) = (cs * 0.3, sn * 0.3);
            let e = (atan2_approx(y, x) - y.atan2(x)).abs();
            let e = e.min((e - std::f64::consts::TAU).abs());
            worst = worst.max(e);
        }
        assert!(worst < 2e-5, "{worst}");
        assert!(worst < CULL_SLACK / 10.0);
    }

    #[test]
    fn rays_toward_keeps_every_ray_that_can_hit() {
        // Every (ray, disc) pair first_in_disc hits lies in the culled range.
        let mut rng = 1u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [8usize, 16, 24] {
            let belt = Belt::new(n, 0.04, 0.25);
            for _ in 0..20_000 {
                let d = 0.03 + next() * 0.35;
                let a = next() * std::f64::consts::TAU;
                let (sn, cs) = crate::fmath::sin_cos(a);
                let v = Vector::new(d * cs, d * sn);
                let (first, count) = rays_toward(n, v, 0.04);
                for (k, dir) in belt.dirs.iter().enumerate() {
                    let s = Point::origin() + dir * belt.start;
                    if first_in_disc(s, *dir, Point::origin() + v, 0.04, 1000).is_some() {
                        let j = (k + n - first) % n;
                        assert!(
                            j < count,
                            "n {n}, ray {k} hits {v:?} but range {first}+{count}"
                        );
                    }
                }
            }
        }
    }
}
