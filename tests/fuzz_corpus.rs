//! Replays the fuzz targets' seed corpora (`tests/fuzz/corpus/<target>/`, crashes found
//! by fuzzing included) through the targets' entry functions
//! ([`swarmtrace::fuzz_targets`]) on stable Rust: every input must be handled without a
//! panic (errors are expected). `docs/reliability.md` describes the targets.

use std::path::Path;

#[test]
fn every_corpus_file_is_handled_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz/corpus");
    let mut replayed = 0;
    for (name, target) in swarmtrace::fuzz_targets::TARGETS {
        let dir = root.join(name);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{}: no seeds", dir.display());
        for f in files {
            let data = std::fs::read(&f).unwrap();
            let r = std::panic::catch_unwind(|| target(&data));
            assert!(r.is_ok(), "target {name} panicked on {}", f.display());
            replayed += 1;
        }
    }
    assert!(replayed >= swarmtrace::fuzz_targets::TARGETS.len());
    // Nothing is left in the system's temporary directory.
    swarmtrace::fuzz_targets::remove_scratch();
    let leftover = format!("swarmtrace-fuzz-{}-", std::process::id());
    let left: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(&leftover))
        .map(|e| e.path())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn every_target_has_a_corpus_and_a_fuzz_binary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fuzz_toml = std::fs::read_to_string(root.join("fuzz/Cargo.toml")).unwrap();
    for (name, _) in swarmtrace::fuzz_targets::TARGETS {
        assert!(root.join("tests/fuzz/corpus").join(name).is_dir(), "{name}");
        assert!(
            root.join("fuzz/fuzz_targets")
                .join(format!("{name}.rs"))
                .is_file(),
            "{name}"
        );
        assert!(fuzz_toml.contains(&format!("name = \"{name}\"")), "{name}");
    }
}
