//! The stored genomes of a trace's individuals (for `--replay`), checked against the
//! genome hashes the trace records.

use std::collections::HashMap;
use std::path::Path;

use arrow_array::{Array, StringArray, UInt32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::error::{AuditError, Result, io_err, parquet_err};
use super::metadata::Plan;
use super::report::{Finding, Sink};
use crate::controller::genome::Genome;
use crate::trace::{META_KEY, TraceReader};

/// Where the genomes of a trace come from.
pub(super) enum Genomes {
    /// Per individual index: the genome (or why it is unavailable).
    Known(Vec<Option<Genome>>),
}

/// The genomes of the trace's individuals, checked against the recorded genome hashes:
/// from the file metadata (`simulate` traces) or from `genomes.parquet` and
/// `champion.json` of the generation directory (run traces).
pub(super) fn load_genomes(
    reader: &TraceReader,
    plan: &Plan,
    path: &Path,
    sink: &mut Sink,
) -> Genomes {
    let n = plan.individuals.len();
    let mut out: Vec<Option<Genome>> = vec![None; n];
    if plan.inline_genomes {
        inline_genomes(reader, plan, path, &mut out, sink);
        return Genomes::Known(out);
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    if !stored_genomes(dir, plan, path, &mut out, sink) {
        return Genomes::Known(out);
    }
    // The post-evaluated champion is also stored as champion.json.
    let is_post = reader.metadata()["what"].as_str() == Some("post-evaluation");
    let champion = dir.join("champion.json");
    if is_post && champion.exists() {
        check_champion(&champion, plan, sink);
    }
    Genomes::Known(out)
}

/// A finding of the genomes (in `file`, at `row` of it when it is a table).
fn hash_finding(file: String, row: Option<usize>, column: &str, message: String) -> Finding {
    Finding {
        file,
        row_group: None,
        row,
        file_row: None,
        column: Some(column.to_string()),
        message,
    }
}

/// The genomes in the file metadata of the `simulate` trace `path`, into `out` where they
/// hash as recorded.
fn inline_genomes(
    reader: &TraceReader,
    plan: &Plan,
    path: &Path,
    out: &mut [Option<Genome>],
    sink: &mut Sink,
) {
    let file = path.display().to_string();
    let list = reader.metadata()["genomes"].as_array().cloned();
    let list = list.unwrap_or_default();
    for (i, slot) in out.iter_mut().enumerate() {
        let column = format!("{META_KEY}.genomes[{i}]");
        match list
            .get(i)
            .map(|v| serde_json::from_value::<Genome>(v.clone()))
        {
            Some(Ok(g)) => {
                let h = g.hash();
                match plan.genome_hashes.get(i) {
                    Some(want) if *want == h => *slot = Some(g),
                    want => sink.push(hash_finding(
                        file.clone(),
                        None,
                        &column,
                        format!("genome hashes to {h}, the trace's genome_hashes[{i}] is {want:?}"),
                    )),
                }
            }
            Some(Err(e)) => sink.push(hash_finding(
                file.clone(),
                None,
                &column,
                format!("not a genome: {e}"),
            )),
            None => sink.push(hash_finding(file.clone(), None, &column, "missing".into())),
        }
    }
}

/// The genomes of `genomes.parquet` in `dir`, the directory of the trace `path`, into
/// `out` where they hash as recorded. Returns whether the table could be read.
fn stored_genomes(
    dir: &Path,
    plan: &Plan,
    path: &Path,
    out: &mut [Option<Genome>],
    sink: &mut Sink,
) -> bool {
    let gp = dir.join("genomes.parquet");
    let gfile = gp.display().to_string();
    let table = match read_genomes(&gp) {
        Ok(t) => t,
        Err(e) => {
            sink.push(hash_finding(
                gfile,
                None,
                "genome",
                format!("the genomes of the trace cannot be read: {e}"),
            ));
            return false;
        }
    };
    for (i, id) in plan.individuals.iter().enumerate() {
        let Some((row, text)) = table.get(id) else {
            sink.push(hash_finding(
                gfile.clone(),
                None,
                "genome_id",
                format!("no genome {id} (individual {i} of the trace)"),
            ));
            continue;
        };
        match Genome::from_json(text, &gfile) {
            Ok(g) => {
                let h = g.hash();
                match plan.genome_hashes.get(i) {
                    Some(want) if *want == h => out[i] = Some(g),
                    want => sink.push(hash_finding(
                        gfile.clone(),
                        Some(*row),
                        "genome",
                        format!(
                            "genome {id} hashes to {h}, the trace {} records {want:?} (genome_hashes[{i}])",
                            path.display()
                        ),
                    )),
                }
            }
            Err(e) => sink.push(hash_finding(
                gfile.clone(),
                Some(*row),
                "genome",
                format!("genome {id} is not a genome: {e}"),
            )),
        }
    }
    true
}

/// The post-evaluated champion stored as `champion` hashes as the post-evaluation trace
/// records.
fn check_champion(champion: &Path, plan: &Plan, sink: &mut Sink) {
    match Genome::read(champion) {
        Ok(g) => {
            if plan.genome_hashes.first() != Some(&g.hash()) {
                sink.push(hash_finding(
                    champion.display().to_string(),
                    None,
                    "genome",
                    format!(
                        "champion hashes to {}, the post-evaluation trace records {:?}",
                        g.hash(),
                        plan.genome_hashes.first()
                    ),
                ));
            }
        }
        Err(e) => sink.push(hash_finding(
            champion.display().to_string(),
            None,
            "genome",
            e.to_string(),
        )),
    }
}

/// `genome_id → (row, genome JSON)` of a `genomes.parquet` file.
fn read_genomes(path: &Path) -> Result<HashMap<u32, (usize, String)>> {
    let f = crate::store::open_input(path).map_err(io_err(path))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.build())
        .map_err(parquet_err(path))?;
    let mut out = HashMap::new();
    let mut row = 0;
    let column = |column: &'static str| AuditError::Column {
        path: path.to_path_buf(),
        column,
    };
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path)(e.into()))?;
        let ids = rb
            .column_by_name("genome_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt32Array>())
            .ok_or_else(|| column("genome_id"))?;
        let gs = rb
            .column_by_name("genome")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
            .ok_or_else(|| column("genome"))?;
        for i in 0..rb.num_rows() {
            out.insert(ids.value(i), (row, gs.value(i).to_string()));
            row += 1;
        }
    }
    Ok(out)
}
