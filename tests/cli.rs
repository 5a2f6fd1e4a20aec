//! Issue 13 item 4: the command line's conventions, end to end with the binary: exit status
//! 0 / 1 (a check found problems) / 2 (an error), value enums that list their values,
//! `--json` reports, the global `-j` (same bytes for any count) and `-q` (nothing printed
//! on success), the old command names, an example in every long help, and `run`'s progress
//! lines off a terminal.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;

use common::{Tmp, exit2, ok, swarmtrace, tree_bytes};

fn st(args: &[&str]) -> Output {
    swarmtrace(args, "2")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The stderr of a check that ran and found problems: exit status 1, no panic.
fn exit1(o: &Output) -> String {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "expected exit 1: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}\n{}", stdout(o), stderr(o)))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small aggregation trace: 2 simulations of 60 steps.
fn simulate(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "simulate",
        "--task",
        "aggregation",
        "--genome",
        "random:1",
        "--sims",
        "2",
        "--seed",
        "3",
        "--steps",
        "60",
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    st(&args)
}

const ONE_RUN: &str = "task=aggregation,treatment=SC,run=0";

/// One smoke run (aggregation, SC, run 0) into `dir`, with `extra` flags before `run`.
fn run_one(dir: &Path, global: &[&str], extra: &[&str]) -> Output {
    let mut args: Vec<&str> = global.to_vec();
    args.extend([
        "run",
        "pipelines/smoke.toml",
        "--out",
        s(dir),
        "--only",
        ONE_RUN,
    ]);
    args.extend_from_slice(extra);
    st(&args)
}

/// Every file under `dir` (relative path → bytes), except the stage log (which records
/// what each invocation did) and the lock.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut t = tree_bytes(dir);
    t.retain(|f, _| !f.ends_with("stage-log.jsonl") && !f.ends_with(".lock"));
    t
}

#[test]
fn audit_exits_0_when_clean_1_on_problems_and_2_on_errors() {
    let t = Tmp::new("cli-audit");
    let good = t.join("good.parquet");
    ok(&simulate(&good, &[]));
    ok(&st(&["audit", s(&good)]));
    // A cut trace is a problem the audit finds, not an error of the command.
    let bytes = std::fs::read(&good).unwrap();
    let cut = t.join("cut.parquet");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = exit1(&st(&["audit", s(&cut)]));
    assert!(e.contains("AUDIT FAILURE"), "{e}");
    assert!(e.contains("audit failed"), "{e}");
    assert!(!e.lines().any(|l| l.starts_with("error:")), "{e}");
    // Its JSON report says so too, with the same status.
    let o = st(&["audit", s(&cut), "--json"]);
    exit1(&o);
    let j = json(&o);
    assert_eq!(j["ok"], false);
    assert!(!j["files"][0]["findings"].as_array().unwrap().is_empty());
    // A path that does not exist is an error.
    let e = exit2(&st(&["audit", s(&t.join("absent"))]));
    assert!(e.starts_with("error:"), "{e}");
}

#[test]
fn verify_exits_0_when_clean_1_on_a_mismatch_and_2_on_errors() {
    let t = Tmp::new("cli-verify");
    let e = t.join("e");
    ok(&run_one(&e, &[], &[]));
    ok(&st(&["verify", s(&e)]));
    let o = st(&["verify", s(&e), "--replay", "2", "--json"]);
    ok(&o);
    let j = json(&o);
    assert_eq!(j["ok"], true);
    assert!(j["artefacts"].as_u64().unwrap() > 10, "{j}");
    assert_eq!(j["mismatches"].as_array().unwrap().len(), 0);
    let reps = j["replays"].as_array().unwrap();
    assert_eq!(reps.len(), 2, "{j}");
    for r in reps {
        assert!(r["problem"].is_null(), "{r}");
        for k in ["path", "row_group", "individual", "sim"] {
            assert!(!r[k].is_null(), "{k} missing: {r}");
        }
    }
    // A flipped byte in an artefact: exit 1, named on stderr and in the JSON.
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(e.join("manifest.json")).unwrap()).unwrap();
    let rel = m["artefacts"][0]["path"].as_str().unwrap().to_string();
    let p = e.join(&rel);
    let mut bytes = std::fs::read(&p).unwrap();
    let i = bytes.len() / 2;
    bytes[i] ^= 1;
    std::fs::write(&p, &bytes).unwrap();
    let err = exit1(&st(&["verify", s(&e)]));
    assert!(err.contains(&format!("MISMATCH {rel}")), "{err}");
    let o = st(&["verify", s(&e), "--json"]);
    exit1(&o);
    let j = json(&o);
    assert_eq!(j["ok"], false);
    assert_eq!(j["mismatches"][0]["path"], rel.as_str());
    // No manifest at all: an error.
    let empty = t.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = exit2(&st(&["verify", s(&empty)]));
    assert!(err.contains("no experiment manifest"), "{err}");
}

