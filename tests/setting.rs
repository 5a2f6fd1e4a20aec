//! The simulation setting of the authors' code (issue 9 item 1): the ray sensor model, the
//! 5 Hz sensor refresh, the [−1, 1] input encoding, walls-only obstacle sensors, the 0/1
//! near sensor, the authors' charging rule with its delay and the placement parameters,
//! each pinned by hand-computed cases in constructed worlds.
#![allow(clippy::needless_range_loop)]

use std::cell::RefCell;
use std::f64::consts::PI;

use swarmtrace::model::setting::{
    ChargeRule, InputEncoding, NearSensor, ObstacleTargets, PlacementSetting, SensorModel, Setting,
};
use swarmtrace::model::task::Task;
use swarmtrace::sim::{Controller, Pose, World, initial_poses_with};
use swarmtrace::trace::TraceBatch;

fn pose(x: f64, y: f64, heading: f64) -> Pose {
    Pose::new(x, y, heading)
}

/// (cos a, sin a) from the crate's own trigonometry (`clippy.toml` forbids the platform's).
fn cos_sin(a: f64) -> (f64, f64) {
    let (s, c) = swarmtrace::fmath::sin_cos(a);
    (c, s)
}

fn rays() -> Setting {
    let mut s = Setting::default();
    s.sensors.model = SensorModel::Rays;
    s
}

fn sense(w: &World, i: usize) -> Vec<f64> {
    let mut v = vec![f64::NAN; w.task.n_inputs()];
    w.sense(i, &mut v);
    v
}

fn close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() < 1e-9, "{what}: got {got}, want {want}");
}

#[test]
fn ray_obstacle_reading_of_a_wall_ahead() {
    // At x = 0.09 facing the wall x = 0: the front ray starts at the body surface
    // (x = 0.05) and its samples reach x ≤ 0 at k = 5: proximity 1 − 0.05/0.1 = 0.5, as the
    // exact model reads. The rays at ±45° need 0.09·√2 − 0.04 = 0.0873 m: k = 9, 0.1.
    let w = World::with_setting(Task::Aggregation, &[pose(0.09, 1.5, PI)], &rays());
    let v = sense(&w, 0);
    close(v[0], 0.5, "front, 5 cm to the wall");
    close(v[1], 0.1, "front-left ray at 45°");
    close(v[7], 0.1, "front-right ray at 45°");
    for k in 2..7 {
        close(v[k], 0.0, "sides and back");
    }
    let exact = World::new(Task::Aggregation, &[pose(0.09, 1.5, PI)]);
    close(sense(&exact, 0)[0], 0.5, "exact model, same gap");
}

#[test]
fn ray_robot_reading_and_the_gap_between_rays() {
    // Robot 1 is 0.2 m ahead of robot 0 (surface gap 0.12): the robot belt's front ray hits
    // at k = 12 → 1 − 0.12/0.25 = 0.52. Rotated so that robot 1 sits 11.25° off the
    // heading, between the rays at 0° and 22.5°: the 0° ray passes 0.039 m from its centre
    // (inside the 0.04 disc, hit later); a robot 0.3 m away at 11.25° falls between rays.
    let s = rays();
    let w = World::with_setting(
        Task::Aggregation,
        &[pose(1.0, 1.0, 0.0), pose(1.2, 1.0, 0.0)],
        &s,
    );
    let v = sense(&w, 0);
    close(v[8], 0.52, "robot front");
    close(
        v[0],
        0.0,
        "the obstacle rays reach 0.09 m: no hit at 0.12 m",
    );
    let a = 11.25f64.to_radians();
    let far = World::with_setting(
        Task::Aggregation,
        &[
            pose(1.0, 1.0, 0.0),
            pose(1.0 + 0.3 * cos_sin(a).0, 1.0 + 0.3 * cos_sin(a).1, 0.0),
        ],
        &s,
    );
    let v = sense(&far, 0);
    assert!(v[8..16].iter().all(|&x| x == 0.0), "between rays: {v:?}");
    // The exact model sees it in sector 0 at surface gap 0.22: 1 − 0.22/0.25.
    let exact = World::new(
        Task::Aggregation,
        &[
            pose(1.0, 1.0, 0.0),
            pose(1.0 + 0.3 * cos_sin(a).0, 1.0 + 0.3 * cos_sin(a).1, 0.0),
        ],
    );
    close(sense(&exact, 0)[8], 1.0 - 0.22 / 0.25, "exact");
}

