//! The entry functions of the fuzz targets (`fuzz/`, run with `cargo +nightly fuzz`) and of
//! their corpus replay (`tests/fuzz_corpus.rs`, on stable): one function per parser of
//! outside input, taking the raw input bytes. Each must return (whatever the bytes) without
//! panicking, aborting or allocating without bound; errors are the expected outcome.
//!
//! Readers that take a path get the bytes through a file in a scratch directory of the
//! calling thread, reused from one call to the next. `docs/reliability.md` lists the
//! targets, their runs and the crashes they found.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use crate::characterise::batch::TraceInput;
use crate::characterise::io::read_characterisations;
use crate::characterise::pages::ZstdPages;
use crate::characterise::{
    AverageStateParams, HammingParams, Measure, SmoothedStateCountParams, StateCountParams,
};
use crate::evolve::spec::RunSpec;
use crate::model::task::Task;
use crate::pipeline::Pipeline;
use crate::trace::TraceReader;

/// The entry function of a target: the input's bytes in, nothing out.
pub type Entry = fn(&[u8]);

/// Every target: its name (the directory of its seeds under `tests/fuzz/corpus/` and the
/// binary name in `fuzz/`) and its entry function.
pub const TARGETS: &[(&str, Entry)] = &[
    ("pipeline", pipeline),
    ("genome", genome),
    ("trace", trace),
    ("trace_pages", trace_pages),
    ("characterisations", characterisations),
    ("distances", distances),
    ("distance_matrix", distance_matrix),
    ("run_state", run_state),
    ("manifest", manifest),
];

thread_local! {
    static SCRATCH: RefCell<Option<PathBuf>> = const { RefCell::new(None) };
}

/// This thread's scratch directory (created on first use, emptied of nothing: callers
/// overwrite or remove what they put there).
fn scratch() -> PathBuf {
    SCRATCH.with(|s| {
        s.borrow_mut()
            .get_or_insert_with(|| {
                let id = format!("{:?}", std::thread::current().id());
                let id: String = id.chars().filter(char::is_ascii_digit).collect();
                let dir = std::env::temp_dir()
                    .join(format!("swarmtrace-fuzz-{}-{id}", std::process::id()));
                std::fs::create_dir_all(&dir).expect("scratch directory");
                dir
            })
            .clone()
    })
}

/// Removes this thread's scratch directory (if it made one), so that a replay of the
/// corpus leaves nothing in the system's temporary directory; the next input makes a new
/// one.
pub fn remove_scratch() {
    SCRATCH.with(|s| {
        if let Some(dir) = s.borrow_mut().take() {
            let _ = std::fs::remove_dir_all(dir);
        }
    });
}

/// Writes `data` to `name` in the scratch directory and returns its path.
fn scratch_file(name: &str, data: &[u8]) -> PathBuf {
    let p = scratch().join(name);
    std::fs::write(&p, data).expect("scratch file");
    p
}

/// An empty directory `name` in the scratch directory.
fn scratch_dir(name: &str) -> PathBuf {
    let d = scratch().join(name);
    if d.exists() {
        std::fs::remove_dir_all(&d).expect("scratch directory");
    }
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

/// The run spec the run-directory targets open a directory for (run 0 of the SC
/// treatment of `pipelines/smoke.toml` on aggregation).
fn smoke_spec() -> &'static RunSpec {
    static SPEC: std::sync::OnceLock<RunSpec> = std::sync::OnceLock::new();
    SPEC.get_or_init(|| {
        let p = Pipeline::parse(
            include_str!("../pipelines/smoke.toml"),
            Path::new("pipelines/smoke.toml"),
        )
        .expect("the smoke pipeline parses");
        p.run_spec(Task::Aggregation, "SC", 0)
            .expect("the smoke pipeline has SC run 0")
    })
}

/// A pipeline TOML file ([`Pipeline::parse`], as [`Pipeline::read`] calls it), then the
/// run specs and hashes of its first runs.
pub fn pipeline(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(p) = Pipeline::parse(text, Path::new("fuzz.toml")) else {
        return;
    };
    let _ = p.hash();
    for plan in &p.tasks {
        for t in &p.treatments {
            for run in 0..p.runs.min(2) {
                let spec = p
                    .run_spec(plan.task, &t.name, run)
                    .expect("a run of the pipeline has a spec");
                let _ = spec.hash();
            }
        }
    }
}

/// Genome JSON ([`crate::controller::genome::Genome::from_json`], as `Genome::read` calls it), its
/// validation against each task and, for a valid genome, its network, one step of it and
/// its exports.
pub fn genome(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(g) = crate::controller::genome::Genome::from_json(text, "fuzz.json") else {
        return;
    };
    let _ = g.to_json();
    for task in Task::ALL {
        if g.validate(task, "fuzz.json").is_err() {
            continue;
        }
        let net = crate::controller::network::Network::new(&g);
        let mut state = net.state();
        let inputs = vec![0.5; net.n_inputs()];
        let mut outputs = vec![0.0; crate::model::task::N_OUTPUTS];
        net.step(&mut state, &inputs, &mut outputs);
        let _ = crate::export::genome::to_json(&g, task);
        let _ = crate::export::genome::to_dot(&g, task, true);
    }
}

