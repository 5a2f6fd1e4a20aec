//! The trace schema (DESIGN section 5, issue 2 item 4): the code's Arrow schema against
//! `schemas/trace.json`, and a write/read round trip of traces with their file metadata.

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;

use arrow_schema::Schema;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use serde_json::Value;
use swarmtrace::controller::genome::Genome;
use swarmtrace::controller::network::Network;
use swarmtrace::model::task::Task;
use swarmtrace::sim::simulate::{self, FITNESS_KEY, SimulateConfig, condition_seed};
use swarmtrace::sim::simulate_network;
use swarmtrace::trace::{self, META_KEY, TraceBatch, TraceReader, TraceWriter};

mod common;
use common::Tmp;

fn schema_file() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas/trace.json");
    let text = std::fs::read_to_string(&path).expect("schemas/trace.json exists");
    serde_json::from_str(&text).expect("schemas/trace.json is JSON")
}

/// Checks an Arrow schema against the column list of `schemas/trace.json` for `task`:
/// the same names in the same order, types, nullability and exact field metadata.
fn check_against_file(task: Task, schema: &Schema) {
    let file = schema_file();
    let spec = file["tasks"][task.name()]["columns"]
        .as_array()
        .unwrap_or_else(|| panic!("schemas/trace.json has no columns for {task}"));
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    let spec_names: Vec<&str> = spec.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, spec_names, "{task}: column names or order differ");
    for (f, c) in schema.fields().iter().zip(spec) {
        let name = f.name();
        assert_eq!(
            f.data_type().to_string(),
            c["type"].as_str().unwrap(),
            "{task}: type of `{name}`"
        );
        assert_eq!(
            f.is_nullable(),
            c["nullable"].as_bool().unwrap(),
            "{task}: nullability of `{name}`"
        );
        let expected: HashMap<String, String> = match c.get("metadata") {
            None => HashMap::new(),
            Some(m) => m
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string()))
                .collect(),
        };
        assert_eq!(f.metadata(), &expected, "{task}: metadata of `{name}`");
    }
}

