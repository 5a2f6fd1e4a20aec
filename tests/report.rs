//! Issue 6: `swarmtrace report` and `swarmtrace export genome`, end to end with the binary
//! on the smoke pipeline: every figure and table is on the page, every plotted number is
//! in a CSV, the page is self-contained and deterministic, bad input gets a clear message
//! and a partial experiment is reported for what it holds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{Tmp, copy_tree, exit2, ok, tree_bytes};

fn swarmtrace(args: &[&str]) -> std::process::Output {
    common::run(args, None)
}

/// The smoke experiment, run once per test binary (never modified: tests copy it).
fn smoke_experiment() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
        // Statics are not dropped: remove the copies of earlier test processes instead.
        for e in std::fs::read_dir(tmp).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(pid) = name.strip_prefix("report-smoke-")
                && !Path::new("/proc").join(pid).exists()
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
        let d = tmp.join(format!("report-smoke-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let pipeline = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml");
        ok(&swarmtrace(&[
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ]));
        let _ = std::fs::remove_dir_all(d.join("report"));
        d
    })
}

/// A private copy of the smoke experiment.
fn smoke_copy(t: &Tmp, name: &str) -> PathBuf {
    let d = t.0.join(name);
    copy_tree(smoke_experiment(), &d);
    d
}

/// Rows of a CSV (no quoted commas in the smoke report) as maps from header to field.
fn csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

const TASKS: [&str; 2] = ["aggregation", "resource-sharing"];

