//! The `swarmtrace simulate` command as a user runs it (issue 2 items 4, 5, 6, 8):
//! byte-identical output whatever the run or thread count, the printed fitnesses, bad
//! input refused cleanly with nothing left behind, and flat memory over 2000 simulations.

use std::path::Path;
use std::process::Command;

use swarmtrace::controller::genome::Genome;
use swarmtrace::model::task::{Task, harmonic_mean};
use swarmtrace::trace::TraceReader;

mod common;
use common::{Tmp, failed_cleanly, run as swarmtrace, run_ok, text};

fn simulate_args<'a>(task: &'a str, genome: &'a str, sims: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "simulate", "--task", task, "--genome", genome, "--sims", sims, "--seed", "9", "--steps",
        "60", "--out", out,
    ]
}

#[test]
fn same_command_gives_byte_identical_files_whatever_the_thread_count() {
    let dir = Tmp::new("determinism");
    for task in Task::ALL {
        let genome_file = dir.path(&format!("{task}-genome.json"));
        std::fs::write(&genome_file, Genome::random(task, 5).to_json()).unwrap();
        let genome_file = genome_file.to_str().unwrap().to_string();
        for genome in ["random:5", genome_file.as_str()] {
            // 20 simulations: more than one parallel chunk, and more than the threads.
            let mut files = Vec::new();
            for (k, threads) in [None, None, Some("1"), Some("2")].into_iter().enumerate() {
                let out = dir.path(&format!("{task}-{k}.parquet"));
                let args = simulate_args(task.name(), genome, "20", out.to_str().unwrap());
                run_ok(&args, threads);
                files.push(std::fs::read(&out).unwrap());
            }
            assert!(files[0].len() > 1000);
            for (k, f) in files.iter().enumerate().skip(1) {
                assert!(
                    f == &files[0],
                    "{task}, genome {genome}: run {k} differs from run 0 (threads: default, default, 1, 2)"
                );
            }
        }
        // Not vacuous: another seed gives another file.
        let a = dir.path("seed-a.parquet");
        let b = dir.path("seed-b.parquet");
        let mut args = simulate_args(task.name(), "random:5", "3", a.to_str().unwrap());
        run_ok(&args, None);
        args[8] = "10";
        args[12] = b.to_str().unwrap();
        run_ok(&args, None);
        assert_ne!(
            std::fs::read(&a).unwrap(),
            std::fs::read(&b).unwrap(),
            "{task}"
        );
    }
}

/// The last whitespace-separated token of a line, as a number.
fn last_number(line: &str) -> f64 {
    line.split_whitespace()
        .last()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no number at the end of `{line}`"))
}

#[test]
fn prints_each_simulations_fitness_and_the_harmonic_mean() {
    let dir = Tmp::new("fitness");
    for task in Task::ALL {
        let out = dir.path(&format!("{task}.parquet"));
        let o = run_ok(
            &simulate_args(task.name(), "random:3", "12", out.to_str().unwrap()),
            None,
        );
        let stdout = text(&o.stdout);
        let lines: Vec<&str> = stdout.lines().collect();
        let sims: Vec<&str> = lines
            .iter()
            .copied()
            .filter(|l| l.starts_with("sim "))
            .collect();
        assert_eq!(sims.len(), 12, "{task}: one line per simulation:\n{stdout}");
        let printed: Vec<f64> = sims
            .iter()
            .enumerate()
            .map(|(k, l)| {
                assert!(
                    l.starts_with(&format!("sim {k}")) && l.contains("fitness"),
                    "{l}"
                );
                last_number(l)
            })
            .collect();
        let hm_line = lines
            .iter()
            .find(|l| l.contains("harmonic mean"))
            .unwrap_or_else(|| panic!("{task}: no harmonic mean line:\n{stdout}"));
        let hm = last_number(hm_line);

        // Against the trace: each simulation's fitness recomputed from its rows.
        let r = TraceReader::open(&out).unwrap();
        assert_eq!(r.num_row_groups(), 12);
        let fitness: Vec<f64> = (0..12)
            .map(|k| swarmtrace::sim::fitness::fitness(task, &r.read_row_group(k).unwrap()))
            .collect();
        for (k, (p, f)) in printed.iter().zip(&fitness).enumerate() {
            assert!(
                (p - f).abs() <= 5.1e-7,
                "{task}: sim {k} printed {p}, trace {f}"
            );
        }
        assert!(
            (hm - harmonic_mean(&fitness)).abs() <= 5.1e-7,
            "{task}: harmonic mean {hm}"
        );
        assert!(fitness.iter().all(|f| (0.0..=1.0).contains(f)));
        // Nothing but the output file is left in the directory.
        assert!(!dir.path(&format!(".{task}.parquet.partial")).exists());
    }
}

