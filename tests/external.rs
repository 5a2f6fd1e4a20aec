//! External measures (issue 36, `docs/external-measures.md`): a treatment `measure =
//! "external"` runs a program of its own once per generation. The two shipped examples
//! (`pipelines/external/`): the numpy average state equals the built-in measure's
//! characterisations within 1e-12 and its run's novelty within 1e-9 in every generation;
//! the occupancy grid's vectors are shares that sum to 1. Runs are byte-identical at any
//! thread count; a changed script changes the pipeline's hash; `verify` checks what the
//! program wrote. Every bad program is refused with exit status 2, naming the treatment,
//! the generation and the program's last lines of stderr, and the run resumes.
//!
//! Needs a Python with numpy and pyarrow (`SWARMTRACE_PYTHON`, else `.venv`; see
//! `tests/common`): the test fails, naming the way to set one up, without it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrow_array::{Array, Float64Array, ListArray, RecordBatch, UInt32Array};

mod common;
use common::{BIN, Tmp, exit2, ok, parquet_batches, root, snapshot, text};

/// A program of every behaviour the tests need, chosen by its first argument: `good`
/// (each individual's mean x and y), `exit1`, `hang`, `nan`, `drop`, `add`, `length`,
/// `schema` (a state-count file where a vector is expected), `garbage` (not Arrow),
/// `stderr` (good output, and a warning), `fail-if` (exits 1 in generation 1 while the
/// file named by its second argument exists), `columns` (writes the number of columns it
/// was handed and whether in a file). It reads the traces from the file
/// `SWARMTRACE_TRACES` names, or from stdin (`input = "stdin"`).
const PROGRAM: &str = r#"
import os, sys, time
mode = sys.argv[1]
if mode == "exit1":
    sys.stderr.write("reading the cells\nboom: no cells in this arena\n")
    sys.exit(1)
if mode == "hang":
    time.sleep(120)
if mode == "fail-if" and os.path.exists(sys.argv[2]) and os.environ["SWARMTRACE_GENERATION"] == "1":
    sys.stderr.write("the marker file is there\n")
    sys.exit(1)
import pyarrow as pa
path = os.environ.get("SWARMTRACE_TRACES")
r = pa.ipc.open_stream(pa.memory_map(path) if path else sys.stdin.buffer)
if mode == "columns":
    # One vector per individual: the number of columns handed, then 1 when handed the
    # traces in a file.
    ids = sorted({b.column("individual")[0].as_py() for b in r})
    t = pa.table({"individual": pa.array(ids, pa.uint32()),
                  "values": pa.array([[float(len(r.schema)), float(path is not None)]] * len(ids),
                                     pa.list_(pa.float64()))})
    with pa.ipc.new_stream(sys.stdout.buffer, t.schema) as w:
        w.write_table(t)
    sys.exit(0)
sums = {}
for b in r:
    ind = b.column("individual")[0].as_py()
    x = sum(b.column("x").to_pylist()) / b.num_rows
    y = sum(b.column("y").to_pylist()) / b.num_rows
    s = sums.setdefault(ind, [0.0, 0.0, 0])
    s[0] += x; s[1] += y; s[2] += 1
ids = sorted(sums)
vals = [[sums[i][0] / sums[i][2], sums[i][1] / sums[i][2]] for i in ids]
if mode == "nan":
    vals[1][0] = float("nan")
if mode == "drop":
    ids, vals = ids[1:], vals[1:]
if mode == "add":
    ids, vals = ids + [99999], vals + [[0.0, 0.0]]
if mode == "length":
    vals[2] = vals[2] + [0.5]
if mode == "garbage":
    sys.stdout.buffer.write(b"individual,values\n1,0.5\n")
    sys.exit(0)
if mode == "schema":
    t = pa.table({"individual": pa.array(ids, pa.uint32()),
                  "state": pa.array([1] * len(ids), pa.uint32()),
                  "count": pa.array([1.0] * len(ids), pa.float64())})
else:
    t = pa.table({"individual": pa.array(ids, pa.uint32()),
                  "values": pa.array(vals, pa.list_(pa.float64()))})
with pa.ipc.new_stream(sys.stdout.buffer, t.schema) as w:
    w.write_table(t)
if mode == "stderr":
    sys.stderr.write("RuntimeWarning: invalid value encountered in divide\n")
"#;

/// A pipeline of `tasks` with `treatments` (TOML tables), small.
fn pipeline(tasks: &[&str], generations: u32, treatments: &str) -> String {
    let mut s = String::from(
        "name = \"ext\"\nseed = 11\nruns = 1\ntraces = \"every:2\"\n\
         [evaluation]\nsims = 2\nsteps = 200\npost_sims = 2\n[neat]\npopulation = 12\n\
         [novelty]\nk = 3\n",
    );
    for t in tasks {
        s += &format!("[tasks.{t}]\ngenerations = {generations}\n");
    }
    s + treatments
}

/// An external treatment `name` running `python` on `script` with `args`, its output a
/// vector (compared by `distance`, else the default) and its one file the script.
fn script_treatment(
    name: &str,
    python: &Path,
    script: &str,
    args: &[&str],
    distance: Option<&str>,
) -> String {
    let args: String = args.iter().map(|a| format!(", \"{a}\"")).collect();
    let distance = distance
        .map(|d| format!("distance = \"{d}\"\n"))
        .unwrap_or_default();
    format!(
        "[treatments.{name}]\nmeasure = \"external\"\n\
         command = [\"{}\", \"{script}\"{args}]\noutput = \"vector\"\n\
         {distance}files = [\"{script}\"]\n",
        python.display()
    )
}

/// An external treatment `name` running `PROGRAM` with `args` (its mode first), the
/// Euclidean distance.
fn external(name: &str, python: &Path, args: &[&str]) -> String {
    script_treatment(name, python, "prog.py", args, Some("euclidean"))
}

/// The path of the shipped example `pipelines/external/NAME`.
fn example(name: &str) -> String {
    root()
        .join("pipelines/external")
        .join(name)
        .display()
        .to_string()
}

