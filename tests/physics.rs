//! Tests that pin the physics (DESIGN sections 2–4, issue 2 item 7): kinematics,
//! collisions, every sensor array against hand-computed placements, energy, charging,
//! death, and both fitness functions on constructed end states.
//!
//! Worlds are built with [`World::new`] from chosen poses and driven by closure
//! controllers `|robot, inputs| [left, right, halt]`. Energy and `alive` are public fields
//! of the world, so a few tests start from a chosen energy.

use std::cell::Cell;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_8, PI, SQRT_2, TAU};

use swarmtrace::controller::genome::Genome;
use swarmtrace::controller::network::Network;
use swarmtrace::model::task::Task;
use swarmtrace::rng::{Purpose, stream};
use swarmtrace::sim::{self, Controller, NetController, Pose, World, initial_poses};
use swarmtrace::trace::TraceBatch;

const EPS: f64 = 1e-9;

fn pose(x: f64, y: f64, heading: f64) -> Pose {
    Pose::new(x, y, heading)
}

/// (cos a, sin a) from the crate's own trigonometry (`clippy.toml` forbids the platform's).
fn cos_sin(a: f64) -> (f64, f64) {
    let (s, c) = swarmtrace::fmath::sin_cos(a);
    (c, s)
}

/// Sensor values of robot `i` at the world's current poses.
fn sense(w: &World, i: usize) -> Vec<f64> {
    let mut v = vec![f64::NAN; w.task.n_inputs()];
    w.sense(i, &mut v);
    v
}

/// Runs `steps` steps of `ctrl`, returning the trace rows.
fn run<C: Controller>(w: &mut World, ctrl: &mut C, steps: u32) -> TraceBatch {
    let mut b = TraceBatch::with_capacity(w.task, 0);
    for t in 0..steps {
        w.step(ctrl, t, (0, 0), &mut b);
    }
    b
}

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (tolerance {tol})"
    );
}

fn assert_array(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= EPS,
            "{what}: sector {k}: got {g}, want {w}\n  got  {got:?}\n  want {want:?}"
        );
    }
}

// Sensor layout (the network input order of DESIGN section 3).
fn wall(v: &[f64]) -> &[f64] {
    &v[0..8]
}
fn robot(v: &[f64]) -> &[f64] {
    &v[8..16]
}
fn station(v: &[f64]) -> &[f64] {
    &v[16..24]
}
const NEAR: usize = 16;
const ON_STATION: usize = 24;
const ENERGY: usize = 25;

/// Proximity of a wall point at centre distance `d`: 1 − (d − 0.04)/0.10, 0 out of range.
fn wall_point(d: f64) -> f64 {
    (1.0 - (d - 0.04) / 0.10).max(0.0)
}

/// An 8-sector array with the given (sector, value) entries, 0 elsewhere.
fn sectors(entries: &[(usize, f64)]) -> Vec<f64> {
    let mut v = vec![0.0; 8];
    for &(k, x) in entries {
        v[k] = x;
    }
    v
}

fn still(_: usize, _: &[f64]) -> [f64; 3] {
    [0.5, 0.5, 0.0]
}

fn halted(_: usize, _: &[f64]) -> [f64; 3] {
    [0.5, 0.5, 1.0]
}

fn full_speed(_: usize, _: &[f64]) -> [f64; 3] {
    [1.0, 1.0, 0.0]
}

// ---------------------------------------------------------------------------------------
// Kinematics and collisions (section 2).

#[test]
fn initial_conditions_are_in_range_and_separated() {
    for task in Task::ALL {
        let (mut sx, mut sy, mut sh, mut n) = (0.0, 0.0, 0.0, 0.0);
        for seed in 0..2000u64 {
            let p = initial_poses(task, seed);
            assert_eq!(p.len(), task.robots());
            assert_eq!(p, initial_poses(task, seed), "deterministic");
            for (i, pose) in p.iter().enumerate() {
                let a = pose.position;
                assert!(
                    (0.1..2.9).contains(&a.x) && (0.1..2.9).contains(&a.y),
                    "{pose:?}"
                );
                assert!((0.0..TAU).contains(&pose.heading), "{pose:?}");
                for other in &p[i + 1..] {
                    let d = (other.position - a).norm();
                    assert!(d >= 0.13, "{task} seed {seed}: centres {d} apart");
                }
                sx += a.x;
                sy += a.y;
                sh += pose.heading;
                n += 1.0;
            }
        }
        // Uniform draws: the means sit near the middle of their ranges (fixed seeds, so
        // this is deterministic; the bounds are many standard errors wide).
        assert!(
            (sx / n - 1.5).abs() < 0.05 && (sy / n - 1.5).abs() < 0.05,
            "{task}"
        );
        assert!((sh / n - PI).abs() < 0.1, "{task}");
    }
}

#[test]
fn straight_driving_at_full_speed_covers_1_2_m_in_10_s() {
    for (task, start, heading) in [
        (Task::Aggregation, (0.5, 1.5), 0.0),
        (Task::Aggregation, (0.5, 0.5), PI / 4.0),
        (Task::ResourceSharing, (0.5, 0.5), FRAC_PI_2),
        (Task::ResourceSharing, (2.5, 2.0), PI),
    ] {
        let mut w = World::new(task, &[pose(start.0, start.1, heading)]);
        let b = run(&mut w, &mut full_speed, 100);
        let (c, s) = (cos_sin(heading).0, cos_sin(heading).1);
        let what = format!("{task} from {start:?} heading {heading}");
        assert_close(w.position[0].x, start.0 + 1.2 * c, EPS, &what);
        assert_close(w.position[0].y, start.1 + 1.2 * s, EPS, &what);
        assert_close(w.heading[0], heading, EPS, &what);
        // Row t holds the pose before step t's move: 0.012 m per step.
        assert_eq!(b.len(), 100);
        for t in 0..100 {
            let d = 0.012 * t as f64;
            assert_close(b.x[t] as f64, start.0 + d * c, 1e-5, &what);
            assert_close(b.y[t] as f64, start.1 + d * s, 1e-5, &what);
            assert_eq!(b.step[t], t as u32);
            assert_eq!(
                [b.effectors[0][t], b.effectors[1][t], b.effectors[2][t]],
                [1.0, 1.0, 0.0]
            );
        }
    }
}