#[test]
fn walls_only_obstacle_sensors_ignore_robots() {
    // Robots 0.1 m apart (surface gap 0.02): with robots as obstacles the front obstacle ray
    // hits at k = 2 (0.8); with walls only it reads 0; the robot belt reads it either way.
    for model in [SensorModel::Exact, SensorModel::Rays] {
        let mut s = Setting::default();
        s.sensors.model = model;
        let poses = [pose(1.0, 1.0, 0.0), pose(1.1, 1.0, PI)];
        let both = sense(&World::with_setting(Task::Aggregation, &poses, &s), 0);
        close(both[0], 0.8, "walls and robots");
        s.sensors.obstacles = ObstacleTargets::Walls;
        let walls = sense(&World::with_setting(Task::Aggregation, &poses, &s), 0);
        close(walls[0], 0.0, "walls only");
        close(walls[8], both[8], "the robot array is unchanged");
        assert!(walls[8] > 0.9);
    }
}

#[test]
fn near_all_or_none_reads_1_only_when_every_other_robot_is_near() {
    // Robot 0 with five of six others within 0.25 m surface gap: fraction 5/6, and 0 under
    // the authors' integer division; all six near: 1 either way.
    let mut poses = vec![pose(1.5, 1.5, 0.0)];
    for k in 0..5 {
        let a = k as f64 * 1.2;
        poses.push(pose(
            1.5 + 0.2 * cos_sin(a).0,
            1.5 + 0.2 * cos_sin(a).1,
            0.0,
        ));
    }
    poses.push(pose(2.5, 2.5, 0.0));
    let mut s = Setting::default();
    close(
        sense(&World::with_setting(Task::Aggregation, &poses, &s), 0)[16],
        5.0 / 6.0,
        "fraction",
    );
    s.sensors.near = NearSensor::AllOrNone;
    close(
        sense(&World::with_setting(Task::Aggregation, &poses, &s), 0)[16],
        0.0,
        "all or none, one far",
    );
    poses[6] = pose(1.5, 1.2, 0.0);
    close(
        sense(&World::with_setting(Task::Aggregation, &poses, &s), 0)[16],
        1.0,
        "all or none, all near",
    );
}

#[test]
fn ray_station_sensor_misses_the_station_far_away_between_rays() {
    // The station disc (0.04 m) seen by 24 rays 15° apart from 1 cm off the centre. At
    // 0.5 m straight ahead the front ray hits it at 0.5 − 0.01 − 0.04 = 0.45 m: k = 45,
    // proximity 0.55. At 0.5 m but 7.5° off the heading (between rays 0° and 15°) the
    // nearest ray passes 0.5·sin 7.5° = 0.065 m from its centre: nothing is seen.
    let s = rays();
    let st = 1.5;
    let ahead = World::with_setting(Task::ResourceSharing, &[pose(st - 0.5, st, 0.0)], &s);
    let v = sense(&ahead, 0);
    close(v[16], 0.55, "station ahead");
    let a = 7.5f64.to_radians();
    let off = World::with_setting(
        Task::ResourceSharing,
        &[pose(st - 0.5 * cos_sin(a).0, st - 0.5 * cos_sin(a).1, 0.0)],
        &s,
    );
    let v = sense(&off, 0);
    assert!(v[16..24].iter().all(|&x| x == 0.0), "between rays: {v:?}");
    // Close by, the same bearing is seen: at 0.2 m the ray passes 0.026 m from the centre.
    let near = World::with_setting(
        Task::ResourceSharing,
        &[pose(st - 0.2 * cos_sin(a).0, st - 0.2 * cos_sin(a).1, 0.0)],
        &s,
    );
    assert!(sense(&near, 0)[16] > 0.8);
}

