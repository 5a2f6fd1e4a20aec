//! Issue 16: what `audit` finds, with and without `--replay`, when one in-range value of
//! one column of a trace is changed (the file metadata kept), for every column of a trace of
//! each task in the default and the paper setting; and that untouched traces of several
//! genomes, grown ones included, pass. The matrix is the one shown in `docs/audit.md`.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, RecordBatch};
use swarmtrace::audit::{AuditOptions, audit_file};
use swarmtrace::controller::genome::Genome;
use swarmtrace::model::setting::Setting;
use swarmtrace::model::task::Task;
use swarmtrace::sim::simulate::{SimulateConfig, run};

mod common;
use common::Tmp;
use common::traces::{read_groups, write_groups};

/// The setting of a pipeline file (its `[sensors]`, `[network]`, `[station]` and
/// `[placement]` tables).
fn pipeline_setting(rel: &str) -> Setting {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    let v: toml::Table = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut t = toml::Table::new();
    for key in ["sensors", "network", "station", "placement"] {
        if let Some(x) = v.get(key) {
            t.insert(key.into(), x.clone());
        }
    }
    toml::Value::Table(t).try_into().unwrap()
}

fn simulate(task: Task, setting: Setting, genome: Genome, sims: u32, steps: u32, out: &Path) {
    let cfg = SimulateConfig {
        task,
        genome,
        genome_spec: "test".into(),
        sims,
        seed: 5,
        steps,
        setting,
    };
    run(&cfg, out).unwrap();
}

fn f32s<'a>(rb: &'a RecordBatch, name: &str) -> &'a [f32] {
    let i = rb.schema().index_of(name).unwrap();
    let a = rb.column(i).as_any().downcast_ref::<Float32Array>();
    a.unwrap().values()
}

fn alive(rb: &RecordBatch) -> Vec<bool> {
    let i = rb.schema().index_of("alive").unwrap();
    let a = rb.column(i).as_any().downcast_ref::<BooleanArray>();
    a.unwrap().values().iter().collect()
}

/// The row changed: robot `i` at a step `t` (a multiple of 10, so a sensor refresh in
/// every setting) at which it is alive, not halted and moves freely to step t + 1.
fn moving_row(rb: &RecordBatch, n: usize) -> Option<usize> {
    let (x, halt, al) = (f32s(rb, "x"), f32s(rb, "e_halt"), alive(rb));
    let (left, right) = (f32s(rb, "e_left"), f32s(rb, "e_right"));
    (100..x.len() / n - 1)
        .step_by(10)
        .flat_map(|t| (0..n).map(move |i| t * n + i))
        .find(|&r| {
            al[r + n]
                && halt[r] < 0.4
                && (left[r] - right[r]).abs() > 0.1
                && (left[r] + right[r] - 1.0).abs() > 0.2
                && x[r] != x[r + n]
        })
}

/// One in-range change of column `name` at row `r`: the old and new values as text.
fn change(rb: &RecordBatch, name: &str, r: usize) -> (RecordBatch, String, String) {
    let i = rb.schema().index_of(name).unwrap();
    let mut cols: Vec<ArrayRef> = rb.columns().to_vec();
    let (from, to) = if name == "alive" {
        let mut v = alive(rb);
        v[r] = !v[r];
        cols[i] = Arc::new(BooleanArray::from(v.clone()));
        (format!("{}", !v[r]), format!("{}", v[r]))
    } else {
        let mut v = f32s(rb, name).to_vec();
        let old = v[r];
        v[r] = match name {
            "x" | "y" => old + if old > 1.5 { -0.01 } else { 0.01 },
            "heading" => (old + 0.1) % std::f32::consts::TAU,
            "energy" => old - 10.0,
            "e_halt" | "s_on_station" => 1.0 - old,
            _ if old < 0.5 => old + 0.25,
            _ => old - 0.25,
        };
        let new = v[r];
        cols[i] = Arc::new(Float32Array::from(v));
        (format!("{old}"), format!("{new}"))
    };
    (RecordBatch::try_new(rb.schema(), cols).unwrap(), from, to)
}