#[test]
fn reverse_driving_and_halt_threshold() {
    // Outputs 0,0: both wheels at −0.12 m/s, backwards 1.2 m in 10 s.
    let mut w = World::new(Task::Aggregation, &[pose(2.0, 1.0, 0.0)]);
    run(&mut w, &mut |_: usize, _: &[f64]| [0.0, 0.0, 0.0], 100);
    assert_close(w.position[0].x, 0.8, EPS, "reverse");
    assert_close(w.position[0].y, 1.0, EPS, "reverse");
    // halt > 0.5 stops both wheels, halt = 0.5 does not.
    let mut w = World::new(Task::Aggregation, &[pose(1.0, 1.0, 0.0)]);
    run(&mut w, &mut |_: usize, _: &[f64]| [1.0, 1.0, 0.51], 10);
    assert_eq!(
        (w.position[0].x, w.position[0].y, w.heading[0]),
        (1.0, 1.0, 0.0)
    );
    let mut w = World::new(Task::Aggregation, &[pose(1.0, 1.0, 0.0)]);
    run(&mut w, &mut |_: usize, _: &[f64]| [1.0, 1.0, 0.5], 10);
    assert_close(w.position[0].x, 1.12, EPS, "halt = 0.5 does not halt");
}

#[test]
fn spinning_in_place_keeps_the_position() {
    let omega = 0.24 / 0.053; // rad/s, (vr − vl)/0.053
    for (task, outputs, sign) in [
        (Task::Aggregation, [0.0, 1.0, 0.0], 1.0f64),
        (Task::ResourceSharing, [1.0, 0.0, 0.0], -1.0),
    ] {
        let mut w = World::new(task, &[pose(1.2, 0.7, 0.25)]);
        let mut ctrl = |_: usize, _: &[f64]| outputs;
        run(&mut w, &mut ctrl, 1);
        assert_eq!((w.position[0].x, w.position[0].y), (1.2, 0.7), "{task}");
        assert_close(
            w.heading[0],
            (0.25 + sign * omega * 0.1).rem_euclid(TAU),
            EPS,
            "heading after one step",
        );
        let b = run(&mut w, &mut ctrl, 99);
        assert_eq!((w.position[0].x, w.position[0].y), (1.2, 0.7), "{task}");
        assert!(b.x.iter().all(|&x| x == 1.2f32) && b.y.iter().all(|&y| y == 0.7f32));
        assert_close(
            w.heading[0],
            (0.25 + sign * omega * 10.0).rem_euclid(TAU),
            1e-9,
            "heading after 100 steps",
        );
        assert!((0.0..TAU).contains(&w.heading[0]));
    }
}

#[test]
fn curved_motion_integrates_heading_before_position() {
    // left 0.75 → 0.06 m/s, right 1 → 0.12 m/s: v = 0.09, ω = 0.06/0.053.
    let mut w = World::new(Task::Aggregation, &[pose(1.5, 1.5, 0.3)]);
    run(&mut w, &mut |_: usize, _: &[f64]| [0.75, 1.0, 0.0], 1);
    let h = 0.3 + 0.06 / 0.053 * 0.1;
    assert_close(w.heading[0], h, 1e-12, "heading");
    assert_close(w.position[0].x, 1.5 + 0.09 * cos_sin(h).0 * 0.1, 1e-12, "x");
    assert_close(w.position[0].y, 1.5 + 0.09 * cos_sin(h).1 * 0.1, 1e-12, "y");
}

#[test]
fn blocked_translation_is_cancelled_and_rotation_kept() {
    // 5 mm from the right wall, facing it, on a curve: the translation would put the disc
    // into the wall, so it is cancelled; the rotation happens.
    let mut w = World::new(Task::Aggregation, &[pose(2.955, 1.5, 0.0)]);
    run(&mut w, &mut |_: usize, _: &[f64]| [0.75, 1.0, 0.0], 1);
    assert_eq!((w.position[0].x, w.position[0].y), (2.955, 1.5));
    assert_close(w.heading[0], 0.06 / 0.053 * 0.1, 1e-12, "rotation kept");

    // Driving straight into a wall stops at the wall and stays in the arena.
    let mut w = World::new(Task::Aggregation, &[pose(2.5, 1.5, 0.0)]);
    run(&mut w, &mut full_speed, 100);
    assert!(
        w.position[0].x <= 3.0 - 0.04 && w.position[0].x > 3.0 - 0.04 - 0.012,
        "x {}",
        w.position[0].x
    );
    assert_eq!(w.position[0].y, 1.5);
}

#[test]
fn robots_move_in_index_order() {
    // Two robots facing each other with 15 mm between their surfaces, both at full speed:
    // the first in index order moves 12 mm (3 mm left), the second would then overlap and
    // is cancelled; on the next step neither can move.
    for first_left in [true, false] {
        let (a, b) = (pose(1.0, 1.5, 0.0), pose(1.095, 1.5, PI));
        let poses = if first_left { [a, b] } else { [b, a] };
        let mut w = World::new(Task::Aggregation, &poses);
        run(&mut w, &mut full_speed, 1);
        let (moved, blocked) = if first_left {
            (1.012, 1.095)
        } else {
            (1.083, 1.0)
        };
        assert_close(w.position[0].x, moved, 1e-12, "robot 0 moves first");
        assert_eq!(
            w.position[1].x, blocked,
            "robot 1 is blocked by robot 0's new position"
        );
        let before = w.position.clone();
        run(&mut w, &mut full_speed, 5);
        assert_eq!(w.position.clone(), before);
        let d = ((w.position[0].x - w.position[1].x).powi(2)
            + (w.position[0].y - w.position[1].y).powi(2))
        .sqrt();
        assert!(d >= 0.08, "centre distance {d}");
    }
}

