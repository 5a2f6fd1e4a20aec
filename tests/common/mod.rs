//! Helpers shared by the integration tests: a temporary directory removed on drop, the
//! binary, and checks of a command's exit status.

#![allow(dead_code)]

pub mod traces;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A pipeline of one run of one generation of one treatment (SC on aggregation), small
/// enough to run in a fraction of a second; tests vary it with `str::replace` on its lines.
pub const TINY_PIPELINE: &str = r#"name = "tiny"
seed = 1
runs = 1
traces = "every:1"
[tasks.aggregation]
generations = 1
[evaluation]
sims = 1
steps = 50
post_sims = 1
[neat]
population = 4
[novelty]
k = 2
[treatments.SC]
measure = "state-count"
"#;

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_swarmtrace");

/// A fresh temporary directory, unique to the test process and name, removed on drop.
pub struct Tmp(pub PathBuf);

impl Tmp {
    /// Creates (empties) `swarmtrace-<name>-<pid>-<n>` in the system's temporary directory
    /// (`n` counts the directories made by the process, so tests running in parallel
    /// threads never share one).
    pub fn new(name: &str) -> Tmp {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "swarmtrace-{name}-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Tmp(p)
    }

    /// A path inside it.
    pub fn join(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }

    /// A path inside it (the same as [`Tmp::join`]).
    pub fn path(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }

    /// Names of the entries in it (not recursive), sorted.
    pub fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The repository root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the binary with `args` (from the repository root) on `threads` threads.
pub fn swarmtrace(args: &[&str], threads: &str) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(root())
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

/// The binary with `args`, run from the repository root; `threads` sets
/// `RAYON_NUM_THREADS` (`None` leaves it unset: every core).
pub fn command<S: AsRef<OsStr>>(args: &[S], threads: Option<&str>) -> Command {
    let mut c = Command::new(BIN);
    c.args(args).current_dir(root());
    match threads {
        Some(n) => c.env("RAYON_NUM_THREADS", n),
        None => c.env_remove("RAYON_NUM_THREADS"),
    };
    c
}

/// Runs [`command`] to completion.
pub fn run<S: AsRef<OsStr>>(args: &[S], threads: Option<&str>) -> Output {
    command(args, threads)
        .output()
        .expect("the swarmtrace binary runs")
}

/// Runs [`command`], which must succeed (its stderr printed if not).
pub fn run_ok<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S], threads: Option<&str>) -> Output {
    let o = run(args, threads);
    assert!(
        o.status.success(),
        "swarmtrace {args:?} failed: {}\n{}\n{}",
        o.status,
        text(&o.stdout),
        text(&o.stderr)
    );
    o
}

/// Runs a command that must fail cleanly: a non-zero exit status (not a signal, not a
/// panic's 101), no panic message, and a message on stderr mentioning each of `mentions`
/// (case-insensitive). Returns stderr.
pub fn run_fails<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S], mentions: &[&str]) -> String {
    failed_cleanly(&run(args, None), args, mentions)
}

/// Checks that `o`, the output of the command with `args`, failed as [`run_fails`] wants;
/// returns its stderr.
pub fn failed_cleanly<S: std::fmt::Debug>(o: &Output, args: &[S], mentions: &[&str]) -> String {
    let stderr = text(&o.stderr);
    assert!(
        !o.status.success(),
        "swarmtrace {args:?} succeeded:\n{stderr}"
    );
    assert!(
        o.status.code().is_some(),
        "killed by a signal: {}",
        o.status
    );
    assert_ne!(o.status.code(), Some(101), "exit code of a panic: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    for m in mentions {
        assert!(
            stderr.to_lowercase().contains(&m.to_lowercase()),
            "stderr of {args:?} does not mention `{m}`:\n{stderr}"
        );
    }
    stderr
}