/// `evolution-by-generation.csv` and `evolution-curves.csv` against the run directories,
/// read independently with pyarrow: each run's novelty extremes and mean, archive rows and
/// distinct species per generation, and the curves' medians of them.
fn evolution_csvs_match_the_run_directories(exp: &Path, rep: &Path) {
    let py = common::python(&["pyarrow"]);
    let script = r#"
import sys, os, pyarrow.parquet as pq
exp = sys.argv[1]
def f(x):
    r = repr(x)
    return r[:-2] if r.endswith(".0") else r
for task in sorted(os.listdir(exp)):
    tdir = os.path.join(exp, task)
    if not os.path.isdir(tdir) or task == "report":
        continue
    for tr in sorted(os.listdir(tdir)):
        for run in sorted(os.listdir(os.path.join(tdir, tr))):
            rd = os.path.join(tdir, tr, run)
            gens = sorted(g for g in os.listdir(rd) if g.startswith("gen-") and "." not in g)
            for g in gens:
                pop = pq.read_table(os.path.join(rd, g, "population.parquet")).to_pydict()
                nov = pop["novelty"]
                sp = len(set(pop["species"]))
                ap = os.path.join(rd, g, "archive.parquet")
                if nov[0] is None:
                    cells = ["", "", "", ""]
                else:
                    cells = [f(min(nov)), f(sum(nov) / len(nov)), f(max(nov)),
                             str(pq.read_table(ap).num_rows)]
                print(",".join([task, tr, run[4:], str(int(g[4:]))] + cells + [str(sp)]))
"#;
    let o = std::process::Command::new(py)
        .args(["-c", script, exp.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want: std::collections::BTreeSet<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    let have_text = std::fs::read_to_string(rep.join("evolution-by-generation.csv")).unwrap();
    let mut lines = have_text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "task,treatment,run,generation,novelty_min,novelty_mean,novelty_max,archive_size,species"
    );
    let have: std::collections::BTreeSet<String> = lines.map(str::to_string).collect();
    // Python's repr and Rust's shortest round-trip form agree on f64 (but for the `.0` of
    // whole numbers); the mean is summed in row order in both.
    assert_eq!(have, want);
    // The curves' medians: the median over runs of one (task, treatment, generation).
    let runs = csv(&rep.join("evolution-by-generation.csv"));
    let curves = csv(&rep.join("evolution-curves.csv"));
    let sc0: Vec<f64> = runs
        .iter()
        .filter(|r| r["task"] == "aggregation" && r["treatment"] == "SC" && r["generation"] == "0")
        .map(|r| r["species"].parse().unwrap())
        .collect();
    let c = curves
        .iter()
        .find(|c| {
            c["task"] == "aggregation"
                && c["treatment"] == "SC"
                && c["quantity"] == "species"
                && c["generation"] == "0"
        })
        .unwrap();
    assert_eq!(c["runs"], sc0.len().to_string());
    let mut s = sc0.clone();
    s.sort_by(f64::total_cmp);
    let median = if s.len() % 2 == 1 {
        s[s.len() / 2]
    } else {
        (s[s.len() / 2 - 1] + s[s.len() / 2]) / 2.0
    };
    assert_eq!(c["median"].parse::<f64>().unwrap(), median);
    assert!(
        !curves
            .iter()
            .any(|c| c["treatment"] == "Fit" && c["quantity"].starts_with("novelty")),
        "fitness-only has no novelty curve"
    );
}
const TREATMENTS: [&str; 6] = ["SC", "AS-1", "AS-10", "AS-50", "DD", "Fit"];

#[test]
fn the_smoke_report_has_every_figure_table_and_csv() {
    let t = Tmp::new("full");
    let exp = smoke_copy(&t, "exp");
    let out = ok(&swarmtrace(&["report", exp.to_str().unwrap()]));
    assert!(
        out.contains("index.html") && out.contains("0 incomplete"),
        "{out}"
    );
    let rep = exp.join("report");
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for task in TASKS {
        for id in [
            format!("id=\"task-{task}\""),
            format!("id=\"fig-{task}-boxplots\""),
            format!("id=\"fig-{task}-curves\""),
            format!("id=\"summary-{task}\""),
            format!("id=\"mwu-{task}\""),
        ] {
            assert!(html.contains(&id), "missing {id}");
        }
        // The state-count figure of SC (the id carries the treatment's index).
        let sc_fig = format!("id=\"fig-{task}-");
        assert_eq!(
            html.match_indices(&sc_fig)
                .filter(|(i, _)| html[*i..]
                    .split('"')
                    .nth(1)
                    .unwrap()
                    .ends_with("-sc-state-counts"))
                .count(),
            1,
            "{task}: one state-count figure"
        );
    }
    for id in [
        "id=\"state-counts\"",
        "id=\"runs\"",
        "id=\"methods\"",
        "id=\"provenance\"",
        "id=\"data\"",
        "id=\"status\"",
    ] {
        assert!(html.contains(id), "missing {id}");
    }
    // Two tasks × (boxplots, curves, state counts of SC; novelty min, mean, max, archive,
    // species; every run's fitness, novelty min, mean, max, archive, species).
    assert_eq!(html.matches("<svg ").count(), 28);
    assert_eq!(html.matches("</svg>").count(), 28);
    for task in TASKS {
        for q in [
            "novelty-min",
            "novelty-mean",
            "novelty-max",
            "archive",
            "species",
        ] {
            assert!(
                html.contains(&format!("id=\"fig-{task}-{q}\"")),
                "{task} {q}"
            );
            assert!(
                html.contains(&format!("id=\"fig-{task}-runs-{q}\"")),
                "{task} {q}"
            );
        }
        assert!(html.contains(&format!("id=\"fig-{task}-runs-fitness\"")));
        // Every run's curves sit behind a toggle, closed when the page opens.
        assert!(html.contains(&format!("<details id=\"runs-{task}\" class=\"every-run\">")));
    }
    evolution_csvs_match_the_run_directories(&exp, &rep);
    assert!(html.contains("Complete: all 24 runs"));
    // The three sampled generations (early, middle, last of 3: 0, 1, 2, counted from 0
    // as the directories are) in each boxplot figure.
    assert_eq!(html.matches(">generation 0</text>").count(), 2);
    assert_eq!(html.matches(">generation 2</text>").count(), 2);
    assert_eq!(html.matches(">generation 3</text>").count(), 0);
    // Provenance: pipeline, hash, seed, software, manifest hash.
    let ej: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exp.join("experiment.json")).unwrap())
            .unwrap();
    assert!(html.contains(ej["pipeline_hash"].as_str().unwrap()));
    assert!(html.contains(&format!("swarmtrace {}", env!("CARGO_PKG_VERSION"))));
    assert!(html.contains("<dt>experiment seed</dt><dd>7</dd>"));
    let manifest = blake3::hash(&std::fs::read(exp.join("manifest.json")).unwrap())
        .to_hex()
        .to_string();
    assert!(
        html.contains(&manifest),
        "manifest hash {manifest} not on the page"
    );
    assert!(
        html.contains("linear interpolation"),
        "the quartile method is stated"
    );
    // Self-contained: no scripts, no external resources of any kind.
    for bad in [
        "<script",
        "http:",
        "https:",
        "url(",
        "@import",
        "<link",
        "<img",
        "<iframe",
        "@font-face",
    ] {
        assert!(!html.contains(bad), "the page contains {bad}");
    }

    // Every CSV exists and holds what the figures plot.
    let names: Vec<String> = tree_bytes(&rep).into_keys().collect();
    for f in swarmtrace::report::csv::CSV_NAMES {
        assert!(names.contains(&f.to_string()), "missing {f}");
        assert!(html.contains(&format!("href=\"{f}\"")), "{f} not linked");
    }
    let by_gen = csv(&rep.join("fitness-by-generation.csv"));
    assert_eq!(by_gen.len(), 2 * 6 * 2 * 3);
    let runs = csv(&rep.join("runs.csv"));
    assert_eq!(runs.len(), 24);
    assert!(
        runs.iter()
            .all(|r| r["status"] == "complete" && r["seed"] == "7")
    );
    let boxes = csv(&rep.join("fitness-boxplots.csv"));
    assert_eq!(boxes.len(), 2 * 3 * 6);
    assert!(boxes.iter().all(|r| r["runs"] == "2"));
    let curves = csv(&rep.join("fitness-curves.csv"));
    assert_eq!(curves.len(), 2 * 6 * 3);
    let tests = csv(&rep.join("mann-whitney.csv"));
    assert_eq!(tests.len(), 2 * 3 * 15);
    let sc = csv(&rep.join("state-counts.csv"));
    assert_eq!(sc.len(), 2 * 3);
    assert!(
        sc.iter()
            .all(|r| r["treatment"] == "SC" && r["runs"] == "2")
    );
    for r in &sc {
        let (s, p, a): (f64, f64, f64) = (
            r["mean_states"].parse().unwrap(),
            r["mean_shared_population"].parse().unwrap(),
            r["mean_shared_archive"].parse().unwrap(),
        );
        assert!(s > 0.0 && p <= s && a <= s, "{r:?}");
        if r["generation"] == "1" {
            assert_eq!(a, 0.0, "the archive is empty at the start of generation 1");
        }
    }
    assert_eq!(csv(&rep.join("state-counts-runs.csv")).len(), 2 * 2 * 3);

    // The numbers agree with each other: the best so far of the CSV is the running maximum
    // of the post-evaluations, the boxplot median is the median of the samples, and each
    // p-value is the test of the samples.
    for r in &by_gen {
        let run: Vec<f64> = by_gen
            .iter()
            .filter(|q| {
                q["task"] == r["task"] && q["treatment"] == r["treatment"] && q["run"] == r["run"]
            })
            .filter(|q| {
                q["generation"].parse::<u32>().unwrap() <= r["generation"].parse::<u32>().unwrap()
            })
            .map(|q| q["post_harmonic_mean"].parse().unwrap())
            .collect();
        let best = run.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(r["best_so_far"].parse::<f64>().unwrap(), best);
    }
    let samples = csv(&rep.join("fitness-samples.csv"));
    let values = |task: &str, g: &str, tr: &str| -> Vec<f64> {
        samples
            .iter()
            .filter(|s| s["task"] == task && s["generation"] == g && s["treatment"] == tr)
            .map(|s| s["best_so_far"].parse().unwrap())
            .collect()
    };
    for b in &boxes {
        let v = values(&b["task"], &b["generation"], &b["treatment"]);
        let s = swarmtrace::report::stats::summarise(&v).unwrap();
        assert_eq!(b["median"].parse::<f64>().unwrap(), s.median);
    }
    for r in &tests {
        let x = values(&r["task"], &r["generation"], &r["treatment_a"]);
        let y = values(&r["task"], &r["generation"], &r["treatment_b"]);
        let m = swarmtrace::report::stats::mann_whitney_u(&x, &y).unwrap();
        assert_eq!(r["p_value"].parse::<f64>().unwrap(), m.p);
        assert_eq!(r["significant"], (m.p < 0.05).to_string());
    }
    for task in TASKS {
        for tr in TREATMENTS {
            assert!(
                html.contains(&format!("{tr}</td>")) || html.contains(&format!("{tr} vs")),
                "{task} {tr}"
            );
        }
    }
}

