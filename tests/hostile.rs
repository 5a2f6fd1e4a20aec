//! Nothing lost, round 2 (issue 32): the classes of hostile input and fault that could lose
//! data, hang, abort, panic or be accepted silently. Each test asserts the exit code, the
//! message and, where a command is refused, that no file changed. `docs/reliability.md`
//! lists the classes and points here.

mod common;

use std::fs::File;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::{BIN, TINY_PIPELINE, Tmp, exit2, ok, root, swarmtrace, text};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs the binary with `args` from the repository root under a watchdog of `secs`.
fn run_within(args: &[&str], secs: u64) -> std::process::Output {
    common::run_within(root(), args, secs)
}

/// `args` must exit 2 with each of `needles` in its message and leave every entry of `t`
/// as it was.
fn refused(t: &Tmp, args: &[&str], needles: &[&str]) -> String {
    common::assert_refused(&t.0, args, needles)
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(s(p)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
}

/// A trace, a tiny experiment (two generations of four individuals), two
/// characterisations of its first generation and their distance matrices, in `t`.
/// Returns the run directory.
fn setup(t: &Tmp) -> PathBuf {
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
            "2",
            "--steps",
            "20",
            "--out",
            s(&trace),
        ],
        "1",
    ));
    let pipeline = TINY_PIPELINE.replace("generations = 1", "generations = 2");
    std::fs::write(t.join("tiny.toml"), pipeline).unwrap();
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
    let run = t.join("exp/aggregation/SC/run-0");
    let gen0 = run.join("gen-0000/traces.parquet");
    for (m, out) in [("domain", "c.parquet"), ("state-count", "c2.parquet")] {
        ok(&swarmtrace(
            &[
                "-q",
                "characterise",
                "--traces",
                s(&gen0),
                "--measure",
                m,
                "--out",
                s(&t.join(out)),
            ],
            "1",
        ));
    }
    for (c, d) in [("c.parquet", "d.parquet"), ("c2.parquet", "d2.parquet")] {
        ok(&swarmtrace(
            &[
                "-q",
                "distances",
                "--chars",
                s(&t.join(c)),
                "--out",
                s(&t.join(d)),
            ],
            "1",
        ));
    }
    run
}

/// Rewrites a Parquet file with its file metadata under `key` changed by `f`.
fn rewrite_metadata(path: &Path, key: &str, f: impl Fn(&mut serde_json::Value)) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let kv: Vec<KeyValue> = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .filter(|k| k.key != "ARROW:schema")
        .map(|mut k| {
            if k.key == key {
                let mut v: serde_json::Value =
                    serde_json::from_str(k.value.as_deref().unwrap()).unwrap();
                f(&mut v);
                k.value = Some(v.to_string());
            }
            k
        })
        .collect();
    let schema = b.schema().clone();
    // Row group by row group, so that the file keeps its row groups.
    let groups = b.metadata().num_row_groups();
    let batches: Vec<_> = (0..groups)
        .map(|g| {
            let r = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
                .unwrap()
                .with_row_groups(vec![g])
                .with_batch_size(1 << 20)
                .build()
                .unwrap();
            let mut v: Vec<_> = r.map(|b| b.unwrap()).collect();
            assert_eq!(v.len(), 1, "one batch per row group");
            v.pop().unwrap()
        })
        .collect();
    let props = WriterProperties::builder()
        .set_key_value_metadata(Some(kv))
        .build();
    let tmp = path.with_extension("rewrite");
    let mut w = ArrowWriter::try_new(File::create(&tmp).unwrap(), schema, Some(props)).unwrap();
    for rb in &batches {
        w.write(rb).unwrap();
        w.flush().unwrap();
    }
    w.close().unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

