//! The Hamming measure end to end: `characterise --measure hamming` and `distances` on
//! simulated traces against the in-memory functions and the evolution loop's matrix; an
//! evolution run's own characterisations and distances against `recharacterise` of its
//! kept traces; the thread count; bad parameters, keys and files (exit 2, naming the key
//! or the file).

use std::fs::File;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, BinaryArray, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use swarmtrace::characterise::io::{Characterisations, read_characterisations};
use swarmtrace::characterise::{
    BitSeq, Canonical, Characterisation, HammingParams, hamming::hamming_bits,
};
use swarmtrace::distance::DistanceKind;
use swarmtrace::distance::batch::read_distances;
use swarmtrace::model::task::Task;
use swarmtrace::trace::TraceBatch;

mod common;
use common::traces::{append, simulate_population, write_trace};
use common::{BIN, TINY_PIPELINE, Tmp, exit2, run, run_ok};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn bits_of(path: &Path) -> Vec<BitSeq> {
    match read_characterisations(path).unwrap().chars {
        Characterisations::Bits(b) => b,
        other => panic!("bit sequences expected, got {other:?}"),
    }
}

#[test]
fn files_equal_the_in_memory_functions_and_the_evolution_matrix() {
    let dir = Tmp::new("hamming-files");
    // Resource sharing: genomes 103.. let some robots run out of energy within 1500 steps.
    for (task, individuals, sims, steps, seed) in [
        (Task::ResourceSharing, 3u32, 2u32, 1500u32, 103u64),
        (Task::Aggregation, 3, 2, 200, 100),
    ] {
        let batches = simulate_population(task, individuals, sims, steps, seed);
        if task.has_energy() {
            assert!(
                batches.iter().any(|b| b.alive.iter().any(|a| !a)),
                "not vacuous: some robot dies"
            );
        }
        let path = dir.join(&format!("{task}.parquet"));
        write_trace(&path, task, steps, sims, &batches);
        let canon = Canonical::for_task(task);
        for (threshold, stride) in [(0.5, 10u32), (0.25, 7), (0.0, 1)] {
            let p = HammingParams { threshold, stride };
            let c = dir.join(&format!("{task}-{stride}.parquet"));
            let (t, st) = (threshold.to_string(), stride.to_string());
            let mut args = vec!["characterise", "--traces", s(&path), "--measure", "hamming"];
            if (threshold, stride) != (0.5, 10) {
                args.extend(["--threshold", &t, "--stride", &st]);
            }
            args.extend(["--out", s(&c)]);
            run_ok(&args, None);
            let f = read_characterisations(&c).unwrap();
            let per_step = if task.has_energy() { 30 } else { 20 };
            let len = sims as usize
                * (steps as usize).div_ceil(stride as usize)
                * task.robots()
                * per_step;
            assert_eq!(f.meta.length, Some(len), "{task} stride {stride}");
            assert_eq!(f.meta.bits_per_robot_step, Some(per_step));
            assert_eq!(f.meta.elements.len(), per_step);
            assert_eq!(f.meta.individuals, (0..individuals).collect::<Vec<_>>());
            let seqs = bits_of(&c);
            for (i, got) in seqs.iter().enumerate() {
                let mut one = TraceBatch::with_capacity(task, 0);
                for b in &batches[i * sims as usize..(i + 1) * sims as usize] {
                    append(&mut one, b);
                }
                assert_eq!(got, &hamming_bits(&one, &canon, &p).unwrap(), "{task} {i}");
                assert!(got.count_ones() > 0 && got.count_ones() < got.len);
            }
            // The distances command equals the evolution loop's matrix, cell for cell.
            let d = dir.join(&format!("{task}-{stride}-d.parquet"));
            run_ok(
                &[
                    "distances",
                    "--chars",
                    s(&c),
                    "--against",
                    s(&c),
                    "--out",
                    s(&d),
                ],
                None,
            );
            let chars: Vec<Characterisation> =
                seqs.iter().cloned().map(Characterisation::Bits).collect();
            let want = swarmtrace::evolve::distance_matrix(DistanceKind::Hamming, &chars, &chars);
            let df = read_distances(&d).unwrap();
            assert_eq!(df.values, want);
            assert_eq!(df.meta.distance, DistanceKind::Hamming);
            let n = seqs.len();
            for i in 0..n {
                assert_eq!(df.values[i * 2 * n + i], 0.0);
                for j in 0..n {
                    let differ = (0..seqs[i].len)
                        .filter(|&k| seqs[i].get(k) != seqs[j].get(k))
                        .count();
                    assert_eq!(df.values[i * 2 * n + j], differ as f64 / seqs[i].len as f64);
                }
            }
            assert!(df.values.iter().any(|&v| v > 0.0));
        }
    }
}

