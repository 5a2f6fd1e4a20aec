//! `swarmtrace explore` (issue 37): the maps against an independent NumPy computation,
//! same run → same bytes at any thread count, re-simulated paths equal to the recorded
//! ones, the measures compared on an experiment, the report's link, the size bound of a
//! demo run, and bad input refused with the file named.

mod common;
use common::{Tmp, exit2, python, root, run, run_ok, text};

use std::path::{Path, PathBuf};

/// A small pipeline whose archive grows fast enough for the maps to be aligned.
const PIPELINE: &str = r#"name = "explore"
seed = 3
runs = 1
traces = "every:3"
[tasks.aggregation]
generations = 7
[evaluation]
sims = 2
steps = 200
post_sims = 2
[neat]
population = 16
[novelty]
k = 3
archive_probability = 0.3
[treatments.SC]
measure = "state-count"
[treatments.AS-10]
measure = "average-state"
windows = 10
[treatments.Fit]
measure = "fitness"
"#;

/// The experiment of [`PIPELINE`] in `t`.
fn experiment(t: &Tmp) -> PathBuf {
    experiment_of(t, PIPELINE)
}

/// The experiment of the pipeline `text` in `t` (`t/exp`, its pipeline `t/explore.toml`).
fn experiment_of(t: &Tmp, text: &str) -> PathBuf {
    let p = t.join("explore.toml");
    std::fs::write(&p, text).unwrap();
    let exp = t.join("exp");
    run_ok(
        &[
            "run",
            p.to_str().unwrap(),
            "--out",
            exp.to_str().unwrap(),
            "-q",
        ],
        Some("2"),
    );
    exp
}

/// The JSON data of an explorer page.
fn data(page: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(page).unwrap();
    let start = html
        .find("<script id=\"data\" type=\"application/json\">")
        .unwrap();
    let rest = &html[start..];
    let body = &rest[rest.find('>').unwrap() + 1..rest.find("</script>").unwrap()];
    serde_json::from_str(&body.replace("<\\/", "</")).unwrap()
}

/// Runs `explore --experiment EXP --task aggregation --run 0` (into `out`, else its
/// default place) and returns the page's data.
fn experiment_page(exp: &Path, out: Option<&Path>) -> serde_json::Value {
    let mut args = vec![
        "explore",
        "--experiment",
        exp.to_str().unwrap(),
        "--task",
        "aggregation",
        "--run",
        "0",
    ];
    if let Some(o) = out {
        args.extend(["--out", o.to_str().unwrap()]);
    }
    run_ok(&args, Some("2"));
    let dir = out.map_or_else(|| exp.join("explore/aggregation/run-0"), Path::to_path_buf);
    data(&dir.join("index.html"))
}