#[test]
fn outputs_inside_another_commands_directory_are_refused() {
    let t = Tmp::new("hostile-owned");
    let run = setup(&t);
    let exp = t.join("exp");
    let (tr, c, d, d2) = (
        t.join("t.parquet"),
        t.join("c.parquet"),
        t.join("d.parquet"),
        t.join("d2.parquet"),
    );
    let in_run = |rel: &str| run.join(rel).to_str().unwrap().to_string();
    let in_exp = |rel: &str| exp.join(rel).to_str().unwrap().to_string();
    let chars_out = in_run("gen-0000/characterisations.parquet");
    refused(
        &t,
        &[
            "characterise",
            "--traces",
            s(&tr),
            "--measure",
            "domain",
            "--out",
            &chars_out,
        ],
        &["lies inside a run directory", "run.json"],
    );
    refused(
        &t,
        &["compare", s(&d), s(&d2), "--csv", &in_exp("manifest.json")],
        &["lies inside an experiment directory", "experiment.json"],
    );
    refused(
        &t,
        &["summarise", s(&run), "--out", &in_exp("summary.parquet")],
        &["lies inside an experiment directory"],
    );
    let traces_out = in_run("gen-0001/traces.parquet");
    refused(
        &t,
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
            &traces_out,
        ],
        &["lies inside a run directory"],
    );
    let champion = in_run("gen-0000/champion.json");
    refused(
        &t,
        &[
            "export",
            "genome",
            &champion,
            "--out",
            &in_run("gen-0001/champion.json"),
        ],
        &["lies inside a run directory"],
    );
    refused(
        &t,
        &["distances", "--chars", s(&c), "--out", &in_exp("d.parquet")],
        &["lies inside an experiment directory"],
    );
    refused(
        &t,
        &[
            "export",
            "mcap",
            s(&tr),
            "--out",
            &in_exp("aggregation/x.mcap"),
        ],
        &["lies inside an experiment directory"],
    );
    // A directory output inside another command's directory: a run inside a run.
    refused(
        &t,
        &[
            "evolve",
            "--pipeline",
            s(&t.join("tiny.toml")),
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            &in_run("nested"),
        ],
        &["lies inside a run directory"],
    );
    // A report of the experiment into another experiment's directory.
    std::fs::create_dir(t.join("exp2")).unwrap();
    std::fs::write(t.join("exp2/experiment.json"), b"{}").unwrap();
    refused(
        &t,
        &["report", s(&exp), "--out", s(&t.join("exp2/report"))],
        &["lies inside an experiment directory"],
    );
    // Outside every owned directory the same commands write.
    ok(&swarmtrace(
        &[
            "-q",
            "compare",
            s(&d),
            s(&d2),
            "--csv",
            s(&t.join("cmp.csv")),
        ],
        "1",
    ));
    ok(&swarmtrace(
        &[
            "-q",
            "summarise",
            s(&run),
            "--out",
            s(&t.join("sum.parquet")),
        ],
        "1",
    ));
}

#[test]
fn outputs_that_are_not_regular_files_are_refused() {
    let t = Tmp::new("hostile-special");
    let fifo = t.join("out.parquet");
    mkfifo(&fifo);
    let sock = t.join("sock.parquet");
    let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    std::fs::write(t.join("target.parquet"), b"precious").unwrap();
    std::os::unix::fs::symlink(t.join("target.parquet"), t.join("link.parquet")).unwrap();
    let sim = |out: &Path| {
        vec![
            "simulate".to_string(),
            "--task".into(),
            "aggregation".into(),
            "--genome".into(),
            "random:1".into(),
            "--sims".into(),
            "1".into(),
            "--steps".into(),
            "10".into(),
            "--out".into(),
            s(out).to_string(),
        ]
    };
    for (out, what) in [
        (&fifo, "a FIFO"),
        (&sock, "a socket"),
        (&t.join("link.parquet"), "a symbolic link"),
    ] {
        let args = sim(out);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&t, &args, &[what, "refusing to replace it"]);
    }
    assert_eq!(
        std::fs::read(t.join("target.parquet")).unwrap(),
        b"precious"
    );
}

#[test]
fn artefacts_take_the_umask_and_leave_no_temporary_file() {
    let t = Tmp::new("hostile-umask");
    for (umask, mode) in [("022", 0o644), ("027", 0o640), ("002", 0o664)] {
        let out = t.join(&format!("t-{umask}.parquet"));
        let o = Command::new("sh")
            .arg("-c")
            .arg(format!(
                "umask {umask}; exec \"$0\" -q simulate --task aggregation --genome random:1 --sims 1 --steps 10 --out \"$1\""
            ))
            .arg(BIN)
            .arg(&out)
            .output()
            .unwrap();
        ok(&o);
        let m = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
        assert_eq!(m, mode, "umask {umask}: mode {m:o}");
    }
    assert!(
        t.entries().iter().all(|n| !n.ends_with(".partial")),
        "{:?}",
        t.entries()
    );
}

