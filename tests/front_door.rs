//! Small things a newcomer met (issue 35 item 5), each as the newcomer would meet it.

mod common;

use common::{TINY_PIPELINE, Tmp, exit2, ok, swarmtrace, text};

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn help_and_errors_name_every_measure_and_the_global_flags_apart() {
    let o = swarmtrace(&["--help"], "1");
    let help = ok(&o);
    let line = help
        .lines()
        .find(|l| l.trim_start().starts_with("characterise"))
        .unwrap();
    for m in [
        "state-count",
        "smoothed-state-count",
        "average-state",
        "domain",
        "hamming",
    ] {
        assert!(line.contains(m), "{line}");
    }
    let e = exit2(&swarmtrace(
        &[
            "characterise",
            "--traces",
            "x.parquet",
            "--measure",
            "domain",
            "--k",
            "3",
            "--out",
            "y.parquet",
        ],
        "1",
    ));
    assert!(
        e.contains("--k applies only to --measure state-count or smoothed-state-count"),
        "{e}"
    );
    let h = ok(&swarmtrace(&["compare", "--help"], "1"));
    let global = h.find("Global options:").expect("a Global options heading");
    assert!(h[global..].contains("--threads") && h[global..].contains("--quiet"));
    assert!(!h[..global].contains("--threads"), "-j listed twice");
}

#[test]
fn runs_verify_simulate_and_export_say_what_a_newcomer_needs() {
    let t = Tmp::new("front-door");
    let p = t.join("two.toml");
    std::fs::write(
        &p,
        TINY_PIPELINE.replace("runs = 1", "runs = 3") + "[treatments.Fit]\nmeasure = \"fitness\"\n",
    )
    .unwrap();
    let exp = t.join("exp");
    let o = swarmtrace(
        &[
            "run",
            s(&p),
            "--out",
            s(&exp),
            "--only",
            "treatment=SC,run=0",
        ],
        "1",
    );
    ok(&o);
    let e = text(&o.stderr);
    assert!(
        !e.contains("incomplete run"),
        "a line per run not asked for: {e}"
    );
    assert!(
        e.contains("5 run(s) of the pipeline not started yet (outside --only)"),
        "{e}"
    );
    // verify on a run directory says what to pass.
    let run = exp.join("aggregation/SC/run-0");
    let e = exit2(&swarmtrace(&["verify", s(&run)], "1"));
    assert!(
        e.contains(
            "is a run directory, not an experiment directory: pass the experiment directory"
        ),
        "{e}"
    );
    // simulate onto an existing trace says it replaced it.
    let tr = t.join("t.parquet");
    let sim = |tr: &std::path::Path| {
        swarmtrace(
            &[
                "simulate",
                "--task",
                "aggregation",
                "--genome",
                "random:1",
                "--sims",
                "1",
                "--steps",
                "10",
                "--out",
                s(tr),
            ],
            "1",
        )
    };
    let first = text(&ok_out(sim(&tr)));
    assert!(!first.contains("replaced"), "{first}");
    let again = text(&ok_out(sim(&tr)));
    assert!(
        again.contains("note: replaced the trace that was at"),
        "{again}"
    );
    // export mcap --champion finds the champion of a generation.
    let out = t.join("champion.mcap");
    let o = swarmtrace(
        &[
            "export",
            "mcap",
            "--champion",
            s(&run.join("gen-0000")),
            "--out",
            s(&out),
        ],
        "1",
    );
    ok(&o);
    assert!(std::fs::metadata(&out).unwrap().len() > 0);
    let e = exit2(&swarmtrace(
        &["export", "mcap", "--champion", s(&t.0), "--out", s(&out)],
        "1",
    ));
    assert!(e.contains("no post-evaluation-traces.parquet there"), "{e}");
}

/// The stderr of a successful command.
fn ok_out(o: std::process::Output) -> Vec<u8> {
    ok(&o);
    o.stderr
}
