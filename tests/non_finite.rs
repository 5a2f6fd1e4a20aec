//! No non-finite value reaches an artefact (issue 14, item 5): where one would arise, the
//! command stops with an error naming its source row, and writes nothing.

mod common;

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, ListBuilder};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use swarmtrace::model::task::Task;

use common::traces::{read_groups, with_f32, write_groups};
use common::{Tmp, exit2, ok, swarmtrace};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn simulate(task: &str, out: &Path) {
    ok(&swarmtrace(
        &[
            "simulate",
            "--task",
            task,
            "--genome",
            "random:5",
            "--sims",
            "3",
            "--steps",
            "100",
            "--seed",
            "2",
            "--out",
            s(out),
            "-q",
        ],
        "1",
    ));
}

#[test]
fn a_trace_with_a_nan_is_refused_by_every_reader_that_would_pass_it_on() {
    let t = Tmp::new("non-finite-trace");
    for (task, name, column) in [
        ("aggregation", Task::Aggregation, "x"),
        ("resource-sharing", Task::ResourceSharing, "energy"),
    ] {
        let good = t.join(&format!("{task}.parquet"));
        simulate(task, &good);
        let (mut groups, kv) = read_groups(&good);
        groups[1] = with_f32(&groups[1], column, |v| v[7] = f32::NAN);
        let bad = t.join(&format!("{task}-nan.parquet"));
        write_groups(&bad, name, &groups, kv);

        // export mcap: the Foxglove schemas need numbers; the error names the row.
        let out = t.join(&format!("{task}.mcap"));
        let e = exit2(&swarmtrace(
            &["export", "mcap", s(&bad), "--sim", "1", "--out", s(&out)],
            "1",
        ));
        assert!(
            e.contains("row group 1, row 7") && e.contains(&format!("`{column}` is NaN")),
            "{e}"
        );
        assert!(!out.exists(), "nothing is written");
        // The other simulations of the file still export.
        ok(&swarmtrace(
            &["export", "mcap", s(&bad), "--sim", "0", "--out", s(&out)],
            "1",
        ));

        // characterise reads the sensors and effectors (not the pose): a non-finite
        // sensor value is named, and nothing written.
        let sensor = name.sensor_names()[0];
        let (mut groups, kv) = read_groups(&good);
        groups[1] = with_f32(&groups[1], sensor, |v| v[7] = f32::INFINITY);
        write_groups(&bad, name, &groups, kv);
        let chars = t.join(&format!("{task}-chars.parquet"));
        let e = exit2(&swarmtrace(
            &[
                "characterise",
                "--traces",
                s(&bad),
                "--measure",
                "average-state",
                "--out",
                s(&chars),
            ],
            "1",
        ));
        assert!(e.contains("row group 1") && e.contains(sensor), "{e}");
        assert!(!chars.exists());
    }
}

/// Rewrites a vector characterisation file with every value replaced by `v`.
fn with_values(from: &Path, to: &Path, v: f64) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(from).unwrap()).unwrap();
    let kv: Vec<_> = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .filter(|k| k.key != "ARROW:schema")
        .collect();
    let schema = b.schema().clone();
    let batches: Vec<RecordBatch> = b.build().unwrap().map(|r| r.unwrap()).collect();
    let item = match schema.field_with_name("values").unwrap().data_type() {
        DataType::List(f) => f.clone(),
        t => panic!("values is {t}"),
    };
    let props = parquet::file::properties::WriterProperties::builder()
        .set_key_value_metadata(Some(kv))
        .build();
    let mut w =
        ArrowWriter::try_new(File::create(to).unwrap(), schema.clone(), Some(props)).unwrap();
    for rb in &batches {
        let list = rb
            .column_by_name("values")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::ListArray>()
            .unwrap();
        let mut lb = ListBuilder::new(Float64Builder::new()).with_field(item.clone());
        for i in 0..list.len() {
            for _ in 0..list.value(i).len() {
                lb.values().append_value(v);
            }
            lb.append(true);
        }
        let mut cols: Vec<ArrayRef> = rb.columns().to_vec();
        cols[schema.index_of("values").unwrap()] = Arc::new(lb.finish());
        w.write(&RecordBatch::try_new(schema.clone(), cols).unwrap())
            .unwrap();
    }
    w.close().unwrap();
}

#[test]
fn a_distance_that_overflows_is_an_error_naming_its_cell() {
    let t = Tmp::new("non-finite-distances");
    let trace = t.join("t.parquet");
    // Several individuals: a population trace from `simulate` has one, so characterise
    // the same trace twice and compare against it.
    simulate("aggregation", &trace);
    let chars = t.join("c.parquet");
    ok(&swarmtrace(
        &[
            "characterise",
            "--traces",
            s(&trace),
            "--measure",
            "average-state",
            "--out",
            s(&chars),
            "-q",
        ],
        "1",
    ));
    let (huge, tiny) = (t.join("huge.parquet"), t.join("tiny.parquet"));
    with_values(&chars, &huge, 1.5e308);
    with_values(&chars, &tiny, -1.5e308);
    let out = t.join("d.parquet");
    let e = exit2(&swarmtrace(
        &[
            "distances",
            "--chars",
            s(&huge),
            "--against",
            s(&tiny),
            "--out",
            s(&out),
        ],
        "1",
    ));
    assert!(
        e.contains("the distance of row 0 (individual 0) to column 1 (individual 0) is inf"),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written");
    // Finite values of that size on one side only are fine.
    ok(&swarmtrace(
        &["distances", "--chars", s(&huge), "--out", s(&out), "-q"],
        "1",
    ));
}
