//! Issue 31: the tables of `docs/fidelity.md` built from the committed per-run records of
//! `data/fidelity/` are what `scripts/fidelity.py` computes from them now (standard-library
//! Python, no run directory needed), and the records themselves are well formed.

use std::path::Path;
use std::process::Command;

mod common;
use common::root;

/// The studies of the station-sensing table, in its order.
const SENSING: [&str; 9] = [
    "rs-range-0.5",
    "rs-range-0.25",
    "rs-range-0.1",
    "rs-range-on-top",
    "rs-charge-0.02",
    "rs-station-sep-0.2",
    "rs-station-sep-0.5",
    "rs-station-sep-1.0",
    "rs-conditions-per-individual",
];

/// The studies of the aggregation conditions table.
const CONDITIONS: [&str; 2] = ["ag-conditions-shared", "ag-conditions-per-individual"];

fn rows(cmd: &str, studies: &[&str]) -> Vec<String> {
    let args: Vec<String> = studies
        .iter()
        .filter(|s| root().join(format!("data/fidelity/{s}.csv")).is_file())
        .map(|s| format!("{s}=data/fidelity/{s}.csv"))
        .collect();
    if args.is_empty() {
        return Vec::new();
    }
    let o = Command::new("python3")
        .current_dir(root())
        .arg("scripts/fidelity.py")
        .arg(cmd)
        .args(&args)
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "fidelity.py {cmd}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8(o.stdout).unwrap();
    // The header and rule rows, then one row per study.
    let lines: Vec<String> = text.lines().skip(2).map(str::to_string).collect();
    assert_eq!(lines.len(), args.len(), "{text}");
    lines
}

#[test]
fn fidelity_tables_are_what_the_committed_records_give() {
    let doc = std::fs::read_to_string(root().join("docs/fidelity.md")).unwrap();
    let sensing = rows("table", &SENSING);
    let conditions = rows("reach", &CONDITIONS);
    let starts = rows("start", &["rs-conditions-per-individual"]);
    assert!(
        !sensing.is_empty(),
        "data/fidelity/ holds no station-sensing record"
    );
    for row in sensing.iter().chain(&conditions).chain(&starts) {
        assert!(
            doc.contains(row.as_str()),
            "docs/fidelity.md lacks the row `{row}`: rerun scripts/fidelity.py on data/fidelity/"
        );
    }
}

/// The study directories of `data/authors-code/`, sorted.
fn authors_studies() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join("data/authors-code"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| {
            format!(
                "data/authors-code/{}",
                p.file_name().unwrap().to_string_lossy()
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn the_authors_code_table_is_what_its_committed_runs_give() {
    let studies = authors_studies();
    assert!(
        !studies.is_empty(),
        "no run of the authors' code in data/authors-code/"
    );
    let o = Command::new("python3")
        .current_dir(root())
        .arg("scripts/authors_code_csv.py")
        .arg("table")
        .args(&studies)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let doc = std::fs::read_to_string(root().join("docs/fidelity.md")).unwrap();
    let runs: usize = studies
        .iter()
        .map(|d| {
            std::fs::read_dir(root().join(d))
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "csv")
                })
                .count()
        })
        .sum();
    let rows: Vec<&str> = text.lines().skip(2).collect();
    assert_eq!(rows.len(), runs, "{text}");
    for row in rows {
        assert!(
            doc.contains(row),
            "docs/fidelity.md lacks `{row}`: rerun scripts/authors_code_csv.py table"
        );
    }
    // Every run has the command it was run with beside it.
    for d in &studies {
        for e in std::fs::read_dir(root().join(d)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "csv") {
                assert!(
                    p.with_extension("cmd").is_file(),
                    "{}: no .cmd",
                    p.display()
                );
            }
        }
    }
}