#[test]
fn the_report_is_deterministic_and_independent_of_where_the_experiment_lies() {
    let t = Tmp::new("determinism");
    let a = smoke_copy(&t, "a");
    let b = smoke_copy(&t, "b");
    ok(&swarmtrace(&["report", a.to_str().unwrap()]));
    ok(&swarmtrace(&[
        "report",
        a.to_str().unwrap(),
        "--out",
        t.0.join("again").to_str().unwrap(),
    ]));
    ok(&swarmtrace(&["report", b.to_str().unwrap()]));
    let first = tree_bytes(&a.join("report"));
    assert_eq!(first.len(), 11);
    assert_eq!(first, tree_bytes(&t.0.join("again")));
    assert_eq!(first, tree_bytes(&b.join("report")));
}

#[test]
fn bad_directories_get_a_clear_message() {
    let t = Tmp::new("bad");
    let nowhere = t.0.join("nowhere");
    let e = exit2(&swarmtrace(&["report", nowhere.to_str().unwrap()]));
    assert!(e.contains("nowhere") && e.contains("does not exist"), "{e}");

    let empty = t.0.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = exit2(&swarmtrace(&["report", empty.to_str().unwrap()]));
    assert!(
        e.contains("no experiment.json") && e.contains("swarmtrace run"),
        "{e}"
    );

    // An experiment directory with no run in it.
    let bare = t.0.join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    for f in ["experiment.json", "pipeline.toml"] {
        std::fs::copy(smoke_experiment().join(f), bare.join(f)).unwrap();
    }
    let e = exit2(&swarmtrace(&["report", bare.to_str().unwrap()]));
    assert!(
        e.contains("no runs to report")
            && e.contains("24 runs")
            && e.contains("gen-0000/post-evaluation.parquet"),
        "{e}"
    );
    assert!(!bare.join("report").exists(), "nothing written on failure");

    // A run directory given instead of the experiment.
    let run = smoke_experiment().join("aggregation/SC/run-0");
    let e = exit2(&swarmtrace(&[
        "report",
        run.to_str().unwrap(),
        "--out",
        t.0.join("r").to_str().unwrap(),
    ]));
    assert!(e.contains("is a run directory"), "{e}");
}