#[test]
fn json_reports_of_simulate_run_and_audit_parse_with_their_key_fields() {
    let t = Tmp::new("cli-json");
    let trace = t.join("a.parquet");
    let o = simulate(&trace, &["--json"]);
    ok(&o);
    let j = json(&o);
    assert_eq!(j["task"], "aggregation");
    assert_eq!(j["genome"], "random:1");
    assert_eq!(j["sims"], 2);
    assert_eq!(j["fitness"].as_array().unwrap().len(), 2);
    assert!(j["harmonic_mean"].as_f64().unwrap() > 0.0);
    assert_eq!(j["rows"], 2 * 60 * 7);
    assert!(j["bytes"].as_u64().unwrap() > 0);
    assert_eq!(j["out"], s(&trace));

    let o = st(&["audit", s(&trace), "--json"]);
    ok(&o);
    let j = json(&o);
    assert_eq!(j["ok"], true);
    assert_eq!(j["robot_steps"], 2 * 60 * 7);
    assert_eq!(j["files"][0]["row_groups"], 2);

    let e = t.join("e");
    for (computed, action) in [(1, "ran"), (0, "skipped")] {
        let o = run_one(&e, &[], &["--json"]);
        ok(&o);
        let j = json(&o);
        assert_eq!(j["computed"], computed, "{j}");
        assert_eq!(j["runs"][0]["run"], "aggregation/SC/run-0");
        assert_eq!(j["runs"][0]["action"], action);
        assert_eq!(j["dir"], s(&e));
        assert!(j["report"].as_str().unwrap().ends_with("index.html"));
        assert!(!j["incomplete"].as_array().unwrap().is_empty());
    }
}

#[test]
fn bad_values_of_enumerated_flags_exit_2_listing_the_possible_ones() {
    let t = Tmp::new("cli-enums");
    let out = t.join("x.parquet");
    let cases: [(Vec<&str>, &str); 6] = [
        (
            vec![
                "simulate",
                "--task",
                "foraging",
                "--genome",
                "random:1",
                "--out",
                s(&out),
            ],
            "aggregation, resource-sharing",
        ),
        (
            vec![
                "characterise",
                "--traces",
                "t",
                "--measure",
                "novel",
                "--out",
                s(&out),
            ],
            "state-count, average-state, domain, smoothed-state-count, hamming",
        ),
        (
            vec![
                "characterise",
                "--traces",
                "t",
                "--measure",
                "state-count",
                "--filter-stage",
                "later",
                "--out",
                s(&out),
            ],
            "merged, per-sim",
        ),
        (
            vec!["export", "genome", "g.json", "--format", "svg"],
            "json, dot",
        ),
        (vec!["bench", "sim", "--genome", "huge"], "initial, grown"),
        (
            vec![
                "evolve",
                "--pipeline",
                "pipelines/smoke.toml",
                "--task",
                "foraging",
                "--treatment",
                "SC",
                "--run",
                "0",
                "--out",
                s(&out),
            ],
            "aggregation, resource-sharing",
        ),
    ];
    for (args, values) in cases {
        let e = exit2(&st(&args));
        assert!(e.contains("invalid value"), "{args:?}: {e}");
        assert!(
            e.contains(&format!("[possible values: {values}]")),
            "{args:?}: {e}"
        );
    }
    assert!(!out.exists());
    // --help lists them too.
    let h = stdout(&st(&["simulate", "--help"]));
    assert!(
        h.contains("[possible values: aggregation, resource-sharing]"),
        "{h}"
    );
    // An unknown command or flag is an error too.
    exit2(&st(&["simulat"]));
    exit2(&st(&["audit", "--colour"]));
}