/// Checks the world invariants after a step: inside the arena, no overlap, heading in
/// [0, 2π), dead robots unmoved; returns (robot-wall contacts, robot-robot contacts).
fn check_invariants(w: &World, prev: &World, what: &str) -> (usize, usize) {
    let (mut walls, mut pairs) = (0, 0);
    for i in 0..w.len() {
        let (x, y) = (w.position[i].x, w.position[i].y);
        assert!(
            (0.04..=2.96).contains(&x) && (0.04..=2.96).contains(&y),
            "{what}: robot {i} at ({x}, {y}) leaves the arena"
        );
        assert!(
            (0.0..TAU).contains(&w.heading[i]),
            "{what}: heading {}",
            w.heading[i]
        );
        if x.min(y) < 0.042 || x.max(y) > 2.958 {
            walls += 1;
        }
        for j in i + 1..w.len() {
            let d2 = (x - w.position[j].x).powi(2) + (y - w.position[j].y).powi(2);
            assert!(
                d2 >= 0.08 * 0.08 - 1e-12,
                "{what}: robots {i} and {j} overlap (centre distance {})",
                d2.sqrt()
            );
            if d2 < 0.082 * 0.082 {
                pairs += 1;
            }
        }
        if !prev.alive[i] {
            assert!(!w.alive[i], "{what}: robot {i} came back to life");
            assert_eq!(
                (w.position[i].x, w.position[i].y, w.heading[i]),
                (prev.position[i].x, prev.position[i].y, prev.heading[i])
            );
        }
    }
    if w.task.has_energy() {
        let gaining = (0..w.len())
            .filter(|&i| w.energy[i] > prev.energy[i])
            .count();
        assert!(gaining <= 1, "{what}: {gaining} robots charge at once");
        assert!(
            w.energy.iter().all(|e| (0.0..=1000.0).contains(e)),
            "{what}"
        );
    }
    (walls, pairs)
}

