//! The `export-mcap` command: one simulation of a trace as an MCAP file that Foxglove
//! opens and draws (issue 7).
//!
//! Channels:
//!
//! - `/arena` (`foxglove.SceneUpdate`, JSON): the walls (four cubes) and, for resource
//!   sharing, the charging station (a flat cylinder), once at time 0;
//! - `/scene` (`foxglove.SceneUpdate`, JSON): per step, each robot as a disc (cylinder)
//!   with a heading arrow, coloured by alive and energy (aggregation: blue; resource
//!   sharing: red at no energy to green at full; dead robots grey);
//! - `/robot/<i>/values` (JSON, schema `swarmtrace.RobotValues`): per step, the robot's
//!   pose, alive, energy, sensors and effectors, for the Plot panel
//!   (`/robot/0/values.s_wall_0`).
//!
//! The provenance (trace file name and blake3, its metadata, the individual, simulation and
//! fitness) is an MCAP metadata record named `swarmtrace.provenance`. Log and publish times
//! are simulated time (step · 0.1 s, in ns). The file is byte-deterministic: a pinned
//! library string, single-threaded zstd compression, no wall-clock time anywhere.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Cursor;
use std::path::PathBuf;

use serde_json::json;

use crate::model::geometry::{Point, point_f32, rotation};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::model::world::{ARENA, RADIUS, STATION, STATION_RADIUS};
use crate::trace::{TraceBatch, TraceError, TraceReader, created_by};