#[test]
fn old_command_names_still_work_and_say_the_new_one() {
    let t = Tmp::new("cli-aliases");
    let trace = t.join("a.parquet");
    ok(&simulate(&trace, &[]));
    let (old, new) = (t.join("old.mcap"), t.join("new.mcap"));
    let o = st(&["export-mcap", s(&trace), "--sim", "1", "--out", s(&old)]);
    ok(&o);
    assert!(
        stderr(&o).contains("`swarmtrace export mcap`"),
        "{}",
        stderr(&o)
    );
    ok(&st(&[
        "export",
        "mcap",
        s(&trace),
        "--sim",
        "1",
        "--out",
        s(&new),
    ]));
    assert_eq!(std::fs::read(&old).unwrap(), std::fs::read(&new).unwrap());

    let e = t.join("e");
    ok(&run_one(&e, &[], &[]));
    let champion = e.join("aggregation/SC/run-0/gen-0002/champion.json");
    let old = st(&["genome", "export", s(&champion), "--format", "dot"]);
    let new = st(&["export", "genome", s(&champion), "--format", "dot"]);
    ok(&old);
    ok(&new);
    assert!(stdout(&new).starts_with("digraph genome {"));
    assert_eq!(old.stdout, new.stdout);
    assert!(stderr(&old).contains("`swarmtrace export genome`"));

    // The benchmarks, tiny, under their old and new names.
    let benches: [(&[&str], &[&str]); 4] = [
        (
            &["bench-audit"],
            &[
                "bench", "audit", "--sims", "1", "--steps", "20", "--repeat", "1",
            ],
        ),
        (
            &["bench-evolve"],
            &[
                "bench",
                "evolve",
                "--population",
                "10",
                "--sims",
                "1",
                "--steps",
                "20",
            ],
        ),
        (
            &["bench-characterise"],
            &[
                "bench",
                "characterise",
                "--individuals",
                "2",
                "--sims",
                "1",
                "--steps",
                "100",
                "--reps",
                "1",
                "--population",
                "10",
                "--archive",
                "10",
                "--task",
                "aggregation",
            ],
        ),
        (
            &["bench"],
            &[
                "bench",
                "sim",
                "--sims",
                "1",
                "--steps",
                "20",
                "--repeat",
                "1",
                "--no-parquet",
                "--task",
                "aggregation",
                "--genome",
                "initial",
            ],
        ),
    ];
    for (old, new) in benches {
        let o = st(new);
        ok(&o);
        assert!(!stdout(&o).is_empty(), "{new:?} printed no figures");
        // The old name takes the same flags (those after the new name's words).
        let mut args = old.to_vec();
        args.extend_from_slice(&new[2..]);
        let o = st(&args);
        ok(&o);
        assert!(
            stderr(&o).contains("note: `swarmtrace "),
            "{args:?}: {}",
            stderr(&o)
        );
        assert!(!stdout(&o).is_empty());
    }
}

#[test]
fn artefacts_are_byte_identical_for_one_and_two_threads() {
    let t = Tmp::new("cli-threads");
    let mut snaps = Vec::new();
    for j in ["1", "2"] {
        let d = t.join(&format!("j{j}"));
        std::fs::create_dir_all(&d).unwrap();
        let trace = d.join("a.parquet");
        // The tests' RAYON_NUM_THREADS is 2: -j must win over it.
        ok(&st(&[
            "-j",
            j,
            "simulate",
            "--task",
            "resource-sharing",
            "--genome",
            "random:4",
            "--sims",
            "6",
            "--steps",
            "80",
            "--out",
            s(&trace),
        ]));
        let chars = d.join("c.parquet");
        ok(&st(&[
            "characterise",
            "-j",
            j,
            "--traces",
            s(&trace),
            "--measure",
            "average-state",
            "--windows",
            "4",
            "--out",
            s(&chars),
        ]));
        let dist = d.join("d.parquet");
        ok(&st(&[
            "-j",
            j,
            "distances",
            "--chars",
            s(&chars),
            "--out",
            s(&dist),
        ]));
        let e = d.join("e");
        ok(&run_one(&e, &["-j", j], &[]));
        snaps.push(snapshot(&d));
    }
    assert_eq!(
        snaps[0].keys().collect::<Vec<_>>(),
        snaps[1].keys().collect::<Vec<_>>()
    );
    for (k, v) in &snaps[0] {
        assert!(v == &snaps[1][k], "{k} differs between -j 1 and -j 2");
    }
    assert!(snaps[0].len() > 20, "{:?}", snaps[0].keys());
}