/// Treatment `PyAS-10`: the shipped numpy average state, 10 windows, the Manhattan
/// distance (the built-in average state's).
fn numpy_average_state(python: &Path) -> String {
    script_treatment(
        "PyAS-10",
        python,
        &example("average_state.py"),
        &["--windows", "10"],
        Some("manhattan"),
    )
}

/// Treatments `AS-10` (the built-in average state, 10 windows) and `PyAS-10`
/// ([`numpy_average_state`]).
fn both_average_states() -> String {
    "[treatments.AS-10]\nmeasure = \"average-state\"\nwindows = 10\n".to_string()
        + &numpy_average_state(&python())
}

/// Treatment `GRID` running the occupancy grid `script` with `cells` per side, the
/// default distance.
fn grid(python: &Path, script: &str, cells: &str) -> String {
    script_treatment("GRID", python, script, &["--cells", cells], None)
}

/// `swarmtrace args…` run in `dir` on `threads` threads.
fn swarmtrace_in(dir: &Path, args: &[&str], threads: &str) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

/// A directory with `PROGRAM` as `prog.py` and `p.toml` holding `text`.
fn setup(name: &str, text: &str) -> Tmp {
    let t = Tmp::new(name);
    std::fs::write(t.join("prog.py"), PROGRAM).unwrap();
    std::fs::write(t.join("p.toml"), text).unwrap();
    t
}

/// [`setup`] with the pipeline of `treatments` on aggregation for `generations`.
fn aggregation_setup(name: &str, generations: u32, treatments: &str) -> Tmp {
    setup(name, &pipeline(&["aggregation"], generations, treatments))
}

/// `swarmtrace run p.toml --out OUT` in `t` on `threads` threads.
fn run_pipeline(t: &Tmp, out: &str, threads: &str) -> Output {
    swarmtrace_in(&t.0, &["run", "p.toml", "--out", out], threads)
}

fn text_of(o: &Output) -> String {
    format!("{}{}", text(&o.stdout), text(&o.stderr))
}

fn python() -> PathBuf {
    common::python(&["pyarrow", "numpy"])
}

/// Column `name` of record batch `rb`, as an `A`.
fn column<'a, A: 'static>(rb: &'a RecordBatch, name: &str) -> &'a A {
    rb.column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref::<A>()
        .unwrap()
}

/// A column of a generation's Parquet table, through pyarrow-free Rust: the arrow reader.
fn read_f64_column(path: &Path, name: &str) -> Vec<f64> {
    parquet_batches(path)
        .iter()
        .flat_map(|rb| column::<Float64Array>(rb, name).values().to_vec())
        .collect()
}

/// A u32 column of a Parquet table (nulls refused).
fn read_u32_column(path: &Path, name: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for rb in parquet_batches(path) {
        let a = column::<UInt32Array>(&rb, name);
        assert_eq!(a.null_count(), 0, "{name} holds nulls");
        out.extend(a.values().iter().copied());
    }
    out
}

/// The `values` lists of a characterisation file, by row.
fn read_vectors(path: &Path) -> Vec<(u32, Vec<f64>)> {
    let mut out = Vec::new();
    for rb in parquet_batches(path) {
        let ids = rb.column(0).as_any().downcast_ref::<UInt32Array>().unwrap();
        let lists = rb.column(1).as_any().downcast_ref::<ListArray>().unwrap();
        for i in 0..rb.num_rows() {
            let v = lists.value(i);
            let v = v.as_any().downcast_ref::<Float64Array>().unwrap();
            out.push((ids.value(i), v.values().to_vec()));
        }
    }
    out
}

#[test]
fn the_numpy_average_state_equals_the_built_in_one() {
    let treatments = both_average_states();
    let gens = 4;
    let t = setup(
        "ext-as",
        &pipeline(&["aggregation", "resource-sharing"], gens, &treatments),
    );
    ok(&run_pipeline(&t, "out", "2"));
    for task in ["aggregation", "resource-sharing"] {
        for g in 0..gens {
            let gen_dir = |tr: &str| t.join(&format!("out/{task}/{tr}/run-0/gen-{g:04}"));
            let (a, b) = (gen_dir("AS-10"), gen_dir("PyAS-10"));
            let (ca, cb) = (
                read_vectors(&a.join("characterisations.parquet")),
                read_vectors(&b.join("characterisations.parquet")),
            );
            assert_eq!(ca.len(), 12);
            for ((ia, va), (ib, vb)) in ca.iter().zip(&cb) {
                assert_eq!(ia, ib, "{task} gen {g}: the same individuals in order");
                assert_eq!(va.len(), vb.len());
                for (x, y) in va.iter().zip(vb) {
                    assert!(
                        (x - y).abs() <= 1e-12,
                        "{task} gen {g} individual {ia}: {x} vs {y}"
                    );
                }
            }
            let (na, nb) = (
                read_f64_column(&a.join("population.parquet"), "novelty"),
                read_f64_column(&b.join("population.parquet"), "novelty"),
            );
            assert_eq!(na.len(), 12);
            for (x, y) in na.iter().zip(&nb) {
                assert!((x - y).abs() <= 1e-9, "{task} gen {g}: novelty {x} vs {y}");
            }
        }
    }
}

#[test]
fn the_occupancy_grid_writes_shares_of_the_cells() {
    let treatments = grid(&python(), &example("occupancy_grid.py"), "4");
    let t = aggregation_setup("ext-grid", 2, &treatments);
    let o = run_pipeline(&t, "out", "2");
    ok(&o);
    // The report and `summarise` read the run as one with novelty and an archive.
    let e = text(&o.stderr);
    assert!(!e.contains("incomplete run"), "{e}");
    ok(&swarmtrace_in(
        &t.0,
        &[
            "summarise",
            "out/aggregation/GRID/run-0",
            "--out",
            "summary.parquet",
        ],
        "2",
    ));
    let sizes = read_u32_column(&t.join("summary.parquet"), "archive_size");
    assert_eq!(sizes.len(), 2);
    let c = read_vectors(&t.join("out/aggregation/GRID/run-0/gen-0001/characterisations.parquet"));
    assert_eq!(c.len(), 12);
    for (id, v) in &c {
        assert_eq!(v.len(), 16);
        let sum: f64 = v.iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "individual {id}: {sum}");
        assert!(v.iter().all(|&x| (0.0..=1.0).contains(&x)));
    }
    // Seven robots over 200 steps visit more than one cell.
    assert!(
        c.iter()
            .any(|(_, v)| v.iter().filter(|&&x| x > 0.0).count() > 1)
    );
}

