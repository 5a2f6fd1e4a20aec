//! Issue 12 items 3–5: `swarmtrace report data/replication --out docs/replication/` builds
//! the figures and tables from the committed run summaries alone, and what is committed
//! (`docs/replication/*` and the tables of `docs/replication.md`) is what it computes now.

mod common;

use common::{Tmp, copy_tree, exit2, files_in, ok, root, swarmtrace};

/// The committed report is what `report` computes from the committed summaries: every file
/// under `docs/replication/` byte for byte (and no other), and every table block of
/// `docs/replication.md`.
#[test]
fn committed_report_and_tables_are_what_report_computes() {
    committed_report_is_computed(
        "data/replication",
        "docs/replication",
        &[
            "runs",
            "claims",
            "rules",
            "medians-resource-sharing",
            "tests-aggregation",
        ],
    );
}

/// The same for the deceptive variant (issue 31 item 4), a replication of its own nested in
/// `data/replication/`, which the original's report does not read.
#[test]
fn committed_deceptive_report_and_tables_are_what_report_computes() {
    committed_report_is_computed(
        "data/replication/resource-sharing-deceptive",
        "docs/replication-deceptive",
        &["runs", "claims", "rules", "medians-resource-sharing"],
    );
}

/// The same for the combinations study (issue 38 item 5), which joins the deceptive
/// replication's Fit, SC and AS-50 to its own treatments.
#[test]
fn committed_combinations_report_and_table_are_what_report_computes() {
    committed_report_is_computed(
        "data/replication/combinations",
        "docs/combinations",
        &["combinations-resource-sharing"],
    );
}

fn committed_report_is_computed(data: &str, docs: &str, blocks: &[&str]) {
    let tmp = Tmp::new("replication-report");
    let out = tmp.join("replication");
    let doc = tmp.join("replication.md");
    let committed_doc = root().join(format!("{docs}.md"));
    std::fs::copy(&committed_doc, &doc).unwrap();
    let o = swarmtrace(&["report", data, "--out", out.to_str().unwrap()], "2");
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("filled the tables of"), "{stdout}");
    let committed = root().join(docs);
    assert_eq!(
        files_in(&out),
        files_in(&committed),
        "{docs}/ holds other files than `report` writes: rerun \
         `swarmtrace report {data} --out {docs}/`"
    );
    for f in files_in(&out) {
        let (a, b) = (
            std::fs::read(out.join(&f)).unwrap(),
            std::fs::read(committed.join(&f)).unwrap(),
        );
        assert!(
            a == b,
            "{docs}/{f} is not what `report` computes from {data} now: \
             rerun `swarmtrace report {data} --out {docs}/`"
        );
    }
    let (a, b) = (
        std::fs::read_to_string(&doc).unwrap(),
        std::fs::read_to_string(&committed_doc).unwrap(),
    );
    assert!(
        a == b,
        "a table of {docs}.md is not what `report` computes from {data} now"
    );
    // The blocks the page promises are there and filled.
    for block in blocks {
        let open = format!("<!-- report:{block} -->\n|");
        assert!(a.contains(&open), "{docs}.md has no filled block `{block}`");
    }
    // Every summary is accounted for in summaries.csv, with its golden digest set; a
    // nested replication (a directory with its own index) is not this one's.
    let dir = root().join(data);
    let on_disk = files_in(&dir)
        .into_iter()
        .filter(|f| f.ends_with(".parquet"))
        .filter(|f| {
            let top = f.split('/').next().unwrap();
            !dir.join(top).join("replication.toml").is_file()
        })
        .count();
    // (A baseline's summaries are listed too, under their path from this directory.)
    let summaries = std::fs::read_to_string(out.join("summaries.csv")).unwrap();
    let own = summaries
        .lines()
        .skip(1)
        .filter(|l| !l.split(',').nth(3).unwrap_or("").starts_with("../"))
        .count();
    assert_eq!(own, on_disk, "{summaries}");
}

/// A replication directory of the committed resource-sharing summaries, indexing the paper
/// pipeline `pipeline` (absolute path).
fn replication(tmp: &Tmp, name: &str, pipeline: &std::path::Path) -> std::path::PathBuf {
    let dir = tmp.join(name);
    copy_tree(
        &root().join("data/replication/resource-sharing"),
        &dir.join("resource-sharing"),
    );
    std::fs::write(
        dir.join("replication.toml"),
        format!("pipelines = [{:?}]\n", pipeline.to_str().unwrap()),
    )
    .unwrap();
    dir
}