#[test]
fn outputs_do_not_depend_on_the_thread_count() {
    let dir = Tmp::new("hamming-threads");
    let path = dir.join("rs.parquet");
    write_trace(
        &path,
        Task::ResourceSharing,
        300,
        3,
        &simulate_population(Task::ResourceSharing, 5, 3, 300, 103),
    );
    let mut outs = Vec::new();
    for threads in ["1", "3"] {
        let sub = dir.join(&format!("t{threads}"));
        std::fs::create_dir_all(&sub).unwrap();
        let (c, d) = (sub.join("c.parquet"), sub.join("d.parquet"));
        for args in [
            vec![
                "characterise",
                "--traces",
                s(&path),
                "--measure",
                "hamming",
                "--stride",
                "1",
                "--out",
                s(&c),
            ],
            vec!["distances", "--chars", s(&c), "--out", s(&d)],
        ] {
            let o = Command::new(BIN)
                .args(&args)
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        outs.push((std::fs::read(&c).unwrap(), std::fs::read(&d).unwrap()));
    }
    assert!(outs[0] == outs[1], "output differs between 1 and 3 threads");
}

const HAMMING_TREATMENT: &str = "[treatments.H]\nmeasure = \"hamming\"\nstride = 5\n";

#[test]
fn an_evolution_run_equals_recharacterise_of_its_traces() {
    let t = Tmp::new("hamming-run");
    let p = t.join("p.toml");
    let text = TINY_PIPELINE
        .replace("generations = 1", "generations = 3")
        .replace("sims = 1", "sims = 2")
        .replace("population = 4", "population = 6")
        .replace("[tasks.aggregation]", "[tasks.resource-sharing]")
        + HAMMING_TREATMENT;
    std::fs::write(&p, text).unwrap();
    let e = t.join("e");
    run_ok(&["run", s(&p), "--out", s(&e)], None);
    let rd = e.join("resource-sharing/H/run-0");
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rd.join("state.json")).unwrap()).unwrap();
    let archive = state["archive"].to_string();
    assert!(
        archive.contains("\"bits\"") && archive.contains("\"zstd\""),
        "the archive stores bit sequences ZSTD-compressed: {archive:.300}"
    );
    let o = t.join("re");
    run_ok(
        &[
            "recharacterise",
            s(&rd),
            "--measure",
            "hamming",
            "--stride",
            "5",
            "--out",
            s(&o),
        ],
        None,
    );
    for g in ["gen-0000", "gen-0001", "gen-0002"] {
        let run_chars = bits_of(&rd.join(format!("{g}/characterisations.parquet")));
        let re_chars = bits_of(&o.join(format!("{g}/characterisations.parquet")));
        assert_eq!(run_chars, re_chars, "{g}: characterisations");
        let run_d = distance_column(&rd.join(format!("{g}/distances.parquet")));
        let re_d = read_distances(&o.join(format!("{g}/distances.parquet"))).unwrap();
        let n = re_d.meta.rows as usize;
        assert_eq!(n, 6);
        let cols = run_d.len() / n;
        assert!(cols >= n && run_d.len() == n * cols);
        for i in 0..n {
            assert_eq!(
                &run_d[i * cols..i * cols + n],
                &re_d.values[i * n..(i + 1) * n],
                "{g}: row {i}, the population's columns"
            );
        }
    }
}