/// Records the inputs the controller receives.
struct Recorder(RefCell<Vec<Vec<f64>>>, [f64; 3]);
impl Controller for Recorder {
    fn act(&mut self, _: usize, inputs: &[f64], outputs: &mut [f64; 3]) {
        self.0.borrow_mut().push(inputs.to_vec());
        *outputs = self.1;
    }
}

fn run(w: &mut World, c: &mut Recorder, steps: u32) -> TraceBatch {
    let mut b = TraceBatch::with_capacity(w.task, 0);
    for t in 0..steps {
        w.step(c, t, (0, 0), &mut b);
    }
    b
}

#[test]
fn five_hz_sensors_hold_their_reading_for_two_steps() {
    // Driving straight at a wall at full speed (1.2 cm per step): at 10 Hz the front wall
    // reading changes every step; at 5 Hz the trace and the controller see each reading
    // twice (steps 2k and 2k + 1 equal).
    let start = [pose(0.3, 1.5, PI)];
    let go = [1.0, 1.0, 0.0];
    let mut s = Setting::default();
    let mut c = Recorder(RefCell::new(Vec::new()), go);
    let b10 = run(
        &mut World::with_setting(Task::Aggregation, &start, &s),
        &mut c,
        20,
    );
    s.sensors.update_hz = 5;
    let mut c5 = Recorder(RefCell::new(Vec::new()), go);
    let b5 = run(
        &mut World::with_setting(Task::Aggregation, &start, &s),
        &mut c5,
        20,
    );
    let (w10, w5) = (&b10.sensors[0], &b5.sensors[0]);
    assert!(w10[19] > w10[18] && w10[18] > w10[17], "{w10:?}");
    for k in 0..10 {
        assert_eq!(w5[2 * k], w5[2 * k + 1], "held at step {}", 2 * k + 1);
        assert_eq!(w5[2 * k], w10[2 * k], "refreshed at step {}", 2 * k);
    }
    let seen = c5.0.borrow();
    assert_eq!(
        seen[3][0] as f32, w5[3],
        "the controller sees the held reading"
    );
    // The motion is the same: only the sensing is slower.
    assert_eq!(b10.x, b5.x);
}

#[test]
fn authors_encoding_maps_every_input_to_minus_one_one() {
    // A robot touching nothing, full energy, off the station: proximities 0 → +1, energy
    // 1 → +1, on_station 0 → −1; the trace keeps the proximities.
    let mut s = Setting::default();
    s.network.inputs = InputEncoding::Authors;
    let mut c = Recorder(RefCell::new(Vec::new()), [0.5, 0.5, 1.0]);
    let mut w = World::with_setting(Task::ResourceSharing, &[pose(0.5, 0.5, 0.0)], &s);
    let b = run(&mut w, &mut c, 1);
    let seen = c.0.borrow();
    let v = &seen[0];
    for k in 0..16 {
        close(v[k], 1.0, "wall and robot arrays, nothing in range");
    }
    // The station is 1.414 m away, beyond the 1 m range.
    for k in 16..24 {
        close(v[k], 1.0, "station array");
    }
    close(v[24], -1.0, "on_station 0");
    close(v[25], 1.0, "energy full");
    assert_eq!(b.sensors[25][0], 1.0, "the trace keeps energy / 1000");
    assert_eq!(b.sensors[0][0], 0.0, "the trace keeps the proximity");
    // Touching a wall: proximity 1 → −1; half the range: 0.5 → 0.
    let mut c = Recorder(RefCell::new(Vec::new()), [0.5, 0.5, 1.0]);
    let mut w = World::with_setting(Task::ResourceSharing, &[pose(0.09, 0.5, PI)], &s);
    run(&mut w, &mut c, 1);
    close(c.0.borrow()[0][0], 0.0, "wall at half range");
}

/// Resource-sharing world with the authors' rule and one robot at (x, y).
fn authors_station(x: f64, delay: u32, charge_distance: f64) -> World {
    let mut s = Setting::default();
    s.station.rule = ChargeRule::Authors;
    s.station.delay = delay;
    s.station.charge_distance = charge_distance;
    let mut w = World::with_setting(
        Task::ResourceSharing,
        &[pose(x, 1.5, 0.0), pose(0.3, 0.3, 0.0)],
        &s,
    );
    w.energy[0] = 500.0;
    w
}