#[test]
fn runs_are_byte_identical_at_any_thread_count_and_verify_checks_the_output() {
    let t = aggregation_setup("ext-det", 3, &external("E", &python(), &["good"]));
    ok(&run_pipeline(&t, "a", "1"));
    ok(&run_pipeline(&t, "b", "2"));
    assert_eq!(snapshot(&t.join("a")), snapshot(&t.join("b")));
    let chars = t.join("a/aggregation/E/run-0/gen-0002/characterisations.parquet");
    assert!(chars.is_file());
    // The manifest records the command and the file's digest.
    let m = std::fs::read_to_string(t.join("a/manifest.json")).unwrap();
    let digest = blake3::hash(PROGRAM.as_bytes()).to_hex().to_string();
    assert!(m.contains(&digest) && m.contains("prog.py"), "{m}");
    ok(&swarmtrace_in(&t.0, &["verify", "a"], "1"));
    // What the program wrote is checked by verify: one byte changed is found.
    let mut bytes = std::fs::read(&chars).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&chars, bytes).unwrap();
    let o = swarmtrace_in(&t.0, &["verify", "a"], "1");
    assert_eq!(o.status.code(), Some(1), "{}", text_of(&o));
    assert!(
        text_of(&o).contains("E/run-0/gen-0002/characterisations.parquet"),
        "{}",
        text_of(&o)
    );
}

/// The same run with the traces handed on stdin and in a file (the default) writes the same
/// characterisations, generation by generation: how the traces travel changes no result.
#[test]
fn stdin_and_file_inputs_give_the_same_characterisations() {
    let py = python();
    let both =
        external("F", &py, &["good"]) + &external("S", &py, &["good"]) + "input = \"stdin\"\n";
    let t = setup("ext-input", &pipeline(&["resource-sharing"], 3, &both));
    ok(&run_pipeline(&t, "o", "2"));
    for g in 0..3 {
        let at = |name: &str| {
            read_vectors(&t.join(&format!(
                "o/resource-sharing/{name}/run-0/gen-{g:04}/characterisations.parquet"
            )))
        };
        let (f, s) = (at("F"), at("S"));
        assert_eq!(f.len(), 12);
        assert_eq!(f, s, "generation {g}");
    }
}

/// `columns` hands the program the ids and the columns it lists (names and `prefix*`), and
/// nothing else; a column the task's trace lacks is refused when the program would start,
/// naming the treatment and the column.
#[test]
fn columns_project_what_the_program_is_handed() {
    let py = python();
    let grid = external("G", &py, &["columns"]) + "columns = [\"x\", \"y\"]\n";
    let sensors = external("S", &py, &["columns"]) + "columns = [\"s_*\"]\ninput = \"stdin\"\n";
    let all = external("A", &py, &["columns"]);
    let t = aggregation_setup("ext-columns", 1, &(grid + &sensors + &all));
    ok(&run_pipeline(&t, "o", "2"));
    let handed = |name: &str| {
        read_vectors(&t.join(&format!(
            "o/aggregation/{name}/run-0/gen-0000/characterisations.parquet"
        )))[0]
            .1
            .clone()
    };
    let sensor_columns = 8 * 2 + 1; // wall and robot arrays, s_near
    assert_eq!(handed("G"), vec![6.0, 1.0]);
    assert_eq!(handed("S"), vec![(4 + sensor_columns) as f64, 0.0]);
    let full = handed("A")[0];
    assert_eq!(full, (4 + 3 + 1 + sensor_columns + 3) as f64);
    // `energy` is a column of resource sharing's traces, not of aggregation's.
    let energy = external("E", &py, &["columns"]) + "columns = [\"energy\"]\n";
    std::fs::write(t.join("p.toml"), pipeline(&["aggregation"], 1, &energy)).unwrap();
    let o = run_pipeline(&t, "e", "1");
    assert!(!o.status.success());
    let e = text_of(&o);
    assert!(
        e.contains("treatment E") && e.contains("`energy` names no column"),
        "{e}"
    );
}

#[test]
fn a_changed_script_or_argument_changes_the_hash_and_the_old_run_is_not_reused() {
    let t = aggregation_setup("ext-hash", 1, &external("E", &python(), &["good"]));
    ok(&run_pipeline(&t, "a", "1"));
    let hash = |t: &Tmp| {
        let e: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(t.join("a/experiment.json")).unwrap())
                .unwrap();
        e.to_string()
    };
    let before = hash(&t);
    // The same script: the run is current and nothing is recomputed.
    let o = run_pipeline(&t, "a", "1");
    assert!(text_of(&o).contains("0 run(s) computed"), "{}", text_of(&o));
    // The script changed: the pipeline is another, and the directory of the old one is
    // refused rather than mixed.
    std::fs::write(t.join("prog.py"), format!("{PROGRAM}\n# changed\n")).unwrap();
    let o = run_pipeline(&t, "a", "1");
    assert_ne!(o.status.code(), Some(0), "{}", text_of(&o));
    assert_eq!(hash(&t), before);
    ok(&run_pipeline(&t, "b", "1"));
    let eb = std::fs::read_to_string(t.join("b/experiment.json")).unwrap();
    assert_ne!(
        before,
        serde_json::from_str::<serde_json::Value>(&eb)
            .unwrap()
            .to_string()
    );
}

