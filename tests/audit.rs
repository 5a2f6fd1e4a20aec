//! `swarmtrace audit` (issue 7 items 1 and 4): untouched traces and run directories pass
//! (with `--replay` too); one changed value, a dropped row, a shuffled row group order and
//! a changed genome each make it fail, naming the file, row group, row and column.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, RecordBatch, StringArray, UInt32Array};
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use swarmtrace::model::task::Task;
use swarmtrace::trace::writer_properties;

mod common;
use common::traces::{read_groups, with_f32, write_groups};
use common::{Tmp, run_ok, text};

fn swarmtrace(args: &[&str]) -> std::process::Output {
    common::run(args, None)
}

fn simulate(task: &str, genome: &str, sims: &str, steps: &str, out: &Path) {
    run_ok(
        &[
            "simulate",
            "--task",
            task,
            "--genome",
            genome,
            "--sims",
            sims,
            "--seed",
            "5",
            "--steps",
            steps,
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
}

/// Runs `audit` expecting it to find problems (exit status 1); returns stderr.
fn audit_fails(args: &[&str]) -> String {
    let mut all = vec!["audit"];
    all.extend_from_slice(args);
    let o = swarmtrace(&all);
    assert_eq!(
        o.status.code(),
        Some(1),
        "audit {args:?} should find problems (exit 1):\n{}\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    text(&o.stderr)
}

#[test]
fn untouched_traces_and_runs_pass_with_replay() {
    let d = Tmp::new("ok");
    let agg = d.path("agg.parquet");
    let rs = d.path("rs.parquet");
    simulate("aggregation", "random:3", "3", "200", &agg);
    // Long enough for robots to die (energy model, death, dead rows).
    simulate("resource-sharing", "random:4", "2", "2500", &rs);
    for p in [&agg, &rs] {
        let o = run_ok(&["audit", p.to_str().unwrap(), "--replay"], None);
        assert!(
            text(&o.stdout).contains("0 problem(s)"),
            "{}",
            text(&o.stdout)
        );
        let o = run_ok(&["audit", p.to_str().unwrap(), "--json"], None);
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(j["ok"], true);
        assert!(j["robot_steps"].as_u64().unwrap() > 0);
    }
    let exp = d.path("smoke");
    run_ok(
        &[
            "run",
            "pipelines/smoke.toml",
            "--out",
            exp.to_str().unwrap(),
            "--only",
            "treatment=SC,run=0",
        ],
        None,
    );
    let o = run_ok(&["audit", exp.to_str().unwrap(), "--replay"], None);
    let out = text(&o.stdout);
    assert!(out.contains("post-evaluation-traces.parquet"), "{out}");
    assert!(out.contains("gen-0000/traces.parquet"), "{out}");
    assert!(out.contains("0 problem(s)"), "{out}");
}

#[test]
fn a_changed_value_is_found() {
    let d = Tmp::new("value");
    let src = d.path("src.parquet");
    simulate("aggregation", "random:3", "3", "100", &src);
    let (groups, kv) = read_groups(&src);
    // A position: caught by the kinematics check without --replay.
    let mut g = groups.clone();
    g[1] = with_f32(&groups[1], "x", |v| v[50] += 0.003);
    let t = d.path("x.parquet");
    write_groups(&t, Task::Aggregation, &g, kv.clone());
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(err.contains("row group 1, row 50"), "{err}");
    assert!(err.contains("column `x`"), "{err}");
    // A value out of its metadata range, and a NaN.
    let mut g = groups.clone();
    g[2] = with_f32(&groups[2], "s_wall_3", |v| v[7] = 1.5);
    g[0] = with_f32(&groups[0], "e_left", |v| v[9] = f32::NAN);
    let t = d.path("range.parquet");
    write_groups(&t, Task::Aggregation, &g, kv.clone());
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(err.contains("row group 2, row 7 (file row"), "{err}");
    assert!(
        err.contains("column `s_wall_3`: 1.5 is outside [0, 1]"),
        "{err}"
    );
    assert!(
        err.contains("row group 0, row 9 (file row 9), column `e_left`: is NaN"),
        "{err}"
    );
    // A sensor value within range: only re-simulation can tell.
    let mut g = groups.clone();
    g[1] = with_f32(&groups[1], "s_robot_2", |v| v[33] = 0.25);
    let t = d.path("sensor.parquet");
    write_groups(&t, Task::Aggregation, &g, kv.clone());
    let err = audit_fails(&[t.to_str().unwrap(), "--replay"]);
    assert!(err.contains("row group 1, row 33"), "{err}");
    assert!(
        err.contains("column `s_robot_2`: recorded 0.25, re-simulated"),
        "{err}"
    );
    // The last positions: the recorded fitness no longer matches.
    let mut g = groups.clone();
    g[0] = with_f32(&groups[0], "y", |v| {
        let n = v.len();
        v[n - 1] = 1.5;
        v[n - 2] = 1.5;
    });
    let t = d.path("fitness.parquet");
    write_groups(&t, Task::Aggregation, &g, kv);
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(
        err.contains("row group 0, column `swarmtrace.fitness`: recorded fitness"),
        "{err}"
    );
}

#[test]
fn a_changed_energy_is_found() {
    let d = Tmp::new("energy");
    let src = d.path("src.parquet");
    simulate("resource-sharing", "random:4", "2", "300", &src);
    let (groups, kv) = read_groups(&src);
    let mut g = groups.clone();
    g[1] = with_f32(&groups[1], "energy", |v| v[121] -= 0.5);
    let t = d.path("e.parquet");
    write_groups(&t, Task::ResourceSharing, &g, kv);
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(err.contains("row group 1, row 121"), "{err}");
    assert!(err.contains("column `energy`"), "{err}");
}

#[test]
fn a_dropped_row_is_found() {
    let d = Tmp::new("drop");
    let src = d.path("src.parquet");
    simulate("aggregation", "random:3", "3", "100", &src);
    let (groups, kv) = read_groups(&src);
    // Row group 1 without its row 100: written as two batches into one row group.
    let kv: Vec<KeyValue> = kv.into_iter().filter(|k| k.key != "ARROW:schema").collect();
    let t = d.path("t.parquet");
    let props = writer_properties(Task::Aggregation, kv);
    let mut w =
        ArrowWriter::try_new(File::create(&t).unwrap(), groups[0].schema(), Some(props)).unwrap();
    for (i, g) in groups.iter().enumerate() {
        if i == 1 {
            w.write(&g.slice(0, 100)).unwrap();
            w.write(&g.slice(101, g.num_rows() - 101)).unwrap();
        } else {
            w.write(g).unwrap();
        }
        w.flush().unwrap();
    }
    w.close().unwrap();
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(
        err.contains("row group 1, row 100 (file row 800), column `robot`"),
        "{err}"
    );
    assert!(
        err.contains("699 rows, 100 steps × 7 robots = 700 expected"),
        "{err}"
    );
}

#[test]
fn a_shuffled_row_group_order_is_found() {
    let d = Tmp::new("shuffle");
    let src = d.path("src.parquet");
    simulate("aggregation", "random:3", "3", "100", &src);
    let (mut groups, kv) = read_groups(&src);
    groups.swap(0, 2);
    let t = d.path("t.parquet");
    write_groups(&t, Task::Aggregation, &groups, kv);
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(
        err.contains("row group 0, row 0 (file row 0), column `sim`: 2, expected 0"),
        "{err}"
    );
    assert!(
        err.contains("row group 2, row 0 (file row 1400), column `sim`: 0, expected 2"),
        "{err}"
    );
}

/// Rewrites the `genomes.parquet` of a generation with one weight of genome `id` changed.
fn tamper_genomes(path: &Path, id: u32) {
    let (groups, kv) = read_groups(path);
    let rb = &groups[0];
    let ids = rb.column(0).as_any().downcast_ref::<UInt32Array>().unwrap();
    let gs = rb.column(1).as_any().downcast_ref::<StringArray>().unwrap();
    let texts: Vec<String> = (0..rb.num_rows())
        .map(|i| {
            let t = gs.value(i).to_string();
            if ids.value(i) != id {
                return t;
            }
            let mut g: serde_json::Value = serde_json::from_str(&t).unwrap();
            let w = &mut g["links"][0]["weight"];
            *w = serde_json::json!(w.as_f64().unwrap() + 0.5);
            g.to_string()
        })
        .collect();
    let cols: Vec<ArrayRef> = vec![rb.column(0).clone(), Arc::new(StringArray::from(texts))];
    let out = RecordBatch::try_new(rb.schema(), cols).unwrap();
    let kv: Vec<KeyValue> = kv.into_iter().filter(|k| k.key != "ARROW:schema").collect();
    let props = WriterProperties::builder()
        .set_key_value_metadata(Some(kv))
        .build();
    let mut w =
        ArrowWriter::try_new(File::create(path).unwrap(), rb.schema(), Some(props)).unwrap();
    w.write(&out).unwrap();
    w.close().unwrap();
}

#[test]
fn a_changed_genome_is_found() {
    let d = Tmp::new("genome");
    // A simulate trace: the genome is in the file metadata.
    let src = d.path("src.parquet");
    simulate("aggregation", "random:3", "2", "100", &src);
    let (groups, kv) = read_groups(&src);
    let change = |rehash: bool| -> Vec<KeyValue> {
        kv.iter()
            .map(|k| {
                if k.key != swarmtrace::trace::META_KEY {
                    return k.clone();
                }
                let mut m: serde_json::Value =
                    serde_json::from_str(k.value.as_deref().unwrap()).unwrap();
                for l in m["genomes"][0]["links"].as_array_mut().unwrap() {
                    let w = l["weight"].as_f64().unwrap();
                    l["weight"] = serde_json::json!(w + 0.5);
                }
                if rehash {
                    let g: swarmtrace::controller::genome::Genome =
                        serde_json::from_value(m["genomes"][0].clone()).unwrap();
                    m["genome_hashes"][0] = serde_json::json!(g.hash());
                }
                KeyValue::new(k.key.clone(), m.to_string())
            })
            .collect()
    };
    let t = d.path("hash.parquet");
    write_groups(&t, Task::Aggregation, &groups, change(false));
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(
        err.contains("column `swarmtrace.trace.genomes[0]`: genome hashes to"),
        "{err}"
    );
    // Genome and hash changed together: the re-simulated rows differ.
    let t = d.path("rehash.parquet");
    write_groups(&t, Task::Aggregation, &groups, change(true));
    run_ok(&["audit", t.to_str().unwrap()], None);
    let err = audit_fails(&[t.to_str().unwrap(), "--replay"]);
    assert!(err.contains("row group 0, row"), "{err}");
    assert!(err.contains("re-simulated"), "{err}");

    // A run: the genome is in the generation's genomes.parquet.
    let exp = d.path("smoke");
    run_ok(
        &[
            "run",
            "pipelines/smoke.toml",
            "--out",
            exp.to_str().unwrap(),
            "--only",
            "treatment=Fit,run=0,task=aggregation",
        ],
        None,
    );
    let gen_dir = exp.join("aggregation/Fit/run-0/gen-0000");
    let trace = gen_dir.join("traces.parquet");
    let ids: Vec<u32> = {
        let r = swarmtrace::trace::TraceReader::open(&trace).unwrap();
        serde_json::from_value(r.metadata()["individuals"].clone()).unwrap()
    };
    tamper_genomes(&gen_dir.join("genomes.parquet"), ids[1]);
    let err = audit_fails(&[trace.to_str().unwrap()]);
    assert!(
        err.contains("genomes.parquet: row 1, column `genome`"),
        "{err}"
    );
    assert!(
        err.contains(&format!("genome {} hashes to", ids[1])),
        "{err}"
    );
}

#[test]
fn traces_of_the_paper_setting_pass_and_a_changed_held_reading_is_found() {
    // The paper pipelines' setting (5 Hz sensors, the authors' charging rule): the held
    // sensor readings and the charging flag are what the model says, with and without
    // --replay, for the smoke-paper run (with its evolved genomes) and simulate traces.
    let d = Tmp::new("paper");
    let exp = d.path("smoke-paper");
    run_ok(
        &[
            "run",
            "pipelines/smoke-paper.toml",
            "--out",
            exp.to_str().unwrap(),
            "--only",
            "treatment=Fit",
        ],
        None,
    );
    let o = run_ok(&["audit", exp.to_str().unwrap(), "--replay"], None);
    assert!(
        text(&o.stdout).contains("0 problem(s)"),
        "{}",
        text(&o.stdout)
    );
    let rs = d.path("rs.parquet");
    run_ok(
        &[
            "simulate",
            "--task",
            "resource-sharing",
            "--genome",
            "random:4",
            "--sims",
            "2",
            "--steps",
            "2500",
            "--seed",
            "5",
            "--setting",
            "pipelines/paper/resource-sharing.toml",
            "--out",
            rs.to_str().unwrap(),
        ],
        None,
    );
    let o = run_ok(&["audit", rs.to_str().unwrap(), "--replay"], None);
    assert!(
        text(&o.stdout).contains("0 problem(s)"),
        "{}",
        text(&o.stdout)
    );
    // Energy is held between refreshes: a held reading changed to the energy of its own
    // step (row 3 + 1·3: robot 0 at step 1, which holds step 0's reading) is found.
    let (groups, kv) = read_groups(&rs);
    let mut g = groups.clone();
    g[0] = with_f32(&groups[0], "s_energy", |v| v[3] = 0.9995);
    let t = d.path("held.parquet");
    write_groups(&t, Task::ResourceSharing, &g, kv);
    let err = audit_fails(&[t.to_str().unwrap()]);
    assert!(err.contains("s_energy"), "{err}");
}
