//! No command writes to one of its inputs, inside an input run or experiment, or into a
//! non-empty directory of another kind (issue 14 item 2). Each writer is tried with outputs
//! that name an input directly, through a symbolic link, a hard link and `..`; each refusal
//! must exit 2 and leave every file as it was.

mod common;

use std::path::Path;

use common::{TINY_PIPELINE, Tmp, ok, swarmtrace};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `args`, expects exit 2 with `needle` in the message and no entry of `t` changed,
/// added or removed ([`common::assert_refused`]).
fn refused(t: &Tmp, args: &[&str], needle: &str) {
    common::assert_refused(&t.0, args, &[needle]);
}

/// A trace, its characterisation, a tiny experiment and a few links, in `t`.
fn setup(t: &Tmp) {
    let trace = t.join("t.parquet");
    ok(&swarmtrace(
        &[
            "-q",
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "1",
            "--steps",
            "20",
            "--out",
            s(&trace),
        ],
        "1",
    ));
    ok(&swarmtrace(
        &[
            "-q",
            "characterise",
            "--traces",
            s(&trace),
            "--measure",
            "domain",
            "--out",
            s(&t.join("c.parquet")),
        ],
        "1",
    ));
    std::fs::write(t.join("tiny.toml"), TINY_PIPELINE).unwrap();
    ok(&swarmtrace(
        &[
            "-q",
            "run",
            s(&t.join("tiny.toml")),
            "--out",
            s(&t.join("exp")),
        ],
        "1",
    ));
    std::os::unix::fs::symlink(&trace, t.join("link.parquet")).unwrap();
    std::fs::hard_link(&trace, t.join("hard.parquet")).unwrap();
    std::fs::hard_link(t.join("c.parquet"), t.join("c-hard.parquet")).unwrap();
    std::fs::create_dir(t.join("sub")).unwrap();
    std::fs::create_dir(t.join("mine")).unwrap();
    std::fs::write(t.join("mine/notes.txt"), b"my notes").unwrap();
    std::fs::write(t.join("mine/manifest.json"), b"{\"mine\": true}").unwrap();
    std::fs::create_dir(t.join("mine/nested")).unwrap();
}