/// Where the findings of an audit are: `—` for none, else the columns they name (first
/// finding's first).
fn found(path: &Path, replay: bool) -> String {
    let opts = AuditOptions {
        replay,
        max_findings: 50,
    };
    let r = audit_file(path, &opts);
    let mut cols: Vec<String> = Vec::new();
    for f in &r.findings {
        let c = f.column.clone().unwrap_or_else(|| "file".into());
        if !cols.contains(&c) {
            cols.push(c);
        }
    }
    if cols.is_empty() {
        "—".into()
    } else {
        cols.iter()
            .map(|c| format!("`{c}`"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// The matrix of one trace as Markdown table rows, and the columns whose change the audit
/// without `--replay` misses.
fn matrix(task: Task, setting: Setting, label: &str, dir: &Path) -> (String, Vec<String>) {
    let src = dir.join(format!("{label}.parquet"));
    // The first random genome (from seed 4) with a robot moving freely.
    let (groups, kv, r) = (4..40)
        .find_map(|seed| {
            simulate(task, setting, Genome::random(task, seed), 1, 300, &src);
            let (groups, kv) = read_groups(&src);
            moving_row(&groups[0], task.robots()).map(|r| (groups, kv, r))
        })
        .expect("a genome with a moving robot");
    assert_eq!(found(&src, true), "—", "{label}: the untouched trace");
    let rb = &groups[0];
    let names: Vec<String> = rb
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .filter(|n| !["individual", "sim", "step", "robot"].contains(&n.as_str()))
        .collect();
    let mut out = format!(
        "| {label}: column changed at row {r} (robot {}, step {}) | from → to | found without `--replay` (columns named) | with `--replay` |\n|---|---|---|---|\n",
        r % task.robots(),
        r / task.robots()
    );
    let mut missed = Vec::new();
    let t = dir.join(format!("{label}-changed.parquet"));
    for name in &names {
        let (g, from, to) = change(rb, name, r);
        write_groups(&t, task, &[g], kv.clone());
        let (plain, replay) = (found(&t, false), found(&t, true));
        assert_ne!(
            replay, "—",
            "{label}: {name} changed, --replay finds nothing"
        );
        if plain == "—" {
            missed.push(name.clone());
        }
        out += &format!("| `{name}` | {from} → {to} | {plain} | {replay} |\n");
    }
    (out, missed)
}

#[test]
fn every_single_changed_value_is_found_without_the_genome() {
    let d = Tmp::new("matrix");
    let mut doc = String::new();
    for task in Task::ALL {
        for (label, setting) in [
            ("default", Setting::default()),
            (
                "paper",
                pipeline_setting(&format!("pipelines/paper/{}.toml", task.name())),
            ),
        ] {
            let label = format!("{} {label}", task.name());
            let (table, missed) = matrix(task, setting, &label, &d.0);
            println!("{table}");
            // Every column is caught without the genome at a row where the robot moves
            // freely (so an effector change changes the motion).
            assert!(missed.is_empty(), "{label}: missed {missed:?}\n{table}");
            doc += &table;
            doc += "\n";
        }
    }
    let md = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/audit.md"))
        .unwrap();
    assert!(
        md.contains(doc.trim()),
        "docs/audit.md does not show the current matrix; it is:\n\n{doc}"
    );
}

#[test]
fn untouched_traces_of_several_genomes_and_settings_pass() {
    let d = Tmp::new("clean");
    for task in Task::ALL {
        let paper = pipeline_setting(&format!("pipelines/paper/{}.toml", task.name()));
        for setting in [Setting::default(), paper] {
            let genomes = [
                Genome::random(task, 1),
                Genome::random(task, 2),
                swarmtrace::bench::sim::grown_genome(task, 1, 10, 2),
                swarmtrace::bench::sim::grown_genome(task, 3, 10, 3),
            ];
            for (k, g) in genomes.into_iter().enumerate() {
                let p = d.0.join(format!("{}-{k}.parquet", task.name()));
                simulate(task, setting, g, 2, 2500, &p);
                let r = audit_file(&p, &AuditOptions::default());
                assert!(
                    r.ok(),
                    "{} genome {k} {setting:?}: {:?}",
                    task.name(),
                    r.findings
                );
            }
        }
    }
}
