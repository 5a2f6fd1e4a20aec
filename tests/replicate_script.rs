//! `scripts/replicate.sh` end to end on a tiny pipeline: the run-index-major order, one
//! summary per run equal to `summarise` of the run, a second invocation that skips every
//! run, the `--status` table, pruning of summarised runs (and `REPLICATION_PRUNE=none`),
//! the free-space guard, and bad arguments.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{BIN, TINY_PIPELINE, Tmp, ok, root, run_ok, text};

/// Two treatments × two runs of the tiny pipeline, two generations each.
fn pipeline(dir: &Tmp) -> PathBuf {
    let text = TINY_PIPELINE
        .replace("runs = 1", "runs = 2")
        .replace("generations = 1", "generations = 2")
        + "[treatments.AS-10]\nmeasure = \"average-state\"\nwindows = 10\n";
    let p = dir.join("tiny.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn script(dir: &Tmp, pipeline: &Path, env: &[(&str, &str)], args: &[&str]) -> Output {
    let mut c = Command::new("bash");
    c.arg(root().join("scripts/replicate.sh"))
        .args(args)
        .env("SWARMTRACE_BIN", BIN)
        .env("REPLICATION_PIPELINES", pipeline)
        .env("REPLICATION_DATA", dir.join("data"))
        .env("REPLICATION_OUT", dir.join("out"))
        .env("REPLICATION_REPORT", "none")
        .env_remove("REPLICATION_PRUNE")
        .env_remove("REPLICATION_MIN_FREE_MB");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// The `gen-*/<name>` files under `dir`.
fn gen_files(dir: &Path, name: &str) -> usize {
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().starts_with("gen-") && p.join(name).exists() {
            n += 1;
        }
    }
    n
}

const ORDER: [(&str, u32); 4] = [("SC", 0), ("AS-10", 0), ("SC", 1), ("AS-10", 1)];

#[test]
fn runs_in_order_summarises_prunes_and_skips_what_exists() {
    let dir = Tmp::new("replicate-script");
    let p = pipeline(&dir);
    let plan = ok(&script(&dir, &p, &[], &["--dry-run"]));
    let lines: Vec<&str> = plan.lines().skip(1).collect();
    assert_eq!(lines.len(), 4, "{plan}");
    for (line, (t, r)) in lines.iter().zip(ORDER) {
        assert!(
            line.contains(" run ") && line.ends_with(&format!("treatment={t},run={r}")),
            "{line}"
        );
    }
    assert!(plan.starts_with("0 of 4 runs summarised"), "{plan}");
    // The estimate comes from a rate measured now (issue 33 item 3), not the defaults:
    // with no run directory yet, from generation 0 alone.
    let first = plan.lines().next().unwrap();
    assert!(
        first.contains("aggregation: measured now")
            && first.contains("2 generations x generation 0")
            && !first.contains("default"),
        "{first}"
    );

    let out = ok(&script(&dir, &p, &[], &[]));
    let next: Vec<&str> = out.lines().filter(|l| l.starts_with("== ")).collect();
    assert_eq!(next.len(), 5, "{out}");
    for (i, (line, (t, r))) in next.iter().zip(ORDER).enumerate() {
        assert!(
            line.starts_with(&format!("== {i} of 4 runs summarised")),
            "{line}"
        );
        assert!(
            line.ends_with(&format!("next: aggregation {t} run {r}")),
            "{line}"
        );
    }
    assert!(next[4].starts_with("== all 4 runs summarised"), "{out}");

    for (t, r) in ORDER {
        let summary = dir.join(&format!("data/aggregation/{t}/run-{r}.parquet"));
        let rd = dir.join(&format!("out/aggregation/aggregation/{t}/run-{r}"));
        // The summary is `summarise` of the run (run before the pruning: the summary
        // does not read what is pruned, so summarising the pruned run gives it again).
        let again = dir.join(&format!("again-{t}-{r}.parquet"));
        run_ok(
            &[
                "summarise",
                rd.to_str().unwrap(),
                "--out",
                again.to_str().unwrap(),
            ],
            None,
        );
        assert_eq!(
            std::fs::read(&summary).unwrap(),
            std::fs::read(&again).unwrap(),
            "{t} run {r}"
        );
        // Pruned: no post-evaluation traces or distances; genomes and state kept.
        assert_eq!(
            gen_files(&rd, "post-evaluation-traces.parquet"),
            0,
            "{t} {r}"
        );
        assert_eq!(gen_files(&rd, "distances.parquet"), 0, "{t} {r}");
        assert_eq!(gen_files(&rd, "genomes.parquet"), 2, "{t} {r}");
        assert!(rd.join("state.json").exists());
    }

    // A second invocation skips every run and changes no summary.
    let before = std::fs::read(dir.join("data/aggregation/SC/run-0.parquet")).unwrap();
    let out = ok(&script(&dir, &p, &[], &[]));
    assert_eq!(
        out.trim(),
        "== all 4 runs summarised in ".to_string()
            + dir.join("data").to_str().unwrap()
            + "/ (4 present)"
    );
    assert_eq!(
        before,
        std::fs::read(dir.join("data/aggregation/SC/run-0.parquet")).unwrap()
    );
    let status = ok(&script(&dir, &p, &[], &["--status"]));
    assert!(
        status.contains("| aggregation | 2/2 | 2/2 | 4/4 |"),
        "{status}"
    );
    assert!(status.contains("4 of 4 runs summarised"), "{status}");
    // With a summary missing and run directories in place, the estimate also times a
    // late generation of one of them (`bench evolve --from`).
    let moved = dir.join("sc-1.parquet");
    std::fs::rename(dir.join("data/aggregation/SC/run-1.parquet"), &moved).unwrap();
    let plan = ok(&script(&dir, &p, &[], &["--dry-run"]));
    let first = plan.lines().next().unwrap();
    assert!(
        first.starts_with("3 of 4 runs summarised")
            && first.contains("2 generations x the mean of generation 0")
            && first.contains("and a late one"),
        "{first}"
    );
    std::fs::rename(&moved, dir.join("data/aggregation/SC/run-1.parquet")).unwrap();
}

#[test]
fn prune_none_keeps_the_traces_and_prune_mode_prunes_them_later() {
    let dir = Tmp::new("replicate-keep");
    let p = pipeline(&dir);
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("runs = 2", "runs = 1");
    std::fs::write(&p, text).unwrap();
    ok(&script(&dir, &p, &[("REPLICATION_PRUNE", "none")], &[]));
    let sc = dir.join("out/aggregation/aggregation/SC/run-0");
    let as10 = dir.join("out/aggregation/aggregation/AS-10/run-0");
    assert_eq!(gen_files(&sc, "post-evaluation-traces.parquet"), 2);
    assert_eq!(gen_files(&as10, "distances.parquet"), 2);
    // A run without a summary is not pruned.
    std::fs::remove_file(dir.join("data/aggregation/AS-10/run-0.parquet")).unwrap();
    let out = ok(&script(&dir, &p, &[], &["--prune"]));
    assert!(
        out.starts_with("pruned the directories of 1 summarised run(s)"),
        "{out}"
    );
    assert_eq!(gen_files(&sc, "post-evaluation-traces.parquet"), 0);
    assert_eq!(gen_files(&as10, "distances.parquet"), 2);
    assert_eq!(gen_files(&as10, "post-evaluation-traces.parquet"), 2);
}

#[test]
fn too_little_free_space_stops_before_a_run_and_bad_arguments_exit_2() {
    let dir = Tmp::new("replicate-guard");
    let p = pipeline(&dir);
    let o = script(&dir, &p, &[("REPLICATION_MIN_FREE_MB", "999999999")], &[]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    let e = text(&o.stderr);
    assert!(
        e.contains("MB free, under REPLICATION_MIN_FREE_MB=999999999") && e.contains("out"),
        "{e}"
    );
    assert!(!dir.join("out/aggregation").exists(), "no run was started");
    assert!(!dir.join("data/aggregation").exists());
    for (env, args, needle) in [
        (
            vec![("REPLICATION_PRUNE", "all")],
            vec![],
            "REPLICATION_PRUNE=all",
        ),
        (
            vec![("REPLICATION_MIN_FREE_MB", "lots")],
            vec![],
            "REPLICATION_MIN_FREE_MB=lots",
        ),
        (vec![], vec!["--bogus"], "usage"),
    ] {
        let o = script(&dir, &p, &env, &args);
        assert_eq!(o.status.code(), Some(2), "{needle}");
        assert!(
            text(&o.stderr).contains(needle),
            "{needle}: {}",
            text(&o.stderr)
        );
    }
    let missing = dir.join("missing.toml");
    let o = script(&dir, &missing, &[], &["--dry-run"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("missing.toml: no such pipeline"));
}
