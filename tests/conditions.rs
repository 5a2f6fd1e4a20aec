//! Per-individual evaluation conditions (issue 31 item 1): `[evaluation] conditions =
//! "per-individual"` gives each individual its own seeded start poses, recorded in the
//! trace metadata; runs stay byte-identical at any thread count, the audit and `verify
//! --replay` check the seeds and re-simulate from them, a shared run keeps its metadata
//! as it was, and a bad value is refused with its key.

use std::path::Path;

use serde_json::Value;

use swarmtrace::evolve::{generation_condition, individual_condition};
use swarmtrace::model::task::Task;
use swarmtrace::trace::TraceReader;

use parquet::file::metadata::KeyValue;

mod common;
use common::traces::{read_groups, write_groups};
use common::{Tmp, run, run_fails, run_ok, tree_bytes};

fn pipeline(conditions: &str) -> String {
    format!(
        r#"name = "conditions-test"
seed = 5
runs = 1
traces = "all"

[tasks.resource-sharing]
generations = 2

[evaluation]
sims = 3
steps = 150
post_sims = 2
{conditions}

[neat]
population = 6

[treatments.Fit]
measure = "fitness"

[treatments.AS]
measure = "average-state"
windows = 2
"#
    )
}

fn evolve(p: &Path, treatment: &str, out: &Path, threads: Option<&str>) {
    run_ok(
        &[
            "evolve",
            "--pipeline",
            p.to_str().unwrap(),
            "--treatment",
            treatment,
            "--run",
            "0",
            "--out",
            out.to_str().unwrap(),
        ],
        threads,
    );
}

fn trace_meta(path: &Path) -> Value {
    TraceReader::open(path).unwrap().metadata().clone()
}

fn seeds(md: &Value) -> Vec<u64> {
    serde_json::from_value(md["condition_seeds"].clone()).unwrap()
}

#[test]
fn per_individual_conditions_are_seeded_recorded_and_thread_count_independent() {
    let dir = Tmp::new("conditions");
    let p = dir.path("p.toml");
    std::fs::write(&p, pipeline("conditions = \"per-individual\"")).unwrap();
    let a = dir.path("a");
    let b = dir.path("b");
    evolve(&p, "AS", &a, Some("1"));
    evolve(&p, "AS", &b, Some("2"));
    assert_eq!(tree_bytes(&a), tree_bytes(&b), "threads 1 and 2");

    for g in 0..2u32 {
        let md = trace_meta(&a.join(format!("gen-{g:04}/traces.parquet")));
        assert_eq!(md["conditions"], "per-individual");
        let ids: Vec<u32> = serde_json::from_value(md["individuals"].clone()).unwrap();
        let s = seeds(&md);
        assert_eq!(s.len(), ids.len() * 3, "one seed per row group");
        for (j, &seed) in s.iter().enumerate() {
            let (i, k) = (j / 3, (j % 3) as u32);
            assert_eq!(
                seed,
                individual_condition(5, Task::ResourceSharing, 0, g, k, ids[i])
            );
        }
        // Every individual has its own conditions, unlike the shared ones.
        let distinct: std::collections::BTreeSet<u64> = s.iter().copied().collect();
        assert_eq!(distinct.len(), s.len());
        assert!(
            !s.contains(&generation_condition(5, Task::ResourceSharing, 0, g, 0)),
            "per-individual seeds are not the shared family"
        );
        // The post-evaluation keeps its fixed, shared conditions.
        let post = trace_meta(&a.join(format!("gen-{g:04}/post-evaluation-traces.parquet")));
        assert!(post.get("conditions").is_none());
        assert_eq!(seeds(&post).len(), 2);
    }

    // The audit checks the recorded seeds, the start poses they give and, with --replay,
    // re-simulates every row group from its own seed.
    let out = run_ok(&["audit", "--replay", a.to_str().unwrap()], None);
    assert!(out.status.success());
    // `verify --replay` re-simulates sampled pairs of an experiment from their seeds.
    let exp = dir.path("exp");
    run_ok(
        &["run", p.to_str().unwrap(), "--out", exp.to_str().unwrap()],
        None,
    );
    run_ok(&["verify", exp.to_str().unwrap(), "--replay", "6"], None);

    // Not vacuous: a seed moved to another individual's slot is found.
    let trace = a.join("gen-0000/traces.parquet");
    let bad = dir.path("swapped.parquet");
    rewrite_seeds(&trace, &bad, |s| s.swap(0, 3));
    let o = run(&["audit", bad.to_str().unwrap()], None);
    assert_eq!(o.status.code(), Some(1), "{}", common::text(&o.stdout));
    let report = common::text(&o.stdout) + &common::text(&o.stderr);
    assert!(report.contains("condition_seeds"), "{report}");
}

/// A copy of a trace file with its condition seeds changed by `f` (the rows kept).
fn rewrite_seeds(from: &Path, to: &Path, f: impl Fn(&mut Vec<u64>)) {
    let (groups, kv) = read_groups(from);
    let kv = kv
        .into_iter()
        .map(|k| {
            if k.key == swarmtrace::trace::META_KEY {
                let mut md: Value = serde_json::from_str(k.value.as_deref().unwrap()).unwrap();
                let mut s = seeds(&md);
                f(&mut s);
                md["condition_seeds"] = serde_json::json!(s);
                KeyValue::new(k.key, md.to_string())
            } else {
                k
            }
        })
        .collect();
    write_groups(to, Task::ResourceSharing, &groups, kv);
}

#[test]
fn shared_conditions_keep_their_metadata_and_a_bad_value_names_its_key() {
    let dir = Tmp::new("conditions-shared");
    let implicit = dir.path("implicit.toml");
    std::fs::write(&implicit, pipeline("")).unwrap();
    let explicit = dir.path("explicit.toml");
    std::fs::write(&explicit, pipeline("conditions = \"shared\"")).unwrap();
    let a = dir.path("a");
    let b = dir.path("b");
    evolve(&implicit, "Fit", &a, None);
    evolve(&explicit, "Fit", &b, None);
    // `conditions = "shared"` is the default: the same run, byte for byte.
    assert_eq!(tree_bytes(&a), tree_bytes(&b));
    let md = trace_meta(&a.join("gen-0001/traces.parquet"));
    assert!(md.get("conditions").is_none());
    assert_eq!(
        seeds(&md),
        (0..3)
            .map(|k| generation_condition(5, Task::ResourceSharing, 0, 1, k))
            .collect::<Vec<_>>()
    );
    // Not vacuous: per-individual conditions give other fitness values.
    let per = dir.path("per.toml");
    std::fs::write(&per, pipeline("conditions = \"per-individual\"")).unwrap();
    let c = dir.path("c");
    evolve(&per, "Fit", &c, None);
    assert_ne!(
        std::fs::read(a.join("gen-0000/population.parquet")).unwrap(),
        std::fs::read(c.join("gen-0000/population.parquet")).unwrap()
    );

    let bad = dir.path("bad.toml");
    std::fs::write(&bad, pipeline("conditions = \"each\"")).unwrap();
    run_fails(
        &[
            "evolve",
            "--pipeline",
            bad.to_str().unwrap(),
            "--treatment",
            "Fit",
            "--run",
            "0",
            "--out",
            dir.path("d").to_str().unwrap(),
        ],
        &["bad.toml", "conditions"],
    );
}