#[test]
fn inputs_that_are_not_regular_files_are_refused_without_blocking() {
    let t = Tmp::new("hostile-fifo-in");
    let run = setup(&t);
    let fifo = t.join("fifo");
    mkfifo(&fifo);
    let f = s(&fifo);
    let d = t.join("d.parquet");
    let out_file = t.join("never.parquet").to_str().unwrap().to_string();
    let out_mcap = t.join("never.mcap").to_str().unwrap().to_string();
    let out_dir = t.join("never").to_str().unwrap().to_string();
    let cases: Vec<Vec<&str>> = vec![
        vec![
            "characterise",
            "--traces",
            f,
            "--measure",
            "domain",
            "--out",
            &out_file,
        ],
        vec!["run", f, "--out", &out_dir],
        vec![
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            f,
            "--sims",
            "1",
            "--steps",
            "10",
            "--out",
            &out_file,
        ],
        vec!["export", "genome", f],
        vec!["compare", f, s(&d)],
        vec!["audit", f],
        vec!["distances", "--chars", f, "--out", &out_file],
        vec!["export", "mcap", f, "--out", &out_mcap],
    ];
    for args in &cases {
        let o = run_within(args, 30);
        let e = exit2(&o);
        assert!(
            e.contains("FIFO"),
            "{args:?}: expected the input named as a FIFO: {e}"
        );
    }
    // A FIFO in place of a run's artefacts: summarise and recharacterise name it too.
    let tr = run.join("gen-0001/traces.parquet");
    std::fs::remove_file(&tr).unwrap();
    mkfifo(&tr);
    let e = exit2(&run_within(
        &[
            "recharacterise",
            s(&run),
            "--measure",
            "domain",
            "--out",
            s(&t.join("rc")),
        ],
        30,
    ));
    assert!(e.contains("FIFO"), "{e}");
    let st = run.join("state.json");
    std::fs::remove_file(&st).unwrap();
    mkfifo(&st);
    let o = run_within(
        &["run", s(&t.join("tiny.toml")), "--out", s(&t.join("exp"))],
        30,
    );
    let e = text(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
    // `verify` of the experiment reports the FIFO artefact as unreadable, at once.
    let o = run_within(&["verify", s(&t.join("exp"))], 30);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("FIFO") || text(&o.stderr).contains("FIFO"));
}

#[test]
fn text_inputs_over_the_bound_are_refused_before_reading() {
    let t = Tmp::new("hostile-big");
    let p = t.join("huge.toml");
    let f = File::create(&p).unwrap();
    f.set_len(65 << 20).unwrap(); // sparse: 65 MiB claimed, nothing written
    let e = exit2(&run_within(&["run", s(&p), "--out", s(&t.join("x"))], 30));
    assert!(e.contains("over the limit"), "{e}");
    let g = t.join("huge.json");
    File::create(&g).unwrap().set_len(65 << 20).unwrap();
    let e = exit2(&run_within(&["export", "genome", s(&g)], 30));
    assert!(e.contains("over the limit"), "{e}");
}

#[test]
fn verify_does_not_follow_a_link_out_of_the_experiment() {
    let t = Tmp::new("hostile-verify-link");
    let run = setup(&t);
    let outside = t.join("outside.json");
    let champion = run.join("gen-0000/champion.json");
    std::fs::copy(&champion, &outside).unwrap();
    std::fs::remove_file(&champion).unwrap();
    std::os::unix::fs::symlink(&outside, &champion).unwrap();
    let o = run_within(&["verify", s(&t.join("exp"))], 30);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let all = text(&o.stdout) + &text(&o.stderr);
    assert!(
        all.contains("leads out of the experiment directory"),
        "{all}"
    );
}

#[test]
fn walks_end_on_cycles_and_count_each_file_once() {
    let t = Tmp::new("hostile-walk");
    let run = setup(&t);
    // A link to an ancestor and a second way into the same run.
    std::os::unix::fs::symlink(t.join("exp"), run.join("gen-0000/up")).unwrap();
    std::os::unix::fs::symlink(&run, t.join("exp/again")).unwrap();
    let o = run_within(&["audit", s(&t.join("exp")), "--json"], 120);
    let out = ok(&o);
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let files = j["files"].as_array().map_or(0, Vec::len);
    // Two kept generations, each with population and post-evaluation traces.
    assert_eq!(files, 4, "{out}");
}