fn report(dir: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    swarmtrace(
        &[
            "report",
            dir.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "1",
    )
}

#[test]
fn bad_replications_are_refused_naming_the_file_and_stale_runs_left_out() {
    let tmp = Tmp::new("replication-bad");
    let paper = root().join("pipelines/paper/resource-sharing.toml");
    let have = files_in(&root().join("data/replication/resource-sharing")).len();
    assert!(
        have >= 1,
        "needs at least one committed resource-sharing summary"
    );

    // The committed summaries alone: every one is a complete run, none stale.
    let good = replication(&tmp, "good", &paper);
    let out = tmp.join("good-out");
    let o = report(&good, &out);
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("({have} of 60 runs complete)")),
        "{stdout}"
    );
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(
        runs.lines().filter(|l| l.contains(",complete,")).count(),
        have
    );
    assert!(
        !out.join("figure2-aggregation.svg").exists(),
        "no aggregation here"
    );
    assert!(out.join("figure2-resource-sharing.svg").exists());

    // A summary no run of the pipeline has.
    let extra = replication(&tmp, "extra", &paper);
    let first = files_in(&extra.join("resource-sharing"))[0].clone();
    let (treatment, _) = first.split_once('/').unwrap();
    std::fs::copy(
        extra.join("resource-sharing").join(&first),
        extra.join(format!("resource-sharing/{treatment}/run-99.parquet")),
    )
    .unwrap();
    let e = exit2(&report(&extra, &tmp.join("extra-out")));
    assert!(
        e.contains(&format!("resource-sharing/{treatment}/run-99.parquet")),
        "{e}"
    );

    // A summary under another run's name: its metadata contradict its path.
    let moved = replication(&tmp, "moved", &paper);
    let other = if treatment == "Fit" { "SC" } else { "Fit" };
    let target = moved.join(format!("resource-sharing/{other}/run-0.parquet"));
    std::fs::create_dir_all(target.parent().unwrap()).unwrap();
    std::fs::copy(moved.join("resource-sharing").join(&first), &target).unwrap();
    let e = exit2(&report(&moved, &tmp.join("moved-out")));
    assert!(
        e.contains(&format!("{other}/run-0.parquet")) && e.contains("`treatment`"),
        "{e}"
    );

    // A truncated summary.
    let cut = replication(&tmp, "cut", &paper);
    let victim = cut.join("resource-sharing").join(&first);
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let e = exit2(&report(&cut, &tmp.join("cut-out")));
    assert!(e.contains(&first) && e.contains("Parquet"), "{e}");

    // An unknown key in the index, and a pipeline that does not exist.
    let idx = replication(&tmp, "idx", &paper);
    std::fs::write(idx.join("replication.toml"), "pipelines = []\nruns = 3\n").unwrap();
    let e = exit2(&report(&idx, &tmp.join("idx-out")));
    assert!(e.contains("replication.toml") && e.contains("runs"), "{e}");
    std::fs::write(
        idx.join("replication.toml"),
        "pipelines = [\"nope.toml\"]\n",
    )
    .unwrap();
    let e = exit2(&report(&idx, &tmp.join("idx-out")));
    assert!(e.contains("nope.toml"), "{e}");

    // The pipeline changed after the runs: every summary is stale, listed, and left out.
    let changed = tmp.join("changed.toml");
    let text = std::fs::read_to_string(&paper).unwrap();
    let text = text.replacen("seed = 2013", "seed = 2014", 1);
    assert!(
        text.contains("seed = 2014"),
        "the paper pipeline's seed line moved"
    );
    std::fs::write(&changed, text).unwrap();
    let stale = replication(&tmp, "stale", &changed);
    let out = tmp.join("stale-out");
    let o = report(&stale, &out);
    ok(&o);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("(0 of 60 runs complete)"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let s = std::fs::read_to_string(out.join("summaries.csv")).unwrap();
    assert_eq!(
        s.lines()
            .filter(|l| l.contains("stale: computed for"))
            .count(),
        have,
        "{s}"
    );
    let t = std::fs::read_to_string(out.join("tables.md")).unwrap();
    assert!(t.contains("Stale (left out, to recompute)"), "{t}");
}

