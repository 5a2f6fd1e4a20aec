//! Simulating populations in memory and writing them as traces; reading a trace's row
//! groups and writing them back changed, for tests that tamper with traces (the file
//! metadata kept, so that only the changed value differs).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float32Array, RecordBatch};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::metadata::KeyValue;
use serde_json::json;
use swarmtrace::controller::genome::Genome;
use swarmtrace::controller::network::Network;
use swarmtrace::model::task::Task;
use swarmtrace::sim::simulate::condition_seed;
use swarmtrace::sim::simulate_network;
use swarmtrace::trace::{self, TraceBatch, writer_properties};

/// Every row group of a trace as one record batch each, and the file metadata.
pub fn read_groups(path: &Path) -> (Vec<RecordBatch>, Vec<KeyValue>) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let kv = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .cloned()
        .unwrap_or_default();
    let n = b.metadata().num_row_groups();
    let groups = (0..n)
        .map(|rg| {
            let r = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
                .unwrap()
                .with_row_groups(vec![rg])
                .with_batch_size(1 << 20)
                .build()
                .unwrap();
            let mut v: Vec<RecordBatch> = r.map(|b| b.unwrap()).collect();
            assert_eq!(v.len(), 1);
            v.pop().unwrap()
        })
        .collect();
    (groups, kv)
}

/// Writes a trace, one row group per batch, with the given file metadata (the Arrow
/// schema entry is left out: the writer adds its own).
pub fn write_groups(path: &Path, task: Task, groups: &[RecordBatch], kv: Vec<KeyValue>) {
    let kv: Vec<KeyValue> = kv.into_iter().filter(|k| k.key != "ARROW:schema").collect();
    let props = writer_properties(task, kv);
    let mut w =
        ArrowWriter::try_new(File::create(path).unwrap(), groups[0].schema(), Some(props)).unwrap();
    for g in groups {
        w.write(g).unwrap();
        w.flush().unwrap();
    }
    w.close().unwrap();
}

/// `rb` with its f32 column `name` replaced by `f(old)`.
pub fn with_f32(rb: &RecordBatch, name: &str, f: impl Fn(&mut Vec<f32>)) -> RecordBatch {
    let i = rb.schema().index_of(name).unwrap();
    let a = rb
        .column(i)
        .as_any()
        .downcast_ref::<Float32Array>()
        .unwrap();
    let mut v = a.values().to_vec();
    f(&mut v);
    let mut cols: Vec<ArrayRef> = rb.columns().to_vec();
    cols[i] = Arc::new(Float32Array::from(v));
    RecordBatch::try_new(rb.schema(), cols).unwrap()
}

/// The simulations of `individuals` random genomes (seeds `genome_seed + i`), `sims` each
/// on the conditions of `simulate --seed 5`, in memory: one batch per simulation.
pub fn simulate_population(
    task: Task,
    individuals: u32,
    sims: u32,
    steps: u32,
    genome_seed: u64,
) -> Vec<TraceBatch> {
    let mut out = Vec::new();
    for i in 0..individuals {
        let net = Network::new(&Genome::random(task, genome_seed + i as u64));
        for k in 0..sims {
            let mut b = TraceBatch::with_capacity(task, steps as usize * task.robots());
            simulate_network(
                task,
                &swarmtrace::model::setting::Setting::default(),
                &net,
                condition_seed(5, k),
                steps,
                (i, k),
                &mut b,
            );
            out.push(b);
        }
    }
    out
}

/// Writes batches as a trace, one row group each, with the trace writer's properties.
pub fn write_trace(path: &Path, task: Task, steps: u32, sims: u32, batches: &[TraceBatch]) {
    let schema = Arc::new(trace::schema(task));
    let meta = json!({"task": task.name(), "steps": steps, "sims": sims, "robots": task.robots(),
                      "software": trace::created_by(), "seed": 5});
    let kv = vec![KeyValue::new(trace::META_KEY.to_string(), meta.to_string())];
    let props = writer_properties(task, kv);
    let mut w =
        ArrowWriter::try_new(File::create(path).unwrap(), schema.clone(), Some(props)).unwrap();
    for b in batches {
        w.write(&b.to_record_batch(&schema)).unwrap();
        w.flush().unwrap();
    }
    w.close().unwrap();
}

/// Appends `b`'s rows to `dst`.
pub fn append(dst: &mut TraceBatch, b: &TraceBatch) {
    dst.individual.extend(&b.individual);
    dst.sim.extend(&b.sim);
    dst.step.extend(&b.step);
    dst.robot.extend(&b.robot);
    dst.x.extend(&b.x);
    dst.y.extend(&b.y);
    dst.heading.extend(&b.heading);
    dst.energy.extend(&b.energy);
    dst.alive.extend(&b.alive);
    for (d, c) in dst.sensors.iter_mut().zip(&b.sensors) {
        d.extend(c);
    }
    for (d, c) in dst.effectors.iter_mut().zip(&b.effectors) {
        d.extend(c);
    }
}