/// Runs the pipeline of one external treatment in `mode`, which must fail with exit 2,
/// naming the treatment, generation 0 and each of `needles`.
fn refused(mode: &str, extra_toml: &str, needles: &[&str]) -> String {
    let treatment = external("BAD", &python(), &[mode]) + extra_toml;
    let t = aggregation_setup(&format!("ext-{mode}"), 2, &treatment);
    let o = run_pipeline(&t, "out", "1");
    let e = exit2(&o);
    assert!(e.contains("treatment BAD, generation 0"), "{mode}: {e}");
    for n in needles {
        assert!(e.contains(n), "{mode}: `{n}` not in: {e}");
    }
    assert!(
        !t.join("out/aggregation/BAD/run-0/gen-0000").exists(),
        "{mode}"
    );
    e
}

#[test]
fn a_program_that_exits_1_is_refused_with_its_stderr() {
    refused(
        "exit1",
        "",
        &[
            "exited with status 1",
            "boom: no cells in this arena",
            "reading the cells",
        ],
    );
}

#[test]
fn a_program_that_hangs_is_killed_after_its_timeout() {
    let t0 = std::time::Instant::now();
    refused("hang", "timeout_s = 2\n", &["timed out", "timeout_s = 2 s"]);
    // The program sleeps 120 s; the run ends long before.
    assert!(t0.elapsed().as_secs() < 100);
}

#[test]
fn a_program_that_writes_nan_is_refused() {
    refused("nan", "", &["value 0 is NaN"]);
}

#[test]
fn a_program_that_leaves_out_an_individual_is_refused() {
    refused(
        "drop",
        "",
        &["no row for individual", "1 of the 12 individuals"],
    );
}

#[test]
fn a_program_that_adds_an_individual_is_refused() {
    refused(
        "add",
        "",
        &["row for individual 99999, which is not one of the 12"],
    );
}

#[test]
fn a_program_that_writes_a_wrong_length_is_refused() {
    refused("length", "", &["3 values, but individual", "has 2"]);
}

#[test]
fn a_program_that_writes_another_schema_or_garbage_is_refused() {
    refused(
        "schema",
        "",
        &[
            "expected the vector schema",
            "state: UInt32",
            "characterisation-vector.json",
        ],
    );
    refused("garbage", "", &["is not an Arrow IPC stream"]);
}

#[test]
fn a_program_that_writes_to_stderr_is_refused() {
    refused(
        "stderr",
        "",
        &["wrote to stderr", "RuntimeWarning: invalid value"],
    );
}

#[test]
fn a_program_that_is_not_executable_is_refused() {
    let t = aggregation_setup(
        "ext-noexec",
        1,
        "[treatments.BAD]\nmeasure = \"external\"\ncommand = [\"./prog.py\", \"good\"]\n\
         output = \"vector\"\nfiles = [\"prog.py\"]\n",
    );
    let e = exit2(&run_pipeline(&t, "out", "1"));
    assert!(
        e.contains("treatment BAD, generation 0")
            && e.contains("cannot start `./prog.py`")
            && e.contains("ermission denied"),
        "{e}"
    );
}

#[test]
fn a_failed_generation_leaves_the_run_resumable() {
    let treatment = external("E", &python(), &["fail-if", "marker"]);
    let t = aggregation_setup("ext-resume", 3, &treatment);
    ok(&run_pipeline(&t, "ref", "1"));
    // With the marker, generation 1 fails: generation 0 stays as written.
    std::fs::write(t.join("marker"), "").unwrap();
    let e = exit2(&run_pipeline(&t, "out", "1"));
    assert!(
        e.contains("treatment E, generation 1") && e.contains("the marker file is there"),
        "{e}"
    );
    let run = t.join("out/aggregation/E/run-0");
    assert!(run.join("gen-0000").is_dir() && !run.join("gen-0001").exists());
    let gen0 = snapshot(&run.join("gen-0000"));
    assert_eq!(gen0, snapshot(&t.join("ref/aggregation/E/run-0/gen-0000")));
    // Without it, the run resumes from generation 1 and ends as the one never stopped.
    std::fs::remove_file(t.join("marker")).unwrap();
    ok(&run_pipeline(&t, "out", "1"));
    assert_eq!(gen0, snapshot(&run.join("gen-0000")));
    assert_eq!(snapshot(&run), snapshot(&t.join("ref/aggregation/E/run-0")));
}

