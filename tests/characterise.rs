//! Integration tests of the `characterise` and `distances` commands: an independent
//! recomputation in Python, bad inputs, thread-count determinism, the schema files, and
//! the in-memory path against the file path.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::{Value, json};

use swarmtrace::characterise::io::{
    Characterisations, bits_schema, read_characterisations, state_count_schema, vector_schema,
};
use swarmtrace::characterise::{
    AverageStateParams, Canonical, FilterStage, StateCountParams, average_state, domain,
    state_count,
};
use swarmtrace::distance::batch::distances_schema;
use swarmtrace::model::task::Task;
use swarmtrace::trace::{self, TraceBatch, TraceReader};

mod common;
use common::traces::{append, simulate_population, write_trace};
use common::{BIN, Tmp, python, run, run_ok};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

struct Traces {
    dir: Tmp,
    agg: PathBuf,
    rs: PathBuf,
    archive: PathBuf,
}

fn traces(name: &str) -> Traces {
    let dir = Tmp::new(name);
    let agg = dir.join("agg.parquet");
    write_trace(
        &agg,
        Task::Aggregation,
        200,
        3,
        &simulate_population(Task::Aggregation, 4, 3, 200, 100),
    );
    // Genomes 103.. let some robots run out of energy within 1500 steps.
    let rs = dir.join("rs.parquet");
    write_trace(
        &rs,
        Task::ResourceSharing,
        1500,
        2,
        &simulate_population(Task::ResourceSharing, 3, 2, 1500, 103),
    );
    let archive = dir.join("archive.parquet");
    write_trace(
        &archive,
        Task::Aggregation,
        200,
        3,
        &simulate_population(Task::Aggregation, 2, 3, 200, 200),
    );
    Traces {
        dir,
        agg,
        rs,
        archive,
    }
}