/// A trace through the parquet crate's Arrow reader ([`TraceReader`]): open, then its
/// first row groups and their fitness.
pub fn trace(data: &[u8]) {
    let path = scratch_file("trace.parquet", data);
    let Ok(r) = TraceReader::open(&path) else {
        return;
    };
    for g in 0..r.num_row_groups().min(4) {
        if let Ok(b) = r.read_row_group(g) {
            let _ = crate::sim::fitness::fitness(r.task(), &b);
        }
    }
}

/// A trace through the project's own page and Thrift reader, as `characterise` reads it
/// ([`TraceInput`], [`crate::characterise::io::ProjectedTrace`]): open and characterise
/// (state count, average state, domain, smoothed state count or Hamming, by the input's length). Input that is not a
/// Parquet file is read as one ZSTD column chunk by [`ZstdPages`].
pub fn trace_pages(data: &[u8]) {
    if !data.starts_with(b"PAR1") {
        for page in ZstdPages::new(data.to_vec(), 1 << 20).take(1000) {
            if page.is_err() {
                break;
            }
        }
        return;
    }
    let path = scratch_file("trace.parquet", data);
    let measure = match data.len() % 5 {
        0 => Measure::StateCount(StateCountParams::default()),
        1 => Measure::AverageState(AverageStateParams { windows: 1 }),
        2 => Measure::Domain,
        3 => Measure::SmoothedStateCount(SmoothedStateCountParams::default()),
        _ => Measure::Hamming(HammingParams::default()),
    };
    let Ok(input) = TraceInput::open(&path, &measure) else {
        return;
    };
    let _ = input.for_each(&measure, |_, _| Ok(()));
}

/// A characterisation file ([`read_characterisations`]).
pub fn characterisations(data: &[u8]) {
    let path = scratch_file("chars.parquet", data);
    let _ = read_characterisations(&path);
}

/// The input of the `distances` stage: a characterisation file read as `--chars` and as
/// `--against`, then its matrix ([`crate::distance::batch::compute`]) when it holds at
/// most 256 individuals (a matrix of a larger file is large by right, not by fault).
pub fn distances(data: &[u8]) {
    let path = scratch_file("chars.parquet", data);
    let Ok(c) = read_characterisations(&path) else {
        return;
    };
    if c.chars.len() <= 256 {
        let _ = crate::distance::batch::compute(&c, Some(&c));
    }
}

/// A distances file, as `compare` reads it ([`crate::distance::batch::read_distances`]):
/// its metadata's counts checked against the file before anything is allocated.
pub fn distance_matrix(data: &[u8]) {
    let path = scratch_file("distances.parquet", data);
    let _ = crate::distance::batch::read_distances(&path);
}

/// A run directory's `state.json` (and, second, its `run.json`), as resuming a run reads
/// them (`crate::evolve::open_run`); for an accepted state, the networks of its population.
pub fn run_state(data: &[u8]) {
    let spec = smoke_spec();
    let run_json = serde_json::json!({ "spec_hash": spec.hash(), "spec": spec }).to_string();
    // state.json from the input, run.json the spec's own.
    let dir = scratch_dir("run");
    std::fs::write(dir.join("run.json"), &run_json).expect("run.json");
    std::fs::write(dir.join("state.json"), data).expect("state.json");
    if let Ok(state) = crate::evolve::open_run(spec, &dir, true) {
        // What evaluating the population does first: a network per member, one step.
        for m in &state.population {
            let net = crate::controller::network::Network::new(&m.genome);
            let mut s = net.state();
            let inputs = vec![0.5; spec.task.n_inputs()];
            let mut outputs = vec![0.0; crate::model::task::N_OUTPUTS];
            net.step(&mut s, &inputs, &mut outputs);
        }
    }
    // run.json from the input, no state.json.
    let dir = scratch_dir("run");
    std::fs::write(dir.join("run.json"), data).expect("run.json");
    let _ = crate::evolve::open_run(spec, &dir, true);
}

/// An experiment's `manifest.json`, as `verify` (with `--replay 2`) reads it, and a run
/// directory's `manifest.json` as `run` reads it ([`crate::experiment::run_status`]).
pub fn manifest(data: &[u8]) {
    let dir = scratch_dir("experiment");
    std::fs::write(dir.join("manifest.json"), data).expect("manifest.json");
    std::fs::write(
        dir.join("pipeline.toml"),
        include_str!("../pipelines/smoke.toml"),
    )
    .expect("pipeline.toml");
    let _ = crate::experiment::verify(&dir);
    let _ = crate::experiment::replay(&dir, 2);
    let spec = smoke_spec();
    let run_json = serde_json::json!({ "spec_hash": spec.hash(), "spec": spec }).to_string();
    let rd = scratch_dir("run");
    std::fs::write(rd.join("run.json"), &run_json).expect("run.json");
    std::fs::write(rd.join("manifest.json"), data).expect("manifest.json");
    let _ = crate::experiment::run_status(spec, &rd);
}