#[test]
fn robots_never_overlap_nor_leave_the_arena() {
    for task in Task::ALL {
        let (mut walls, mut pairs) = (0, 0);
        // Random initial-population genomes on random initial conditions.
        for seed in 0..24u64 {
            let net = Network::new(&Genome::random(task, seed));
            let poses = initial_poses(task, 5000 + seed);
            let mut ctrl = NetController::new(&net, task.robots());
            let mut w = World::new(task, &poses);
            let mut b = TraceBatch::with_capacity(task, 0);
            for t in 0..2500 {
                let prev = w.clone();
                w.step(&mut ctrl, t, (0, 0), &mut b);
                b.clear();
                let (a, p) = check_invariants(&w, &prev, &format!("{task} genome {seed} step {t}"));
                walls += a;
                pairs += p;
            }
        }
        // A crowd: every robot heads for the arena centre at nearly full speed with random
        // steering, so that they jam into each other and the station.
        for seed in 0..16u64 {
            let mut poses = initial_poses(task, 9000 + seed);
            for p in &mut poses {
                // A test input only (any heading towards the centre will do).
                #[allow(clippy::disallowed_methods)]
                let towards_centre = (1.5 - p.position.y).atan2(1.5 - p.position.x);
                p.heading = towards_centre;
            }
            let mut rng = stream(seed, Purpose::Reproduction, &[]);
            let mut ctrl = |_: usize, _: &[f64]| {
                let u = rng.unit();
                if u < 0.5 {
                    [1.0, 1.0 - 0.4 * u, 0.0]
                } else {
                    [1.0 - 0.4 * (u - 0.5), 1.0, 0.0]
                }
            };
            let mut w = World::new(task, &poses);
            let mut b = TraceBatch::with_capacity(task, 0);
            for t in 0..1500 {
                let prev = w.clone();
                w.step(&mut ctrl, t, (0, 0), &mut b);
                b.clear();
                let (a, p) = check_invariants(&w, &prev, &format!("{task} crowd {seed} step {t}"));
                walls += a;
                pairs += p;
            }
        }
        // The runs did push robots against walls and against each other.
        assert!(
            walls > 100 && pairs > 100,
            "{task}: {walls} wall and {pairs} robot contacts"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Sensors (section 3).

/// Proximity on the 22.5°-off sector boundary of a wall 0.09 m (5 cm surface gap) away:
/// the nearest wall point inside the neighbouring sector is on the boundary ray.
fn boundary_reading() -> f64 {
    wall_point(0.09 / cos_sin(FRAC_PI_8).0)
}

#[test]
fn wall_5_cm_ahead_reads_half_on_wall_0() {
    let p = boundary_reading();
    assert_close(
        p,
        0.425_84,
        1e-5,
        "hand value 1 − (0.09/cos 22.5° − 0.04)/0.1",
    );
    // Facing each of the four walls, 5 cm of surface gap.
    for task in Task::ALL {
        for (x, y, h) in [
            (2.91, 1.5, 0.0),
            (1.2, 2.91, FRAC_PI_2),
            (0.09, 1.7, PI),
            (1.9, 0.09, 3.0 * FRAC_PI_2),
        ] {
            let w = World::new(task, &[pose(x, y, h)]);
            let v = sense(&w, 0);
            assert_array(
                wall(&v),
                &sectors(&[(0, 0.5), (1, p), (7, p)]),
                &format!("{task} at ({x}, {y}, {h})"),
            );
            assert_array(robot(&v), &[0.0; 8], "no robot");
        }
    }
}

#[test]
fn wall_behind_reads_on_sectors_3_to_5_only() {
    let p = boundary_reading();
    for (x, y, h) in [
        (2.91, 1.5, PI),
        (0.09, 1.0, 0.0),
        (1.0, 2.91, 3.0 * FRAC_PI_2),
    ] {
        let w = World::new(Task::Aggregation, &[pose(x, y, h)]);
        let v = sense(&w, 0);
        assert_array(
            wall(&v),
            &sectors(&[(3, p), (4, 0.5), (5, p)]),
            &format!("({x}, {y}, {h})"),
        );
    }
}

#[test]
fn oblique_wall_and_corner() {
    // Facing 30° left of the right wall's normal, 5 cm gap: the foot of the perpendicular
    // is at −30° (sector 7) and reads 0.5; sector 0 [−22.5°, 22.5°) nearest point is on its
    // −22.5° boundary, 7.5° from the normal; sector 6 [−112.5°, −67.5°) on its −67.5°
    // boundary, 37.5° from the normal; sector 1 starts 52.5° off: 0.09/cos 52.5° > 0.14.
    let w = World::new(Task::Aggregation, &[pose(2.91, 1.5, PI / 6.0)]);
    let v = sense(&w, 0);
    let off = |deg: f64| wall_point(0.09 / cos_sin(deg.to_radians()).0);
    assert_close(off(7.5), 0.492_24, 1e-5, "hand value");
    assert_close(off(37.5), 0.265_57, 1e-5, "hand value");
    assert_array(
        wall(&v),
        &sectors(&[(0, off(7.5)), (6, off(37.5)), (7, 0.5)]),
        "oblique",
    );

    // In the top-right corner, 5 cm from both walls, heading along +x: the right wall
    // reads on 7, 0, 1 and the top wall on 1, 2, 3; each sector keeps its highest reading.
    let p = boundary_reading();
    let w = World::new(Task::Aggregation, &[pose(2.91, 2.91, 0.0)]);
    let v = sense(&w, 0);
    assert_array(
        wall(&v),
        &sectors(&[(0, 0.5), (1, p), (2, 0.5), (3, p), (7, p)]),
        "corner",
    );

    // A wall just out of range (11 cm gap) and the arena centre read nothing.
    for (x, y) in [(2.85, 1.5), (1.5, 1.5)] {
        let w = World::new(Task::ResourceSharing, &[pose(x, y, 0.0)]);
        assert_array(wall(&sense(&w, 0)), &[0.0; 8], "out of range");
    }
    // Touching a wall reads 1.
    let w = World::new(Task::Aggregation, &[pose(2.96, 1.5, 0.0)]);
    assert_close(wall(&sense(&w, 0))[0], 1.0, EPS, "touching");
}

/// A two-robot world: robot 0 at (1.5, 1.5) heading `h`, robot 1 at surface gap `gap` in
/// direction `h + rel` (radians).
fn pair(task: Task, h: f64, rel: f64, gap: f64) -> World {
    let d = 0.08 + gap;
    let a = h + rel;
    World::new(
        task,
        &[
            pose(1.5, 1.5, h),
            pose(1.5 + d * cos_sin(a).0, 1.5 + d * cos_sin(a).1, 0.7),
        ],
    )
}

#[test]
fn robot_behind_reads_only_on_robot_sector_4() {
    for deg in [180.0f64, 170.0, 190.0] {
        for gap in [0.05, 0.15] {
            for task in Task::ALL {
                let w = pair(task, 0.4, deg.to_radians(), gap);
                let v = sense(&w, 0);
                let what = format!("{task}: robot at {deg}°, gap {gap}");
                assert_array(robot(&v), &sectors(&[(4, 1.0 - gap / 0.25)]), &what);
                let wall_want = if gap < 0.1 {
                    sectors(&[(4, 1.0 - gap / 0.1)])
                } else {
                    vec![0.0; 8]
                };
                assert_array(wall(&v), &wall_want, &what);
            }
        }
    }
}

#[test]
fn robot_at_a_known_gap_in_every_sector() {
    for task in Task::ALL {
        for k in 0..8 {
            for gap in [0.0, 0.02, 0.05, 0.09, 0.12, 0.2, 0.24, 0.26, 0.5] {
                // 10° inside sector k, heading arbitrary.
                let rel = (k as f64 * 45.0 + 10.0).to_radians();
                let w = pair(task, 2.0, rel, gap);
                let v = sense(&w, 0);
                let what = format!("{task}: sector {k}, gap {gap}");
                let r = if gap < 0.25 { 1.0 - gap / 0.25 } else { 0.0 };
                let o = if gap < 0.1 { 1.0 - gap / 0.1 } else { 0.0 };
                assert_array(robot(&v), &sectors(&[(k, r)]), &what);
                assert_array(wall(&v), &sectors(&[(k, o)]), &what);
                // And the other robot sees robot 0 in the sector of the opposite direction.
                let back = sense(&w, 1);
                let h1 = 0.7f64;
                let dir = (2.0 + rel + PI - h1).rem_euclid(TAU).to_degrees();
                let k1 = ((dir + 22.5) / 45.0).floor() as usize % 8;
                assert_array(
                    robot(&back),
                    &sectors(&[(k1, r)]),
                    &format!("{what}, seen back"),
                );
            }
        }
    }
}

#[test]
fn near_is_the_fraction_of_other_robots_within_0_25() {
    // Robot 0 at the centre; six others at 60° apart with surface gaps 0.1, 0.2, 0.24
    // (near) and 0.26, 0.5, 1.0 (not): near = 3/6.
    let gaps = [0.1, 0.2, 0.24, 0.26, 0.5, 1.0];
    let mut poses = vec![pose(1.5, 1.5, 0.0)];
    for (k, g) in gaps.iter().enumerate() {
        let a = (k as f64 * 60.0).to_radians();
        poses.push(pose(
            1.5 + (0.08 + g) * cos_sin(a).0,
            1.5 + (0.08 + g) * cos_sin(a).1,
            0.0,
        ));
    }
    let w = World::new(Task::Aggregation, &poses);
    let v = sense(&w, 0);
    assert_close(v[NEAR], 0.5, EPS, "near of robot 0");
    // The far robot (1.08 m from the centre) has none of the others within 0.25 m gap.
    assert_eq!(sense(&w, 6)[NEAR], 0.0);
    // Every robot against a direct count.
    for i in 0..7 {
        let n = (0..7)
            .filter(|&j| {
                j != i
                    && ((w.position[i].x - w.position[j].x).powi(2)
                        + (w.position[i].y - w.position[j].y).powi(2))
                    .sqrt()
                        - 0.08
                        < 0.25
            })
            .count();
        assert_close(
            sense(&w, i)[NEAR],
            n as f64 / 6.0,
            EPS,
            &format!("near of robot {i}"),
        );
    }
    // All seven in a tight cluster: near = 1.
    let poses: Vec<Pose> = (0..7)
        .map(|k| {
            let a = (k as f64 * 360.0 / 7.0).to_radians();
            pose(1.5 + 0.12 * cos_sin(a).0, 1.5 + 0.12 * cos_sin(a).1, 0.0)
        })
        .collect();
    let w = World::new(Task::Aggregation, &poses);
    assert!((0..7).all(|i| sense(&w, i)[NEAR] == 1.0));
}

#[test]
fn station_sensors() {
    let one =
        |x: f64, y: f64, h: f64| sense(&World::new(Task::ResourceSharing, &[pose(x, y, h)]), 0);
    // 0.5 m from the station centre: proximity 1 − 0.5/1.0 on the sector towards it.
    let v = one(1.0, 1.5, 0.0);
    assert_array(station(&v), &sectors(&[(0, 0.5)]), "ahead");
    assert_eq!(v[ON_STATION], 0.0);
    assert_eq!(v[ENERGY], 1.0);
    assert_array(
        station(&one(1.0, 1.5, FRAC_PI_2)),
        &sectors(&[(6, 0.5)]),
        "right",
    );
    assert_array(station(&one(1.0, 1.5, PI)), &sectors(&[(4, 0.5)]), "behind");
    assert_array(
        station(&one(1.0, 1.5, -FRAC_PI_2)),
        &sectors(&[(2, 0.5)]),
        "left",
    );
    // From (1.8, 1.9) the station is 0.5 m away at atan2(−0.4, −0.3) = 233.13°: sector 5.
    assert_array(station(&one(1.8, 1.9, 0.0)), &sectors(&[(5, 0.5)]), "233°");
    // From (1.5, 2.2) heading 45°: station at −90° absolute, −135° relative: sector 5,
    // proximity 0.3.
    assert_array(
        station(&one(1.5, 2.2, PI / 4.0)),
        &sectors(&[(5, 0.3)]),
        "0.7 m",
    );
    // Beyond 1 m: nothing.
    assert_array(station(&one(0.4, 1.5, 0.0)), &[0.0; 8], "1.1 m away");
    // On the station (centre within 0.06 m).
    let v = one(1.55, 1.5, 0.0);
    assert_eq!(v[ON_STATION], 1.0);
    assert_array(station(&v), &sectors(&[(4, 0.95)]), "on the station");
    let v = one(1.5, 1.57, 0.0);
    assert_eq!(
        v[ON_STATION], 0.0,
        "0.07 m from the centre is off the station"
    );
    assert_array(station(&v), &sectors(&[(6, 0.93)]), "just off the station");
    // The energy sensor is energy / 1000.
    let mut w = World::new(Task::ResourceSharing, &[pose(1.0, 1.0, 0.0)]);
    w.energy[0] = 250.0;
    assert_eq!(sense(&w, 0)[ENERGY], 0.25);
    // Aggregation has none of these sensors.
    assert_eq!(Task::Aggregation.n_inputs(), 17);
}

// ---------------------------------------------------------------------------------------
// Energy, charging and death (section 4).

fn rs_world(poses: &[(f64, f64, f64)]) -> World {
    let p: Vec<Pose> = poses.iter().map(|&(x, y, h)| pose(x, y, h)).collect();
    World::new(Task::ResourceSharing, &p)
}

#[test]
fn a_stopped_robot_loses_5_units_per_second() {
    for ctrl in [
        halted as fn(usize, &[f64]) -> [f64; 3],
        still,
        |_: usize, _: &[f64]| [1.0, 1.0, 1.0],
    ] {
        let mut ctrl = ctrl;
        let mut w = rs_world(&[(0.5, 0.5, 0.0), (2.5, 0.5, 1.0), (0.5, 2.5, 2.0)]);
        let b = run(&mut w, &mut ctrl, 10);
        for i in 0..3 {
            assert_close(w.energy[i], 995.0, EPS, "after 1 s at rest");
        }
        // Row t holds the energy before step t's drain: 1000 − 0.5·t; s_energy = energy/1000.
        let s_energy = b.value_column(Task::ResourceSharing, "s_energy").unwrap();
        for ((&t, &e), &s) in b.step.iter().zip(&b.energy).zip(s_energy) {
            let want = 1000.0 - 0.5 * t as f64;
            assert_eq!(e as f64, want);
            assert_close(s as f64, want / 1000.0, 1e-6, "s_energy");
        }
    }
}

#[test]
fn a_moving_robot_loses_up_to_10_units_per_second() {
    // Drain per second: 5 + 5·(|vl| + |vr|)/(2·0.12).
    for (outputs, per_s) in [
        ([1.0, 1.0, 0.0], 10.0),
        ([0.0, 0.0, 0.0], 10.0),
        ([0.0, 1.0, 0.0], 10.0),
        ([0.75, 0.75, 0.0], 7.5),
        ([0.75, 0.5, 0.0], 6.25),
    ] {
        let mut w = rs_world(&[(1.0, 0.8, 0.0)]);
        run(&mut w, &mut |_: usize, _: &[f64]| outputs, 10);
        assert_close(
            w.energy[0],
            1000.0 - per_s,
            1e-9,
            &format!("outputs {outputs:?}"),
        );
    }
}

#[test]
fn a_charging_robot_gains_95_units_per_second() {
    let mut w = rs_world(&[(1.53, 1.5, 0.0), (0.5, 0.5, 0.0), (2.5, 2.5, 0.0)]);
    w.energy[0] = 500.0;
    let b = run(&mut w, &mut halted, 10);
    assert_eq!(w.charger, Some(0));
    assert_close(w.energy[0], 595.0, 1e-9, "charging robot after 1 s");
    assert_close(w.energy[1], 995.0, 1e-9, "resting robot");
    assert_eq!(
        b.value_column(Task::ResourceSharing, "s_on_station")
            .unwrap()[0],
        1.0
    );
    // Capped at 1000.
    w.energy[0] = 995.0;
    run(&mut w, &mut halted, 3);
    assert_eq!(w.energy[0], 1000.0);
    // On the station but not halted (wheels at 0): no charging.
    let mut w = rs_world(&[(1.53, 1.5, 0.0)]);
    w.energy[0] = 500.0;
    run(&mut w, &mut still, 10);
    assert_eq!(w.charger, None);
    assert_close(w.energy[0], 495.0, 1e-9, "not halted");
    // Halted next to the station (0.07 m from its centre): no charging.
    let mut w = rs_world(&[(1.57, 1.5, 0.0)]);
    w.energy[0] = 500.0;
    run(&mut w, &mut halted, 10);
    assert_close(w.energy[0], 495.0, 1e-9, "off the station");
}

#[test]
fn only_one_robot_charges_at_once() {
    // Both halted on the station, 0.05 and 0.04 m from its centre: the closer one charges.
    let mut w = rs_world(&[(1.45, 1.5, 0.0), (1.54, 1.5, 0.0), (0.5, 0.5, 0.0)]);
    w.energy = vec![500.0, 500.0, 500.0];
    run(&mut w, &mut halted, 10);
    assert_eq!(w.charger, Some(1));
    assert_close(w.energy[0], 495.0, 1e-9, "robot 0 waits");
    assert_close(w.energy[1], 595.0, 1e-9, "robot 1 charges");
    // At equal distances (3/64 m, exact in binary) the lowest index charges.
    let d = 3.0 / 64.0;
    let mut w = rs_world(&[(0.5, 0.5, 0.0), (1.5, 1.5 + d, 0.0), (1.5, 1.5 - d, 0.0)]);
    w.energy = vec![500.0, 500.0, 500.0];
    run(&mut w, &mut halted, 10);
    assert_eq!(w.charger, Some(1));
    assert_close(w.energy[1], 595.0, 1e-9, "tie: lowest index charges");
    assert_close(w.energy[2], 495.0, 1e-9, "tie: the other waits");
}

#[test]
fn the_charger_keeps_the_station_until_it_moves() {
    // Robot 1 sits halted on the station 0.05 m from its centre from step 0. Robot 0 drives
    // in for 5 steps (1.40 → 1.46) and halts 0.04 m from the centre, closer than robot 1:
    // robot 1 keeps the station. At step 30 robot 1 drives off and robot 0 takes it.
    let mut w = rs_world(&[(1.40, 1.5, 0.0), (1.55, 1.5, 0.0), (0.5, 0.5, 0.0)]);
    w.energy = vec![500.0, 500.0, 500.0];
    let t = Cell::new(0u32);
    let mut ctrl = |i: usize, _: &[f64]| match (i, t.get()) {
        (0, 0..5) => [1.0, 1.0, 0.0],
        (1, 30..) => [1.0, 1.0, 0.0],
        _ => [0.5, 0.5, 1.0],
    };
    let mut b = TraceBatch::with_capacity(Task::ResourceSharing, 0);
    for step in 0..40 {
        t.set(step);
        let prev = w.energy.clone();
        w.step(&mut ctrl, step, (0, 0), &mut b);
        let delta: Vec<f64> = w.energy.iter().zip(&prev).map(|(a, b)| a - b).collect();
        match step {
            0..5 => {
                assert_eq!(w.charger, Some(1), "step {step}");
                assert_close(delta[0], -1.0, 1e-9, "robot 0 drives in");
                assert_close(delta[1], 9.5, 1e-9, "robot 1 charges");
            }
            5..30 => {
                assert_close(w.position[0].x, 1.46, 1e-9, "robot 0 parked");
                assert!(w.on_station(0));
                assert_eq!(
                    w.charger,
                    Some(1),
                    "step {step}: the charger keeps the station"
                );
                assert_close(delta[0], -0.5, 1e-9, "robot 0 waits");
                assert_close(delta[1], 9.5, 1e-9, "robot 1 charges");
            }
            _ => {
                assert_eq!(w.charger, Some(0), "step {step}: robot 0 takes the station");
                assert_close(delta[0], 9.5, 1e-9, "robot 0 charges");
                assert_close(delta[1], -1.0, 1e-9, "robot 1 drives off");
            }
        }
        assert_close(delta[2], -0.5, 1e-9, "robot 2 rests");
    }
}

#[test]
fn a_dead_robot_stays_put_and_its_rows_hold_the_dead_values() {
    // Robot 0 drives at full speed (1 unit per step) with 2 units left: it moves on steps 0
    // and 1 and dies at the end of step 1, at x = 1.024. Robot 1 drives into it from the
    // right and stops against it. Robot 2 rests.
    let task = Task::ResourceSharing;
    let mut w = rs_world(&[(1.0, 1.0, 0.0), (1.21, 1.0, PI), (0.5, 2.5, 0.0)]);
    w.energy[0] = 2.0;
    let calls = Cell::new(0usize);
    let mut ctrl = |i: usize, _: &[f64]| {
        if i == 0 {
            calls.set(calls.get() + 1);
        }
        if i == 2 {
            [0.5, 0.5, 1.0]
        } else {
            [1.0, 1.0, 0.0]
        }
    };
    let b = run(&mut w, &mut ctrl, 30);
    assert!(!w.alive[0]);
    assert_eq!(w.energy[0], 0.0);
    assert_close(w.position[0].x, 1.024, 1e-12, "dead robot x");
    assert_eq!((w.position[0].y, w.heading[0]), (1.0, 0.0));
    // Robot 1 is blocked by the dead robot: 1.21 − 8·0.012 = 1.114, 9 cm from its centre.
    assert_close(
        w.position[1].x,
        1.114,
        1e-9,
        "robot 1 stopped by the dead robot",
    );
    assert!(w.alive[1]);
    // The dead robot is seen, 1 cm of surface gap straight ahead of robot 1.
    let v = sense(&w, 1);
    assert_array(
        robot(&v),
        &sectors(&[(0, 1.0 - 0.01 / 0.25)]),
        "dead robot seen",
    );
    assert_array(
        wall(&v),
        &sectors(&[(0, 1.0 - 0.01 / 0.1)]),
        "dead robot is an obstacle",
    );
    assert_eq!(
        calls.get(),
        2,
        "the controller is not asked for a dead robot"
    );

    let n = 3;
    let names = task.sensor_names();
    for r in (0..b.len()).filter(|&r| b.robot[r] == 0) {
        let t = b.step[r];
        let eff = [b.effectors[0][r], b.effectors[1][r], b.effectors[2][r]];
        if t < 2 {
            assert!(b.alive[r]);
            assert_eq!(b.energy[r], 2.0 - t as f32);
            assert_eq!(eff, [1.0, 1.0, 0.0]);
        } else {
            assert!(!b.alive[r], "step {t}");
            assert_eq!(b.energy[r], 0.0, "step {t}");
            assert_eq!(
                (b.x[r], b.y[r], b.heading[r]),
                (1.024f64 as f32, 1.0, 0.0),
                "step {t}"
            );
            assert_eq!(eff, [0.5, 0.5, 1.0], "step {t}: dead effectors");
            for (s, name) in names.iter().enumerate() {
                assert_eq!(b.sensors[s][r], 0.0, "step {t}: {name} of a dead robot");
            }
        }
    }
    assert_eq!(b.len(), 30 * n);
}

#[test]
fn a_robot_dies_when_its_energy_reaches_zero() {
    // Halted with 0.5 units left: the drain of one step takes it to exactly 0.
    let mut w = rs_world(&[(0.5, 0.5, 0.0)]);
    w.energy[0] = 0.5;
    let b = run(&mut w, &mut halted, 3);
    assert_eq!(b.alive, vec![true, false, false]);
    assert_eq!(b.energy, vec![0.5, 0.0, 0.0]);
    // A dead robot on the station does not charge (nor hold the station).
    let mut w = rs_world(&[(1.5, 1.53, 0.0)]);
    w.energy[0] = 1.0;
    run(&mut w, &mut full_speed, 1);
    w.energy[0] = 0.0;
    w.alive[0] = false;
    run(&mut w, &mut halted, 5);
    assert_eq!(w.energy[0], 0.0);
    assert_eq!(w.charger, None);
}

#[test]
fn robots_that_never_move_die_at_200_s_and_score_0_04002() {
    // Energy 1000 at 0.5 per step: alive for steps 0..1999, dead from step 2000.
    // Σ_t e = Σ_{t<2000} (1000 − 0.5 t) = 1 000 500 per robot, so
    // F = 0.9·0 + 0.1·1 000 500/(2500·1000) = 0.04002.
    let task = Task::ResourceSharing;
    for seed in 0..4 {
        // Wheels at zero speed but not halted, so that no robot charges wherever it starts.
        let poses = initial_poses(task, 77 + seed);
        let mut b = TraceBatch::with_capacity(task, 0);
        let w = sim::simulate(
            task,
            &swarmtrace::model::setting::Setting::default(),
            &mut still,
            &poses,
            2500,
            (0, 0),
            &mut b,
        );
        assert!(w.alive.iter().all(|a| !a));
        for (i, p) in poses.iter().enumerate() {
            assert_eq!(w.position[i], p.position);
        }
        for r in 0..b.len() {
            let t = b.step[r];
            assert_eq!(b.alive[r], t < 2000, "step {t}");
            let want = if t < 2000 {
                1000.0 - 0.5 * t as f64
            } else {
                0.0
            };
            assert_eq!(b.energy[r] as f64, want, "step {t}");
        }
        let f = swarmtrace::sim::fitness::fitness(task, &b);
        assert_close(f, 0.04002, 1e-12, "fitness of robots that never move");
    }
    // Halted away from the station: the same.
    let mut w = rs_world(&[(0.5, 0.5, 0.0), (2.5, 0.5, 1.0), (0.5, 2.5, 2.0)]);
    let b = run(&mut w, &mut halted, 2500);
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &b),
        0.04002,
        1e-12,
        "halted robots",
    );
}

// ---------------------------------------------------------------------------------------
// Fitness on constructed end states (section 4).

/// A hand-built trace of one simulation: `positions[t][i]` is robot i's (x, y) at step t;
/// `energy[t][i]` and `alive[t][i]` likewise (resource sharing only).
fn trace(
    task: Task,
    positions: &[Vec<(f64, f64)>],
    energy: &[Vec<f64>],
    alive: &[Vec<bool>],
) -> TraceBatch {
    let mut b = TraceBatch::with_capacity(task, 0);
    for (t, row) in positions.iter().enumerate() {
        for (i, &(x, y)) in row.iter().enumerate() {
            b.individual.push(0);
            b.sim.push(0);
            b.step.push(t as u32);
            b.robot.push(i as u32);
            b.x.push(x as f32);
            b.y.push(y as f32);
            b.heading.push(0.0);
            if task.has_energy() {
                b.energy.push(energy[t][i] as f32);
            }
            b.alive
                .push(if task.has_energy() { alive[t][i] } else { true });
            for c in &mut b.sensors {
                c.push(0.0);
            }
            for c in &mut b.effectors {
                c.push(0.5);
            }
        }
    }
    b
}

#[test]
fn aggregation_fitness_on_constructed_end_states() {
    let task = Task::Aggregation;
    let half_diag = 3.0 * SQRT_2 / 2.0;
    let spread: Vec<(f64, f64)> = (0..7)
        .map(|i| (0.2 + 0.4 * i as f64, 0.3 * i as f64 + 0.1))
        .collect();
    let f = |last: Vec<(f64, f64)>| {
        swarmtrace::sim::fitness::fitness(
            task,
            &trace(task, &[spread.clone(), spread.clone(), last], &[], &[]),
        )
    };
    // All seven at one point: mean distance 0, fitness 1 (only the last row counts).
    assert_close(f(vec![(2.0, 0.7); 7]), 1.0, 1e-12, "one point");
    // Four in the corners, three at the centre: centre of mass at the centre, mean distance
    // 4·half_diag/7, fitness 3/7.
    let mut corners = vec![(0.0, 0.0), (3.0, 0.0), (0.0, 3.0), (3.0, 3.0)];
    corners.extend([(1.5, 1.5); 3]);
    assert_close(f(corners), 3.0 / 7.0, 1e-6, "corners");
    // Three at (0.5, 1.5), four at (2.5, 1.5): centre of mass x = 11.5/7, distances 8/7 and
    // 6/7, mean 48/49.
    let mut two = vec![(0.5, 1.5); 3];
    two.extend([(2.5, 1.5); 4]);
    assert_close(f(two), 1.0 - (48.0 / 49.0) / half_diag, 1e-6, "two groups");
    // A hexagon of radius 0.5 around a robot at (1.0, 2.0): mean distance 6·0.5/7.
    let mut hex = vec![(1.0, 2.0)];
    hex.extend((0..6).map(|k| {
        let a = (k as f64 * 60.0).to_radians();
        (1.0 + 0.5 * cos_sin(a).0, 2.0 + 0.5 * cos_sin(a).1)
    }));
    assert_close(f(hex), 1.0 - (3.0 / 7.0) / half_diag, 1e-6, "hexagon");
    // A one-step trace is its own last row.
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &trace(task, &[vec![(1.0, 1.0); 7]], &[], &[])),
        1.0,
        1e-12,
        "one step",
    );
}