fn explore(run_dir: &Path, out: &Path, extra: &[&str], threads: &str) {
    let mut args = vec![
        "explore",
        run_dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    run_ok(&args, Some(threads));
}

#[test]
fn maps_equal_numpy_eigenvectors_and_same_run_gives_same_bytes() {
    let t = Tmp::new("explore-mds");
    let exp = experiment(&t);
    let py = python(&["numpy", "pyarrow"]);
    let script = root().join("tests/python/explore_mds.py");
    let mut pages = Vec::new();
    for (treatment, threads) in [("SC", "1"), ("AS-10", "2"), ("SC", "2")] {
        let rd = exp.join("aggregation").join(treatment).join("run-0");
        let out = t.join(&format!("ex-{treatment}-{threads}"));
        explore(&rd, &out, &[], threads);
        let page = out.join("index.html");
        let o = std::process::Command::new(&py)
            .args([script.as_os_str(), rd.as_os_str(), page.as_os_str()])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{treatment}: {}{}",
            text(&o.stdout),
            text(&o.stderr)
        );
        let d = data(&page);
        let gens = d["runs"][0]["gens"].as_array().unwrap();
        assert_eq!(gens.len(), 7);
        // The alignment was fitted somewhere (so the check above went through it).
        assert!(gens.iter().any(|g| g["shared"].as_u64().unwrap() >= 3));
        pages.push((rd, page));
    }
    // The check can fail: the SC page against the AS-10 run's distances.
    let o = std::process::Command::new(&py)
        .args([
            script.as_os_str(),
            pages[1].0.as_os_str(),
            pages[0].1.as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "a mismatched page passed: {}",
        text(&o.stdout)
    );
    // A pruned run (no distances.parquet, as scripts/replicate.sh --prune leaves it): the
    // distances recomputed from the characterisations give the same page.
    let pruned = t.join("pruned");
    common::copy_tree(&pages[0].0, &pruned);
    for g in 0..7 {
        std::fs::remove_file(pruned.join(format!("gen-{g:04}/distances.parquet"))).unwrap();
    }
    let out = t.join("ex-pruned");
    explore(&pruned, &out, &[], "2");
    let again = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(again.contains("\"recomputed\":true"));
    assert_eq!(
        again.replace("\"recomputed\":true", "\"recomputed\":false"),
        std::fs::read_to_string(&pages[0].1).unwrap()
    );
    // -j 1 and -j 2: the same bytes.
    assert_eq!(
        std::fs::read(&pages[0].1).unwrap(),
        std::fs::read(&pages[2].1).unwrap()
    );
}

#[test]
fn resimulated_paths_are_the_recorded_ones_and_the_page_says_which() {
    let t = Tmp::new("explore-resim");
    let exp = experiment(&t);
    let rd = exp.join("aggregation/SC/run-0");
    let copy = t.join("copy");
    common::copy_tree(&rd, &copy);
    std::fs::remove_file(copy.join("gen-0003/traces.parquet")).unwrap();
    let (a, b) = (t.join("a"), t.join("b"));
    explore(&rd, &a, &[], "2");
    explore(&copy, &b, &["--resimulate", "all"], "2");
    let (da, db) = (data(&a.join("index.html")), data(&b.join("index.html")));
    let gen3 = &da["runs"][0]["gens"][3]["pop"];
    let mut n = 0;
    for p in gen3.as_array().unwrap() {
        let id = p[0].to_string();
        let (pa, pb) = (&da["runs"][0]["paths"][&id], &db["runs"][0]["paths"][&id]);
        assert_eq!(pa["src"], "r");
        assert_eq!(pb["src"], "s");
        assert_eq!(pa["sims"], pb["sims"], "genome {id}");
        assert_eq!(pa["sims"].as_array().unwrap().len(), 2);
        n += 1;
    }
    assert_eq!(n, 16);
    // With the default, a generation without traces has its fittest and most novel only.
    let d = data(&a.join("index.html"));
    let pop1: Vec<String> = d["runs"][0]["gens"][1]["pop"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[0].to_string())
        .collect();
    let with: Vec<&String> = pop1
        .iter()
        .filter(|id| !d["runs"][0]["paths"][id.as_str()].is_null())
        .collect();
    assert!((1..=2).contains(&with.len()), "{with:?}");
    assert_eq!(d["runs"][0]["paths"][with[0].as_str()]["src"], "s");
}

#[test]
fn an_experiment_page_puts_the_treatments_side_by_side_and_the_report_links_it() {
    let t = Tmp::new("explore-exp");
    let exp = experiment(&t);
    let e = exp.to_str().unwrap();
    let d = experiment_page(&exp, None);
    let names: Vec<&str> = d["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["treatment"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["SC", "AS-10", "Fit"]);
    assert_eq!(d["cmp"]["measures"], serde_json::json!(["SC", "AS-10"]));
    // Three runs × the kept generations 0, 3 and 6.
    let mapped = d["cmp"]["mapped"].as_array().unwrap();
    assert_eq!(mapped.len(), 9);
    for m in mapped {
        let rho = m["rho"][0][2].as_f64().unwrap();
        assert!((-1.0..=1.0).contains(&rho));
    }
    // SC's population under SC's measure, recharacterised from its traces: the map of its
    // stored distances (the same numbers, the same sign convention).
    let stored = &d["runs"][0]["gens"][3];
    let cmp = mapped
        .iter()
        .find(|m| m["run"] == 0 && m["g"] == 3)
        .unwrap();
    assert_eq!(cmp["maps"][0]["share"], stored["share"]);
    // The report links the explorer once it exists.
    run_ok(&["report", e, "-q"], Some("2"));
    let report = std::fs::read_to_string(exp.join("report/index.html")).unwrap();
    assert!(
        report.contains("../explore/aggregation/run-0/index.html"),
        "no link in the report"
    );
    // verify still passes: the explorer is not an artefact of the experiment.
    run_ok(&["verify", e, "-q"], Some("2"));
}

#[test]
fn bad_input_is_refused_naming_the_file() {
    let t = Tmp::new("explore-bad");
    let exp = experiment(&t);
    let rd = exp.join("aggregation/SC/run-0");
    let out = t.join("out");
    let o = |args: &[&str]| run(args, Some("2"));
    // Not a run.
    let empty = t.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = exit2(&o(&[
        "explore",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(e.contains("run.json"), "{e}");
    // Fitness-only.
    let fit = exp.join("aggregation/Fit/run-0");
    let e = exit2(&o(&[
        "explore",
        fit.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(e.contains("fitness-only"), "{e}");
    // A truncated distances file.
    let copy = t.join("copy");
    common::copy_tree(&rd, &copy);
    let dp = copy.join("gen-0002/distances.parquet");
    let bytes = std::fs::read(&dp).unwrap();
    std::fs::write(&dp, &bytes[..bytes.len() / 2]).unwrap();
    let e = exit2(&o(&[
        "explore",
        copy.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(e.contains("gen-0002/distances.parquet"), "{e}");
    // An output inside the run; no --out.
    let inside = rd.join("explore");
    let e = exit2(&o(&[
        "explore",
        rd.to_str().unwrap(),
        "--out",
        inside.to_str().unwrap(),
    ]));
    assert!(e.contains("run"), "{e}");
    let e = exit2(&o(&["explore", rd.to_str().unwrap()]));
    assert!(e.contains("--out"), "{e}");
    // A run index the experiment does not have.
    let e = exit2(&o(&[
        "explore",
        "--experiment",
        exp.to_str().unwrap(),
        "--task",
        "aggregation",
        "--run",
        "5",
    ]));
    assert!(e.contains("no run 5"), "{e}");
    assert!(!out.exists());
}

/// Issue 37 item 5: the explorer of a demo run is at most 20 MB (resource sharing: the
/// longer task, 50 generations; aggregation's explorer is 2.1 MB).
#[test]
fn the_explorer_of_a_demo_run_is_at_most_20_mb() {
    let t = Tmp::new("explore-size");
    let rd = t.join("run");
    run_ok(
        &[
            "evolve",
            "--pipeline",
            root().join("pipelines/demo.toml").to_str().unwrap(),
            "--task",
            "resource-sharing",
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            rd.to_str().unwrap(),
            "-q",
        ],
        None,
    );
    let out = t.join("ex");
    explore(&rd, &out, &[], "2");
    let bytes = std::fs::metadata(out.join("index.html")).unwrap().len();
    assert!(bytes <= 20_000_000, "{bytes} bytes");
    let d = data(&out.join("index.html"));
    assert_eq!(d["runs"][0]["gens"].as_array().unwrap().len(), 50);
}

/// "Measures side by side" with an external treatment: the numpy average state
/// (`pipelines/external/average_state.py`, W = 10) is handed each kept trace as
/// `recharacterise --treatment` hands it, and is compared with the built-in measures. It
/// equals the built-in AS-10 within 1e-12, so the two agree at ρ = 1 on every population
/// and their maps are the same; and the external treatment's own population, re-handed to
/// its program, maps as its stored distances do.
#[test]
fn an_experiment_page_compares_an_external_treatment_beside_the_built_in_ones() {
    let py = python(&["numpy", "pyarrow"]);
    let script = root().join("pipelines/external/average_state.py");
    let text = PIPELINE.replace(
        "[treatments.Fit]",
        &format!(
            "[treatments.PyAS-10]\nmeasure = \"external\"\n\
             command = [\"{}\", \"{}\", \"--windows\", \"10\"]\noutput = \"vector\"\n\
             distance = \"manhattan\"\nfiles = [\"{}\"]\ncolumns = [\"s_*\", \"e_*\"]\n\
             [treatments.Fit]",
            py.display(),
            script.display(),
            script.display()
        ),
    );
    let t = Tmp::new("explore-ext");
    let exp = experiment_of(&t, &text);
    let d = experiment_page(&exp, None);
    assert_eq!(
        d["cmp"]["measures"],
        serde_json::json!(["SC", "AS-10", "PyAS-10"])
    );
    let mapped = d["cmp"]["mapped"].as_array().unwrap();
    // Four runs × the kept generations 0, 3 and 6.
    assert_eq!(mapped.len(), 12);
    for m in mapped {
        // The pairs in order: (SC, AS-10), (SC, PyAS-10), (AS-10, PyAS-10).
        let rho = &m["rho"][2];
        assert_eq!((rho[0].as_u64(), rho[1].as_u64()), (Some(1), Some(2)));
        let r = rho[2].as_f64().unwrap();
        assert!(r > 0.999_999, "AS-10 and PyAS-10 disagree: ρ {r}");
        let (a, b) = (&m["maps"][1]["xy"], &m["maps"][2]["xy"]);
        let (a, b) = (a.as_array().unwrap(), b.as_array().unwrap());
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(b) {
            for k in 0..2 {
                let (p, q) = (p[k].as_f64().unwrap(), q[k].as_f64().unwrap());
                assert!((p - q).abs() < 1e-6, "the maps differ: {p} against {q}");
            }
        }
    }
    // PyAS-10's own run (the page's third): its population re-handed to the program maps
    // as the run's stored distances do.
    let stored = &d["runs"][2]["gens"][3];
    let cmp = mapped
        .iter()
        .find(|m| m["run"] == 2 && m["g"] == 3)
        .unwrap();
    assert_eq!(cmp["maps"][2]["share"], stored["share"]);
}

/// The columns of a population file: genome ids, and per id its species, NSGA-II front
/// and crowding (null when the column is absent or the value null), and its criterion.
#[allow(clippy::type_complexity)]
fn population_columns(
    path: &Path,
) -> std::collections::BTreeMap<u32, (Option<u32>, Option<u32>, Option<f64>, Option<f64>)> {
    use arrow_array::{Array, Float64Array, UInt32Array};
    let mut out = std::collections::BTreeMap::new();
    for b in common::parquet_batches(path) {
        let u = |name: &str, i: usize| {
            b.column_by_name(name).and_then(|c| {
                let a = c.as_any().downcast_ref::<UInt32Array>().unwrap();
                a.is_valid(i).then(|| a.value(i))
            })
        };
        let f = |name: &str, i: usize| {
            b.column_by_name(name)
                .map(|c| c.as_any().downcast_ref::<Float64Array>().unwrap().value(i))
        };
        for i in 0..b.num_rows() {
            let id = u("genome_id", i).unwrap();
            out.insert(
                id,
                (
                    u("species", i),
                    u("front", i),
                    f("crowding", i),
                    f("criterion", i),
                ),
            );
        }
    }
    out
}

/// An NSGA-II run (whose `population.parquet` leaves `species` null for the individuals
/// its selection did not keep) is mapped like any other: its page lists those species as
/// null, one for each null of the file, and each individual's front and crowding distance
/// as the file has them (infinite ones as "inf"); a PMCNS run's page gives each
/// generation's criterion, and a blend run's none of the three.
#[test]
fn nsga2_and_pmcns_runs_are_mapped_with_what_their_method_decided() {
    let t = Tmp::new("explore-nsga2");
    let text = PIPELINE.replace(
        "[treatments.Fit]",
        "[treatments.NSGA2-SC]\nmeasure = \"state-count\"\ncombine = \"nsga2\"\n\
         [treatments.PMCNS-SC]\nmeasure = \"state-count\"\ncombine = \"pmcns\"\npercentile = 0.5\nsmoothing = 0.5\n\
         [treatments.Fit]",
    );
    let exp = experiment_of(&t, &text);
    let (mut nulls, mut ends) = (0, 0);
    for treatment in ["NSGA2-SC", "PMCNS-SC", "SC"] {
        let rd = exp.join(format!("aggregation/{treatment}/run-0"));
        let out = t.join(&format!("page-{treatment}"));
        explore(&rd, &out, &[], "2");
        let d = data(&out.join("index.html"));
        let gens = d["runs"][0]["gens"].as_array().unwrap();
        assert_eq!(gens.len(), 7);
        for (g, gn) in gens.iter().enumerate() {
            let stored = population_columns(&rd.join(format!("gen-{g:04}/population.parquet")));
            let pop = gn["pop"].as_array().unwrap();
            assert_eq!(pop.len(), stored.len(), "{treatment} generation {g}");
            let first = stored.values().next().unwrap();
            // The page's numbers have six significant digits.
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * b.abs();
            match (gn["crit"].as_f64(), first.3) {
                (Some(a), Some(b)) => assert!(close(a, b), "{treatment} generation {g}"),
                (a, b) => assert_eq!(a, b, "{treatment} generation {g}"),
            }
            assert_eq!(first.3.is_some(), treatment == "PMCNS-SC");
            for row in pop {
                let id = row[0].as_u64().unwrap() as u32;
                let (species, front, crowding, _) = stored[&id];
                let here = || format!("{treatment} generation {g}, genome {id}");
                assert_eq!(row[5].as_u64().map(|s| s as u32), species, "{}", here());
                assert_eq!(row[8].as_u64().map(|s| s as u32), front, "{}", here());
                assert_eq!(front.is_some(), treatment == "NSGA2-SC", "{}", here());
                match crowding {
                    None => assert!(row[9].is_null(), "{}", here()),
                    Some(c) if c.is_infinite() => {
                        assert_eq!(row[9], "inf", "{}", here());
                        ends += 1;
                    }
                    Some(c) => {
                        assert!(close(row[9].as_f64().unwrap(), c), "{}", here());
                    }
                }
                nulls += usize::from(species.is_none());
            }
        }
    }
    assert!(
        nulls > 0,
        "no individual left speciesless: the test tests nothing"
    );
    assert!(ends > 0, "no front's end: the test tests nothing");
    // Side by side, the treatments of one measure under three combinations share one
    // measure entry.
    let d = experiment_page(&exp, Some(&t.join("side")));
    assert_eq!(
        d["cmp"]["measures"],
        serde_json::json!(["SC = NSGA2-SC = PMCNS-SC", "AS-10"])
    );
    assert_eq!(d["runs"].as_array().unwrap().len(), 5);
    // A population whose NSGA-II columns are broken is refused, naming the file and the
    // column: `crowding` dropped, then a NaN crowding distance.
    let rd = exp.join("aggregation/NSGA2-SC/run-0");
    for (what, needle) in [
        ("drop", "column `front` without column `crowding`"),
        ("nan", "column `crowding` holds NaN"),
    ] {
        let copy = t.join(&format!("broken-{what}"));
        common::copy_tree(&rd, &copy);
        let pp = copy.join("gen-0001/population.parquet");
        rewrite_crowding(&pp, what == "drop");
        let out = t.join(&format!("page-broken-{what}"));
        let e = exit2(&run(
            &[
                "explore",
                copy.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            Some("2"),
        ));
        assert!(e.contains("gen-0001/population.parquet"), "{e}");
        assert!(e.contains(needle), "{e}");
        assert!(!out.exists());
    }
}

/// Rewrites the population file `path` without its `crowding` column (`drop`), or with
/// the first crowding distance NaN; the rest as it was.
fn rewrite_crowding(path: &Path, drop: bool) {
    use arrow_array::{ArrayRef, Float64Array, RecordBatch};
    use std::sync::Arc;
    let batches = common::parquet_batches(path);
    let i = batches[0].schema().index_of("crowding").unwrap();
    let fixed: Vec<RecordBatch> = batches
        .into_iter()
        .enumerate()
        .map(|(k, mut b)| {
            if drop {
                b.remove_column(i);
                return b;
            }
            let c = b.column(i).as_any().downcast_ref::<Float64Array>().unwrap();
            let mut v: Vec<f64> = c.values().to_vec();
            if k == 0 {
                v[0] = f64::NAN;
            }
            let mut cols: Vec<ArrayRef> = b.columns().to_vec();
            cols[i] = Arc::new(Float64Array::from(v));
            RecordBatch::try_new(b.schema(), cols).unwrap()
        })
        .collect();
    let f = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(f, fixed[0].schema(), None).unwrap();
    for b in &fixed {
        w.write(b).unwrap();
    }
    w.close().unwrap();
}
