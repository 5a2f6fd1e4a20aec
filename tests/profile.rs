//! Where a run's time goes (issue 33 item 1): `evolve --profile` accounts for the run's
//! wall time by stage, and `bench evolve --from RUN_DIR` times the next generation of a
//! real run from its checkpoint without touching the run. Figures are machine-dependent;
//! these tests check the accounting, not the speed.

mod common;

use common::{TINY_PIPELINE, Tmp, ok, swarmtrace, text, tree_bytes};

#[test]
fn a_profile_accounts_for_every_stage_and_bench_from_reads_a_run_only() {
    let t = Tmp::new("profile");
    let p = t.join("tiny.toml");
    std::fs::write(
        &p,
        TINY_PIPELINE.replace("generations = 1", "generations = 3"),
    )
    .unwrap();
    let run = t.join("run");
    let o = swarmtrace(
        &[
            "-q",
            "evolve",
            "--pipeline",
            p.to_str().unwrap(),
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            run.to_str().unwrap(),
            "--profile",
        ],
        "1",
    );
    ok(&o);
    let e = text(&o.stderr);
    assert!(
        e.contains("profile: aggregation SC run 0, 3 generation(s)"),
        "{e}"
    );
    let mut share = 0.0;
    for stage in [
        "evaluate (simulate + characterise, wall)",
        "distances against population and archive",
        "novelty, archive, reproduce",
        "post-evaluate",
        "write the generation's artefacts",
        "checkpoint (state.json)",
        "run manifest (manifest.json)",
        "other (start-up, progress, between stages)",
    ] {
        let line = e
            .lines()
            .find(|l| l.trim_start().starts_with(stage))
            .unwrap_or_else(|| panic!("no `{stage}` line: {e}"));
        let pct: f64 = line
            .trim_end()
            .trim_end_matches('%')
            .split_whitespace()
            .last()
            .unwrap()
            .parse()
            .unwrap();
        share += pct;
    }
    assert!((share - 100.0).abs() < 0.6, "shares sum to {share}: {e}");
    let before = tree_bytes(&run);
    let o = swarmtrace(&["bench", "evolve", "--from", run.to_str().unwrap()], "1");
    let out = ok(&o);
    assert!(
        out.contains("generation 3 of aggregation SC run 0 (4 individuals"),
        "{out}"
    );
    assert!(out.contains("mid-run generation"), "{out}");
    assert!(out.contains("checkpoint"), "{out}");
    assert!(
        tree_bytes(&run) == before,
        "bench evolve --from changed the run"
    );
}