#[test]
fn python_recomputes_every_measure_and_distance() {
    let py = python(&["pyarrow"]);
    let t = traces("python");
    let r = TraceReader::open(&t.rs).unwrap();
    let dead = (0..r.num_row_groups())
        .map(|g| {
            r.read_row_group(g)
                .unwrap()
                .alive
                .iter()
                .filter(|&&a| !a)
                .count()
        })
        .sum::<usize>();
    assert!(
        dead > 0,
        "the resource-sharing trace should hold dead robots"
    );

    let mut cases = Vec::new();
    let mut add = |name: &str,
                   trace: &Path,
                   flags: &[&str],
                   params: Value,
                   against: Option<(&Path, &str)>| {
        let chars = t.dir.join(&format!("{name}.parquet"));
        let measure = flags[1];
        let mut args = vec!["characterise", "--traces", s(trace)];
        args.extend(flags);
        args.extend(["--out", s(&chars)]);
        run_ok(&args, None);
        let dist = t.dir.join(&format!("{name}-d.parquet"));
        let mut case = json!({"name": name, "trace": s(trace), "measure": measure,
                              "params": params, "chars": s(&chars), "distances": s(&dist)});
        let mut dargs = vec!["distances", "--chars", s(&chars)];
        if let Some((atrace, aname)) = against {
            let achars = t.dir.join(&format!("{aname}.parquet"));
            case["against_trace"] = json!(s(atrace));
            case["against_chars"] = json!(s(&achars));
            dargs.extend(["--against", achars.to_str().unwrap()]);
            dargs.extend(["--out", s(&dist)]);
            run_ok(&dargs, None);
        } else {
            dargs.extend(["--out", s(&dist)]);
            run_ok(&dargs, None);
        }
        cases.push(case);
    };
    let sc = |k: u32, f: f64, st: &str| json!({"k": k, "filter": f, "filter-stage": st});
    add(
        "arch-sc3",
        &t.archive,
        &["--measure", "state-count"],
        sc(3, 0.01, "merged"),
        None,
    );
    add(
        "arch-as10",
        &t.archive,
        &["--measure", "average-state", "--windows", "10"],
        json!({"windows": 10}),
        None,
    );
    add(
        "agg-sc3",
        &t.agg,
        &["--measure", "state-count"],
        sc(3, 0.01, "merged"),
        Some((&t.archive, "arch-sc3")),
    );
    add(
        "agg-sc2-persim",
        &t.agg,
        &[
            "--measure",
            "state-count",
            "--k",
            "2",
            "--filter",
            "0.05",
            "--filter-stage",
            "per-sim",
        ],
        sc(2, 0.05, "per-sim"),
        None,
    );
    add(
        "agg-sc5-nofilter",
        &t.agg,
        &["--measure", "state-count", "--k", "5", "--filter", "0"],
        sc(5, 0.0, "merged"),
        None,
    );
    add(
        "agg-sc12",
        &t.agg,
        &["--measure", "state-count", "--k", "12", "--filter", "0.002"],
        sc(12, 0.002, "merged"),
        None,
    );
    add(
        "agg-as10",
        &t.agg,
        &["--measure", "average-state", "--windows", "10"],
        json!({"windows": 10}),
        Some((&t.archive, "arch-as10")),
    );
    add(
        "agg-as1",
        &t.agg,
        &["--measure", "average-state", "--windows", "1"],
        json!({"windows": 1}),
        None,
    );
    add("agg-dd", &t.agg, &["--measure", "domain"], json!({}), None);
    add(
        "rs-sc3",
        &t.rs,
        &["--measure", "state-count"],
        sc(3, 0.01, "merged"),
        None,
    );
    add(
        "rs-sc3-persim",
        &t.rs,
        &["--measure", "state-count", "--filter-stage", "per-sim"],
        sc(3, 0.01, "per-sim"),
        None,
    );
    add(
        "rs-as50",
        &t.rs,
        &["--measure", "average-state", "--windows", "50"],
        json!({"windows": 50}),
        None,
    );
    add("rs-dd", &t.rs, &["--measure", "domain"], json!({}), None);
    // The two measures of the related and future work (issue 17): recomputed from their
    // definitions in Python, not from the Rust code's structure.
    let ssc = |r: u32| json!({"k": 3, "filter": 0.01, "filter-stage": "merged", "radius": r});
    add(
        "rs-ssc2",
        &t.rs,
        &["--measure", "smoothed-state-count"],
        ssc(2),
        None,
    );
    add(
        "agg-ssc3-persim",
        &t.agg,
        &[
            "--measure",
            "smoothed-state-count",
            "--radius",
            "3",
            "--filter-stage",
            "per-sim",
        ],
        json!({"k": 3, "filter": 0.01, "filter-stage": "per-sim", "radius": 3}),
        None,
    );
    add(
        "rs-hamming",
        &t.rs,
        &["--measure", "hamming"],
        json!({"threshold": 0.5, "stride": 10}),
        None,
    );
    add(
        "agg-hamming",
        &t.agg,
        &[
            "--measure",
            "hamming",
            "--threshold",
            "0.25",
            "--stride",
            "3",
        ],
        json!({"threshold": 0.25, "stride": 3}),
        None,
    );
    let manifest = t.dir.join("manifest.json");
    std::fs::write(
        &manifest,
        serde_json::to_string_pretty(&json!({"cases": cases})).unwrap(),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/recompute.py");
    let o = Command::new(&py)
        .arg(&script)
        .arg(&manifest)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    println!("{out}");
    assert!(
        o.status.success(),
        "Python recomputation differs:\n{out}\n{err}"
    );
    assert_eq!(out.lines().count(), 17, "{out}");
}

#[test]
fn in_memory_characterisation_equals_the_command_output() {
    let dir = Tmp::new("memory");
    let task = Task::ResourceSharing;
    let batches = simulate_population(task, 2, 3, 400, 103);
    let path = dir.join("rs.parquet");
    write_trace(&path, task, 400, 3, &batches);
    let canon = Canonical::for_task(task);
    let one = |i: usize| -> TraceBatch {
        let mut b = TraceBatch::with_capacity(task, 0);
        for x in &batches[i * 3..i * 3 + 3] {
            append(&mut b, x);
        }
        b
    };
    let p = StateCountParams {
        k: 3,
        filter: 0.01,
        filter_stage: FilterStage::Merged,
    };
    let out = dir.join("sc.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&path),
            "--measure",
            "state-count",
            "--out",
            s(&out),
        ],
        None,
    );
    let f = read_characterisations(&out).unwrap();
    let Characterisations::StateCounts(maps) = f.chars else {
        panic!("state counts expected")
    };
    for (i, m) in maps.iter().enumerate() {
        assert_eq!(m, &state_count(&one(i), &canon, &p).unwrap());
    }
    let out = dir.join("as.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&path),
            "--measure",
            "average-state",
            "--windows",
            "8",
            "--out",
            s(&out),
        ],
        None,
    );
    let Characterisations::Vectors(vs) = read_characterisations(&out).unwrap().chars else {
        panic!("vectors expected")
    };
    for (i, v) in vs.iter().enumerate() {
        assert_eq!(
            v,
            &average_state(&one(i), &canon, &AverageStateParams { windows: 8 }).unwrap()
        );
    }
    let out = dir.join("dd.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&path),
            "--measure",
            "domain",
            "--out",
            s(&out),
        ],
        None,
    );
    let Characterisations::Vectors(vs) = read_characterisations(&out).unwrap().chars else {
        panic!("vectors expected")
    };
    for (i, v) in vs.iter().enumerate() {
        assert_eq!(v, &domain(&one(i), task).unwrap());
    }
}