#[test]
fn resource_sharing_fitness_on_constructed_end_states() {
    let task = Task::ResourceSharing;
    let pos = vec![vec![(1.0, 1.0), (2.0, 2.0), (1.0, 2.0)]; 4];
    // T = 4, N = 3. Robot 0: 1000, 900, 800, 700 (alive); robot 1: 500 throughout (alive);
    // robot 2: 10, 5, then dead (0, 0). Σe = 3400 + 2000 + 15 = 5415.
    // F = 0.9·2/3 + 0.1·5415/(4·3·1000) = 0.6 + 0.045125.
    let energy = vec![
        vec![1000.0, 500.0, 10.0],
        vec![900.0, 500.0, 5.0],
        vec![800.0, 500.0, 0.0],
        vec![700.0, 500.0, 0.0],
    ];
    let alive = vec![
        vec![true, true, true],
        vec![true, true, true],
        vec![true, true, false],
        vec![true, true, false],
    ];
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &trace(task, &pos, &energy, &alive)),
        0.645125,
        1e-9,
        "mixed",
    );
    // All alive at full energy throughout: 1.
    let full = vec![vec![1000.0; 3]; 4];
    let all = vec![vec![true; 3]; 4];
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &trace(task, &pos, &full, &all)),
        1.0,
        1e-12,
        "all full",
    );
    // Only the last row's alive count matters: all alive until the last step, when all are
    // dead with 0 energy: F = 0.1·(3·3·1000)/(4·3·1000) = 0.075.
    let mut e = full.clone();
    e[3] = vec![0.0; 3];
    let mut a = all.clone();
    a[3] = vec![false; 3];
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &trace(task, &pos, &e, &a)),
        0.075,
        1e-12,
        "all die at the end",
    );
    // One robot keeps full energy and survives, two are dead from the start: 0.3 + 0.1/3.
    let e = vec![vec![1000.0, 0.0, 0.0]; 4];
    let a = vec![vec![true, false, false]; 4];
    assert_close(
        swarmtrace::sim::fitness::fitness(task, &trace(task, &pos, &e, &a)),
        0.3 + 0.1 / 3.0,
        1e-12,
        "one survivor",
    );
}

