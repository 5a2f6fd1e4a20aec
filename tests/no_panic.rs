//! No panic on any argument (issue 14 item 4): every subcommand's options that take a value
//! (read from its `--help`, so a new option is walked without editing this file) are set in
//! turn to 0, 1, u32::MAX and u64::MAX on a small valid invocation; each run must exit 0, 1
//! or 2 and print no panic. Huge values fail fast on the size bounds (issue 14 item 3), so
//! the walk takes seconds. Also: pipeline files with each size key at 0 and at u32::MAX.

mod common;

use std::path::Path;
use std::process::Command;

use common::{BIN, TINY_PIPELINE, Tmp, exit2, ok, swarmtrace};

const VALUES: [&str; 4] = ["0", "1", "4294967295", "18446744073709551615"];

/// Runs the binary in `dir` with a 120 s watchdog; returns (exit code, stderr).
fn run_in(dir: &Path, args: &[String]) -> (Option<i32>, String) {
    let o = common::run_within(dir, args, 120);
    (o.status.code(), common::text(&o.stderr))
}

/// The options of `cmd` that take a value, from its `--help` (`--name <VALUE>` or
/// `-x, --name <VALUE>`).
fn value_options(dir: &Path, cmd: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = cmd.iter().map(|s| s.to_string()).collect();
    args.push("--help".into());
    let o = Command::new(BIN)
        .args(&args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{args:?}");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut v = Vec::new();
    for line in text.lines() {
        let l = line.trim_start();
        let l = l.strip_prefix("-j, ").unwrap_or(l);
        let Some(rest) = l.strip_prefix("--") else {
            continue;
        };
        let mut parts = rest.split_whitespace();
        let name = parts.next().unwrap();
        if parts.next().is_some_and(|p| p.starts_with('<')) {
            v.push(format!("--{name}"));
        }
    }
    v
}

/// The subcommands listed under `Commands:` in the help of `cmd`.
fn subcommands(dir: &Path, cmd: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = cmd.iter().map(|s| s.to_string()).collect();
    args.push("--help".into());
    let o = Command::new(BIN)
        .args(&args)
        .current_dir(dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let Some(section) = text.split("Commands:\n").nth(1) else {
        return Vec::new();
    };
    section
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != "help")
        .map(str::to_string)
        .collect()
}

/// A small valid invocation of each leaf command (`OUT` is replaced by a fresh name).
fn base(cmd: &str) -> Vec<&'static str> {
    let run = "exp/aggregation/SC/run-0";
    match cmd {
        "simulate" => vec![
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "1",
            "--steps",
            "50",
            "--out",
            "OUT",
        ],
        "characterise" => vec![
            "--traces",
            "t.parquet",
            "--measure",
            "state-count",
            "--out",
            "OUT",
        ],
        "distances" => vec!["--chars", "c.parquet", "--out", "OUT"],
        "compare" => vec!["d.parquet", "d.parquet", "--permutations", "9"],
        "evolve" => vec![
            "--pipeline",
            "tiny.toml",
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            "OUT",
        ],
        "run" => vec!["tiny.toml", "--out", "OUT"],
        "slurm" => vec!["tiny.toml", "--out", "OUT"],
        "recharacterise" => vec![run, "--measure", "state-count", "--out", "OUT"],
        "audit" => vec!["t.parquet"],
        "verify" => vec!["exp"],
        "summarise" => vec![run, "--out", "OUT"],
        "report" => vec!["exp", "--out", "OUT"],
        "explore" => vec![run, "--out", "OUT"],
        "export mcap" => vec!["t.parquet", "--out", "OUT"],
        "export genome" => vec!["g.json", "--out", "OUT"],
        "bench sim" => vec![
            "--sims",
            "1",
            "--steps",
            "50",
            "--repeat",
            "1",
            "--task",
            "aggregation",
            "--no-parquet",
        ],
        "bench characterise" => vec![
            "--individuals",
            "1",
            "--sims",
            "1",
            "--steps",
            "50",
            "--reps",
            "1",
            "--task",
            "aggregation",
            "--population",
            "2",
            "--archive",
            "1",
            "--map-states",
            "2",
        ],
        "bench evolve" => vec!["--population", "2", "--sims", "1", "--steps", "50"],
        "bench audit" => vec!["--sims", "1", "--steps", "50", "--repeat", "1"],
        "bench explore" => vec![run],
        other => panic!("no base invocation for `{other}`: add one to tests/no_panic.rs"),
    }
}

/// `args` with `opt` set to `value` (replacing its value in `args`, or appended).
fn with(args: &[&str], opt: &str, value: &str, out: &str) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    let mut i = 0;
    let mut set = false;
    while i < args.len() {
        if args[i] == opt {
            v.push(opt.into());
            v.push(value.into());
            set = true;
            i += 2;
            continue;
        }
        v.push(if args[i] == "OUT" {
            out.into()
        } else {
            args[i].into()
        });
        i += 1;
    }
    if !set {
        v.push(opt.into());
        v.push(value.into());
    }
    v
}

fn setup(t: &Tmp) {
    let d = &t.0;
    let run = |args: &[&str]| {
        let o = Command::new(BIN)
            .args(args)
            .current_dir(d)
            .output()
            .unwrap();
        ok(&o);
    };
    run(&[
        "-q",
        "simulate",
        "--task",
        "aggregation",
        "--genome",
        "random:1",
        "--sims",
        "2",
        "--steps",
        "50",
        "--out",
        "t.parquet",
    ]);
    run(&[
        "-q",
        "characterise",
        "--traces",
        "t.parquet",
        "--measure",
        "domain",
        "--out",
        "c.parquet",
    ]);
    run(&[
        "-q",
        "distances",
        "--chars",
        "c.parquet",
        "--out",
        "d.parquet",
    ]);
    std::fs::write(d.join("tiny.toml"), TINY_PIPELINE).unwrap();
    run(&["-q", "run", "tiny.toml", "--out", "exp"]);
    std::fs::copy(
        d.join("exp/aggregation/SC/run-0/gen-0000/champion.json"),
        d.join("g.json"),
    )
    .unwrap();
}