#[test]
fn outputs_do_not_depend_on_the_thread_count() {
    let dir = Tmp::new("threads");
    let path = dir.join("agg.parquet");
    write_trace(
        &path,
        Task::Aggregation,
        100,
        3,
        &simulate_population(Task::Aggregation, 5, 3, 100, 300),
    );
    for measure in [
        &["--measure", "state-count"][..],
        &["--measure", "average-state", "--windows", "5"],
        &["--measure", "domain"],
    ] {
        let mut outs = Vec::new();
        for threads in ["1", "3"] {
            // Same file names (they are recorded in the metadata), separate directories.
            let sub = dir.join(&format!("t{threads}"));
            std::fs::create_dir_all(&sub).unwrap();
            let c = sub.join("c.parquet");
            let d = sub.join("d.parquet");
            let mut args = vec!["characterise", "--traces", s(&path)];
            args.extend(measure);
            args.extend(["--out", s(&c)]);
            let o = Command::new(BIN)
                .args(&args)
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let o = Command::new(BIN)
                .args([
                    "distances",
                    "--chars",
                    s(&c),
                    "--against",
                    s(&c),
                    "--out",
                    s(&d),
                ])
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            outs.push((std::fs::read(&c).unwrap(), std::fs::read(&d).unwrap()));
        }
        assert!(
            outs[0] == outs[1],
            "{measure:?}: output differs between 1 and 3 threads"
        );
    }
}

/// The field list of a schema file: (name, type, nullable).
fn schema_file(name: &str) -> (Value, Vec<(String, String, bool)>) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("schemas")
        .join(name);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let fields = v["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["name"].as_str().unwrap().to_string(),
                f["type"].as_str().unwrap().to_string(),
                f["nullable"].as_bool().unwrap(),
            )
        })
        .collect();
    (v, fields)
}

fn type_name(t: &DataType) -> String {
    t.to_string()
}

fn fields_of(s: &Schema) -> Vec<(String, String, bool)> {
    s.fields()
        .iter()
        .map(|f: &Arc<Field>| (f.name().clone(), type_name(f.data_type()), f.is_nullable()))
        .collect()
}

#[test]
fn schema_files_describe_the_written_files() {
    let dir = Tmp::new("schema");
    let path = dir.join("agg.parquet");
    write_trace(
        &path,
        Task::Aggregation,
        20,
        2,
        &simulate_population(Task::Aggregation, 2, 2, 20, 400),
    );
    let cases = [
        (
            "characterisation-state-count.json",
            state_count_schema(),
            vec!["--measure", "state-count"],
            "swarmtrace.characterisation",
        ),
        (
            "characterisation-state-count.json",
            state_count_schema(),
            vec!["--measure", "smoothed-state-count", "--radius", "3"],
            "swarmtrace.characterisation",
        ),
        (
            "characterisation-vector.json",
            vector_schema(),
            vec!["--measure", "average-state", "--windows", "2"],
            "swarmtrace.characterisation",
        ),
        (
            "distances.json",
            distances_schema(),
            vec![],
            "swarmtrace.distances",
        ),
        (
            "characterisation-bits.json",
            bits_schema(),
            vec!["--measure", "hamming", "--stride", "3"],
            "swarmtrace.characterisation",
        ),
    ];
    let chars = dir.join("c.parquet");
    for (file, schema, flags, key) in cases {
        let (v, fields) = schema_file(file);
        assert_eq!(fields, fields_of(&schema), "{file} against the code");
        assert_eq!(v["file_metadata"]["key"], key, "{file}");
        let out = dir.join("out.parquet");
        if flags.is_empty() {
            run_ok(&["distances", "--chars", s(&chars), "--out", s(&out)], None);
        } else {
            let mut args = vec!["characterise", "--traces", s(&path)];
            args.extend(&flags);
            args.extend(["--out", s(&chars)]);
            run_ok(&args, None);
            std::fs::copy(&chars, &out).unwrap();
        }
        let b = ParquetRecordBatchReaderBuilder::try_new(File::open(&out).unwrap()).unwrap();
        assert_eq!(
            fields_of(b.schema()),
            fields,
            "{file} against the written file"
        );
        let md = b.metadata().file_metadata();
        assert_eq!(md.created_by(), Some(trace::created_by().as_str()));
        let kv = md.key_value_metadata().unwrap();
        let meta: Value = serde_json::from_str(
            kv.iter()
                .find(|k| k.key == key)
                .unwrap()
                .value
                .as_ref()
                .unwrap(),
        )
        .unwrap();
        let documented = v["file_metadata"]["fields"].as_object().unwrap();
        for k in documented.keys() {
            assert!(
                meta.get(k).is_some(),
                "{file}: metadata field `{k}` missing from {meta}"
            );
        }
        for k in meta.as_object().unwrap().keys() {
            assert!(
                documented.contains_key(k),
                "{file}: metadata field `{k}` undocumented"
            );
        }
        // The state-count schema documents its measures and every parameter name.
        if file != "characterisation-state-count.json" {
            continue;
        }
        let name = meta["measure"].as_str().unwrap();
        assert!(
            documented["measure"]
                .as_str()
                .unwrap()
                .contains(&format!("`{name}`")),
            "{file}: measure `{name}` undocumented"
        );
        for p in meta["params"]
            .as_object()
            .into_iter()
            .flat_map(|o| o.keys())
        {
            assert!(
                documented["params"]
                    .as_str()
                    .unwrap()
                    .contains(&format!("`{p}`")),
                "{file}: parameter `{p}` of {name} undocumented"
            );
        }
    }
}