/// Runs a command that must fail: non-zero exit, no panic, a message on stderr naming each
/// of `mentions`, no fitness printed, and nothing new in `dir` (no output file, no
/// `.NAME.partial`).
fn expect_failure(args: &[&str], mentions: &[&str], dir: &Tmp, out: &Path) {
    let before = dir.entries();
    let o = swarmtrace(args, None);
    failed_cleanly(&o, args, mentions);
    assert!(!text(&o.stdout).contains("harmonic mean"), "{args:?}");
    assert!(!out.exists(), "{} left behind", out.display());
    if let (Some(parent), Some(name)) = (out.parent(), out.file_name()) {
        let partial = parent.join(format!(".{}.partial", name.to_string_lossy()));
        assert!(!partial.exists(), "{} left behind", partial.display());
    }
    assert_eq!(dir.entries(), before, "{args:?} left files behind");
}

fn fail_case(tag: &str, make_args: impl FnOnce(&Tmp, &str) -> (Vec<String>, Vec<String>)) {
    let dir = Tmp::new(tag);
    let out = dir.path("out.parquet");
    let (args, mentions) = make_args(&dir, out.to_str().unwrap());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mentions: Vec<&str> = mentions.iter().map(String::as_str).collect();
    expect_failure(&args, &mentions, &dir, &out);
}