#[test]
fn filling_the_fidelity_tables_from_the_records_changes_nothing() {
    let tmp = std::env::temp_dir().join(format!("swarmtrace-fidelity-fill-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let doc = tmp.join("fidelity.md");
    let committed = std::fs::read_to_string(root().join("docs/fidelity.md")).unwrap();
    // Emptied blocks, filled again, give the committed page.
    let emptied = empty_table_blocks(&committed);
    assert_ne!(emptied, committed, "docs/fidelity.md has no table blocks");
    std::fs::write(&doc, &emptied).unwrap();
    let o = Command::new("python3")
        .current_dir(root())
        .args(["scripts/fidelity.py", "fill"])
        .arg(&doc)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let filled = std::fs::read_to_string(&doc).unwrap();
    std::fs::remove_dir_all(&tmp).unwrap();
    assert!(
        filled == committed,
        "docs/fidelity.md is not what `scripts/fidelity.py fill` gives from data/: rerun it"
    );
}

/// `text` with every `<!-- table:NAME -->` block's rows removed.
fn empty_table_blocks(text: &str) -> String {
    let mut out = String::new();
    let mut inside = false;
    for line in text.lines() {
        if line.starts_with("<!-- /table:") {
            inside = false;
        }
        if !inside {
            out.push_str(line);
            out.push('\n');
        }
        if line.starts_with("<!-- table:") {
            inside = true;
        }
    }
    out
}

#[test]
fn fidelity_records_have_their_columns_and_whole_runs() {
    let dir = root().join("data/fidelity");
    let mut seen = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "csv") {
            continue;
        }
        seen += 1;
        check_record(&p);
    }
    assert!(seen >= 1, "no record in data/fidelity/");
}

fn check_record(p: &Path) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("run,generation,best,median,post,gen0_above_0.6"),
        "{}",
        p.display()
    );
    let mut last: Option<(u32, u32)> = None;
    let mut runs = std::collections::BTreeSet::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 6, "{}: line {}", p.display(), i + 2);
        let (run, g): (u32, u32) = (f[0].parse().unwrap(), f[1].parse().unwrap());
        for v in &f[2..5] {
            let x: f64 = v.parse().unwrap();
            assert!(
                (0.0..=1.0).contains(&x),
                "{}: line {}: {x}",
                p.display(),
                i + 2
            );
        }
        // Runs in order, each from generation 0 without gaps.
        match last {
            Some((r, lg)) if r == run => assert_eq!(g, lg + 1, "{}", p.display()),
            _ => {
                assert_eq!(g, 0, "{}: run {run} starts at {g}", p.display());
                assert!(runs.insert(run), "{}: run {run} twice", p.display());
            }
        }
        last = Some((run, g));
    }
    assert!(!runs.is_empty(), "{}: no rows", p.display());
}

/// The training best per generation of each run: their code's runs
/// (`data/authors-code/<study>/run-*.csv`, column `best`, ordered by run number) or a
/// swarmtrace record (`data/fidelity/<study>.csv`, column 3, runs in order).
fn training_bests(path: &Path) -> Vec<Vec<f64>> {
    if path.is_dir() {
        let mut files: Vec<(u32, std::path::PathBuf)> = std::fs::read_dir(path)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .map(|p| {
                let n = p.file_stem().unwrap().to_string_lossy()[4..]
                    .parse()
                    .unwrap();
                (n, p)
            })
            .collect();
        files.sort();
        return files
            .iter()
            .map(|(_, p)| {
                let text = std::fs::read_to_string(p).unwrap();
                text.lines()
                    .skip(1)
                    .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
                    .collect()
            })
            .collect();
    }
    let text = std::fs::read_to_string(path).unwrap();
    let mut runs: Vec<Vec<f64>> = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f[1] == "0" {
            runs.push(Vec::new());
        }
        runs.last_mut().unwrap().push(f[2].parse().unwrap());
    }
    runs
}