#[test]
fn provenance_names_the_source_trace_and_its_hash() {
    let dir = Tmp::new("provenance");
    let path = dir.join("agg.parquet");
    write_trace(
        &path,
        Task::Aggregation,
        20,
        2,
        &simulate_population(Task::Aggregation, 1, 2, 20, 500),
    );
    let out = dir.join("c.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&path),
            "--measure",
            "state-count",
            "--k",
            "2",
            "--out",
            s(&out),
        ],
        None,
    );
    let f = read_characterisations(&out).unwrap();
    let want = blake3::hash(&std::fs::read(&path).unwrap())
        .to_hex()
        .to_string();
    assert_eq!(f.meta.source.blake3, want);
    assert_eq!(f.meta.source.file, "agg.parquet");
    assert_eq!(f.meta.source.metadata["steps"], 20);
    assert_eq!(f.meta.individuals, vec![0]);
}

// ---------------------------------------------------------------------------------------
// Bad input

/// Runs a command that must fail: non-zero exit, no panic, no output file, and every
/// `needle` in its error message.
fn fails(args: &[&str], out: &Path, needles: &[&str]) {
    let o = run(args, None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?} panicked:\n{err}");
    for n in needles {
        assert!(
            err.contains(n),
            "{args:?}: error should mention `{n}`:\n{err}"
        );
    }
    assert!(!out.exists(), "{args:?} left {}", out.display());
    let partial = out.with_file_name(format!(
        ".{}.partial",
        out.file_name().unwrap().to_string_lossy()
    ));
    assert!(!partial.exists(), "{args:?} left {}", partial.display());
}