#[test]
fn bad_external_treatments_name_the_file_and_the_key() {
    let t = setup("ext-keys", "");
    let cases = [
        (
            "measure = \"external\"\noutput = \"vector\"\n",
            "treatments.X.command",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\n",
            "treatments.X.output",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"matrix\"\n",
            "treatments.X.output",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\ndistance = \"hamming\"\n",
            "treatments.X.distance",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\nfiles = [\"nope.py\"]\n",
            "treatments.X.files",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\ntimeout_s = 0\n",
            "treatments.X.timeout_s",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\nwindows = 10\n",
            "treatments.X.windows",
        ),
        (
            "measure = \"average-state\"\ncommand = [\"x\"]\n",
            "treatments.X.command",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\ninput = \"pipe\"\n",
            "treatments.X.input",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\ncolumns = [\"s_nope*\"]\n",
            "treatments.X.columns",
        ),
        (
            "measure = \"external\"\ncommand = [\"x\"]\noutput = \"vector\"\ncolumns = []\n",
            "treatments.X.columns",
        ),
    ];
    for (table, key) in cases {
        std::fs::write(
            t.join("p.toml"),
            pipeline(&["aggregation"], 1, &format!("[treatments.X]\n{table}")),
        )
        .unwrap();
        let e = exit2(&run_pipeline(&t, "out", "1"));
        assert!(e.contains("p.toml") && e.contains(key), "{key}: {e}");
    }
}

/// `recharacterise --pipeline P --treatment NAME` hands each kept trace of a run to the
/// external measure's program: its characterisations and the population's distances (in
/// the batch form `compare` reads) equal what the run itself wrote in those generations; a
/// rerun is skipped by the stage cache; a fitness-only or unknown treatment is refused
/// naming it.
#[test]
fn recharacterise_hands_the_kept_traces_to_the_program_and_equals_the_run() {
    let treatments = numpy_average_state(&python()) + "[treatments.Fit]\nmeasure = \"fitness\"\n";
    let t = aggregation_setup("ext-rechar", 3, &treatments);
    ok(&run_pipeline(&t, "out", "2"));
    let run = "out/aggregation/PyAS-10/run-0";
    let args = [
        "recharacterise",
        run,
        "--pipeline",
        "p.toml",
        "--treatment",
        "PyAS-10",
        "--out",
        "re",
    ];
    let first = ok(&swarmtrace_in(&t.0, &args, "2"));
    // traces = "every:2" over 3 generations keeps generations 0 and 2: characterisations
    // and distances of each.
    assert_eq!(first.matches(" ran ").count(), 4, "{first}");
    for g in ["gen-0000", "gen-0002"] {
        let own = t.join(&format!("{run}/{g}"));
        let re = t.join(&format!("re/{g}"));
        let (a, b) = (
            read_vectors(&own.join("characterisations.parquet")),
            read_vectors(&re.join("characterisations.parquet")),
        );
        assert_eq!(a.len(), 12);
        assert_eq!(a, b, "{g}: the same characterisations");
        let (da, db) = (
            read_f64_column(&own.join("distances.parquet"), "distance"),
            read_f64_column(&re.join("distances.parquet"), "distance"),
        );
        let n = 12;
        assert_eq!(db.len(), n * n);
        let cols = da.len() / n;
        for i in 0..n {
            for j in 0..n {
                assert_eq!(db[i * n + j], da[i * cols + j], "{g}: cell ({i}, {j})");
            }
        }
    }
    let again = ok(&swarmtrace_in(&t.0, &args, "2"));
    assert_eq!(again.matches(" skipped ").count(), 4, "{again}");
    assert!(!again.contains(" ran "), "{again}");
    for (treatment, needle) in [("Fit", "fitness-only"), ("Nope", "no treatment `Nope`")] {
        let mut bad = args;
        bad[5] = treatment;
        bad[7] = "re-bad";
        let o = swarmtrace_in(&t.0, &bad, "2");
        assert_eq!(o.status.code(), Some(2), "{treatment}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{treatment}: {e}");
    }
}

/// Issue 38 item 1 with an external measure: PMCNS and NSGA-II over the occupancy grid's
/// novelty run end to end, record their columns, and their scores recompute exactly from
/// the stored columns (`tests/python/combine_check.py`, independent of the code).
#[test]
fn combinations_work_with_an_external_measure() {
    let py = python();
    let script = example("occupancy_grid.py");
    let grid = |name: &str, combine: &str| {
        script_treatment(name, &py, &script, &["--cells", "5"], Some("manhattan")) + combine + "\n"
    };
    let treatments = grid(
        "GRID-PMCNS",
        "combine = \"pmcns\"\npercentile = 0.5\nsmoothing = 0.5",
    ) + &grid("GRID-NSGA2", "combine = \"nsga2\"");
    let t = aggregation_setup("ext-combine", 4, &treatments);
    ok(&run_pipeline(&t, "out", "2"));
    let runs: Vec<String> = ["GRID-PMCNS", "GRID-NSGA2"]
        .iter()
        .map(|n| {
            t.join(&format!("out/aggregation/{n}/run-0"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let criterion = read_f64_column(
        &t.join("out/aggregation/GRID-PMCNS/run-0/gen-0003/population.parquet"),
        "criterion",
    );
    assert_eq!(criterion.len(), 12);
    let o = Command::new(&py)
        .arg(root().join("tests/python/combine_check.py"))
        .args(&runs)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(out.lines().count(), 2, "{out}");
}

/// A pipeline of three treatments (SC, the numpy average state, the occupancy grid as
/// `grid.py`, a copy of `pipelines/external/occupancy_grid.py` the test may change) and a
/// `[sweep]` table over both external treatments' arguments beside the built-in average
/// state's windows; its SC run (the only one run) is the sweep's.
fn sweep_setup(name: &str) -> (Tmp, &'static str) {
    let py = python();
    let treatments = "[treatments.SC]\nmeasure = \"state-count\"\n".to_string()
        + &numpy_average_state(&py)
        + &grid(&py, "grid.py", "4")
        + "[treatments.Fit]\nmeasure = \"fitness\"\n\
           [sweep]\naverage-state = { windows = [5, 10] }\n\
           PyAS-10 = { windows = [5, 10] }\nGRID = { cells = [2, 4] }\n";
    let t = aggregation_setup(name, 3, &treatments);
    std::fs::copy(example("occupancy_grid.py"), t.join("grid.py")).unwrap();
    let run = ["run", "p.toml", "--out", "out", "--only", "treatment=SC"];
    ok(&swarmtrace_in(&t.0, &run, "2"));
    (t, "out/aggregation/SC/run-0")
}

/// The stage records `recharacterise` printed, as (stage, action, output).
fn printed(stdout: &str) -> Vec<(String, String, String)> {
    stdout
        .lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.len() == 3).then(|| (w[0].into(), w[1].into(), w[2].into()))
        })
        .collect()
}

/// Issue 36 item 1 and 5: `[sweep]` over an external treatment's arguments writes one
/// setting per value, named `external-TREATMENT-…`, in the files every sweep setting has
/// (listed in `sweep.json`); the numpy average state's distances equal the built-in
/// average state's of the same windows within 1e-9, cell for cell; `compare` and the
/// sensitivity report read them; `recharacterise --treatment` writes the same bytes; a
/// rerun skips every current setting and a changed script makes its settings stale.
#[test]
fn a_sweep_over_an_external_measure_is_a_sweep_like_any_other() {
    let (t, run) = sweep_setup("ext-sweep");
    // No --pipeline: the [sweep] of the run's experiment pipeline (out/pipeline.toml).
    let sweep = ["recharacterise", run, "--out", "sw"];
    let first = printed(&ok(&swarmtrace_in(&t.0, &sweep, "2")));
    // 6 settings × 2 kept generations × 2 stages.
    assert_eq!(first.len(), 24);
    assert!(first.iter().all(|(_, a, _)| a == "ran"), "{first:?}");
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t.join("sw/sweep.json")).unwrap()).unwrap();
    let names: Vec<&str> = index["settings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "average-state-windows10",
            "average-state-windows5",
            "external-GRID-cells-2",
            "external-GRID-cells-4",
            "external-PyAS-10-windows-10",
            "external-PyAS-10-windows-5"
        ]
    );
    let grid = &index["settings"][2];
    assert_eq!(grid["treatment"], "GRID");
    assert_eq!(grid["measure"], "external");
    assert_eq!(grid["params"]["command"][3], "2");
    assert!(index["settings"][0].get("treatment").is_none());
    let dir = |s: &str, g: &str| t.join(&format!("sw/sweep/{s}/{g}"));
    for g in ["gen-0000", "gen-0002"] {
        for w in [5, 10] {
            let (a, b) = (
                dir(&format!("average-state-windows{w}"), g),
                dir(&format!("external-PyAS-10-windows-{w}"), g),
            );
            let (da, db) = (
                read_f64_column(&a.join("distances.parquet"), "distance"),
                read_f64_column(&b.join("distances.parquet"), "distance"),
            );
            assert_eq!(da.len(), 144, "{g} W={w}: 12 × 12");
            for (i, (x, y)) in da.iter().zip(&db).enumerate() {
                assert!((x - y).abs() <= 1e-9, "{g} W={w} cell {i}: {x} vs {y}");
            }
        }
        let c = read_vectors(&dir("external-GRID-cells-2", g).join("characterisations.parquet"));
        assert!(c.iter().all(|(_, v)| v.len() == 4), "2 × 2 cells");
    }
    // compare reads them beside the built-in setting's.
    let d = |s: &str| format!("sw/sweep/{s}/gen-0002/distances.parquet");
    let files = [
        d("average-state-windows10"),
        d("external-PyAS-10-windows-10"),
        d("external-GRID-cells-4"),
    ];
    let mut args = vec!["compare", "--json", "--permutations", "0"];
    args.extend(files.iter().map(String::as_str));
    let pairs: serde_json::Value =
        serde_json::from_str(&ok(&swarmtrace_in(&t.0, &args, "2"))).unwrap();
    assert_eq!(pairs.as_array().unwrap().len(), 3);
    let rho = pairs[0]["spearman"].as_f64().unwrap();
    assert!(
        rho > 1.0 - 1e-9,
        "the numpy and built-in average states agree: {rho}"
    );
    // The sensitivity report holds them.
    ok(&swarmtrace_in(&t.0, &["report", "sw"], "2"));
    let csv = std::fs::read_to_string(t.join("sw/report/sensitivity.csv")).unwrap();
    assert!(
        csv.contains("gen-0002,average-state-windows10,external-PyAS-10-windows-10,1\n"),
        "{csv}"
    );
    assert!(
        csv.contains(",external-GRID-cells-2,external-GRID-cells-4,"),
        "{csv}"
    );
    let states = std::fs::read_to_string(t.join("sw/report/states-by-generation.csv")).unwrap();
    assert!(
        states.contains("gen-0000,external-GRID-cells-4,external,vector-spread,"),
        "{states}"
    );
    // recharacterise --treatment writes a setting's bytes.
    let one = [
        "recharacterise",
        run,
        "--pipeline",
        "p.toml",
        "--treatment",
        "GRID",
        "--out",
        "re",
    ];
    ok(&swarmtrace_in(&t.0, &one, "2"));
    for f in ["characterisations.parquet", "distances.parquet"] {
        assert_eq!(
            std::fs::read(t.join(&format!("re/gen-0002/{f}"))).unwrap(),
            std::fs::read(dir("external-GRID-cells-4", "gen-0002").join(f)).unwrap(),
            "{f}"
        );
    }
    // A rerun skips everything; a changed script makes only its settings stale.
    let again = printed(&ok(&swarmtrace_in(&t.0, &sweep, "1")));
    assert!(again.iter().all(|(_, a, _)| a == "skipped"), "{again:?}");
    let mut script = std::fs::read_to_string(t.join("grid.py")).unwrap();
    script.push_str("\n# changed\n");
    std::fs::write(t.join("grid.py"), script).unwrap();
    let changed = printed(&ok(&swarmtrace_in(&t.0, &sweep, "2")));
    for (stage, action, output) in &changed {
        let grid = output.starts_with("sweep/external-GRID-");
        assert_eq!(action == "ran", grid, "{stage} {output}: {action}");
    }
    assert_eq!(changed.iter().filter(|(_, a, _)| a == "ran").count(), 8);
}