/// A subdirectory with its own index is another replication: the outer report does not
/// read (or refuse) its summaries, and the inner one reads them as its own.
#[test]
fn a_nested_replication_is_left_to_its_own_index() {
    let tmp = Tmp::new("replication-nested");
    let paper = root().join("pipelines/paper/resource-sharing.toml");
    let outer = replication(&tmp, "outer", &paper);
    let inner = outer.join("variant");
    copy_tree(
        &root().join("data/replication/resource-sharing"),
        &inner.join("resource-sharing"),
    );
    // Without an index the copied summaries are foreign to the outer replication.
    let o = report(&outer, &tmp.join("refused"));
    let err = exit2(&o);
    assert!(err.contains("variant/resource-sharing/"), "{err}");
    std::fs::write(
        inner.join("replication.toml"),
        format!("pipelines = [{:?}]\n", paper.to_str().unwrap()),
    )
    .unwrap();
    let have = files_in(&root().join("data/replication/resource-sharing")).len();
    for (dir, name) in [(&outer, "outer-out"), (&inner, "inner-out")] {
        let o = report(dir, &tmp.join(name));
        ok(&o);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            stdout.contains(&format!("({have} of 60 runs complete)")),
            "{name}: {stdout}"
        );
    }
}

/// Issue 38 item 5: a replication whose index names a `[baseline]` reports the baseline's
/// treatments beside its own, and writes the combinations table: the baseline rows carry
/// the baseline replication's own numbers (its medians table), and a baseline that does
/// not pair is refused naming `baseline`.
#[test]
fn a_study_joins_its_baselines_treatments_and_tables_the_combinations() {
    let tmp = Tmp::new("combinations-report");
    let dir = tmp.join("combinations");
    std::fs::create_dir_all(&dir).unwrap();
    let index = |baseline: &str, treatments: &str| {
        format!(
            "pipelines = [{:?}]\n[baseline]\ndir = {:?}\ntreatments = {treatments}\n",
            root()
                .join("pipelines/combinations/resource-sharing-deceptive.toml")
                .to_str()
                .unwrap(),
            root().join(baseline).to_str().unwrap()
        )
    };
    std::fs::write(
        dir.join("replication.toml"),
        index(
            "data/replication/resource-sharing-deceptive",
            r#"["Fit", "SC", "AS-50"]"#,
        ),
    )
    .unwrap();
    let out = tmp.join("out");
    ok(&report(&dir, &out));
    let csv = std::fs::read_to_string(out.join("combinations.csv")).unwrap();
    let tables = std::fs::read_to_string(out.join("tables.md")).unwrap();
    let block = tables
        .split("## combinations-resource-sharing\n")
        .nth(1)
        .expect("the combinations block");
    let rows: Vec<Vec<&str>> = block
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| treatment"))
        .map(|l| l.trim_matches('|').split(" | ").map(str::trim).collect())
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(
        names,
        [
            "Fit",
            "SC",
            "AS-50",
            "PMCNS-SC",
            "PMCNS-AS-50",
            "NSGA2-SC",
            "NSGA2-AS-50",
            "Random"
        ],
        "the baseline's treatments first, then the study's"
    );
    assert_eq!(rows[3][1], "pmcns");
    assert_eq!(rows[5][1], "nsga2");
    assert_eq!(rows[7][2], "fitness-only");
    // The baseline's numbers are the deceptive replication's own: its medians table at
    // generation 49 (the second column of its resource-sharing medians).
    let deceptive =
        std::fs::read_to_string(root().join("docs/replication-deceptive/tables.md")).unwrap();
    let medians = deceptive
        .split("## medians-resource-sharing\n")
        .nth(1)
        .unwrap();
    for (i, name) in ["Fit", "SC", "AS-50"].iter().enumerate() {
        let line = medians
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap();
        let cells: Vec<&str> = line.trim_matches('|').split(" | ").map(str::trim).collect();
        assert_eq!(rows[i][4], cells[1], "{name} at generation 49");
    }
    assert_eq!(rows[0][7], "–", "fitness-only is not tested against itself");
    assert!(
        rows[1][7].starts_with("p = "),
        "SC against Fit: {}",
        rows[1][7]
    );
    assert_eq!(csv.lines().count(), 1 + 8);
    assert!(csv.starts_with("task,treatment,combine,measure,"));

    // A baseline without the treatment, or of another seed, is refused naming `baseline`.
    let bad = [
        (
            index(
                "data/replication/resource-sharing-deceptive",
                r#"["Fit", "DD-nope"]"#,
            ),
            "DD-nope",
        ),
        (
            index("data/replication", r#"["Fit"]"#),
            "differs from this replication's in `setting`",
        ),
    ];
    for (text, what) in bad {
        std::fs::write(dir.join("replication.toml"), text).unwrap();
        let o = report(&dir, &tmp.join("bad-out"));
        let e = exit2(&o);
        assert!(e.contains("`baseline`") && e.contains(what), "{e}");
    }
}
