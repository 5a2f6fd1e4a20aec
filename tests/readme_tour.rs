//! The README's tour runs as written, in order, from a clone (issue 35 item 1): every
//! ```` ```bash ```` block from "## A tour of the commands" up to "## Replicating the paper",
//! and those of "### Auditing a trace, and viewing it in Foxglove", concatenated into one
//! script and run by one `bash -euo pipefail` in a directory laid out as a clone after
//! `cargo build --release` (`target/release/swarmtrace` is the binary under test).
//!
//! Three things differ from a reader's machine, and only these: the pipelines the tour runs
//! (`pipelines/demo.toml`, `pipelines/measures.toml`, `pipelines/smoke.toml`) are the
//! repository's with their sizes cut (one run, population 16, 2 simulations of 100 steps,
//! 2 post-evaluations; generations, treatments, traces kept, settings and sweeps as in
//! the file), so the README's paths (`gen-0039`, `gen-0020`) exist; and the tour's
//! `/tmp/` is a directory of the test's own, so that nothing is left in the system's
//! temporary directory; and `python3` (the external measures of `pipelines/measures.toml`)
//! is the tests' Python with numpy and pyarrow (`tests/common`'s `python`), first on the
//! `PATH`. The main job the tour starts from (`out/demo/`) is the tour's own
//! `$B run pipelines/demo.toml`.

use std::path::Path;
use std::process::Command;

mod common;
use common::{BIN, Tmp, root, text};

/// The README's shell blocks of the tour, in order.
fn tour_blocks(readme: &str) -> Vec<String> {
    let section = |from: &str, to: &str| -> String {
        let a = readme
            .find(from)
            .unwrap_or_else(|| panic!("README: no `{from}`"));
        let b = readme[a..].find(to).map_or(readme.len(), |b| a + b);
        readme[a..b].to_string()
    };
    let mut out = Vec::new();
    for part in [
        section("## A tour of the commands", "## Replicating the paper"),
        section("### Auditing a trace, and viewing it in Foxglove", "\n## "),
    ] {
        let mut rest = part.as_str();
        while let Some(i) = rest.find("```bash\n") {
            let body = &rest[i + "```bash\n".len()..];
            let end = body.find("```").expect("a closed block");
            out.push(body[..end].to_string());
            rest = &body[end + 3..];
        }
    }
    out
}