/// Errors of the MCAP export; each names the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The trace is unreadable.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// The trace does not hold what was asked for, or its metadata is malformed.
    #[error("{path}: {what}")]
    Invalid {
        /// The trace.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// A [`Result`] with an [`ExportError`].
pub type Result<T, E = ExportError> = std::result::Result<T, E>;

/// The official `foxglove.SceneUpdate` JSON schema (from the `@foxglove/schemas` package,
/// version 2.1.0).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../../schemas/foxglove/SceneUpdate.json");

/// Nanoseconds per control step (0.1 s).
pub const STEP_NS: u64 = 100_000_000;

/// Wall height drawn, m.
const WALL_HEIGHT: f64 = 0.05;
/// Wall thickness drawn, m (outside the arena).
const WALL_THICKNESS: f64 = 0.02;
/// Robot body height drawn, m.
const ROBOT_HEIGHT: f64 = 0.03;

/// The library string written in the MCAP header (pinned, so files are byte-identical).
pub fn library() -> String {
    format!("{} (mcap 0.26)", created_by())
}

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportConfig {
    /// The trace file.
    pub trace: PathBuf,
    /// The value of the trace's `individual` column to export.
    pub individual: u32,
    /// The simulation index.
    pub sim: u32,
    /// The MCAP file to write.
    pub out: PathBuf,
}

/// What an export wrote.
#[derive(Clone, Debug)]
pub struct ExportReport {
    /// Steps exported (one scene message each).
    pub steps: usize,
    /// Messages written.
    pub messages: u64,
    /// Bytes of the MCAP file.
    pub bytes: u64,
}

/// Exports one simulation of a trace as MCAP.
pub fn export(cfg: &ExportConfig) -> Result<ExportReport> {
    let invalid = |what: String| ExportError::Invalid {
        path: cfg.trace.clone(),
        what,
    };
    let reader = TraceReader::open(&cfg.trace)?;
    let task = reader.task();
    let md = reader.metadata().clone();
    let meta = reader.meta()?;
    let sims = meta
        .sims
        .and_then(|s| usize::try_from(s).ok())
        .ok_or_else(|| invalid("trace metadata has no `sims`".into()))?;
    let individuals: Vec<u32> = meta.individuals.unwrap_or_else(|| vec![0]);
    let Some(i) = individuals.iter().position(|&v| v == cfg.individual) else {
        return Err(invalid(format!(
            "no individual {} (the trace holds {:?})",
            cfg.individual, individuals
        )));
    };
    if cfg.sim as usize >= sims {
        return Err(invalid(format!(
            "no simulation {} (the trace has {sims} per individual)",
            cfg.sim
        )));
    }
    let rg = i * sims + cfg.sim as usize;
    let batch = reader.read_row_group(rg)?;
    let n = task.robots();
    if batch.is_empty()
        || !batch.len().is_multiple_of(n)
        || batch.individual.iter().any(|&v| v != cfg.individual)
        || batch.sim.iter().any(|&v| v != cfg.sim)
    {
        return Err(invalid(format!(
            "row group {rg} does not hold individual {} simulation {} (run `swarmtrace audit` on it)",
            cfg.individual, cfg.sim
        )));
    }
    if let Some(v) = batch.first_non_finite(task) {
        return Err(invalid(format!(
            "row group {rg}, {v}: the Foxglove schemas need numbers (run `swarmtrace audit` on it)"
        )));
    }
    let trace_bytes =
        crate::store::read_input(&cfg.trace, u64::MAX).map_err(|source| ExportError::Io {
            path: cfg.trace.clone(),
            source,
        })?;
    let fitness = crate::audit::recorded_fitness(&cfg.trace)
        .ok()
        .and_then(|v| v.get(rg).copied());
    let mut provenance = BTreeMap::new();
    let name = cfg
        .trace
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    provenance.insert("trace_file".to_string(), name);
    provenance.insert(
        "trace_blake3".to_string(),
        blake3::hash(&trace_bytes).to_hex().to_string(),
    );
    provenance.insert("trace_metadata".to_string(), md.to_string());
    provenance.insert("task".to_string(), task.name().to_string());
    provenance.insert("individual".to_string(), cfg.individual.to_string());
    provenance.insert("sim".to_string(), cfg.sim.to_string());
    provenance.insert("row_group".to_string(), rg.to_string());
    if let Some(f) = fitness {
        provenance.insert("fitness".to_string(), format!("{f:?}"));
    }
    provenance.insert("software".to_string(), created_by());
    provenance.insert(
        "time".to_string(),
        "log time = step × 0.1 s (simulated time)".to_string(),
    );
    let bytes = write_mcap(task, &batch, &provenance)?;
    let messages = (batch.len() / n) as u64 * (1 + n as u64) + 1;
    {
        use std::io::Write;
        let (file, mut h) = crate::trace::AtomicFile::create(&cfg.out)?;
        h.write_all(&bytes).map_err(|source| ExportError::Io {
            path: cfg.out.clone(),
            source,
        })?;
        drop(h);
        file.commit()?;
    }
    Ok(ExportReport {
        steps: batch.len() / n,
        messages,
        bytes: bytes.len() as u64,
    })
}

/// The MCAP bytes of one simulation's rows.
pub fn write_mcap(
    task: Task,
    rows: &TraceBatch,
    provenance: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let n = task.robots();
    let opts = mcap::WriteOptions::new()
        .library(library())
        .profile("")
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .compression_level(3);
    let mut w = opts.create(Cursor::new(Vec::new()))?;
    let scene_schema = w.add_schema(
        "foxglove.SceneUpdate",
        "jsonschema",
        SCENE_UPDATE_SCHEMA.as_bytes(),
    )?;
    let values_schema = w.add_schema(
        "swarmtrace.RobotValues",
        "jsonschema",
        values_schema(task).as_bytes(),
    )?;
    let none = BTreeMap::new();
    let arena_ch = w.add_channel(scene_schema, "/arena", "json", &none)?;
    let scene_ch = w.add_channel(scene_schema, "/scene", "json", &none)?;
    let robot_ch: Vec<u16> = (0..n)
        .map(|i| w.add_channel(values_schema, &format!("/robot/{i}/values"), "json", &none))
        .collect::<Result<_, _>>()?;
    w.write_metadata(&mcap::records::Metadata {
        name: "swarmtrace.provenance".into(),
        metadata: provenance.clone(),
    })?;
    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, ch: u16, t: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        )
    };
    put(
        &mut w,
        arena_ch,
        0,
        arena_scene(task).to_string().as_bytes(),
    )?;
    let steps = rows.len() / n;
    let mut text = String::new();
    for t in 0..steps {
        let ns = t as u64 * STEP_NS;
        let b = t * n;
        put(
            &mut w,
            scene_ch,
            ns,
            robots_scene(task, rows, b, ns).to_string().as_bytes(),
        )?;
        for (i, &ch) in robot_ch.iter().enumerate() {
            robot_values(task, rows, b + i, &mut text);
            put(&mut w, ch, ns, text.as_bytes())?;
        }
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

fn time(ns: u64) -> serde_json::Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A Foxglove pose at `p`, height `z`, turned by `yaw` rad about +z: the quaternion
/// (0, 0, sin(yaw/2), cos(yaw/2)), the half-angle rotation's (im, re).
fn pose(p: Point, z: f64, yaw: f64) -> serde_json::Value {
    let half = rotation(yaw / 2.0);
    json!({
        "position": {"x": p.x, "y": p.y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": half.im, "w": half.re},
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> serde_json::Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn entity(id: &str, ns: u64) -> serde_json::Map<String, serde_json::Value> {
    let v = json!({
        "timestamp": time(ns),
        "frame_id": "arena",
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    match v {
        serde_json::Value::Object(m) => m,
        _ => unreachable!("an object"),
    }
}

/// The walls (and the station): a scene update sent once.
fn arena_scene(task: Task) -> serde_json::Value {
    let mut e = entity("arena", 0);
    let (a, t, h) = (ARENA, WALL_THICKNESS, WALL_HEIGHT);
    let wall = |x: f64, y: f64, sx: f64, sy: f64| {
        json!({
            "pose": pose(Point::new(x, y), h / 2.0, 0.0),
            "size": {"x": sx, "y": sy, "z": h},
            "color": color(0.55, 0.55, 0.6, 1.0),
        })
    };
    e.insert(
        "cubes".into(),
        json!([
            wall(a / 2.0, -t / 2.0, a + 2.0 * t, t),
            wall(a / 2.0, a + t / 2.0, a + 2.0 * t, t),
            wall(-t / 2.0, a / 2.0, t, a),
            wall(a + t / 2.0, a / 2.0, t, a),
        ]),
    );
    let floor = json!({
        "pose": pose(Point::new(a / 2.0, a / 2.0), -0.001, 0.0),
        "size": {"x": a, "y": a, "z": 0.002},
        "color": color(0.93, 0.93, 0.9, 1.0),
    });
    e["cubes"].as_array_mut().expect("array").push(floor);
    if task.has_energy() {
        e.insert(
            "cylinders".into(),
            json!([{
                "pose": pose(STATION, 0.001, 0.0),
                "size": {"x": 2.0 * STATION_RADIUS, "y": 2.0 * STATION_RADIUS, "z": 0.002},
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": color(1.0, 0.8, 0.1, 1.0),
            }]),
        );
    }
    json!({"deletions": [], "entities": [serde_json::Value::Object(e)]})
}

/// The robots of one step: a disc and a heading arrow each.
fn robots_scene(task: Task, rows: &TraceBatch, b: usize, ns: u64) -> serde_json::Value {
    let n = task.robots();
    let entities: Vec<serde_json::Value> = (0..n)
        .map(|i| {
            let r = b + i;
            let (p, h) = (point_f32(rows.x[r], rows.y[r]), rows.heading[r] as f64);
            let c = if !rows.alive[r] {
                color(0.5, 0.5, 0.5, 0.8)
            } else if task.has_energy() {
                let e = (rows.energy[r] as f64 / crate::model::world::ENERGY_MAX).clamp(0.0, 1.0);
                color(1.0 - e, e, 0.1, 1.0)
            } else {
                color(0.15, 0.35, 0.9, 1.0)
            };
            let mut e = entity(&format!("robot/{i}"), ns);
            e.insert(
                "cylinders".into(),
                json!([{
                    "pose": pose(p, ROBOT_HEIGHT / 2.0, h),
                    "size": {"x": 2.0 * RADIUS, "y": 2.0 * RADIUS, "z": ROBOT_HEIGHT},
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": c,
                }]),
            );
            e.insert(
                "arrows".into(),
                json!([{
                    "pose": pose(p, ROBOT_HEIGHT + 0.005, h),
                    "shaft_length": 0.045,
                    "shaft_diameter": 0.012,
                    "head_length": 0.025,
                    "head_diameter": 0.03,
                    "color": color(0.1, 0.1, 0.1, 1.0),
                }]),
            );
            e.insert(
                "metadata".into(),
                json!([{"key": "robot", "value": i.to_string()}]),
            );
            serde_json::Value::Object(e)
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

/// The JSON of one robot-step's values (f32 printed shortest, so byte-stable).
fn robot_values(task: Task, rows: &TraceBatch, r: usize, out: &mut String) {
    fn num(out: &mut String, key: &str, v: f32) {
        if v.is_finite() {
            let _ = write!(out, ",\"{key}\":{v}");
        } else {
            let _ = write!(out, ",\"{key}\":null");
        }
    }
    out.clear();
    let _ = write!(
        out,
        "{{\"step\":{},\"robot\":{},\"alive\":{}",
        rows.step[r], rows.robot[r], rows.alive[r]
    );
    num(out, "x", rows.x[r]);
    num(out, "y", rows.y[r]);
    num(out, "heading", rows.heading[r]);
    if task.has_energy() {
        num(out, "energy", rows.energy[r]);
    }
    for (name, col) in task.sensor_names().iter().zip(&rows.sensors) {
        num(out, name, col[r]);
    }
    for (name, col) in EFFECTOR_NAMES.iter().zip(&rows.effectors) {
        num(out, name, col[r]);
    }
    out.push('}');
}

/// The JSON schema of the `/robot/<i>/values` messages.
pub fn values_schema(task: Task) -> String {
    let mut props = serde_json::Map::new();
    props.insert("step".into(), json!({"type": "integer", "minimum": 0}));
    props.insert("robot".into(), json!({"type": "integer", "minimum": 0}));
    props.insert("alive".into(), json!({"type": "boolean"}));
    let mut names: Vec<&str> = vec!["x", "y", "heading"];
    if task.has_energy() {
        names.push("energy");
    }
    names.extend(task.sensor_names().iter().copied());
    names.extend(EFFECTOR_NAMES);
    for n in &names {
        props.insert((*n).into(), json!({"type": "number"}));
    }
    json!({
        "title": "swarmtrace.RobotValues",
        "description": "One robot's pose, energy, sensor and effector values at one control step",
        "type": "object",
        "properties": props,
    })
    .to_string()
}
