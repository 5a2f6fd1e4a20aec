//! The report's sensitivity section (issue 17, item 3): `swarmtrace report SWEEP` on a
//! `recharacterise --sweep` directory writes the agreement of every pair of settings per
//! kept generation (equal to `swarmtrace compare --json`'s Spearman), heatmaps, the states
//! figures by generation (equal to an independent pyarrow computation), line charts and a
//! Markdown page; the same bytes across runs and thread counts; a bad `sweep.json` exits 2
//! naming the file and writes nothing.

mod common;

use common::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn make_sweep(t: &Tmp) -> std::path::PathBuf {
    let p = t.join("p.toml");
    let pipeline = TINY_PIPELINE
        .replace("generations = 1", "generations = 2")
        .replace("sims = 1", "sims = 2")
        .replace("population = 4", "population = 6");
    std::fs::write(&p, pipeline).unwrap();
    let e = t.join("e");
    run_ok(
        &["run", p.to_str().unwrap(), "--out", e.to_str().unwrap()],
        None,
    );
    let run = e.join("aggregation/SC/run-0");
    let out = t.join("sw");
    run_ok(
        &[
            "recharacterise",
            run.to_str().unwrap(),
            "--sweep",
            "state-count k=2,3",
            "--sweep",
            "average-state windows=1,5",
            "--sweep",
            "hamming stride=1,10",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    out
}

fn report(dir: &Path, out: &Path, j: &str) {
    run_ok(
        &[
            "-j",
            j,
            "report",
            dir.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

const CHECK: &str = r#"
import sys, json, xml.etree.ElementTree as ET
import pyarrow.parquet as pq
out = {}
for path in sys.argv[1:]:
    if path.endswith('.svg'):
        ET.parse(path)
        continue
    t = pq.read_table(path).to_pydict()
    if 'bits' in t:
        meta = json.loads(pq.read_metadata(path).metadata[b'swarmtrace.characterisation'])
        ones = sum(bin(b).count('1') for bs in t['bits'] for b in bs)
        out[path] = ones / (meta['length'] * len(t['bits']))
    elif 'state' in t:
        inds = t['individual']
        out[path] = len(inds) / len(set(inds))
    else:
        vs = t['values']
        n, d = len(vs), len(vs[0])
        total = 0.0
        for k in range(d):
            col = [v[k] for v in vs]
            m = sum(col) / n
            total += (sum((x - m) ** 2 for x in col) / n) ** 0.5
        out[path] = total / d
print(json.dumps(out))
"#;

#[test]
fn the_sensitivity_section_matches_compare_and_the_files() {
    let t = Tmp::new("sensitivity");
    let sw = make_sweep(&t);
    let out = t.join("rep");
    report(&sw, &out, "2");
    let names = [
        "average-state-windows1",
        "average-state-windows5",
        "hamming-threshold0.5-stride1",
        "hamming-threshold0.5-stride10",
        "state-count-k2-filter0.01",
        "state-count-k3-filter0.01",
    ];
    let gens = ["gen-0000", "gen-0001"];
    let mut expected_files: Vec<String> = vec![
        "ones-by-generation.svg".into(),
        "sensitivity-gen-0000.svg".into(),
        "sensitivity-gen-0001.svg".into(),
        "sensitivity.csv".into(),
        "sensitivity.md".into(),
        "spread-by-generation.svg".into(),
        "states-by-generation.csv".into(),
        "states-by-generation.svg".into(),
    ];
    expected_files.sort();
    assert_eq!(files_in(&out), expected_files);

    // Agreement: the full matrix per generation, symmetric, 1 on the diagonal, and equal
    // to `compare --json` on the same files.
    let rows = csv_rows(&out.join("sensitivity.csv"));
    assert_eq!(rows.len(), gens.len() * names.len() * names.len());
    let cell: BTreeMap<(String, String, String), String> = rows
        .iter()
        .map(|r| ((r[0].clone(), r[1].clone(), r[2].clone()), r[3].clone()))
        .collect();
    for g in gens {
        let files: Vec<String> = names
            .iter()
            .map(|n| {
                sw.join(format!("sweep/{n}/{g}/distances.parquet"))
                    .to_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        let mut args = vec!["compare", "--json", "--permutations", "0"];
        args.extend(files.iter().map(String::as_str));
        let o = run_ok(&args, None);
        let pairs: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(pairs.len(), names.len() * (names.len() - 1) / 2);
        for p in &pairs {
            let i = files
                .iter()
                .position(|f| f == p["a"].as_str().unwrap())
                .unwrap();
            let j = files
                .iter()
                .position(|f| f == p["b"].as_str().unwrap())
                .unwrap();
            let ours = &cell[&(g.to_string(), names[i].to_string(), names[j].to_string())];
            let theirs = p["spearman"]
                .as_f64()
                .map(|v| v.to_string())
                .unwrap_or_default();
            assert_eq!(ours, &theirs, "{g} {} {}", names[i], names[j]);
        }
        for a in names {
            assert_eq!(cell[&(g.into(), a.into(), a.into())], "1", "{g} {a}");
            for b in names {
                assert_eq!(
                    cell[&(g.into(), a.into(), b.into())],
                    cell[&(g.into(), b.into(), a.into())]
                );
            }
        }
    }

    // States: the means computed from the characterisation files by pyarrow; SVGs parse.
    let mut paths = Vec::new();
    for g in gens {
        for n in names {
            paths.push(
                sw.join(format!("sweep/{n}/{g}/characterisations.parquet"))
                    .to_str()
                    .unwrap()
                    .to_string(),
            );
        }
    }
    for f in files_in(&out) {
        if f.ends_with(".svg") {
            let s = std::fs::read_to_string(out.join(&f)).unwrap();
            assert!(
                s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
                "{f}"
            );
            paths.push(out.join(&f).to_str().unwrap().to_string());
        }
    }
    let o = Command::new(python(&["pyarrow"]))
        .args(["-c", CHECK])
        .args(&paths)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let py: BTreeMap<String, f64> = serde_json::from_slice(&o.stdout).unwrap();
    let states = csv_rows(&out.join("states-by-generation.csv"));
    assert_eq!(states.len(), gens.len() * names.len());
    for r in &states {
        let path = sw.join(format!("sweep/{}/{}/characterisations.parquet", r[1], r[0]));
        let want = py[path.to_str().unwrap()];
        let ours: f64 = r[4].parse().unwrap();
        let figure = if r[1].starts_with("state-count") {
            assert_eq!(r[3], "mean-distinct-states");
            assert!(ours >= 1.0);
            ours
        } else if r[1].starts_with("hamming") {
            assert_eq!(r[3], "mean-fraction-of-ones");
            assert!(ours > 0.0 && ours < 1.0, "{r:?}");
            ours
        } else {
            assert_eq!(r[3], "vector-spread");
            ours
        };
        assert!(
            (figure - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{r:?}: python {want}"
        );
    }
    let md = std::fs::read_to_string(out.join("sensitivity.md")).unwrap();
    for f in files_in(&out) {
        if f != "sensitivity.md" {
            assert!(md.contains(&format!("({f})")), "{f} not linked");
        }
    }

    // The same bytes again, with one thread, into the default directory too.
    let again = t.join("rep-j1");
    report(&sw, &again, "1");
    assert_eq!(tree_bytes(&out), tree_bytes(&again));
    report(&sw, &out, "2");
    assert_eq!(tree_bytes(&out), tree_bytes(&again));
    report(&sw, &sw.join("report"), "2");
    assert_eq!(tree_bytes(&sw.join("report")), tree_bytes(&again));
    // A sweep directory holding its report still takes a rerun of the sweep.
    let rerun = run(
        &[
            "recharacterise",
            t.join("e/aggregation/SC/run-0").to_str().unwrap(),
            "--sweep",
            "state-count k=2,3",
            "--sweep",
            "average-state windows=1,5",
            "--sweep",
            "hamming stride=1,10",
            "--out",
            sw.to_str().unwrap(),
        ],
        None,
    );
    ok(&rerun);
}

#[test]
fn a_bad_sweep_index_exits_2_naming_the_file_and_writes_nothing() {
    let t = Tmp::new("sensitivity-bad");
    let sw = make_sweep(&t);
    let index = std::fs::read_to_string(sw.join("sweep.json")).unwrap();
    let out = t.join("rep");
    let check = |dir: &Path, mentions: &[&str]| {
        let e = exit2(&run(
            &[
                "report",
                dir.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            None,
        ));
        for m in mentions {
            assert!(e.contains(m), "{m} not in: {e}");
        }
        assert!(!out.exists(), "wrote {}", out.display());
    };
    // A missing file.
    let bad = t.join("missing");
    copy_tree(&sw, &bad);
    let gone = "sweep/state-count-k2-filter0.01/gen-0001/distances.parquet";
    std::fs::remove_file(bad.join(gone)).unwrap();
    check(&bad, &[gone, "sweep.json"]);
    // A foreign file in place of a distances file.
    let bad = t.join("foreign");
    copy_tree(&sw, &bad);
    std::fs::write(bad.join(gone), b"not parquet").unwrap();
    check(&bad, &[gone]);
    // Characterisations where distances should be.
    let bad = t.join("swapped");
    copy_tree(&sw, &bad);
    std::fs::write(
        bad.join("sweep.json"),
        index.replacen(
            "gen-0000/distances.parquet",
            "gen-0000/characterisations.parquet",
            1,
        ),
    )
    .unwrap();
    check(&bad, &["gen-0000/characterisations.parquet"]);
    // Not an index; a path outside the sweep.
    let bad = t.join("junk");
    copy_tree(&sw, &bad);
    std::fs::write(bad.join("sweep.json"), "{\"settings\": 3}").unwrap();
    check(&bad, &["sweep.json", "not a sweep index"]);
    let bad = t.join("outside");
    copy_tree(&sw, &bad);
    std::fs::write(
        bad.join("sweep.json"),
        index.replacen("\"sweep/", "\"../sweep/", 1),
    )
    .unwrap();
    check(&bad, &["sweep.json", "../sweep/"]);
}
