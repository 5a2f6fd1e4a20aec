//! Two processes writing one output path at once (issue 14, item 1): each writes its own
//! temporary file and renames it into place, so both succeed and the path ends up holding
//! exactly one writer's complete file, byte for byte what that writer writes alone, with
//! no temporary file left behind.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::{BIN, Tmp, ok, root, swarmtrace};

/// Runs `a` and `b` at once (each `rounds` times) into `out`; both must succeed and `out`
/// must equal `ref_a` or `ref_b`.
fn race(a: &[&str], b: &[&str], out: &Path, ref_a: &Path, ref_b: &Path, rounds: usize) {
    let (want_a, want_b) = (std::fs::read(ref_a).unwrap(), std::fs::read(ref_b).unwrap());
    assert_ne!(want_a, want_b, "the two writers must write different bytes");
    let mut seen = [0usize; 2];
    for _ in 0..rounds {
        let spawn = |args: &[&str]| {
            Command::new(BIN)
                .args(args)
                .current_dir(root())
                .env("RAYON_NUM_THREADS", "1")
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (pa, pb) = (spawn(a), spawn(b));
        let (oa, ob) = (
            pa.wait_with_output().unwrap(),
            pb.wait_with_output().unwrap(),
        );
        ok(&oa);
        ok(&ob);
        for o in [&oa, &ob] {
            let text = String::from_utf8_lossy(&o.stdout).to_string()
                + &String::from_utf8_lossy(&o.stderr);
            assert!(
                text.contains(&out.display().to_string()),
                "a writer must name the file it wrote: {text}"
            );
        }
        let got = std::fs::read(out).unwrap();
        if got == want_a {
            seen[0] += 1;
        } else if got == want_b {
            seen[1] += 1;
        } else {
            panic!(
                "{}: {} bytes, neither writer's file ({} or {} bytes)",
                out.display(),
                got.len(),
                want_a.len(),
                want_b.len()
            );
        }
        let dir = out.parent().unwrap();
        let leftovers: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".partial"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
    assert_eq!(seen.iter().sum::<usize>(), rounds);
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn two_writers_of_one_path_leave_one_complete_file() {
    let t = Tmp::new("concurrent-writers");
    let sim = |genome: &str, out: &Path| {
        vec![
            "simulate".to_string(),
            "--task".into(),
            "resource-sharing".into(),
            "--genome".into(),
            genome.into(),
            "--sims".into(),
            "40".into(),
            "--steps".into(),
            "300".into(),
            "--seed".into(),
            "9".into(),
            "--out".into(),
            s(out),
        ]
    };
    let (ta, tb, out) = (t.join("a.parquet"), t.join("b.parquet"), t.join("race"));
    std::fs::create_dir_all(&out).unwrap();
    ok(&swarmtrace(&strs(&sim("random:1", &ta)), "1"));
    ok(&swarmtrace(&strs(&sim("random:2", &tb)), "1"));

    // simulate
    let o = out.join("traces.parquet");
    race(
        &strs(&sim("random:1", &o)),
        &strs(&sim("random:2", &o)),
        &o,
        &ta,
        &tb,
        4,
    );

    // characterise
    let char_of = |traces: &Path, out: &Path| {
        vec![
            "characterise".to_string(),
            "--traces".into(),
            s(traces),
            "--measure".into(),
            "average-state".into(),
            "--out".into(),
            s(out),
        ]
    };
    let (ca, cb) = (t.join("ca.parquet"), t.join("cb.parquet"));
    ok(&swarmtrace(&strs(&char_of(&ta, &ca)), "1"));
    ok(&swarmtrace(&strs(&char_of(&tb, &cb)), "1"));
    let o = out.join("chars.parquet");
    race(
        &strs(&char_of(&ta, &o)),
        &strs(&char_of(&tb, &o)),
        &o,
        &ca,
        &cb,
        3,
    );

    // distances
    let dist_of = |chars: &Path, out: &Path| {
        vec![
            "distances".to_string(),
            "--chars".into(),
            s(chars),
            "--out".into(),
            s(out),
        ]
    };
    let (da, db) = (t.join("da.parquet"), t.join("db.parquet"));
    ok(&swarmtrace(&strs(&dist_of(&ca, &da)), "1"));
    ok(&swarmtrace(&strs(&dist_of(&cb, &db)), "1"));
    let o = out.join("distances.parquet");
    race(
        &strs(&dist_of(&ca, &o)),
        &strs(&dist_of(&cb, &o)),
        &o,
        &da,
        &db,
        3,
    );

    // export mcap
    let mcap_of = |traces: &Path, out: &Path| {
        vec![
            "export".to_string(),
            "mcap".into(),
            s(traces),
            "--out".into(),
            s(out),
        ]
    };
    let (ma, mb) = (t.join("a.mcap"), t.join("b.mcap"));
    ok(&swarmtrace(&strs(&mcap_of(&ta, &ma)), "1"));
    ok(&swarmtrace(&strs(&mcap_of(&tb, &mb)), "1"));
    let o = out.join("trace.mcap");
    race(
        &strs(&mcap_of(&ta, &o)),
        &strs(&mcap_of(&tb, &o)),
        &o,
        &ma,
        &mb,
        3,
    );
}
