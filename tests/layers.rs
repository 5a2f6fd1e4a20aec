//! The architecture holds (issue 13, docs/architecture.md): every `crate::` path in `src/`
//! goes down a layer or stays in its own, the modules of a layer import each other without
//! a cycle, nothing imports the faces (`cli`, `bench`; `cli` may dispatch to `bench`), and
//! `clap` and `anyhow` appear only in the faces.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The layers, bottom first, and their top-level modules.
const LAYERS: &[(&str, &[&str])] = &[
    ("base", &["fmath", "rng", "model"]),
    ("data", &["trace", "controller", "store"]),
    (
        "stages",
        &[
            "sim",
            "characterise",
            "distance",
            "evolve",
            "compare",
            "audit",
            "pipeline",
            "experiment",
            "report",
            "export",
        ],
    ),
    ("faces", &["bench", "cli", "fuzz_targets"]),
];

/// Imports refused within the stage layer (issue 34 item 6): the report reads experiments
/// through the pipeline's run specs and the typed files of `store::layout`, not through
/// `experiment`; the audit takes the evaluation conditions' seeds from `model::conditions`,
/// not from `evolve`.
const REFUSED: &[(&str, &str)] = &[("report", "experiment"), ("audit", "evolve")];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|(_, ms)| ms.contains(&module))
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text of a file without its comments (line comments, doc comments) and string
/// literals, so that a path mentioned in prose or a message is not an import.
fn code(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'"' && (i == 0 || b[i - 1] != b'\'') {
            // A string literal (raw strings of this code base hold no crate paths).
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

/// Top-level module of a source file: `src/X.rs` or `src/X/…`.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

#[test]
fn imports_go_down_the_layers_without_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut problems = Vec::new();
    for f in &files {
        let from = module_of(&src, f);
        if from == "lib" || from == "main" {
            continue;
        }
        let Some(lf) = layer_of(&from) else {
            problems.push(format!(
                "{}: module `{from}` is in no layer (add it to docs/architecture.md and this test)",
                f.display()
            ));
            continue;
        };
        let text = code(&std::fs::read_to_string(f).unwrap());
        let mut rest = text.as_str();
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            rest = after;
            if name.is_empty() || name == from {
                continue;
            }
            let Some(lt) = layer_of(&name) else {
                continue;
            };
            edges.entry(from.clone()).or_default().insert(name.clone());
            let what = format!("{}: `{from}` uses `crate::{name}`", f.display());
            if REFUSED.contains(&(from.as_str(), name.as_str())) {
                problems.push(format!("{what}, which is refused"));
            } else if lt > lf {
                problems.push(format!(
                    "{what}, which is up a layer ({} → {})",
                    LAYERS[lf].0, LAYERS[lt].0
                ));
            } else if lt == 3 && !(from == "cli" && name == "bench") {
                problems.push(format!("{what}: nothing imports a face"));
            }
        }
        if lf < 3 {
            for dep in ["clap::", "anyhow"] {
                if text.contains(dep) {
                    problems.push(format!(
                        "{}: `{from}` uses {}; only the faces (cli, bench) do",
                        f.display(),
                        dep.trim_end_matches("::")
                    ));
                }
            }
        }
    }
    // Cycles among top-level modules (depth-first search).
    fn visit(
        m: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
        cycles: &mut BTreeSet<String>,
    ) {
        if let Some(i) = path.iter().position(|p| p == m) {
            let mut c = path[i..].to_vec();
            c.push(m.to_string());
            cycles.insert(c.join(" → "));
            return;
        }
        if done.contains(m) {
            return;
        }
        path.push(m.to_string());
        for n in edges.get(m).into_iter().flatten() {
            visit(n, edges, path, done, cycles);
        }
        path.pop();
        done.insert(m.to_string());
    }
    let mut cycles = BTreeSet::new();
    let mut done = BTreeSet::new();
    for m in edges.keys() {
        visit(m, &edges, &mut Vec::new(), &mut done, &mut cycles);
    }
    for c in cycles {
        problems.push(format!("import cycle: {c}"));
    }
    assert!(
        problems.is_empty(),
        "{} problem(s):\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn the_checker_sees_through_comments_and_strings() {
    let c = code("use crate::a; // crate::b\nlet s = \"crate::c\";\n/// crate::d\n");
    assert!(c.contains("crate::a") && !c.contains("crate::b"));
    assert!(!c.contains("crate::c") && !c.contains("crate::d"));
}