/// The repository's pipeline `text` with its sizes cut (see the module's comment).
fn small(text: &str) -> String {
    text.lines()
        .map(|l| {
            let key = l.split('=').next().unwrap_or("").trim();
            match key {
                "runs" => "runs = 1".to_string(),
                "population" => "population = 16".to_string(),
                "sims" => "sims = 2".to_string(),
                "steps" => "steps = 100".to_string(),
                "post_sims" => "post_sims = 2".to_string(),
                _ => l.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// A directory laid out as a clone: the binary at `target/release/swarmtrace`, the
/// pipelines (the tour's cut), `/tmp/` of its own.
fn clone_dir(t: &Tmp) -> std::path::PathBuf {
    let w = t.join("clone");
    std::fs::create_dir_all(w.join("target/release")).unwrap();
    std::os::unix::fs::symlink(BIN, w.join("target/release/swarmtrace")).unwrap();
    common::copy_tree(&root().join("pipelines"), &w.join("pipelines"));
    for name in ["demo.toml", "measures.toml", "smoke.toml"] {
        let p = w.join("pipelines").join(name);
        let cut = small(&std::fs::read_to_string(&p).unwrap());
        std::fs::write(&p, cut).unwrap();
    }
    std::fs::create_dir_all(t.join("tmp")).unwrap();
    let bin = t.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    // A wrapper, not a link: a virtual environment's Python finds its packages from the
    // path it is started by.
    let wrapper = format!(
        "#!/bin/sh\nexec '{}' \"$@\"\n",
        common::python(&["numpy", "pyarrow"]).display()
    );
    std::fs::write(bin.join("python3"), wrapper).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(bin.join("python3"), std::fs::Permissions::from_mode(0o755)).unwrap();
    w
}

#[test]
fn the_readme_tour_runs_as_written_in_order() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let blocks = tour_blocks(&readme);
    assert!(blocks.len() >= 8, "{} blocks", blocks.len());
    let t = Tmp::new("readme-tour");
    let w = clone_dir(&t);
    let tmp = format!("{}/", t.join("tmp").display());
    let script: String = blocks
        .iter()
        .enumerate()
        .map(|(i, b)| {
            format!(
                "echo '### README tour block {}'\n{}\n",
                i + 1,
                b.replace("/tmp/", &tmp)
            )
        })
        .collect();
    std::fs::write(t.join("tour.sh"), &script).unwrap();
    let o = Command::new("bash")
        .args(["-euo", "pipefail"])
        .arg(t.join("tour.sh"))
        .current_dir(&w)
        .env("RAYON_NUM_THREADS", "2")
        .env("TMPDIR", t.join("tmp"))
        .env(
            "PATH",
            format!(
                "{}:{}",
                t.join("bin").display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        )
        .output()
        .unwrap();
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    let last = out
        .lines()
        .rfind(|l| l.starts_with("### README tour block"))
        .unwrap_or("none");
    assert!(
        o.status.success(),
        "the README's tour failed ({:?}) in {last}\nstderr (tail):\n{}",
        o.status.code(),
        tail(&err, 40)
    );
    assert_eq!(last, format!("### README tour block {}", blocks.len()));
    // What the tour says it makes is there.
    for p in [
        "out/demo/manifest.json",
        "out/demo/report/index.html",
        "out/demo/aggregation/SC/run-0/gen-0039/champion.json",
    ] {
        assert!(w.join(p).is_file(), "{p}");
    }
    for p in [
        "agg.parquet",
        "uc/compare.csv",
        "uc-sweep/sweep.json",
        "uc-sensitivity/sensitivity.csv",
        "meas-sweep/sweep.json",
        "meas-sweep/sweep/external-GRID-cells-5/gen-0020/distances.parquet",
        "meas-sweep/sweep/external-PyAS-10-windows-10/gen-0020/characterisations.parquet",
        "meas-sweep/report/sensitivity.csv",
        "grid-sweep/sweep/external-GRID-cells-8/gen-0020/distances.parquet",
        "champion.mcap",
        "agg-3.mcap",
    ] {
        assert!(Path::new(&tmp).join(p).is_file(), "{p}");
    }
    // The sweep's five state-count matrices of the population compared (the summary line
    // is on stderr, the table on stdout).
    assert!(
        err.contains("compared 5 matrices of 16 × 16"),
        "{}",
        tail(&err, 20)
    );
    // The measures' sweep holds the two external treatments' settings (21 in all), and
    // its compare line puts two of them beside the paper's measures.
    let index = std::fs::read_to_string(Path::new(&tmp).join("meas-sweep/sweep.json")).unwrap();
    assert_eq!(index.matches("\"name\": ").count(), 21, "{index}");
    assert!(
        err.contains("compared 6 matrices of 16 × 16"),
        "{}",
        tail(&err, 20)
    );
}

fn tail(s: &str, n: usize) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

#[test]
fn the_tour_blocks_are_found_and_the_binary_path_is_absolute() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let blocks = tour_blocks(&readme);
    assert!(
        blocks[0].contains("B=$PWD/target/release/swarmtrace"),
        "{}",
        blocks[0]
    );
    // Every `cd` of the tour is in a subshell, so the blocks run in order in one shell.
    for b in &blocks {
        for l in b.lines() {
            let l = l.trim_start();
            assert!(!l.starts_with("cd "), "a bare cd in the tour: {l}");
        }
    }
    assert_eq!(
        small("runs = 2\nsteps = 2500 # x\n"),
        "runs = 1\nsteps = 100\n"
    );
}