#[test]
fn quiet_prints_nothing_for_a_successful_command() {
    let t = Tmp::new("cli-quiet");
    let trace = t.join("a.parquet");
    let chars = t.join("c.parquet");
    let e = t.join("e");
    let commands: Vec<Vec<&str>> = vec![
        vec![
            "-q",
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "2",
            "--steps",
            "40",
            "--out",
            s(&trace),
        ],
        vec!["audit", "-q", s(&trace)],
        vec![
            "characterise",
            "--traces",
            s(&trace),
            "--measure",
            "domain",
            "--out",
            s(&chars),
            "--quiet",
        ],
        vec![
            "-q",
            "run",
            "pipelines/smoke.toml",
            "--out",
            s(&e),
            "--only",
            ONE_RUN,
        ],
        vec!["-q", "verify", s(&e), "--replay", "1"],
        vec!["-q", "report", s(&e)],
    ];
    for args in &commands {
        let o = st(args);
        ok(&o);
        assert!(
            o.stdout.is_empty() && o.stderr.is_empty(),
            "{args:?} printed:\n{}\n{}",
            stdout(&o),
            stderr(&o)
        );
    }
    // What was asked for still prints: a --json report.
    let o = st(&["-q", "audit", s(&trace), "--json"]);
    ok(&o);
    assert_eq!(json(&o)["ok"], true);
    assert!(o.stderr.is_empty());
    // And the problems of a failed check still go to stderr.
    let bytes = std::fs::read(&trace).unwrap();
    std::fs::write(&trace, &bytes[..bytes.len() / 2]).unwrap();
    let o = st(&["-q", "audit", s(&trace)]);
    assert!(exit1(&o).contains("AUDIT FAILURE"));
    assert!(o.stdout.is_empty());
}

#[test]
fn run_off_a_terminal_prints_a_line_per_run_and_per_generation() {
    let t = Tmp::new("cli-progress");
    let e = t.join("e");
    let o = run_one(&e, &[], &[]);
    ok(&o);
    let err = stderr(&o);
    assert!(
        err.contains("run 1 of 1: aggregation/SC/run-0 starting"),
        "{err}"
    );
    assert_eq!(
        err.matches("aggregation SC run 0: gen ").count(),
        3,
        "{err}"
    );
    assert!(
        err.contains("run 1 of 1: aggregation/SC/run-0 ran, 3 generation(s)"),
        "{err}"
    );
    let o = run_one(&e, &[], &[]);
    ok(&o);
    let err = stderr(&o);
    assert!(
        err.contains("run 1 of 1: aggregation/SC/run-0 complete, skipped"),
        "{err}"
    );
    assert!(!err.contains(": gen "), "{err}");
}

#[test]
fn every_command_has_an_example_in_its_long_help() {
    let top = stdout(&st(&["--help"]));
    assert!(top.contains("Exit status: 0 success; 1 a check"), "{top}");
    let commands: &[&[&str]] = &[
        &["simulate"],
        &["characterise"],
        &["distances"],
        &["compare"],
        &["evolve"],
        &["run"],
        &["slurm"],
        &["recharacterise"],
        &["audit"],
        &["verify"],
        &["summarise"],
        &["report"],
        &["explore"],
        &["export"],
        &["export", "mcap"],
        &["export", "genome"],
        &["bench"],
        &["bench", "sim"],
        &["bench", "characterise"],
        &["bench", "evolve"],
        &["bench", "audit"],
        &["bench", "explore"],
    ];
    // The commands in pipeline order, as --help lists them.
    let listed: Vec<&str> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    let top_level: Vec<&str> = commands
        .iter()
        .filter(|c| c.len() == 1)
        .map(|c| c[0])
        .collect();
    assert_eq!(listed, top_level, "{top}");
    for c in commands {
        let mut args = c.to_vec();
        args.push("--help");
        let o = st(&args);
        ok(&o);
        let h = stdout(&o);
        assert!(h.contains("Example"), "{c:?} --help has no example:\n{h}");
        let words = c.join(" ");
        assert!(
            h.contains(&format!("swarmtrace {words}"))
                || h.contains(&format!("swarmtrace -j 2 {words}")),
            "{c:?}: the example does not run the command:\n{h}"
        );
    }
}