/// Every record batch of the Parquet file at `path`, in order.
pub fn parquet_batches(path: &Path) -> Vec<arrow_array::RecordBatch> {
    let f = std::fs::File::open(path).unwrap();
    parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

/// Bytes as text (lossy).
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The Python interpreter for the tests that check against Python readers: the
/// `SWARMTRACE_PYTHON` environment variable, else the `.venv` that `bash .ci/run` makes.
/// Panics with the way to set it up unless it imports each module of `modules`.
pub fn python(modules: &[&str]) -> PathBuf {
    let p = std::env::var_os("SWARMTRACE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    let imports = format!("import {}", modules.join(", "));
    let works = Command::new(&p)
        .args(["-c", &imports])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        works,
        "{}: no Python that can `{imports}`; run `bash .ci/run` (it creates .venv from \
         .ci/requirements.txt) or set SWARMTRACE_PYTHON",
        p.display()
    );
    p
}

/// Asserts that the command succeeded, printing its output if not; returns its stdout.
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    text(&o.stdout)
}

/// The stderr of a failed command, which must exit with status 2 and not panic.
pub fn exit2(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected exit 2: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

/// Copies the tree `from` into `to` (created).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.path().is_dir() {
            copy_tree(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// The files of a directory tree, relative, sorted.
pub fn files_in(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// Every file of a directory tree with its bytes, by relative path.
pub fn tree_bytes(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    files_in(dir)
        .into_iter()
        .map(|f| {
            let b = std::fs::read(dir.join(&f)).unwrap();
            (f, b)
        })
        .collect()
}

/// Runs the binary with `args` in `dir` (one rayon thread, stdin closed), killing it after
/// `secs` seconds: a command that hangs fails the test, naming the command. Stdout and
/// stderr are read while it runs, so a long output cannot stall it.
pub fn run_within<S: AsRef<OsStr> + std::fmt::Debug>(dir: &Path, args: &[S], secs: u64) -> Output {
    let child = Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "1")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id() as i32;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(std::time::Duration::from_secs(secs)) {
        Ok(o) => o.unwrap(),
        Err(_) => {
            // SAFETY: signalling the child this function started, by its pid.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            let o = rx.recv().unwrap().unwrap();
            panic!(
                "swarmtrace {args:?} still running after {secs} s (it hangs):\n{}",
                text(&o.stderr)
            );
        }
    }
}

/// Every entry under `dir` (links not followed), by relative path: a file's bytes, a
/// link's target, a directory as `rel/` with nothing, a special file (FIFO, socket) as its
/// mode.
pub fn snapshot(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    use std::os::unix::fs::PermissionsExt;
    fn walk(base: &Path, d: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let t = m.file_type();
            if t.is_dir() {
                out.insert(format!("{rel}/"), Vec::new());
                walk(base, &p, out);
            } else if t.is_symlink() {
                let target = std::fs::read_link(&p).unwrap();
                out.insert(rel, target.into_os_string().into_encoded_bytes());
            } else if t.is_file() {
                out.insert(rel, std::fs::read(&p).unwrap());
            } else {
                out.insert(rel, format!("special {:o}", m.permissions().mode()).into());
            }
        }
    }
    let mut m = std::collections::BTreeMap::new();
    walk(dir, dir, &mut m);
    m
}

/// Runs `args` from the repository root (under a 60 s watchdog), which must exit 2 with
/// each of `needles` in its message and leave every entry under `dir` as it was
/// ([`snapshot`]); returns stderr.
pub fn assert_refused(dir: &Path, args: &[&str], needles: &[&str]) -> String {
    let before = snapshot(dir);
    let e = exit2(&run_within(root(), args, 60));
    for n in needles {
        assert!(e.contains(n), "{args:?}: expected `{n}` in: {e}");
    }
    let after = snapshot(dir);
    let changed: Vec<&String> = after
        .iter()
        .filter(|(k, v)| before.get(*k) != Some(v))
        .map(|(k, _)| k)
        .chain(before.keys().filter(|k| !after.contains_key(*k)))
        .collect();
    assert!(changed.is_empty(), "{args:?} changed files: {changed:?}");
    e
}
