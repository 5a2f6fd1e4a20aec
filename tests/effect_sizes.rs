//! Effect sizes and corrected p-values beside every test (issue 35 items 7 and 8): the
//! report's Mann-Whitney table recomputed with SciPy (U, p, Vargha–Delaney Â12 and its
//! reading, Holm over each generation's pairs), and the page saying when samples are too
//! small for any test to reach α.

mod common;

use common::{TINY_PIPELINE, Tmp, ok, python, root, swarmtrace, text};

#[test]
fn the_replication_tests_match_scipy() {
    let py = python(&["scipy"]);
    let t = Tmp::new("effect-sizes");
    let out = t.join("report");
    ok(&swarmtrace(
        &[
            "-q",
            "report",
            root().join("data/replication").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "1",
    ));
    let o = std::process::Command::new(py)
        .arg(root().join("tests/python/stats_check.py"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}{}", text(&o.stdout), text(&o.stderr));
    assert!(
        text(&o.stdout).contains("checked 90 tests in 6 families"),
        "{}",
        text(&o.stdout)
    );
    // The Markdown tables carry both beside each p-value; bold follows the corrected p.
    let md = std::fs::read_to_string(out.join("tables.md")).unwrap();
    assert!(
        md.contains("**0.0004** (DD higher; Holm 0.0066; Â12 0.03 large)"),
        "tables.md"
    );
    assert!(
        md.contains("0.0036 (Holm 0.0542; Â12 0.11 large)"),
        "tables.md"
    );
}

#[test]
fn too_small_samples_are_said_above_the_tests() {
    let t = Tmp::new("small-samples");
    let p = t.join("p.toml");
    std::fs::write(
        &p,
        TINY_PIPELINE.replace("runs = 1", "runs = 2") + "[treatments.Fit]\nmeasure = \"fitness\"\n",
    )
    .unwrap();
    let exp = t.join("exp");
    ok(&swarmtrace(
        &[
            "-q",
            "run",
            p.to_str().unwrap(),
            "--out",
            exp.to_str().unwrap(),
        ],
        "1",
    ));
    let html = std::fs::read_to_string(exp.join("report/index.html")).unwrap();
    assert!(
        html.contains(
            "Too few runs to test: with 2 and 2 runs a side no pair can reach p &lt; 0.05"
        ),
        "{}",
        &html[..html.len().min(3000)]
    );
    assert!(html.contains("Holm-corrected p &lt; 0.05"), "caption");
    // Boxes of fewer than 5 runs draw every run as a point: 2 runs × 2 treatments.
    assert_eq!(html.matches("<circle class=\"run\"").count(), 4, "points");
    assert!(html.contains("<span class=\"a12\">Â12"), "cells");
    let csv = std::fs::read_to_string(exp.join("report/mann-whitney.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with("a12,a12_magnitude,p_holm,significant_holm"),
        "{header}"
    );
}