#[test]
fn schema_file_describes_both_tasks_as_design_says() {
    // The file itself against DESIGN section 5 and the task definitions, so that a wrong
    // file cannot make the code check pass.
    let file = schema_file();
    assert_eq!(file["file_metadata"]["key"], META_KEY);
    for task in Task::ALL {
        let t = &file["tasks"][task.name()];
        assert_eq!(t["robots"].as_u64(), Some(task.robots() as u64), "{task}");
        let cols = t["columns"].as_array().unwrap();
        let names: Vec<&str> = cols.iter().map(|c| c["name"].as_str().unwrap()).collect();
        let mut expected: Vec<String> = ["individual", "sim", "step", "robot", "x", "y", "heading"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        if task == Task::ResourceSharing {
            expected.push("energy".into());
        }
        expected.push("alive".into());
        for a in ["wall", "robot"] {
            expected.extend((0..8).map(|i| format!("s_{a}_{i}")));
        }
        match task {
            Task::Aggregation => expected.push("s_near".into()),
            Task::ResourceSharing => {
                expected.extend((0..8).map(|i| format!("s_station_{i}")));
                expected.push("s_on_station".into());
                expected.push("s_energy".into());
            }
        }
        expected.extend(["e_left", "e_right", "e_halt"].map(String::from));
        assert_eq!(names, expected, "{task}");
        for c in cols {
            let name = c["name"].as_str().unwrap();
            let ty = c["type"].as_str().unwrap();
            let want = match name {
                "individual" | "sim" | "step" | "robot" => "UInt32",
                "alive" => "Boolean",
                _ => "Float32",
            };
            assert_eq!(ty, want, "{task}: {name}");
            let role = c.get("metadata").map(|m| m["role"].as_str().unwrap());
            let want_role = if name.starts_with("s_") {
                Some("sensor")
            } else if name.starts_with("e_") {
                Some("effector")
            } else {
                None
            };
            assert_eq!(role, want_role, "{task}: role of {name}");
            if role.is_some() {
                let m = c["metadata"].as_object().unwrap();
                assert_eq!(m.len(), 3, "{task}: {name} has role, min, max only");
                let lo: f64 = m["min"].as_str().unwrap().parse().unwrap();
                let hi: f64 = m["max"].as_str().unwrap().parse().unwrap();
                assert_eq!((lo, hi), (0.0, 1.0), "{task}: range of {name}");
            }
        }
    }
}

#[test]
fn code_schema_matches_schema_file() {
    for task in Task::ALL {
        check_against_file(task, &trace::schema(task));
        // The sensor columns are the network inputs, in order.
        let s = trace::schema(task);
        let sensors: Vec<&str> = s
            .fields()
            .iter()
            .map(|f| f.name().as_str())
            .filter(|n| n.starts_with("s_"))
            .collect();
        assert_eq!(sensors, task.sensor_names(), "{task}");
    }
}

/// A few simulations of a random genome, one batch per simulation.
fn simulate_batches(task: Task, sims: u32, steps: u32) -> Vec<TraceBatch> {
    let net = Network::new(&Genome::random(task, 7));
    (0..sims)
        .map(|k| {
            let mut b = TraceBatch::with_capacity(task, steps as usize * task.robots());
            simulate_network(
                task,
                &swarmtrace::model::setting::Setting::default(),
                &net,
                1000 + k as u64,
                steps,
                (3, k),
                &mut b,
            );
            b
        })
        .collect()
}

#[test]
fn trace_round_trips_through_parquet() {
    let dir = Tmp::new("roundtrip");
    for task in Task::ALL {
        let batches = simulate_batches(task, 3, 40);
        let rows = 40 * task.robots();
        assert!(batches.iter().all(|b| b.len() == rows));
        assert_eq!(batches[0].sensors.len(), task.n_inputs());
        assert_eq!(
            batches[0].energy.len(),
            if task.has_energy() { rows } else { 0 }
        );
        let path = dir.join(&format!("{task}.parquet"));
        let meta = serde_json::json!({"task": task.name(), "note": "round trip"});
        let mut w = TraceWriter::create(&path, task, &meta).unwrap();
        for b in &batches {
            w.write(b.clone()).unwrap();
        }
        assert_eq!(w.rows(), (3 * rows) as u64);
        let size = w.finish().unwrap();
        assert_eq!(size, std::fs::metadata(&path).unwrap().len());
        assert!(!dir.join(&format!(".{task}.parquet.partial")).exists());

        let r = TraceReader::open(&path).unwrap();
        assert_eq!(r.task(), task);
        assert_eq!(r.metadata(), &meta);
        assert_eq!(r.num_row_groups(), 3, "{task}: one row group per write");
        for (k, b) in batches.iter().enumerate() {
            assert_eq!(&r.read_row_group(k).unwrap(), b, "{task}: row group {k}");
        }
        assert_eq!(r.ranges().len(), task.n_inputs() + 3);
        assert!(r.ranges().values().all(|&v| v == (0.0, 1.0)));

        // The Arrow schema stored in the file carries the field metadata of the schema file.
        let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
        check_against_file(task, builder.schema());
        let md = builder.metadata();
        assert_eq!(
            md.file_metadata().created_by(),
            Some(trace::created_by().as_str())
        );
        for rg in md.row_groups() {
            for c in rg.columns() {
                assert!(
                    matches!(c.compression(), Compression::ZSTD(_)),
                    "{task}: column {} is {:?}",
                    c.column_path(),
                    c.compression()
                );
            }
        }
    }
}

#[test]
fn simulate_run_writes_the_simulations_and_their_provenance() {
    let dir = Tmp::new("provenance");
    for task in Task::ALL {
        let genome = Genome::random(task, 11);
        let cfg = SimulateConfig {
            task,
            genome: genome.clone(),
            genome_spec: "random:11".into(),
            sims: 10,
            seed: 42,
            steps: 30,
            setting: swarmtrace::model::setting::Setting::default(),
        };
        let path = dir.join(&format!("{task}.parquet"));
        let report = simulate::run(&cfg, &path).unwrap();
        assert_eq!(report.fitness.len(), 10);
        assert_eq!(report.rows, (10 * 30 * task.robots()) as u64);

        let r = TraceReader::open(&path).unwrap();
        assert_eq!(r.num_row_groups(), 10, "{task}: a row group per simulation");
        let net = Network::new(&genome);
        for k in 0..10u32 {
            let mut b = TraceBatch::with_capacity(task, 0);
            simulate_network(
                task,
                &swarmtrace::model::setting::Setting::default(),
                &net,
                condition_seed(42, k),
                30,
                (0, k),
                &mut b,
            );
            let got = r.read_row_group(k as usize).unwrap();
            assert_eq!(got, b, "{task}: simulation {k}");
            assert_eq!(
                swarmtrace::sim::fitness::fitness(task, &got),
                report.fitness[k as usize]
            );
        }

        let m = r.metadata();
        assert_eq!(m["task"], task.name());
        assert_eq!(
            m["software"],
            format!("swarmtrace {}", env!("CARGO_PKG_VERSION"))
        );
        assert_eq!(m["seed"], 42);
        let seeds: Vec<u64> = (0..10).map(|k| condition_seed(42, k)).collect();
        assert_eq!(m["condition_seeds"], serde_json::json!(seeds));
        assert_eq!(m["genome_hashes"], serde_json::json!([genome.hash()]));
        let p = &m["params"];
        for (key, v) in [
            ("arena_m", 3.0),
            ("dt_s", 0.1),
            ("radius_m", 0.04),
            ("wheel_separation_m", 0.053),
            ("max_speed_m_s", 0.12),
            ("wall_range_m", 0.1),
            ("robot_range_m", 0.25),
            ("station_range_m", 1.0),
            ("station_radius_m", 0.06),
            ("energy_max", 1000.0),
            ("drain_rest_per_s", 5.0),
            ("drain_move_per_s", 5.0),
            ("charge_per_s", 100.0),
        ] {
            assert_eq!(p[key].as_f64(), Some(v), "{task}: params.{key}");
        }
        for key in schema_file()["file_metadata"]["required"]
            .as_array()
            .unwrap()
        {
            let key = key.as_str().unwrap();
            assert!(m.get(key).is_some(), "{task}: file metadata lacks `{key}`");
        }
        // The per-simulation fitness is in the footer too.
        let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
        let kv = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .unwrap();
        let fit = kv.iter().find(|k| k.key == FITNESS_KEY).unwrap();
        // Parsed with Rust's correctly rounding float parser, so that the check does not
        // depend on serde_json's float features (without `float_roundtrip` it may be one
        // ulp off on shortest-representation floats).
        let text = fit.value.as_deref().unwrap().trim();
        let fit: Vec<f64> = text
            .strip_prefix('[')
            .and_then(|t| t.strip_suffix(']'))
            .unwrap()
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect();
        assert_eq!(fit, report.fitness, "{task}: {FITNESS_KEY}");
    }
}