/// Simulations run together (`simulate_networks`: one network batch for the robots of all
/// of them) give every simulation exactly the rows it gets alone through the per-world
/// controller path (`World::step` with a `NetController`), in the default and in the
/// paper's setting (rays at 5 Hz, the authors' encoding and charging), with a recurrent
/// grown genome, and whatever the grouping.
#[test]
fn simulations_run_together_equal_each_run_alone() {
    for task in Task::ALL {
        let paper = swarmtrace::experiment::pipeline::Pipeline::read(std::path::Path::new(
            &format!("{}/pipelines/paper/{task}.toml", env!("CARGO_MANIFEST_DIR")),
        ))
        .expect("paper pipeline")
        .setting;
        for setting in [swarmtrace::model::setting::Setting::default(), paper] {
            for genome in [
                Genome::random(task, 4),
                swarmtrace::bench::sim::grown_genome(task, 4, 10, 2),
            ] {
                let net = Network::new(&genome);
                let seeds: Vec<u64> = (0..5).map(|k| 1000 + k).collect();
                let ids: Vec<(u32, u32)> = (0..5).map(|k| (7, k)).collect();
                let steps = 400;
                let alone: Vec<TraceBatch> = seeds
                    .iter()
                    .zip(&ids)
                    .map(|(&seed, &id)| {
                        let poses = sim::initial_poses_with(task, seed, &setting.placement);
                        let mut ctrl = NetController::new(&net, task.robots());
                        let mut b = TraceBatch::with_capacity(task, 0);
                        sim::simulate(task, &setting, &mut ctrl, &poses, steps, id, &mut b);
                        b
                    })
                    .collect();
                for group in [5, 2, 1] {
                    let mut together = vec![TraceBatch::with_capacity(task, 0); 5];
                    for ((s, i), b) in seeds
                        .chunks(group)
                        .zip(ids.chunks(group))
                        .zip(together.chunks_mut(group))
                    {
                        sim::simulate_networks(task, &setting, &net, s, steps, i, b);
                    }
                    for (k, (a, t)) in alone.iter().zip(&together).enumerate() {
                        assert_eq!(a.len(), t.len());
                        assert_eq!(a.sensors.len(), task.n_inputs());
                        assert!(a == t, "{task} sim {k} in groups of {group} differs");
                    }
                }
            }
        }
    }
}