/// `--sweep` over an external treatment of the run's experiment pipeline or of
/// `--pipeline`; bad specs and tables exit 2 naming the spec (or `sweep.NAME.KEY`), the key
/// and the treatment, and write nothing.
#[test]
fn bad_external_sweeps_exit_2_naming_the_key_and_write_nothing() {
    let (t, run) = sweep_setup("ext-sweep-bad");
    let spec = [
        "recharacterise",
        run,
        "--sweep",
        "GRID cells=3",
        "--out",
        "one",
    ];
    ok(&swarmtrace_in(&t.0, &spec, "2"));
    assert!(
        t.join("one/sweep/external-GRID-cells-3/gen-0002/distances.parquet")
            .is_file()
    );
    for (spec, needles) in [
        (
            "NOPE cells=5",
            &[
                "--sweep 'NOPE cells=5'",
                "unknown measure or treatment",
                "PyAS-10, GRID",
            ][..],
        ),
        ("SC k=2", &["key `SC`", "built-in measure state-count"]),
        ("Fit", &["key `Fit`", "fitness-only"]),
        (
            "GRID size=5",
            &["key `size`", "treatment GRID", "no `--size`"],
        ),
        (
            "PyAS-10 cells=5",
            &["key `cells`", "treatment PyAS-10", "no `--cells`"],
        ),
        ("GRID cells=5,5", &["key `cells`", "listed twice"]),
    ] {
        for with_pipeline in [false, true] {
            let mut args = vec!["recharacterise", run, "--sweep", spec, "--out", "bad"];
            if with_pipeline {
                args.extend(["--pipeline", "p.toml"]);
            }
            let e = exit2(&swarmtrace_in(&t.0, &args, "2"));
            for n in needles {
                assert!(e.contains(n), "{spec}: {n}: {e}");
            }
            assert!(!t.join("bad").exists(), "{spec}: nothing written");
        }
    }
    let text = std::fs::read_to_string(t.join("p.toml")).unwrap();
    for (table, key) in [
        ("GRID = { cells = [2, 4] }", "GRID = { size = [2] }"),
        ("GRID = { cells = [2, 4] }", "SC = {}"),
        ("GRID = { cells = [2, 4] }", "NOPE = {}"),
    ] {
        let bad = text.replace(table, key);
        std::fs::write(t.join("bad.toml"), &bad).unwrap();
        let args = [
            "recharacterise",
            run,
            "--pipeline",
            "bad.toml",
            "--out",
            "bad",
        ];
        let e = exit2(&swarmtrace_in(&t.0, &args, "2"));
        let dotted = format!("sweep.{}", key.split(' ').next().unwrap());
        assert!(e.contains("bad.toml") && e.contains(&dotted), "{key}: {e}");
        assert!(!t.join("bad").exists(), "{key}: nothing written");
    }
}