#[test]
fn file_outputs_that_are_inputs_are_refused() {
    let t = Tmp::new("outputs-files");
    setup(&t);
    let trace = s(&t.join("t.parquet")).to_string();
    let chars = s(&t.join("c.parquet")).to_string();
    // The trace named directly, through a symbolic link, a hard link and `..`.
    let same_trace = [
        trace.clone(),
        s(&t.join("link.parquet")).to_string(),
        s(&t.join("hard.parquet")).to_string(),
        s(&t.join("sub/../t.parquet")).to_string(),
        s(&t.join("./sub/.././t.parquet")).to_string(),
    ];
    for out in &same_trace {
        refused(
            &t,
            &[
                "characterise",
                "--traces",
                &trace,
                "--measure",
                "domain",
                "--out",
                out,
            ],
            "is the input",
        );
        refused(
            &t,
            &["export", "mcap", &trace, "--out", out],
            "is the input",
        );
        refused(&t, &["export-mcap", &trace, "--out", out], "is the input");
    }
    // Through a link as the input, the trace itself as the output.
    refused(
        &t,
        &[
            "characterise",
            "--traces",
            s(&t.join("link.parquet")),
            "--measure",
            "domain",
            "--out",
            &trace,
        ],
        "is the input",
    );
    for out in [&chars, &s(&t.join("c-hard.parquet")).to_string()] {
        refused(
            &t,
            &["distances", "--chars", &chars, "--out", out],
            "is the input",
        );
    }
    let other = s(&t.join("other.parquet")).to_string();
    refused(
        &t,
        &[
            "distances",
            "--chars",
            &chars,
            "--against",
            &chars,
            "--out",
            &chars,
        ],
        "is the input",
    );
    refused(
        &t,
        &[
            "distances",
            "--chars",
            &other,
            "--against",
            &chars,
            "--out",
            &chars,
        ],
        "is the input",
    );
    // simulate's inputs: a genome file and the setting's pipeline file.
    let champion = t.join("exp/aggregation/SC/run-0/gen-0000/champion.json");
    let genome = t.join("g.json");
    std::fs::copy(&champion, &genome).unwrap();
    let sim = |genome: &str, setting: Option<&str>, out: &str| {
        let mut v = vec![
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            genome,
            "--sims",
            "1",
            "--steps",
            "5",
            "--out",
            out,
        ];
        v.extend(setting.map(|p| ["--setting", p]).into_iter().flatten());
        v.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    let g = s(&genome).to_string();
    let tiny = s(&t.join("tiny.toml")).to_string();
    for args in [sim(&g, None, &g), sim("random:1", Some(&tiny), &tiny)] {
        let a: Vec<&str> = args.iter().map(|x| x.as_str()).collect();
        refused(&t, &a, "is the input");
    }
    // export genome: its input file.
    refused(&t, &["export", "genome", &g, "--out", &g], "is the input");
    // Outputs inside an input run: summarise, export genome.
    let run = t.join("exp/aggregation/SC/run-0");
    refused(
        &t,
        &[
            "summarise",
            s(&run),
            "--out",
            s(&run.join("summary.parquet")),
        ],
        "lies inside the input",
    );
    refused(
        &t,
        &[
            "summarise",
            s(&run),
            "--out",
            s(&run.join("gen-0000/traces.parquet")),
        ],
        "lies inside the input",
    );
    // A file output that is a directory.
    refused(
        &t,
        &[
            "characterise",
            "--traces",
            &trace,
            "--measure",
            "domain",
            "--out",
            s(&t.join("sub")),
        ],
        "is a directory",
    );
    // What is not an input is written.
    ok(&swarmtrace(
        &[
            "-q",
            "characterise",
            "--traces",
            &trace,
            "--measure",
            "domain",
            "--out",
            &other,
        ],
        "1",
    ));
    ok(&swarmtrace(
        &[
            "-q",
            "summarise",
            s(&run),
            "--out",
            s(&t.join("sub/summary.parquet")),
        ],
        "1",
    ));
}

#[test]
fn directory_outputs_that_are_inputs_or_foreign_are_refused() {
    let t = Tmp::new("outputs-dirs");
    setup(&t);
    let tiny = s(&t.join("tiny.toml")).to_string();
    let exp = t.join("exp");
    let run = exp.join("aggregation/SC/run-0");
    let mine = t.join("mine");
    // run: `..` after a missing directory, `..` into a non-empty directory, a link to it,
    // and a pipeline named `..` or with a treatment named `..`.
    refused(
        &t,
        &["run", &tiny, "--out", s(&mine.join("nope/.."))],
        "does not exist",
    );
    refused(
        &t,
        &["run", &tiny, "--out", s(&mine.join("nested/.."))],
        "non-empty directory",
    );
    std::os::unix::fs::symlink(&mine, t.join("mine-link")).unwrap();
    refused(
        &t,
        &["run", &tiny, "--out", s(&t.join("mine-link"))],
        "non-empty directory",
    );
    refused(
        &t,
        &["slurm", &tiny, "--out", s(&mine)],
        "non-empty directory",
    );
    for (from, to) in [
        ("name = \"tiny\"", "name = \"..\""),
        ("name = \"tiny\"", "name = \".\""),
        ("[treatments.SC]", "[treatments.\"..\"]"),
    ] {
        let p = t.join("sub/dots.toml");
        std::fs::write(&p, TINY_PIPELINE.replace(from, to)).unwrap();
        refused(
            &t,
            &["run", s(&p), "--out", s(&t.join("sub/x"))],
            "may not start with `.`",
        );
        std::fs::remove_file(&p).unwrap();
    }
    // evolve: a non-empty directory that is not a run.
    refused(
        &t,
        &[
            "evolve",
            "--pipeline",
            &tiny,
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            s(&mine),
        ],
        "non-empty directory that is not a run directory",
    );
    // recharacterise: the run itself, inside it, a foreign directory.
    for (out, needle) in [
        (run.clone(), "is the input"),
        (run.join("gen-0000"), "lies inside the input"),
        (run.join("new"), "lies inside the input"),
        (mine.clone(), "non-empty directory"),
        (
            t.join("exp/aggregation/SC/run-0/gen-0000/.."),
            "is the input",
        ),
        // The treatment's directory: inside the experiment (issue 32).
        (
            t.join("exp/aggregation/SC/run-0/gen-0000/../.."),
            "lies inside an experiment directory",
        ),
    ] {
        refused(
            &t,
            &[
                "recharacterise",
                s(&run),
                "--measure",
                "state-count",
                "--out",
                s(&out),
            ],
            needle,
        );
    }
    // report: the experiment itself, inside it (but for DIR/report), a foreign directory.
    for (out, needle) in [
        (exp.clone(), "is the input"),
        (exp.join("aggregation"), "lies inside the input"),
        (exp.join("report/x"), "lies inside the input"),
        (
            mine.clone(),
            "non-empty directory that is not a report directory",
        ),
    ] {
        refused(&t, &["report", s(&exp), "--out", s(&out)], needle);
    }
    // bench audit --dir: a directory holding other files.
    refused(
        &t,
        &[
            "bench",
            "audit",
            "--dir",
            s(&mine),
            "--sims",
            "1",
            "--steps",
            "5",
            "--repeat",
            "1",
        ],
        "non-empty directory",
    );
    // Their own kind of directory is written again.
    ok(&swarmtrace(&["-q", "run", &tiny, "--out", s(&exp)], "1"));
    ok(&swarmtrace(&["-q", "report", s(&exp)], "1"));
    let rep = t.join("rep");
    for _ in 0..2 {
        ok(&swarmtrace(
            &["-q", "report", s(&exp), "--out", s(&rep)],
            "1",
        ));
    }
    let rc = t.join("rc");
    for k in ["3", "2"] {
        ok(&swarmtrace(
            &[
                "-q",
                "recharacterise",
                s(&run),
                "--measure",
                "state-count",
                "--k",
                k,
                "--out",
                s(&rc),
            ],
            "1",
        ));
    }
    assert_eq!(
        std::fs::read(mine.join("manifest.json")).unwrap(),
        b"{\"mine\": true}"
    );
}