#[test]
fn metadata_claims_are_checked_against_the_file() {
    let t = Tmp::new("hostile-claims");
    setup(&t);
    // A distances file claiming 30 000 × 30 000 cells.
    let d = t.join("d.parquet");
    let big = t.join("big.parquet");
    std::fs::copy(&d, &big).unwrap();
    rewrite_metadata(&big, "swarmtrace.distances", |v| {
        v["rows"] = 30000.into();
        v["cols"] = 30000.into();
        v["row_individuals"] = (0..30000).collect::<Vec<u32>>().into();
        v["col_individuals"] = (0..30000).collect::<Vec<u32>>().into();
    });
    let e = refused(
        &t,
        &["compare", s(&big), s(&d)],
        &["claims a 30000 × 30000 matrix", "holds"],
    );
    assert!(e.contains("big.parquet"), "{e}");
    // Within 1 GB of address space (the bound for an input of at most 1 MB): the
    // claim is refused, not allocated (an allocation of 7.2 GB would abort, exit 134).
    assert!(std::fs::metadata(&big).unwrap().len() < 1 << 20);
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1048576; exec \"$0\" compare \"$1\" \"$2\"")
        .arg(BIN)
        .arg(&big)
        .arg(&d)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    let e = exit2(&o);
    assert!(e.contains("claims a 30000 × 30000 matrix"), "{e}");
    // Duplicate individuals.
    let dup = t.join("dup.parquet");
    std::fs::copy(&d, &dup).unwrap();
    rewrite_metadata(&dup, "swarmtrace.distances", |v| {
        let mut ids = v["row_individuals"].as_array().unwrap().clone();
        ids[1] = ids[0].clone();
        v["row_individuals"] = ids.clone().into();
        v["col_individuals"] = ids.into();
    });
    refused(&t, &["compare", s(&dup), s(&d)], &["appears twice"]);
    // A trace whose `steps` and `sims` contradict its row groups.
    for (key, value, needle) in [
        ("steps", serde_json::json!(1_000_000_000u64), "key `steps`"),
        ("sims", serde_json::json!(3), "key `sims`"),
    ] {
        let tr = t.join(&format!("bad-{key}.parquet"));
        std::fs::copy(t.join("t.parquet"), &tr).unwrap();
        rewrite_metadata(&tr, "swarmtrace.trace", |v| v[key] = value.clone());
        refused(
            &t,
            &[
                "characterise",
                "--traces",
                s(&tr),
                "--measure",
                "average-state",
                "--out",
                s(&t.join("never.parquet")),
            ],
            &[needle, "simulations"],
        );
    }
}

#[test]
fn placements_that_cannot_end_and_thread_counts_over_the_bound_are_refused() {
    let t = Tmp::new("hostile-placement");
    let p = t.join("p.toml");
    std::fs::write(
        &p,
        format!("{TINY_PIPELINE}[placement]\nmargin = 1.4\nseparation = 0.5\n"),
    )
    .unwrap();
    let e = refused(
        &t,
        &["run", s(&p), "--out", s(&t.join("x"))],
        &["placement.margin", "placement.separation"],
    );
    assert!(e.contains("p.toml"), "{e}");
    let o = Command::new(BIN)
        .args(["simulate", "--task", "aggregation", "--genome", "random:1"])
        .args(["--sims", "1", "--steps", "10", "--out"])
        .arg(t.join("x.parquet"))
        .env("RAYON_NUM_THREADS", "3000")
        .output()
        .unwrap();
    let e = exit2(&o);
    assert!(e.contains("RAYON_NUM_THREADS=3000"), "{e}");
    assert!(!t.join("x.parquet").exists());
}