/// The `distance` column of a run's distances file (row-major cells).
fn distance_column(path: &Path) -> Vec<f64> {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let mut out = Vec::new();
    for rb in b.build().unwrap() {
        let rb = rb.unwrap();
        let d = rb
            .column_by_name("distance")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .unwrap()
            .clone();
        out.extend(d.values().iter());
    }
    out
}

/// Writes `src` (a Hamming characterisation file) again with its `bits` column replaced
/// by `bits(old)`.
fn rewrite_bits(src: &Path, dst: &Path, bits: impl Fn(&BinaryArray) -> ArrayRef) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(src).unwrap()).unwrap();
    let kv = b.metadata().file_metadata().key_value_metadata().cloned();
    let mut w: Option<ArrowWriter<File>> = None;
    for rb in b.build().unwrap() {
        let rb = rb.unwrap();
        let new = bits(
            rb.column_by_name("bits")
                .unwrap()
                .as_any()
                .downcast_ref::<BinaryArray>()
                .unwrap(),
        );
        let schema = Arc::new(Schema::new(vec![
            Field::new("individual", DataType::UInt32, false),
            Field::new("bits", new.data_type().clone(), false),
        ]));
        let rb = RecordBatch::try_new(schema.clone(), vec![rb.column(0).clone(), new]).unwrap();
        let w = w.get_or_insert_with(|| {
            let props = parquet::file::properties::WriterProperties::builder()
                .set_key_value_metadata(
                    kv.clone()
                        .map(|kv| kv.into_iter().filter(|k| k.key != "ARROW:schema").collect()),
                )
                .build();
            ArrowWriter::try_new(File::create(dst).unwrap(), schema, Some(props)).unwrap()
        });
        w.write(&rb).unwrap();
    }
    w.unwrap().close().unwrap();
}