/// Two-sided Fisher's exact test of `[[a, b], [c, d]]`, summing the tables with the same
/// margins no likelier than this one (exact integer counts; small samples only).
fn fisher(a: u64, b: u64, c: u64, d: u64) -> f64 {
    fn choose(n: u64, k: u64) -> u128 {
        (1..=k as u128).fold(1, |acc, i| acc * (n as u128 - k as u128 + i) / i)
    }
    let (n1, n2, k) = (a + b, c + d, a + c);
    let ways = |x: u64| choose(n1, x) * choose(n2, k - x);
    let here = ways(a);
    let sum: u128 = (k.saturating_sub(n2)..=k.min(n1))
        .map(ways)
        .filter(|&w| w <= here)
        .sum();
    sum as f64 / choose(n1 + n2, k) as f64
}

#[test]
fn the_aggregation_contrast_is_the_reports_statistics_of_the_committed_runs() {
    use swarmtrace::report::stats::{mann_whitney_u, vargha_delaney_a12};
    let theirs = training_bests(&root().join("data/authors-code/ag-paper"));
    assert!(!theirs.is_empty(), "no ag-paper run in data/authors-code/");
    let reading = |runs: &[Vec<f64>]| {
        let gens: Vec<f64> = runs
            .iter()
            .map(|b| b.iter().position(|&v| v >= 0.66).unwrap_or(b.len()) as f64)
            .collect();
        let never = runs.iter().filter(|b| b.iter().all(|&v| v < 0.66)).count() as u64;
        let at20: Vec<f64> = runs
            .iter()
            .filter(|b| b.len() > 20)
            .map(|b| b[20])
            .collect();
        (gens, never, at20)
    };
    let (tg, tn, t20) = reading(&theirs);
    let args: Vec<String> = CONDITIONS
        .iter()
        .map(|s| format!("{s}=data/fidelity/{s}.csv"))
        .collect();
    let o = Command::new("python3")
        .current_dir(root())
        .args([
            "scripts/fidelity.py",
            "contrast",
            "ag-paper=data/authors-code/ag-paper",
        ])
        .args(&args)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<&str> = text.lines().skip(2).collect();
    assert_eq!(rows.len(), CONDITIONS.len(), "{text}");
    let doc = std::fs::read_to_string(root().join("docs/fidelity.md")).unwrap();
    for (study, row) in CONDITIONS.iter().zip(&rows) {
        let runs = training_bests(&root().join(format!("data/fidelity/{study}.csv")));
        let (og, on, o20) = reading(&runs);
        let (n1, n2) = (tg.len() as u64, og.len() as u64);
        let pf = fisher(tn, n1 - tn, on, n2 - on);
        let pg = mann_whitney_u(&tg, &og).unwrap().p;
        let ag = vargha_delaney_a12(&tg, &og).unwrap();
        let p20 = mann_whitney_u(&t20, &o20).unwrap().p;
        let a20 = vargha_delaney_a12(&t20, &o20).unwrap();
        let cells: Vec<&str> = row.split(" | ").collect();
        assert_eq!(cells[0], format!("| {study}"), "{row}");
        assert_eq!(cells[1], format!("{n1} / {n2}"), "{row}");
        assert_eq!(cells[2], format!("{tn} / {on} ({pf:.3})"), "{row}");
        assert!(
            cells[3].ends_with(&format!("; {pg:.3}; {ag:.2}")),
            "{row}: Rust gives p {pg:.3}, Â12 {ag:.2}"
        );
        assert!(
            cells[4].ends_with(&format!("; {p20:.3}; {a20:.2} |")),
            "{row}: Rust gives p {p20:.3}, Â12 {a20:.2}"
        );
        assert!(
            doc.contains(row),
            "docs/fidelity.md lacks `{row}`: rerun fill"
        );
    }
    // The censoring is what the table says: a run that never reaches 0.66 counts as 25.
    assert!(tg.iter().all(|&g| g <= 25.0));
    assert!(fisher(4, 5, 0, 10) > 0.03 && fisher(4, 5, 0, 10) < 0.04);
}