/// Rewrites a trace with a changed Arrow schema (`f` edits the fields; columns whose field
/// was removed are dropped).
fn rewrite(src: &Path, dst: &Path, f: impl Fn(Vec<Field>) -> Vec<Field>) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(src).unwrap()).unwrap();
    let kv = b.metadata().file_metadata().key_value_metadata().cloned();
    let old = b.schema().clone();
    let fields = f(old.fields().iter().map(|f| f.as_ref().clone()).collect());
    let schema = Arc::new(Schema::new(fields));
    let props = parquet::file::properties::WriterProperties::builder()
        .set_key_value_metadata(
            kv.map(|kv| kv.into_iter().filter(|k| k.key != "ARROW:schema").collect()),
        )
        .build();
    let mut w =
        ArrowWriter::try_new(File::create(dst).unwrap(), schema.clone(), Some(props)).unwrap();
    for rb in b.build().unwrap() {
        let rb = rb.unwrap();
        let cols = schema
            .fields()
            .iter()
            .map(|f| rb.column_by_name(f.name()).unwrap().clone())
            .collect();
        w.write(&arrow_array::RecordBatch::try_new(schema.clone(), cols).unwrap())
            .unwrap();
        w.flush().unwrap();
    }
    w.close().unwrap();
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = Tmp::new("bad");
    let good = dir.join("good.parquet");
    write_trace(
        &good,
        Task::Aggregation,
        20,
        2,
        &simulate_population(Task::Aggregation, 2, 2, 20, 600),
    );
    let out = dir.join("out.parquet");
    let o = s(&out);
    let sc = |trace: &Path, extra: &[&str], needles: &[&str]| {
        let mut args = vec![
            "characterise",
            "--traces",
            s(trace),
            "--measure",
            "state-count",
            "--out",
            o,
        ];
        args.extend(extra);
        fails(&args, &out, needles);
    };

    // A trace missing a required column, or a column's min/max metadata.
    let missing = dir.join("missing.parquet");
    rewrite(&good, &missing, |f| {
        f.into_iter().filter(|f| f.name() != "s_robot_3").collect()
    });
    sc(&missing, &[], &["missing.parquet", "s_robot_3"]);
    let nomax = dir.join("nomax.parquet");
    rewrite(&good, &nomax, |f| {
        f.into_iter()
            .map(|f| {
                if f.name() == "e_halt" {
                    let md: std::collections::HashMap<String, String> = [
                        ("role".to_string(), "effector".to_string()),
                        ("min".into(), "0".into()),
                    ]
                    .into();
                    f.with_metadata(md)
                } else {
                    f
                }
            })
            .collect()
    });
    sc(&nomax, &[], &["nomax.parquet", "e_halt", "max"]);
    // Not Parquet; truncated; absent.
    let text = dir.join("text.parquet");
    std::fs::write(&text, "individual,sim\n0,0\n").unwrap();
    sc(&text, &[], &["text.parquet", "Parquet"]);
    let cut = dir.join("cut.parquet");
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    sc(&cut, &[], &["cut.parquet"]);
    let cut_end = dir.join("cut_end.parquet");
    std::fs::write(&cut_end, &bytes[..bytes.len() - 3]).unwrap();
    sc(&cut_end, &[], &["cut_end.parquet"]);
    sc(&dir.join("absent.parquet"), &[], &["absent.parquet"]);
    // Parameters.
    sc(&good, &["--k", "1"], &["k = 1", "2..=255"]);
    sc(&good, &["--k", "256"], &["k = 256", "2..=255"]);
    sc(&good, &["--filter", "1"], &["filter = 1", "[0, 1)"]);
    sc(&good, &["--filter", "-0.5"], &["filter = -0.5", "[0, 1)"]);
    sc(&good, &["--filter", "NaN"], &["filter = NaN", "[0, 1)"]);
    sc(
        &good,
        &["--filter-stage", "later"],
        &["filter-stage", "per-sim"],
    );
    sc(&good, &["--windows", "3"], &["--windows", "average-state"]);
    let avg = |w: &str, needles: &[&str]| {
        let args = [
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "average-state",
            "--windows",
            w,
            "--out",
            o,
        ];
        fails(&args, &out, needles);
    };
    avg("3", &["good.parquet", "`steps` = 20", "--windows 3"]);
    avg("0", &["windows = 0"]);
    fails(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "average-state",
            "--k",
            "2",
            "--out",
            o,
        ],
        &out,
        &["--k", "state-count"],
    );
    fails(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "novelty",
            "--out",
            o,
        ],
        &out,
        &[
            "invalid value 'novelty' for '--measure",
            "[possible values: state-count, average-state, domain, smoothed-state-count, hamming]",
        ],
    );
    fails(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "domain",
            "--out",
            s(&dir.join("no/such/dir.parquet")),
        ],
        &dir.join("no/such/dir.parquet"),
        &["does not exist"],
    );

    // Distances: files of different measures or parameters, and a trace given as chars.
    let c_sc = dir.join("sc.parquet");
    let c_sc2 = dir.join("sc2.parquet");
    let c_as = dir.join("as.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "state-count",
            "--out",
            s(&c_sc),
        ],
        None,
    );
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "state-count",
            "--k",
            "2",
            "--out",
            s(&c_sc2),
        ],
        None,
    );
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&good),
            "--measure",
            "average-state",
            "--windows",
            "4",
            "--out",
            s(&c_as),
        ],
        None,
    );
    fails(
        &[
            "distances",
            "--chars",
            s(&c_sc),
            "--against",
            s(&c_as),
            "--out",
            o,
        ],
        &out,
        &[
            "sc.parquet",
            "as.parquet",
            "`measure`",
            "state-count",
            "average-state",
        ],
    );
    fails(
        &[
            "distances",
            "--chars",
            s(&c_sc),
            "--against",
            s(&c_sc2),
            "--out",
            o,
        ],
        &out,
        &["sc2.parquet", "`params`", "\"k\":2"],
    );
    fails(
        &["distances", "--chars", s(&good), "--out", o],
        &out,
        &["good.parquet", "swarmtrace.characterisation"],
    );
    fails(
        &["distances", "--chars", s(&text), "--out", o],
        &out,
        &["text.parquet", "Parquet"],
    );
}