#[test]
fn every_numeric_option_at_0_1_and_huge_neither_panics_nor_aborts() {
    let t = Tmp::new("no-panic-walk");
    setup(&t);
    let d = &t.0;
    let mut leaves: Vec<Vec<String>> = Vec::new();
    for c in subcommands(d, &[]) {
        let subs = subcommands(d, &[&c]);
        if subs.is_empty() {
            leaves.push(vec![c]);
        } else {
            leaves.extend(subs.into_iter().map(|s| vec![c.clone(), s]));
        }
    }
    assert!(leaves.len() >= 17, "{leaves:?}");
    let mut n = 0;
    let mut failures = Vec::new();
    for leaf in &leaves {
        let cmd: Vec<&str> = leaf.iter().map(String::as_str).collect();
        let b = base(&cmd.join(" "));
        for opt in value_options(d, &cmd) {
            for value in VALUES {
                n += 1;
                let mut args: Vec<String> = leaf.clone();
                args.extend(with(&b, &opt, value, &format!("out-{n}")));
                args.insert(0, "-q".into());
                let (code, err) = run_in(d, &args);
                if err.contains("panicked") || !matches!(code, Some(0..=2)) {
                    failures.push(format!("{args:?}: exit {code:?}: {err}"));
                }
            }
        }
    }
    assert!(n > 150, "only {n} invocations");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn pipeline_sizes_at_0_and_huge_are_refused_naming_their_key() {
    let t = Tmp::new("no-panic-pipeline");
    setup(&t);
    let d = &t.0;
    for (key, line) in [
        ("runs", "runs = 1"),
        ("tasks.aggregation.generations", "generations = 1"),
        ("evaluation.sims", "sims = 1"),
        ("evaluation.steps", "steps = 50"),
        ("evaluation.post_sims", "post_sims = 1"),
        ("neat.population", "population = 4"),
    ] {
        for value in ["0", "4294967295"] {
            let name = key.rsplit('.').next().unwrap();
            let p = d.join(format!("p-{name}-{value}.toml"));
            std::fs::write(
                &p,
                TINY_PIPELINE.replace(line, &format!("{name} = {value}")),
            )
            .unwrap();
            let out = format!("o-{name}-{value}");
            let (code, err) = run_in(
                d,
                &[
                    "run".into(),
                    p.to_string_lossy().into(),
                    "--out".into(),
                    out.clone(),
                ],
            );
            assert_eq!(code, Some(2), "{key} = {value}: {err}");
            assert!(err.contains(&format!("`{key}`")), "{key} = {value}: {err}");
            assert!(!err.contains("panicked"), "{err}");
            assert!(!d.join(&out).exists(), "{key} = {value}: {out} was made");
        }
    }
    // A huge population through `evolve`: refused before the run directory is made.
    let p = d.join("huge.toml");
    std::fs::write(
        &p,
        TINY_PIPELINE.replace("population = 4", "population = 1000000000"),
    )
    .unwrap();
    let (code, err) = run_in(
        d,
        &[
            "evolve",
            "--pipeline",
            "huge.toml",
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            "evo",
        ]
        .map(String::from),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("`neat.population`") && err.contains("bound"),
        "{err}"
    );
    assert!(!d.join("evo").exists());
}

/// A characterisation file of more individuals than a distance matrix can hold in the
/// memory budget is refused by `distances` before the matrix is allocated.
#[test]
fn a_distance_matrix_over_the_memory_bound_is_refused_naming_the_file() {
    use swarmtrace::characterise::io::{CharWriter, read_characterisations};
    let t = Tmp::new("matrix-bound");
    let trace = t.join("t.parquet");
    let chars = t.join("c.parquet");
    ok(&swarmtrace(
        &[
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "1",
            "--steps",
            "50",
            "--seed",
            "1",
            "--out",
            trace.to_str().unwrap(),
            "-q",
        ],
        "1",
    ));
    ok(&swarmtrace(
        &[
            "characterise",
            "--traces",
            trace.to_str().unwrap(),
            "--measure",
            "average-state",
            "--windows",
            "1",
            "--out",
            chars.to_str().unwrap(),
            "-q",
        ],
        "1",
    ));
    let f = read_characterisations(&chars).unwrap();
    let one = match &f.chars {
        swarmtrace::characterise::io::Characterisations::Vectors(v) => v[0].clone(),
        _ => unreachable!("average state gives vectors"),
    };
    // 33 000 individuals: 33 000² × 8 bytes = 8.7 GB, over the 8 GiB budget.
    let big = t.join("big.parquet");
    let mut w = CharWriter::create_shape(&big, f.meta.measure.shape(), Some(one.len())).unwrap();
    for i in 0..33_000u32 {
        w.push(
            i,
            &swarmtrace::characterise::Characterisation::Vector(one.clone()),
        )
        .unwrap();
    }
    w.finish(f.meta.clone()).unwrap();
    let out = t.join("d.parquet");
    let e = exit2(&swarmtrace(
        &[
            "distances",
            "--chars",
            big.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "1",
    ));
    assert!(
        e.contains("big.parquet")
            && e.contains("individuals (matrix rows) = 33000 is over its bound"),
        "{e}"
    );
    assert!(!out.exists());
}