#[test]
fn closed_and_full_standard_streams_never_panic() {
    let t = Tmp::new("hostile-stdio");
    setup(&t);
    let (d, d2) = (t.join("d.parquet"), t.join("d2.parquet"));
    let args = ["compare", s(&d), s(&d2), "--permutations", "9"];
    // A closed pipe: the reading end is dropped before the command prints.
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = text(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    // A full device: exit 2, said on stderr.
    let full = File::create("/dev/full");
    if let Ok(full) = full {
        let o = Command::new(BIN)
            .args(args)
            .stdout(full)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let e = exit2(&o);
        assert!(e.contains("writing to standard output"), "{e}");
    }
}

#[test]
fn names_are_restricted_before_anything_is_written() {
    let t = Tmp::new("hostile-names");
    for (name_line, key) in [
        ("name = \"x\\necho owned\"", "name"),
        ("name = \"a b\"", "name"),
        ("name = \"-rf\"", "name"),
    ] {
        let p = t.join("p.toml");
        std::fs::write(&p, TINY_PIPELINE.replace("name = \"tiny\"", name_line)).unwrap();
        let out = t.join("exp");
        for args in [
            vec!["run", s(&p), "--out", s(&out)],
            vec!["slurm", s(&p), "--out", s(&out)],
        ] {
            let e = exit2(&run_within(&args, 30));
            assert!(e.contains(&format!("`{key}`")) || e.contains(key), "{e}");
            assert!(!out.exists(), "{args:?} wrote {}", out.display());
        }
    }
    let long = "T".repeat(300);
    for treatment in [long.as_str(), "a\\u0000b", "x;y", "$(id)"] {
        let p = t.join("p.toml");
        std::fs::write(
            &p,
            TINY_PIPELINE.replace("[treatments.SC]", &format!("[treatments.\"{treatment}\"]")),
        )
        .unwrap();
        let out = t.join("exp");
        let e = exit2(&run_within(&["run", s(&p), "--out", s(&out)], 30));
        assert!(e.contains("treatment name"), "{e}");
        assert!(!out.exists());
    }
}

#[test]
fn resume_never_throws_finished_generations_away() {
    let t = Tmp::new("hostile-resume");
    let run = setup(&t);
    // No state.json, two complete generations: refused, nothing deleted.
    std::fs::remove_file(run.join("state.json")).unwrap();
    std::fs::remove_file(run.join("manifest.json")).unwrap();
    let e = refused(
        &t,
        &["run", s(&t.join("tiny.toml")), "--out", s(&t.join("exp"))],
        &["no state.json", "gen-0001"],
    );
    assert!(e.contains("refusing to resume"), "{e}");
    // A complete run with one generation missing is not called complete.
    let t2 = Tmp::new("hostile-resume-missing");
    let run2 = setup(&t2);
    std::fs::remove_dir_all(run2.join("gen-0000")).unwrap();
    refused(
        &t2,
        &["run", s(&t2.join("tiny.toml")), "--out", s(&t2.join("exp"))],
        &["gen-0000 is missing"],
    );
}

#[test]
fn contradictions_are_errors() {
    let t = Tmp::new("hostile-contradictions");
    let run = setup(&t);
    refused(
        &t,
        &[
            "run",
            s(&t.join("tiny.toml")),
            "--out",
            s(&t.join("exp")),
            "--only",
            "treatment=SC,treatment=SC",
        ],
        &["`treatment` is given twice"],
    );
    // A resource-sharing trace in an aggregation run.
    let rs = t.join("rs.parquet");
    ok(&swarmtrace(
        &[
            "-q",
            "simulate",
            "--task",
            "resource-sharing",
            "--genome",
            "random:1",
            "--sims",
            "1",
            "--steps",
            "20",
            "--out",
            s(&rs),
        ],
        "1",
    ));
    std::fs::copy(&rs, run.join("gen-0001/traces.parquet")).unwrap();
    refused(
        &t,
        &[
            "recharacterise",
            s(&run),
            "--measure",
            "domain",
            "--out",
            s(&t.join("rc")),
        ],
        &["is a trace of resource-sharing", "of aggregation"],
    );
}

#[test]
fn the_distances_and_trace_metadata_fuzz_shapes_are_seeded() {
    // The fuzz corpus holds the shapes of this issue (tests/fuzz_corpus.rs replays them
    // through the targets); each is refused by its reader, naming the claim.
    let t = Tmp::new("hostile-corpus");
    let out_file = t.join("never.parquet").to_str().unwrap().to_string();
    for (target, file) in [
        ("distance_matrix", "distances.parquet"),
        ("distance_matrix", "claims-huge-matrix.parquet"),
        ("distance_matrix", "duplicate-individuals.parquet"),
        ("trace", "claims-contradicting-steps.parquet"),
        ("trace", "claims-contradicting-sims.parquet"),
    ] {
        let p = root().join("tests/fuzz/corpus").join(target).join(file);
        assert!(p.is_file(), "{} is missing", p.display());
        if file.starts_with("claims") || file.starts_with("duplicate") {
            let args: Vec<&str> = if target == "trace" {
                vec![
                    "characterise",
                    "--traces",
                    s(&p),
                    "--measure",
                    "domain",
                    "--out",
                    &out_file,
                ]
            } else {
                vec!["compare", s(&p), s(&p)]
            };
            let o = run_within(&args, 30);
            let e = exit2(&o);
            assert!(
                e.contains("claims") || e.contains("appears twice"),
                "{file}: {e}"
            );
        }
    }
}
