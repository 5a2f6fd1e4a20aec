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
            "explore",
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

/// The text of a Rust file with its comments, string literals (raw ones included) and
/// character literals blanked, line breaks kept: what the size limits count.
fn code_lines(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let newlines = |s: &[u8], out: &mut String| {
        for _ in s.iter().filter(|&&c| c == b'\n') {
            out.push('\n');
        }
    };
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let word_before = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let end = text[i + 2..].find("*/").map_or(b.len(), |e| i + 2 + e + 2);
            newlines(&b[i..end], &mut out);
            i = end;
        } else if c == b'r' && !word_before && matches!(b.get(i + 1), Some(b'"' | b'#')) {
            let hashes = b[i + 1..].iter().take_while(|&&h| h == b'#').count();
            if b.get(i + 1 + hashes) != Some(&b'"') {
                out.push('r');
                i += 1;
                continue;
            }
            let close = format!("\"{}", "#".repeat(hashes));
            let start = i + 2 + hashes;
            let end = text[start..]
                .find(&close)
                .map_or(b.len(), |e| start + e + close.len());
            newlines(&b[i..end], &mut out);
            out.push_str("\"\"");
            i = end;
        } else if c == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            newlines(&b[i..j.min(b.len())], &mut out);
            out.push_str("\"\"");
            i = j + 1;
        } else if c == b'\'' {
            // A character literal ('x', '\n', '\u{..}', '"'); otherwise a lifetime.
            let lit = if b.get(i + 1) == Some(&b'\\') {
                text[i + 2..].find('\'').map(|e| i + 2 + e + 1)
            } else {
                let ch = text[i + 1..].chars().next().map_or(1, char::len_utf8);
                (b.get(i + 1 + ch) == Some(&b'\'')).then_some(i + 1 + ch + 1)
            };
            match lit {
                Some(end) => {
                    out.push_str("' '");
                    i = end;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            let ch = text[i..].chars().next().expect("in bounds");
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// The lines of a file before its `#[cfg(test)] mod tests`, and each function among
/// them as (name, first line, length in lines).
fn sizes(text: &str) -> (usize, Vec<(String, usize, usize)>) {
    let code = code_lines(text);
    let lines: Vec<&str> = code.lines().collect();
    let cut = (0..lines.len())
        .find(|&k| {
            lines[k].trim() == "#[cfg(test)]"
                && lines.get(k + 1).is_some_and(|l| {
                    l.trim_start()
                        .trim_start_matches("pub ")
                        .starts_with("mod tests")
                })
        })
        .unwrap_or(lines.len());
    let mut fns = Vec::new();
    for k in 0..cut {
        let mut words = lines[k].split_whitespace().peekable();
        while let Some(w) = words.peek() {
            if w.starts_with("pub") || ["const", "unsafe", "async", "extern", "\"\""].contains(w) {
                words.next();
            } else {
                break;
            }
        }
        if words.next() != Some("fn") {
            continue;
        }
        let Some(name) = words.next() else { continue };
        let name: String = name
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        // The body: from the first `{` to its match (a `;` first: a declaration).
        let mut depth = 0i32;
        let mut end = None;
        'scan: for (j, line) in lines.iter().enumerate().take(cut).skip(k) {
            for ch in line.chars() {
                match ch {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            end = Some(j);
                            break 'scan;
                        }
                    }
                    ';' if depth == 0 => break 'scan,
                    _ => {}
                }
            }
        }
        if let Some(j) = end {
            fns.push((name, k + 1, j - k + 1));
        }
    }
    (cut, fns)
}

/// Issue 34 item 5: no file of `src/` over 1 000 lines and no function over 120, test
/// modules excepted, so the rooms stay small.
#[test]
fn no_file_over_1000_lines_and_no_function_over_120() {
    const FILE_LINES: usize = 1000;
    const FN_LINES: usize = 120;
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let mut problems = Vec::new();
    for f in &files {
        let (lines, fns) = sizes(&std::fs::read_to_string(f).unwrap());
        let rel = f.strip_prefix(&src).unwrap().display();
        if lines > FILE_LINES {
            problems.push(format!(
                "src/{rel}: {lines} lines (at most {FILE_LINES} before its tests)"
            ));
        }
        for (name, at, n) in fns {
            if n > FN_LINES {
                problems.push(format!(
                    "src/{rel}:{at}: fn {name} is {n} lines (at most {FN_LINES})"
                ));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "{} problem(s):\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn the_size_checker_counts_code_not_strings_or_tests() {
    let text = "fn a() {\n    let s = \"}\n}\";\n    let r = r#\"{\"#;\n    let c = '}';\n    x::<'static>();\n}\n\
                pub(crate) fn b(x: u32) -> u32 {\n    x\n}\nfn decl();\n\
                #[cfg(test)]\nmod tests {\n    fn t() {\n    }\n}\n";
    let (lines, fns) = sizes(text);
    assert_eq!(lines, 11);
    assert_eq!(fns, vec![("a".to_string(), 1, 7), ("b".to_string(), 8, 3)]);
}