/// `explore` maps an external treatment's run as a built-in one's: its stored distances
/// (checked against numpy's eigenvectors by `tests/python/explore_mds.py`), its measure
/// named on the page, and, for a pruned run, the distances recomputed from what the
/// program wrote give the same page.
#[test]
fn explore_maps_an_external_treatments_run() {
    let py = python();
    let t = aggregation_setup("ext-explore", 4, &external("E", &py, &["good"]));
    ok(&run_pipeline(&t, "o", "2"));
    let rd = t.join("o/aggregation/E/run-0");
    let page_of = |dir: &Path, out: &str| {
        ok(&swarmtrace_in(
            &t.0,
            &["explore", dir.to_str().unwrap(), "--out", out],
            "2",
        ));
        std::fs::read_to_string(t.join(out).join("index.html")).unwrap()
    };
    let html = page_of(&rd, "ex");
    assert!(html.contains("external: "), "the page names the measure");
    let check = root().join("tests/python/explore_mds.py");
    let o = Command::new(&py)
        .args([
            check.as_os_str(),
            rd.as_os_str(),
            t.join("ex/index.html").as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text_of(&o));
    let pruned = t.join("pruned");
    common::copy_tree(&rd, &pruned);
    for g in 0..4 {
        std::fs::remove_file(pruned.join(format!("gen-{g:04}/distances.parquet"))).unwrap();
    }
    let again = page_of(&pruned, "ex-pruned");
    assert!(again.contains("\"recomputed\":true"));
    let again = again.replace("\"recomputed\":true", "\"recomputed\":false");
    assert!(again == html, "the pruned run's page differs");
}

/// A trace of `individuals` random genomes on `task` (2 simulations of 200 steps each),
/// as `simulate` writes one: no `individuals` provenance, the row groups name them.
fn population_trace(path: &Path, task: swarmtrace::model::task::Task, individuals: u32) {
    use common::traces::{simulate_population, write_trace};
    write_trace(
        path,
        task,
        200,
        2,
        &simulate_population(task, individuals, 2, 200, 40),
    );
}

/// `characterise --pipeline P --treatment PyAS-10` (the numpy average state) hands the
/// trace to the program and writes its characterisations as an external measure's file:
/// its values equal `characterise --measure average-state --windows 10`'s within 1e-12, on
/// both tasks, its metadata follows the built-in's (source, individuals, task, distance),
/// `distances` reads it (the matrix equal to the built-in's within 1e-9), and the bytes do
/// not depend on the thread count. A built-in treatment is its measure with its
/// parameters, byte for byte.
#[test]
fn characterise_with_an_external_treatment_equals_the_built_in_measure() {
    use swarmtrace::characterise::io::{FileMeasure, read_characterisations};
    use swarmtrace::distance::batch::read_distances;
    let treatments = both_average_states();
    let t = aggregation_setup("ext-characterise", 1, &treatments);
    for (task, n) in [
        (swarmtrace::model::task::Task::Aggregation, 5),
        (swarmtrace::model::task::Task::ResourceSharing, 3),
    ] {
        let trace = format!("{}.parquet", task.name());
        population_trace(&t.join(&trace), task, n);
        let treatment = |name: &str, out: &str, threads: &str| {
            let args = [
                "characterise",
                "--traces",
                &trace,
                "--pipeline",
                "p.toml",
                "--treatment",
                name,
                "--out",
                out,
            ];
            ok(&swarmtrace_in(&t.0, &args, threads));
        };
        treatment("PyAS-10", "ext.parquet", "1");
        treatment("AS-10", "as-treatment.parquet", "2");
        ok(&swarmtrace_in(
            &t.0,
            &[
                "characterise",
                "--traces",
                &trace,
                "--measure",
                "average-state",
                "--windows",
                "10",
                "--out",
                "as.parquet",
            ],
            "2",
        ));
        let bytes = |f: &str| std::fs::read(t.join(f)).unwrap();
        assert_eq!(
            bytes("as-treatment.parquet"),
            bytes("as.parquet"),
            "{task}: treatment AS-10 is --measure average-state --windows 10"
        );

        // The values, and the metadata beside the built-in file's.
        let (ext, builtin) = (
            read_vectors(&t.join("ext.parquet")),
            read_vectors(&t.join("as.parquet")),
        );
        assert_eq!(ext.len(), n as usize, "{task}");
        assert_eq!(ext.len(), builtin.len());
        for ((ia, va), (ib, vb)) in ext.iter().zip(&builtin) {
            assert_eq!(ia, ib, "{task}: the same individuals in order");
            assert_eq!(va.len(), vb.len(), "{task}");
            for (x, y) in va.iter().zip(vb) {
                assert!((x - y).abs() <= 1e-12, "{task} individual {ia}: {x} vs {y}");
            }
        }
        let e = read_characterisations(&t.join("ext.parquet")).unwrap();
        let b = read_characterisations(&t.join("as.parquet")).unwrap();
        let FileMeasure::External(x) = &e.meta.measure else {
            panic!("{task}: not read as an external measure's file");
        };
        assert_eq!(x.command[2..], ["--windows", "10"]);
        assert!(e.meta.measure.builtin().is_none() && b.meta.measure.builtin().is_some());
        assert_eq!(e.meta.distance, b.meta.distance);
        assert_eq!(e.meta.task, task);
        assert_eq!(e.meta.length, b.meta.length);
        assert_eq!(e.meta.individuals, b.meta.individuals);
        assert_eq!(e.meta.software, b.meta.software);
        assert_eq!(e.meta.source.file, b.meta.source.file);
        assert_eq!(e.meta.source.blake3, b.meta.source.blake3);
        assert_eq!(e.meta.source.metadata["steps"], 200);

        // `distances` reads it like any characterisation file.
        ok(&swarmtrace_in(
            &t.0,
            &[
                "distances",
                "--chars",
                "ext.parquet",
                "--out",
                "d-ext.parquet",
            ],
            "2",
        ));
        ok(&swarmtrace_in(
            &t.0,
            &[
                "distances",
                "--chars",
                "as.parquet",
                "--out",
                "d-as.parquet",
            ],
            "2",
        ));
        let (de, da) = (
            read_distances(&t.join("d-ext.parquet")).unwrap(),
            read_distances(&t.join("d-as.parquet")).unwrap(),
        );
        assert_eq!((de.meta.rows, de.meta.cols), (n, n));
        assert_eq!(de.meta.row_individuals, da.meta.row_individuals);
        assert_eq!(
            de.meta.measure, e.meta.measure,
            "{task}: the distances carry the measure"
        );
        for (x, y) in de.values.iter().zip(&da.values) {
            assert!((x - y).abs() <= 1e-9, "{task}: distance {x} vs {y}");
        }
        // Against itself, fine; against the built-in file, a mismatch naming `measure`.
        ok(&swarmtrace_in(
            &t.0,
            &[
                "distances",
                "--chars",
                "ext.parquet",
                "--against",
                "ext.parquet",
                "--out",
                "d2.parquet",
            ],
            "2",
        ));
        let e = exit2(&swarmtrace_in(
            &t.0,
            &[
                "distances",
                "--chars",
                "ext.parquet",
                "--against",
                "as.parquet",
                "--out",
                "d3.parquet",
            ],
            "2",
        ));
        assert!(
            e.contains("field `measure` differs (external vs average-state)"),
            "{e}"
        );

        // The same bytes on two threads.
        treatment("PyAS-10", "ext-2.parquet", "2");
        assert_eq!(bytes("ext.parquet"), bytes("ext-2.parquet"), "{task}");
    }
}

/// `characterise --treatment`'s errors: a fitness-only treatment, an unknown one, a
/// program that fails (named with its stderr, nothing written), the flags of a measure
/// beside it, and the trace as the output; each exit status 2.
#[test]
fn characterise_with_a_treatment_refuses_clearly() {
    let py = python();
    let treatments = external("BOOM", &py, &["exit1"])
        + &external("GOOD", &py, &["good"])
        + "[treatments.Fit]\nmeasure = \"fitness\"\n";
    let t = aggregation_setup("ext-characterise-bad", 1, &treatments);
    population_trace(
        &t.join("agg.parquet"),
        swarmtrace::model::task::Task::Aggregation,
        3,
    );
    let run = |args: &[&str]| {
        let mut all = vec!["characterise", "--traces", "agg.parquet"];
        all.extend(args);
        exit2(&swarmtrace_in(&t.0, &all, "2"))
    };
    let with = |name: &str| {
        run(&[
            "--pipeline",
            "p.toml",
            "--treatment",
            name,
            "--out",
            "o.parquet",
        ])
    };
    let cases: [(String, &[&str]); 3] = [
        (
            with("Fit"),
            &["pipeline file p.toml", "treatment `Fit` is fitness-only"],
        ),
        (
            with("NOPE"),
            &[
                "pipeline file p.toml",
                "`treatments.NOPE`",
                "no such treatment (it has BOOM, GOOD, Fit)",
            ],
        ),
        (
            with("BOOM"),
            &[
                "treatment BOOM, generation 0: external measure",
                "exited with status 1",
                "boom: no cells in this arena",
            ],
        ),
    ];
    for (e, needles) in &cases {
        for n in *needles {
            assert!(e.contains(n), "{n}: {e}");
        }
    }
    assert!(
        !t.join("o.parquet").exists(),
        "a failed program left an output"
    );
    let e = run(&[
        "--pipeline",
        "p.toml",
        "--treatment",
        "GOOD",
        "--measure",
        "domain",
        "--out",
        "o.parquet",
    ]);
    assert!(e.contains("cannot be used with"), "{e}");
    let e = run(&[
        "--pipeline",
        "p.toml",
        "--treatment",
        "GOOD",
        "--windows",
        "5",
        "--out",
        "o.parquet",
    ]);
    assert!(e.contains("cannot be used with"), "{e}");
    let e = run(&["--treatment", "GOOD", "--out", "o.parquet"]);
    assert!(e.contains("--pipeline"), "{e}");
    let e = run(&[
        "--pipeline",
        "p.toml",
        "--treatment",
        "GOOD",
        "--out",
        "agg.parquet",
    ]);
    assert!(e.contains("refusing to overwrite an input"), "{e}");
    // The good program's file is written, its two-value vectors one per individual.
    ok(&swarmtrace_in(
        &t.0,
        &[
            "characterise",
            "--traces",
            "agg.parquet",
            "--pipeline",
            "p.toml",
            "--treatment",
            "GOOD",
            "--out",
            "o.parquet",
        ],
        "2",
    ));
    let v = read_vectors(&t.join("o.parquet"));
    assert_eq!(
        v.iter().map(|(i, x)| (*i, x.len())).collect::<Vec<_>>(),
        [(0, 2), (1, 2), (2, 2)]
    );
}