#[test]
fn runs_of_another_pipeline_are_refused_by_name() {
    let t = Tmp::new("other");
    let exp = smoke_copy(&t, "exp");
    let rj = exp.join("resource-sharing/DD/run-1/run.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rj).unwrap()).unwrap();
    v["spec"]["pipeline_hash"] = "0123456789abcdef0123".into();
    v["spec"]["experiment"] = "elsewhere".into();
    std::fs::write(&rj, serde_json::to_string(&v).unwrap()).unwrap();
    let e = exit2(&swarmtrace(&["report", exp.to_str().unwrap()]));
    assert!(
        e.contains("another pipeline")
            && e.contains(
                "resource-sharing/DD/run-1 is a run of pipeline `elsewhere` (hash 0123456789ab)"
            )
            && e.contains("`smoke`"),
        "{e}"
    );
}

#[test]
fn a_partial_experiment_is_reported_for_what_it_holds() {
    let t = Tmp::new("partial");
    let exp = smoke_copy(&t, "exp");
    // A gap: generation 2 of one run removed, generation 3 left behind.
    std::fs::remove_dir_all(exp.join("aggregation/SC/run-1/gen-0001")).unwrap();
    // A run that stopped after its first generation.
    for g in ["gen-0001", "gen-0002"] {
        std::fs::remove_dir_all(exp.join("resource-sharing/AS-10/run-0").join(g)).unwrap();
    }
    // A run that never started.
    std::fs::remove_dir_all(exp.join("resource-sharing/Fit/run-0")).unwrap();
    // A state-count run missing one characterisation file.
    std::fs::remove_file(exp.join("resource-sharing/SC/run-0/gen-0002/characterisations.parquet"))
        .unwrap();
    let o = swarmtrace(&["report", exp.to_str().unwrap()]);
    let out = ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(out.contains("4 incomplete"), "{out}");
    assert!(err.contains("incomplete run aggregation/SC/run-1"), "{err}");
    let rep = exp.join("report");
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(
        html.contains("Incomplete experiment: 4 of 24 runs are incomplete"),
        "status banner"
    );
    assert!(html.contains("<code>aggregation/SC/run-1</code> (1 of 3 generations read): gen-0001 missing while 1 later generation(s) are present"));
    assert!(html.contains("<code>resource-sharing/AS-10/run-0</code> (1 of 3 generations read): gen-0001 to gen-0002 missing"));
    assert!(html.contains(
        "<code>resource-sharing/Fit/run-0</code> (0 of 3 generations read): no run directory"
    ));
    assert!(html.contains("resource-sharing/SC/run-0</code> (3 of 3 generations read): gen-0002/characterisations.parquet"));
    let runs = csv(&rep.join("runs.csv"));
    let status: BTreeMap<String, String> = runs
        .iter()
        .map(|r| (r["directory"].clone(), r["status"].clone()))
        .collect();
    assert_eq!(status["aggregation/SC/run-1"], "partial");
    assert_eq!(status["resource-sharing/Fit/run-0"], "absent");
    assert_eq!(status["aggregation/SC/run-0"], "complete");
    // The boxes at generations 1 and 2 hold the runs that reached them.
    let boxes = csv(&rep.join("fitness-boxplots.csv"));
    let n = |task: &str, g: &str, tr: &str| -> String {
        boxes
            .iter()
            .find(|b| b["task"] == task && b["generation"] == g && b["treatment"] == tr)
            .unwrap()["runs"]
            .clone()
    };
    assert_eq!(n("aggregation", "0", "SC"), "2");
    assert_eq!(n("aggregation", "2", "SC"), "1");
    assert_eq!(n("resource-sharing", "2", "AS-10"), "1");
    assert_eq!(n("resource-sharing", "0", "Fit"), "1");
    let tests = csv(&rep.join("mann-whitney.csv"));
    let t_sc = tests
        .iter()
        .find(|r| {
            r["task"] == "aggregation"
                && r["generation"] == "2"
                && (r["treatment_a"] == "SC" || r["treatment_b"] == "SC")
                && (r["treatment_a"] == "AS-1" || r["treatment_b"] == "AS-1")
        })
        .unwrap();
    let n_sc = if t_sc["treatment_a"] == "SC" {
        &t_sc["n_a"]
    } else {
        &t_sc["n_b"]
    };
    let n_as = if t_sc["treatment_a"] == "SC" {
        &t_sc["n_b"]
    } else {
        &t_sc["n_a"]
    };
    assert_eq!((n_sc.as_str(), n_as.as_str()), ("1", "2"));
    let sc = csv(&rep.join("state-counts-runs.csv"));
    assert_eq!(
        sc.iter()
            .filter(|r| r["task"] == "resource-sharing")
            .count(),
        2 + 3,
        "run 0 stops before generation 2"
    );
    assert!(
        html.contains(">n=1</text>"),
        "short boxes are labelled with their n"
    );
}

#[test]
fn genome_export_writes_json_and_dot() {
    let t = Tmp::new("genome");
    let exp = smoke_experiment();
    let champion = exp.join("aggregation/SC/run-0/gen-0002/champion.json");
    let dot = ok(&swarmtrace(&[
        "export",
        "genome",
        champion.to_str().unwrap(),
        "--format",
        "dot",
    ]));
    assert!(
        dot.starts_with("digraph genome {") && dot.trim_end().ends_with('}'),
        "{dot}"
    );
    for s in [
        "subgraph cluster_inputs",
        "subgraph cluster_outputs",
        "label=\"s_near\"",
        "e_halt",
        "rankdir=LR",
    ] {
        assert!(dot.contains(s), "missing {s}");
    }
    let out = t.0.join("g.json");
    ok(&swarmtrace(&[
        "export",
        "genome",
        champion.to_str().unwrap(),
        "--format",
        "json",
        "--out",
        out.to_str().unwrap(),
    ]));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&champion).unwrap()).unwrap();
    assert_eq!(v["genome"], file, "the export holds the genome as it is");
    assert_eq!(v["task"], "aggregation");
    assert_eq!(
        v["network"]["links"].as_array().unwrap().len(),
        file["links"].as_array().unwrap().len()
    );

    // The same genome from genomes.parquet by id (the champion's id from the report CSV).
    let r = Tmp::new("genome-report");
    ok(&swarmtrace(&[
        "report",
        exp.to_str().unwrap(),
        "--out",
        r.0.to_str().unwrap(),
    ]));
    let id = csv(&r.0.join("fitness-by-generation.csv"))
        .into_iter()
        .find(|q| {
            q["task"] == "aggregation"
                && q["treatment"] == "SC"
                && q["run"] == "0"
                && q["generation"] == "2"
        })
        .unwrap()["genome_id"]
        .clone();
    let parquet = exp.join("aggregation/SC/run-0/gen-0002/genomes.parquet");
    let j = ok(&swarmtrace(&[
        "export",
        "genome",
        parquet.to_str().unwrap(),
        "--id",
        &id,
    ]));
    let w: serde_json::Value = serde_json::from_str(&j).unwrap();
    assert_eq!(w["genome"], file);

    let e = exit2(&swarmtrace(&[
        "export",
        "genome",
        parquet.to_str().unwrap(),
    ]));
    assert!(e.contains("--id"), "{e}");
    let e = exit2(&swarmtrace(&[
        "export",
        "genome",
        parquet.to_str().unwrap(),
        "--id",
        "999999",
    ]));
    assert!(e.contains("no genome with id 999999"), "{e}");
}