/// Every lane width the batch path uses (4, 8, 16 and a 16 + 8 mix, with or without
/// AVX2) gives each lane exactly what a robot's own state gives, over steps with a
/// recurrent genome.
#[test]
fn every_batch_width_equals_the_per_robot_step() {
    let task = Task::Aggregation;
    let g = swarmtrace::bench::sim::grown_genome(task, 3, 10, 2);
    let net = Network::new(&g);
    let n_in = net.n_inputs();
    for robots in [3, 7, 15, 30, 35, 40, 70] {
        let mut b = net.batch(robots);
        let l = b.lanes();
        let mut states: Vec<swarmtrace::controller::network::NetState> =
            (0..robots).map(|_| net.state()).collect();
        for t in 0..5 {
            let value = |k: usize, r: usize| {
                swarmtrace::fmath::sin_cos((t * 31 + k * 7 + r) as f64 * 0.173)
                    .0
                    .abs()
            };
            let mut inputs = vec![0.0; n_in * l];
            for k in 0..n_in {
                for r in 0..robots {
                    inputs[k * l + r] = value(k, r);
                }
            }
            net.step_batch(&mut b, &inputs);
            for (r, s) in states.iter_mut().enumerate() {
                let x: Vec<f64> = (0..n_in).map(|k| value(k, r)).collect();
                let mut out = [0.0; 3];
                net.step(s, &x, &mut out);
                for (k, o) in out.iter().enumerate() {
                    assert_eq!(
                        o.to_bits(),
                        b.output(k)[r].to_bits(),
                        "{robots} robots, lane {r}, step {t}"
                    );
                }
            }
        }
    }
}