#[test]
fn authors_charging_delay_by_hand() {
    // Halted on the station from step 0. Delay d: the robot holds the station from step 0
    // and energy flows once it has held it for more than d steps, i.e. from step d + 1.
    // Each step drains 0.5 (at rest); charging steps add 10.
    for delay in [0u32, 1, 3] {
        let mut w = authors_station(1.5, delay, 0.1);
        let mut c = Recorder(RefCell::new(Vec::new()), [0.5, 0.5, 1.0]);
        let steps = 8;
        let b = run(&mut w, &mut c, steps);
        let charging = (steps - (delay + 1)) as f64;
        close(
            w.energy[0],
            500.0 - 0.5 * steps as f64 + 10.0 * charging,
            "energy",
        );
        // The charging flag (s_on_station) is set from the step after it took the station.
        let flag = &b.sensors[24];
        assert_eq!(flag[0], 0.0);
        assert_eq!(flag[2], 1.0, "delay {delay}: {flag:?}");
        assert_eq!(w.charger, Some(0));
    }
}

#[test]
fn authors_rule_gives_the_flag_to_a_moving_robot_and_takes_it_back() {
    // A robot 0.08 m from the station centre, spinning in place (not halted): under the
    // authors' rule it takes the station (within 0.10) and its flag reads 1 at the next
    // step; it loses it at once because it is not halted, so it never charges. Under the
    // default rule (0.06 m, halted only) nothing happens.
    let mut w = authors_station(1.42, 0, 0.1);
    let mut c = Recorder(RefCell::new(Vec::new()), [0.0, 1.0, 0.0]);
    let b = run(&mut w, &mut c, 6);
    let flag = &b.sensors[24];
    assert!(
        flag.iter().step_by(2).skip(1).any(|&f| f == 1.0),
        "{flag:?}"
    );
    assert!(w.energy[0] < 500.0 - 6.0 * 0.5, "drains, never charges");
    let mut d = World::new(
        Task::ResourceSharing,
        &[pose(1.42, 1.5, 0.0), pose(0.3, 0.3, 0.0)],
    );
    let mut c = Recorder(RefCell::new(Vec::new()), [0.5, 0.5, 1.0]);
    let b = run(&mut d, &mut c, 3);
    assert!(
        b.sensors[24].iter().all(|&f| f == 0.0),
        "0.08 m is off the default station"
    );
    assert_eq!(d.charger, None);
}

#[test]
fn placement_margin_and_separation() {
    let p = PlacementSetting {
        margin: 0.5,
        separation: 0.4,
        station_separation: 0.0,
    };
    for seed in 0..200 {
        let poses = initial_poses_with(Task::Aggregation, seed, &p);
        for (i, pose) in poses.iter().enumerate() {
            let a = pose.position;
            assert!((0.5..=2.5).contains(&a.x) && (0.5..=2.5).contains(&a.y));
            for b in &poses[..i] {
                assert!((b.position - a).norm() >= 0.4);
            }
        }
    }
}

#[test]
fn station_separation_keeps_starts_off_the_centre_and_zero_changes_nothing() {
    let far = PlacementSetting {
        station_separation: 1.0,
        ..PlacementSetting::default()
    };
    let centre = swarmtrace::model::world::STATION;
    let mut moved = 0;
    for seed in 0..200 {
        let plain = initial_poses_with(Task::ResourceSharing, seed, &PlacementSetting::default());
        let zero = initial_poses_with(
            Task::ResourceSharing,
            seed,
            &PlacementSetting {
                station_separation: 0.0,
                ..PlacementSetting::default()
            },
        );
        assert_eq!(
            plain, zero,
            "station separation 0 is the original placement"
        );
        let poses = initial_poses_with(Task::ResourceSharing, seed, &far);
        for pose in &poses {
            assert!(
                (pose.position - centre).norm() >= 1.0,
                "seed {seed}: {pose:?}"
            );
        }
        if poses != plain {
            moved += 1;
        }
    }
    // About 40 % of the arena is within 1 m of the centre: most placements change.
    assert!(moved > 100, "{moved} of 200 placements changed");
}