#[test]
fn bad_parameters_keys_and_files_exit_2_naming_them() {
    let dir = Tmp::new("hamming-bad");
    // Resource sharing, 2 sims of 20 steps, stride 3: 2 × 7 × 3 × 30 = 1260 bits, 158
    // bytes whose last 4 bits are padding.
    let trace = dir.join("rs.parquet");
    write_trace(
        &trace,
        Task::ResourceSharing,
        20,
        2,
        &simulate_population(Task::ResourceSharing, 2, 2, 20, 600),
    );
    let out = dir.join("out.parquet");
    let ch = |extra: &[&str], needles: &[&str]| {
        let mut args = vec!["characterise", "--traces", s(&trace)];
        args.extend(extra);
        args.extend(["--out", s(&out)]);
        let e = exit2(&run(&args, None));
        for n in needles {
            assert!(e.contains(n), "{extra:?}: should mention `{n}`: {e}");
        }
        assert!(!out.exists());
    };
    ch(
        &["--measure", "hamming", "--threshold", "1.5"],
        &["threshold", "1.5"],
    );
    ch(
        &["--measure", "hamming", "--threshold", "-0.1"],
        &["threshold"],
    );
    ch(&["--measure", "hamming", "--stride", "0"], &["stride"]);
    ch(&["--measure", "hamming", "--windows", "5"], &["--windows"]);
    ch(&["--measure", "hamming", "--k", "3"], &["--k"]);
    ch(
        &["--measure", "state-count", "--stride", "3"],
        &["--stride", "hamming"],
    );
    ch(
        &["--measure", "domain", "--threshold", "0.3"],
        &["--threshold"],
    );

    // Treatments: a key of another measure, an unknown key, out-of-range values.
    for (treatment, key) in [
        (
            "measure = \"hamming\"\nwindows = 10\n",
            "treatments.H.windows",
        ),
        ("measure = \"hamming\"\nk = 3\n", "treatments.H.k"),
        ("measure = \"hamming\"\nbogus = 1\n", "bogus"),
        (
            "measure = \"hamming\"\nthreshold = 1.5\n",
            "treatments.H.threshold",
        ),
        ("measure = \"hamming\"\nstride = 0\n", "treatments.H.stride"),
        (
            "measure = \"state-count\"\nstride = 5\n",
            "treatments.H.stride",
        ),
        (
            "measure = \"domain\"\nthreshold = 0.5\n",
            "treatments.H.threshold",
        ),
    ] {
        let p = dir.join("p.toml");
        std::fs::write(&p, format!("{TINY_PIPELINE}[treatments.H]\n{treatment}")).unwrap();
        let e = dir.join("e");
        let err = exit2(&run(&["run", s(&p), "--out", s(&e)], None));
        assert!(err.contains(key), "{treatment}: should name `{key}`: {err}");
        assert!(!e.join("aggregation").exists(), "{treatment}: ran");
    }

    // Files: a good one, then foreign, truncated and malformed ones.
    let good = dir.join("good.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&trace),
            "--measure",
            "hamming",
            "--stride",
            "3",
            "--out",
            s(&good),
        ],
        None,
    );
    assert_eq!(bits_of(&good).len(), 2);
    let d = dir.join("d.parquet");
    let dist = |chars: &Path, needles: &[&str]| {
        let e = exit2(&run(
            &["distances", "--chars", s(chars), "--out", s(&d)],
            None,
        ));
        for n in needles {
            assert!(
                e.contains(n),
                "{}: should mention `{n}`: {e}",
                chars.display()
            );
        }
        assert!(!d.exists());
    };
    dist(&trace, &["rs.parquet", "swarmtrace.characterisation"]);
    let cut = dir.join("cut.parquet");
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    dist(&cut, &["cut.parquet"]);
    let short = dir.join("short.parquet");
    rewrite_bits(&good, &short, |b| {
        let v: Vec<&[u8]> = (0..b.len())
            .map(|i| if i == 1 { &b.value(i)[1..] } else { b.value(i) })
            .collect();
        Arc::new(BinaryArray::from(v))
    });
    dist(
        &short,
        &["short.parquet", "row group 0", "row 1", "bits", "bytes"],
    );
    let padded = dir.join("padded.parquet");
    rewrite_bits(&good, &padded, |b| {
        let v: Vec<Vec<u8>> = (0..b.len())
            .map(|i| {
                let mut x = b.value(i).to_vec();
                *x.last_mut().unwrap() |= 0x80; // a padding bit
                x
            })
            .collect();
        Arc::new(BinaryArray::from(
            v.iter().map(|x| x.as_slice()).collect::<Vec<_>>(),
        ))
    });
    assert_eq!(
        read_characterisations(&good).unwrap().meta.length,
        Some(1260)
    );
    dist(&padded, &["padded.parquet", "row group 0", "past"]);
    let strings = dir.join("strings.parquet");
    rewrite_bits(&good, &strings, |b| {
        Arc::new(StringArray::from(
            (0..b.len()).map(|_| "01").collect::<Vec<_>>(),
        ))
    });
    dist(&strings, &["strings.parquet", "column `bits`", "Binary"]);
    // A Hamming file against a state-count file is refused.
    let sc = dir.join("sc.parquet");
    run_ok(
        &[
            "characterise",
            "--traces",
            s(&trace),
            "--measure",
            "state-count",
            "--out",
            s(&sc),
        ],
        None,
    );
    let e = exit2(&run(
        &[
            "distances",
            "--chars",
            s(&good),
            "--against",
            s(&sc),
            "--out",
            s(&d),
        ],
        None,
    ));
    assert!(e.contains("measure"), "{e}");
}