fn owned(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

#[test]
fn unknown_task_is_refused() {
    fail_case("task", |_, out| {
        (
            owned(&simulate_args("foraging", "random:1", "2", out)),
            owned(&["task", "foraging"]),
        )
    });
}

#[test]
fn missing_genome_file_is_refused() {
    fail_case("missing-genome", |dir, out| {
        let g = dir
            .path("no-such-genome.json")
            .to_str()
            .unwrap()
            .to_string();
        let args = owned(&simulate_args("aggregation", &g, "2", out));
        (args, vec![g])
    });
}

#[test]
fn malformed_genome_file_is_refused() {
    for (k, content) in ["{not json", "", "{\"format\": 1}", "[1, 2, 3]"]
        .iter()
        .enumerate()
    {
        fail_case(&format!("malformed-{k}"), |dir, out| {
            let g = dir.path("bad.json");
            std::fs::write(&g, content).unwrap();
            let g = g.to_str().unwrap().to_string();
            let args = owned(&simulate_args("resource-sharing", &g, "2", out));
            (args, vec![g, "malformed".into()])
        });
    }
}

#[test]
fn genome_of_the_wrong_task_is_refused() {
    for (file_task, run_task) in [
        (Task::ResourceSharing, Task::Aggregation),
        (Task::Aggregation, Task::ResourceSharing),
    ] {
        fail_case("wrong-task", |dir, out| {
            let g = dir.path("genome.json");
            std::fs::write(&g, Genome::random(file_task, 2).to_json()).unwrap();
            let g = g.to_str().unwrap().to_string();
            let args = owned(&simulate_args(run_task.name(), &g, "2", out));
            let mentions = vec![
                g,
                file_task.n_inputs().to_string(),
                run_task.n_inputs().to_string(),
                "input".into(),
            ];
            (args, mentions)
        });
    }
}

#[test]
fn bad_random_genome_spec_is_refused() {
    fail_case("random-spec", |_, out| {
        (
            owned(&simulate_args("aggregation", "random:abc", "2", out)),
            owned(&["random:abc"]),
        )
    });
}

#[test]
fn zero_sims_or_steps_are_refused() {
    fail_case("sims0", |_, out| {
        (
            owned(&simulate_args("aggregation", "random:1", "0", out)),
            owned(&["--sims"]),
        )
    });
    fail_case("steps0", |_, out| {
        let mut a = owned(&simulate_args("resource-sharing", "random:1", "2", out));
        a[10] = "0".into();
        (a, owned(&["--steps"]))
    });
}

#[test]
fn output_in_a_nonexistent_directory_is_refused() {
    fail_case("nodir", |dir, _| {
        let missing = dir.path("no-such-dir");
        let out = missing.join("x.parquet").to_str().unwrap().to_string();
        let args = owned(&simulate_args("aggregation", "random:1", "2", &out));
        (args, vec![missing.to_str().unwrap().to_string()])
    });
}

#[test]
fn output_under_a_regular_file_is_refused() {
    fail_case("underfile", |dir, _| {
        let file = dir.path("plain-file");
        std::fs::write(&file, "not a directory").unwrap();
        let out = file.join("x.parquet").to_str().unwrap().to_string();
        let args = owned(&simulate_args("aggregation", "random:1", "2", &out));
        (args, vec![file.to_str().unwrap().to_string()])
    });
}

#[test]
fn output_that_is_a_directory_is_refused() {
    fail_case("outdir", |dir, _| {
        let d = dir.path("a-directory.parquet");
        std::fs::create_dir(&d).unwrap();
        let d = d.to_str().unwrap().to_string();
        let args = owned(&simulate_args("aggregation", "random:1", "2", &d));
        (args, vec![d, "directory".into()])
    });
}

#[test]
fn output_in_a_read_only_directory_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = Tmp::new("readonly");
    let ro = dir.path("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root (and some sandboxes) may write regardless of the mode: nothing to test then.
    let probe = ro.join("probe");
    if std::fs::write(&probe, b"x").is_ok() {
        let _ = std::fs::remove_file(&probe);
        eprintln!("read-only directory is writable here (running as root?): check skipped");
    } else {
        let out = ro.join("x.parquet");
        let args = simulate_args("aggregation", "random:1", "2", out.to_str().unwrap());
        let o = swarmtrace(&args, None);
        let stderr = text(&o.stderr);
        assert!(
            !o.status.success() && !stderr.contains("panicked"),
            "{stderr}"
        );
        assert!(stderr.contains(out.to_str().unwrap()), "{stderr}");
        assert_eq!(
            std::fs::read_dir(&ro).unwrap().count(),
            0,
            "files left in {ro:?}"
        );
    }
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn a_write_error_mid_run_leaves_nothing_behind() {
    // The file-size limit makes a write fail once the file passes 64 KiB (SIGXFSZ ignored,
    // so the write returns EFBIG instead of killing the process); the limit applies to
    // root too. The trace of 40 full simulations is far larger.
    let dir = Tmp::new("efbig");
    let out = dir.path("big.parquet");
    let script = format!(
        "trap '' XFSZ; ulimit -f 128 && exec \"$0\" simulate --task aggregation --genome random:1 \
         --sims 40 --out '{}'",
        out.display()
    );
    let o = Command::new("sh")
        .arg("-c")
        .arg(&script)
        .arg(env!("CARGO_BIN_EXE_swarmtrace"))
        .env_remove("RAYON_NUM_THREADS")
        .output()
        .unwrap();
    let stderr = text(&o.stderr);
    assert!(
        !o.status.success(),
        "succeeded despite the file-size limit: {stderr}"
    );
    assert!(
        o.status.code().is_some(),
        "killed by a signal: {} {stderr}",
        o.status
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains(out.to_str().unwrap()),
        "error does not name the file: {stderr}"
    );
    assert_eq!(dir.entries(), Vec::<String>::new(), "left behind");
}

#[test]
fn a_failed_command_leaves_an_existing_output_untouched() {
    let dir = Tmp::new("existing");
    let out = dir.path("keep.parquet");
    std::fs::write(&out, b"previous contents").unwrap();
    let g = dir.path("bad.json");
    std::fs::write(&g, "{").unwrap();
    for args in [
        simulate_args(
            "aggregation",
            g.to_str().unwrap(),
            "2",
            out.to_str().unwrap(),
        ),
        simulate_args("aggregation", "random:1", "0", out.to_str().unwrap()),
    ] {
        let o = swarmtrace(&args, None);
        assert!(!o.status.success());
        assert!(!text(&o.stderr).contains("panicked"));
        assert_eq!(std::fs::read(&out).unwrap(), b"previous contents");
        assert_eq!(
            dir.entries(),
            vec!["bad.json".to_string(), "keep.parquet".to_string()]
        );
    }
}

#[test]
fn two_thousand_aggregation_simulations_stay_under_300_mb() {
    let dir = Tmp::new("memory");
    let out = dir.path("big.parquet");
    let o = run_ok(
        &[
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "2000",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    let stderr = text(&o.stderr);
    let line = stderr
        .lines()
        .find(|l| l.starts_with("peak RSS"))
        .unwrap_or_else(|| panic!("no `peak RSS` line on stderr:\n{stderr}"));
    let mb: f64 = line
        .split_whitespace()
        .nth(2)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("unreadable line `{line}`"));
    assert!(mb < 300.0, "peak RSS {mb} MB (line `{line}`)");
    // Every simulation was written, at full length.
    let r = TraceReader::open(&out).unwrap();
    assert_eq!(r.num_row_groups(), 2000);
    assert_eq!(r.metadata()["steps"], 2500);
    eprintln!(
        "{line}; file {} bytes",
        std::fs::metadata(&out).unwrap().len()
    );
}