#[test]
fn on_top_only_station_rays_see_the_station_only_from_on_top_of_it() {
    // Range 0.001 m: one sample per ray, at its start 1 cm from the robot centre, which
    // reads "touching" (proximity 1) when it lies in the 0.04 m station disc. A robot
    // centred 0.02 m from the station centre has every ray start inside: all 8 sectors
    // read 1. At 0.045 m only the rays pointing at the station start inside; at 0.06 m
    // none does, and at 0.3 m (seen at range 1 m) nothing is seen.
    let mut s = rays();
    s.sensors.station_range = 0.001;
    let st = 1.5;
    let on = World::with_setting(Task::ResourceSharing, &[pose(st - 0.02, st, 0.3)], &s);
    let v = sense(&on, 0);
    assert!(v[16..24].iter().all(|&x| x == 1.0), "on top: {v:?}");
    let edge = World::with_setting(Task::ResourceSharing, &[pose(st - 0.045, st, 0.0)], &s);
    let v = sense(&edge, 0);
    assert_eq!(
        v[16], 1.0,
        "the ray toward the station starts inside it: {v:?}"
    );
    assert_eq!(v[20], 0.0, "the ray away from it does not: {v:?}");
    let off = World::with_setting(Task::ResourceSharing, &[pose(st - 0.06, st, 0.0)], &s);
    assert!(sense(&off, 0)[16..24].iter().all(|&x| x == 0.0));
    let far = World::with_setting(Task::ResourceSharing, &[pose(st - 0.3, st, 0.0)], &s);
    assert!(sense(&far, 0)[16..24].iter().all(|&x| x == 0.0));
    // The same robot at the default range sees it ahead: 0.3 − 0.05 = 0.25 m, k = 25.
    let far = World::with_setting(Task::ResourceSharing, &[pose(st - 0.3, st, 0.0)], &rays());
    close(sense(&far, 0)[16], 0.75, "range 1 m");
    // A half-metre range: the same ray reads 1 − 0.25/0.5.
    let mut half = rays();
    half.sensors.station_range = 0.5;
    let far = World::with_setting(Task::ResourceSharing, &[pose(st - 0.3, st, 0.0)], &half);
    close(sense(&far, 0)[16], 0.5, "range 0.5 m");
    // The exact model honours the range too: 0.3 m centre to centre, range 0.5 m.
    let mut exact = Setting::default();
    exact.sensors.station_range = 0.5;
    let far = World::with_setting(Task::ResourceSharing, &[pose(st - 0.3, st, 0.0)], &exact);
    close(sense(&far, 0)[16], 0.4, "exact, range 0.5 m");
}

#[test]
fn a_pipeline_carries_its_setting_into_the_run_spec_and_refuses_bad_values() {
    use std::path::Path;
    use swarmtrace::experiment::pipeline::Pipeline;
    let base = "name = \"t\"\nseed = 1\nruns = 1\n[tasks.resource-sharing]\ngenerations = 1\n\
                [treatments.Fit]\nmeasure = \"fitness\"\n";
    let plain = Pipeline::parse(base, Path::new("p.toml")).unwrap();
    assert_eq!(plain.setting, Setting::default());
    let text = format!(
        "{base}[sensors]\nmodel = \"rays\"\nupdate_hz = 5\n[station]\nrule = \"authors\"\n\
         charge_distance = 0.1\n"
    );
    let p = Pipeline::parse(&text, Path::new("p.toml")).unwrap();
    assert_eq!(p.setting.sensors.update_hz, 5);
    assert_ne!(p.hash(), plain.hash());
    let spec = p.run_spec(Task::ResourceSharing, "Fit", 0).unwrap();
    assert_eq!(spec.setting, p.setting);
    let bad = format!("{base}[sensors]\nupdate_hz = 4\n");
    let e = Pipeline::parse(&bad, Path::new("p.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("p.toml") && e.contains("sensors.update_hz"),
        "{e}"
    );
    let bad = format!("{base}[station]\ncharge = 1\n");
    let e = Pipeline::parse(&bad, Path::new("p.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("charge"), "{e}");
}
