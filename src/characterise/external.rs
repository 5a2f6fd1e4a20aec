//! External measures: a characterisation computed by a program of the researcher's own, in
//! any language, through a columnar contract (`docs/external-measures.md`).
//!
//! Unlike the measures of the table ([`super::Measure`]), an external measure runs once per
//! generation on every individual at once (a batch), and its parameters are a command, not
//! numbers: it is its own type, [`ExternalMeasure`], which a treatment holds beside (not
//! inside) [`super::Measure`], so the serde form and the hashes of the built-in measures do
//! not change. The program is handed the generation's traces as an Arrow IPC stream on its
//! standard input (the schema of `schemas/trace.json`, one record batch per simulation, in
//! population order) and writes its characterisations as an Arrow IPC stream on its
//! standard output, in the schema of `schemas/characterisation-<output>.json`
//! ([`ExternalOutput`]). Everything it writes is checked ([`check_output`]) before
//! evolution uses it; [`process`] runs it ([`process::ExternalRun`]).

pub mod process;
pub mod shared;
pub mod trace_file;

use std::collections::HashMap;
use std::path::Path;

use arrow_array::{Array, BinaryArray, Float64Array, ListArray, RecordBatch, UInt32Array};
use arrow_schema::DataType;
use serde::{Deserialize, Serialize};

use super::{BitSeq, Characterisation, DistanceKind, Shape, StateCounts};

/// The default of `timeout_s`: how long swarmtrace waits for the program to take a batch
/// of traces or, after the last, to finish.
pub const DEFAULT_TIMEOUT_S: u32 = 600;

/// What an external program writes: the characterisation schema of its output (`output =
/// "vector" | "state-count" | "bits"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExternalOutput {
    /// One vector per individual, every one of the same length
    /// (`schemas/characterisation-vector.json`).
    Vector,
    /// Sparse state maps: rows (individual, state, count)
    /// (`schemas/characterisation-state-count.json`).
    StateCount,
    /// One bit sequence per individual, every one of the same length
    /// (`schemas/characterisation-bits.json`).
    Bits,
}

impl ExternalOutput {
    /// Every output, in the order the pipeline's error lists them.
    pub const ALL: [ExternalOutput; 3] = [
        ExternalOutput::Vector,
        ExternalOutput::StateCount,
        ExternalOutput::Bits,
    ];

    /// The pipeline's name of the output.
    pub fn name(self) -> &'static str {
        match self {
            ExternalOutput::Vector => "vector",
            ExternalOutput::StateCount => "state-count",
            ExternalOutput::Bits => "bits",
        }
    }

    /// The output called `name`.
    pub fn by_name(name: &str) -> Option<ExternalOutput> {
        ExternalOutput::ALL.into_iter().find(|o| o.name() == name)
    }

    /// The shape of the characterisations.
    pub fn shape(self) -> Shape {
        match self {
            ExternalOutput::Vector => Shape::Vector,
            ExternalOutput::StateCount => Shape::StateCounts,
            ExternalOutput::Bits => Shape::Bits,
        }
    }

    /// The distances that apply to the output, the first its default.
    pub fn distances(self) -> &'static [DistanceKind] {
        match self {
            ExternalOutput::Vector => &[DistanceKind::Manhattan, DistanceKind::Euclidean],
            ExternalOutput::StateCount => &[DistanceKind::BrayCurtis],
            ExternalOutput::Bits => &[DistanceKind::Hamming],
        }
    }

    /// The columns of the output's schema, as `name: type` (for messages).
    fn columns_text(self) -> &'static str {
        match self {
            ExternalOutput::Vector => "individual: UInt32, values: List(Float64)",
            ExternalOutput::StateCount => "individual: UInt32, state: UInt32, count: Float64",
            ExternalOutput::Bits => "individual: UInt32, bits: Binary",
        }
    }
}

/// A file the program depends on, with its blake3 digest when the pipeline was read.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileDigest {
    /// The path as the pipeline gives it (relative to the directory `swarmtrace` runs in).
    pub path: String,
    /// blake3 of its bytes, hex.
    pub blake3: String,
}

impl FileDigest {
    /// The digest of `path` now.
    pub fn of(path: &str) -> std::io::Result<FileDigest> {
        let (blake3, _) = crate::store::hash_file(Path::new(path))?;
        Ok(FileDigest {
            path: path.to_string(),
            blake3,
        })
    }
}

/// An external measure: the program, what it writes, the distance swarmtrace applies to
/// it, and the files it depends on. Its serialised form (everything but the timeout) is
/// part of the pipeline's and the run's hash, so a changed command, argument or file makes
/// the runs that used it stale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct ExternalMeasure {
    /// The program and its arguments (`command = ["python3", "x.py", "--cells", "10"]`).
    pub command: Vec<String>,
    /// The characterisation it writes.
    pub output: ExternalOutput,
    /// The distance between its characterisations.
    pub distance: DistanceKind,
    /// The files it depends on (its script, its data), with their digests.
    pub files: Vec<FileDigest>,
    /// The trace columns it is handed besides the ids (`individual`, `sim`, `step`,
    /// `robot`, always handed), as the pipeline lists them: names, or prefixes ending in
    /// `*` (`"s_*"`); all of them when absent. Part of the hash when given: it changes
    /// what the program sees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub columns: Option<Vec<String>>,
    /// Seconds the program may keep swarmtrace waiting, for it to take a batch or to
    /// finish after the last one. Not part of the hash: it changes no result.
    #[serde(skip, default = "default_timeout")]
    pub timeout_s: u32,
    /// How the traces reach the program: its standard input, or a memory-mapped file.
    /// Not part of the hash: it changes no result.
    #[serde(skip, default)]
    pub input: ExternalInput,
}

/// How an external program is handed the traces (`input = "stdin" | "file"`): the same
/// Arrow IPC stream either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExternalInput {
    /// Streamed into its standard input while the generation is simulated; the program
    /// runs beside the simulation.
    Stdin,
    /// Written to an in-memory file (a `memfd`) whose path is `SWARMTRACE_TRACES`; the
    /// program is started once every trace is written, and maps the file instead of
    /// copying it through a pipe (`pyarrow.memory_map`). The default: it costs the
    /// fewest copies (`docs/external-measures.md`, "Cost").
    #[default]
    File,
}

impl ExternalInput {
    /// Every input, in the order the pipeline's error lists them.
    pub const ALL: [ExternalInput; 2] = [ExternalInput::File, ExternalInput::Stdin];

    /// The pipeline's name of the input.
    pub fn name(self) -> &'static str {
        match self {
            ExternalInput::Stdin => "stdin",
            ExternalInput::File => "file",
        }
    }
}

fn default_timeout() -> u32 {
    DEFAULT_TIMEOUT_S
}

impl ExternalMeasure {
    /// The name used in metadata and the sweep directories: `external`.
    pub const NAME: &'static str = "external";

    /// The measure's parameters as JSON (the `params` of file metadata).
    pub fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("external measure serialises")
    }

    /// The shape of its characterisations.
    pub fn shape(&self) -> Shape {
        self.output.shape()
    }

    /// The indices, in `schema`, of the columns it is handed: the ids and those `columns`
    /// lists (a name, or a prefix ending in `*`), in the schema's order; an entry that
    /// matches no column of `schema` is an error naming it.
    pub fn projection(&self, schema: &arrow_schema::Schema) -> Result<Vec<usize>, String> {
        let Some(list) = &self.columns else {
            return Ok((0..schema.fields().len()).collect());
        };
        for entry in list {
            if !schema
                .fields()
                .iter()
                .any(|f| column_matches(entry, f.name()))
            {
                return Err(format!(
                    "columns: `{entry}` names no column of the trace (its columns: {})",
                    schema
                        .fields()
                        .iter()
                        .map(|f| f.name().as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        Ok(schema
            .fields()
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                crate::trace::ID_COLUMNS.contains(&f.name().as_str())
                    || list.iter().any(|e| column_matches(e, f.name()))
            })
            .map(|(i, _)| i)
            .collect())
    }

    /// The files whose digest differs from the one recorded (or that cannot be read), each
    /// with what is wrong: a script changed during a run would mix two measures in it.
    pub fn changed_files(&self) -> Vec<String> {
        self.files
            .iter()
            .filter_map(|f| match FileDigest::of(&f.path) {
                Ok(now) if now.blake3 == f.blake3 => None,
                Ok(now) => Some(format!(
                    "{}: blake3 is {}, the pipeline was read with {}",
                    f.path, now.blake3, f.blake3
                )),
                Err(e) => Some(format!("{}: {e}", f.path)),
            })
            .collect()
    }

    /// The deterministic directory name of this measure as a sweep setting of treatment
    /// `treatment` (`sweep/NAME/`): `external-`, the treatment's name, then the command's
    /// arguments after the program but for the files of `files` (its script), each without
    /// its leading dashes and made safe (letters, digits, `.`, `_`, `+`; others become
    /// `_`), all joined by `-`, at most 120 bytes: `external-GRID-cells-10` for
    /// `python3 grid.py --cells 10`. No measure of the table is named `external`, so no
    /// built-in setting has such a name.
    pub fn setting_name(&self, treatment: &str) -> String {
        let args: Vec<String> = self
            .command
            .iter()
            .skip(1)
            .filter(|a| !self.files.iter().any(|f| &f.path == *a))
            .map(|a| {
                a.trim_start_matches('-')
                    .chars()
                    .map(|c| {
                        if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+') {
                            c
                        } else {
                            '_'
                        }
                    })
                    .collect()
            })
            .filter(|a: &String| !a.is_empty())
            .collect();
        let mut name = format!("{}-{treatment}", Self::NAME);
        for a in args {
            name.push('-');
            name.push_str(&a);
        }
        // Every character is ASCII, so any length is a character boundary.
        name.truncate(120);
        name
    }
}

/// Whether `entry` of a `columns` list (a name, or a prefix ending in `*`) names column
/// `name`.
pub fn column_matches(entry: &str, name: &str) -> bool {
    match entry.strip_suffix('*') {
        Some(prefix) => name.starts_with(prefix),
        None => entry == name,
    }
}

/// What is wrong with a program's output.
pub type OutputError = String;

/// The characterisations in `batches` (the program's output, `output`'s schema), checked
/// and put in the order of `individuals` (the input's): every column of the schema with its
/// type, no nulls, every input individual and no other, one row each (one row per state
/// for state counts, each state once), vectors and bit sequences of one length, values
/// finite, counts non-negative.
pub fn check_output(
    output: ExternalOutput,
    batches: &[RecordBatch],
    individuals: &[u32],
) -> Result<Vec<Characterisation>, OutputError> {
    let position: HashMap<u32, usize> = individuals
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    let mut out: Vec<Option<Characterisation>> = vec![None; individuals.len()];
    let mut states: Vec<Vec<(u32, f64)>> = Vec::new();
    if output == ExternalOutput::StateCount {
        states = vec![Vec::new(); individuals.len()];
    }
    let mut length: Option<(u32, usize)> = None;
    for rb in batches {
        check_schema(output, rb)?;
        let ids = column::<UInt32Array>(rb, "individual");
        for row in 0..rb.num_rows() {
            let id = ids.value(row);
            let Some(&i) = position.get(&id) else {
                return Err(format!(
                    "row for individual {id}, which is not one of the {} individuals of the input",
                    individuals.len()
                ));
            };
            let c = match output {
                ExternalOutput::StateCount => {
                    let state = column::<UInt32Array>(rb, "state").value(row);
                    let count = column::<Float64Array>(rb, "count").value(row);
                    if !count.is_finite() || count < 0.0 {
                        return Err(format!(
                            "individual {id}, state {state}: count {count} (counts are finite and non-negative)"
                        ));
                    }
                    states[i].push((state, count));
                    continue;
                }
                ExternalOutput::Vector => vector_row(rb, row, id)?,
                ExternalOutput::Bits => {
                    let b = column::<BinaryArray>(rb, "bits").value(row);
                    BitSeq::from_bytes(b, b.len() as u64 * 8)
                        .map(Characterisation::Bits)
                        .map_err(|e| format!("individual {id}: bits: {e}"))?
                }
            };
            let len = match &c {
                Characterisation::Vector(v) => v.len(),
                Characterisation::Bits(b) => b.len as usize,
                Characterisation::StateCounts(_) => unreachable!("state counts are rows"),
            };
            match length {
                None => length = Some((id, len)),
                Some((first, want)) if want != len => {
                    return Err(format!(
                        "individual {id}: {len} values, but individual {first} has {want} (every characterisation has one length)"
                    ));
                }
                Some(_) => {}
            }
            if out[i].replace(c).is_some() {
                return Err(format!("individual {id} has two rows"));
            }
        }
    }
    if output == ExternalOutput::StateCount {
        for (i, mut s) in states.into_iter().enumerate() {
            s.sort_by_key(|&(h, _)| h);
            if let Some(w) = s.windows(2).find(|w| w[0].0 == w[1].0) {
                return Err(format!(
                    "individual {}: state {} has two rows",
                    individuals[i], w[0].0
                ));
            }
            if !s.is_empty() {
                out[i] = Some(Characterisation::StateCounts(StateCounts { states: s }));
            }
        }
    }
    if let Some(i) = out.iter().position(Option::is_none) {
        let missing = out.iter().filter(|c| c.is_none()).count();
        return Err(format!(
            "no row for individual {} ({missing} of the {} individuals of the input have none)",
            individuals[i],
            individuals.len()
        ));
    }
    Ok(out
        .into_iter()
        .map(|c| c.expect("every one present"))
        .collect())
}

/// Column `name` of `rb`, whose type [`check_schema`] has checked.
fn column<'a, T: 'static>(rb: &'a RecordBatch, name: &str) -> &'a T {
    rb.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .expect("the schema was checked")
}

/// One row's vector: finite values, at least one.
fn vector_row(rb: &RecordBatch, row: usize, id: u32) -> Result<Characterisation, OutputError> {
    let list = column::<ListArray>(rb, "values");
    let values = list.value(row);
    if values.null_count() > 0 {
        return Err(format!("individual {id}: a null value"));
    }
    let v = values
        .as_any()
        .downcast_ref::<Float64Array>()
        .expect("the item type was checked")
        .values()
        .to_vec();
    if v.is_empty() {
        return Err(format!("individual {id}: an empty vector"));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(format!(
            "individual {id}: value {k} is {} (values are finite)",
            v[k]
        ));
    }
    Ok(Characterisation::Vector(v))
}

/// `rb` holds the columns of `output`'s schema with their types and no nulls (other
/// columns are refused: a file of another schema is a mistake, not an extension).
fn check_schema(output: ExternalOutput, rb: &RecordBatch) -> Result<(), OutputError> {
    let want: &[(&str, &str)] = match output {
        ExternalOutput::Vector => &[("individual", "UInt32"), ("values", "List(Float64)")],
        ExternalOutput::StateCount => &[
            ("individual", "UInt32"),
            ("state", "UInt32"),
            ("count", "Float64"),
        ],
        ExternalOutput::Bits => &[("individual", "UInt32"), ("bits", "Binary")],
    };
    let schema = rb.schema();
    let found: Vec<String> = schema
        .fields()
        .iter()
        .map(|f| format!("{}: {}", f.name(), f.data_type()))
        .collect();
    let wrong = || {
        format!(
            "the output's schema is ({}), expected the {} schema ({}) of schemas/characterisation-{}.json",
            found.join(", "),
            output.name(),
            output.columns_text(),
            output.name()
        )
    };
    if schema.fields().len() != want.len() {
        return Err(wrong());
    }
    for (f, (name, ty)) in schema.fields().iter().zip(want) {
        let ok = f.name() == name
            && match (*ty, f.data_type()) {
                ("List(Float64)", DataType::List(item)) => item.data_type() == &DataType::Float64,
                (ty, dt) => dt.to_string() == ty,
            };
        if !ok {
            return Err(wrong());
        }
        if let Some(c) = rb.column_by_name(name)
            && c.null_count() > 0
        {
            return Err(format!("column `{name}` holds nulls"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::ArrayRef;
    use arrow_array::builder::{Float64Builder, ListBuilder};
    use std::sync::Arc;

    fn vectors(ids: &[u32], rows: &[Vec<f64>]) -> RecordBatch {
        let mut b = ListBuilder::new(Float64Builder::new());
        for r in rows {
            b.values().append_slice(r);
            b.append(true);
        }
        RecordBatch::try_from_iter([
            (
                "individual",
                Arc::new(UInt32Array::from(ids.to_vec())) as ArrayRef,
            ),
            ("values", Arc::new(b.finish()) as ArrayRef),
        ])
        .unwrap()
    }

    #[test]
    fn vectors_are_put_in_input_order_and_checked() {
        let rb = vectors(&[7, 5], &[vec![1.0, 2.0], vec![3.0, 4.0]]);
        let c = check_output(ExternalOutput::Vector, &[rb], &[5, 7]).unwrap();
        assert_eq!(c[0], Characterisation::Vector(vec![3.0, 4.0]));
        assert_eq!(c[1], Characterisation::Vector(vec![1.0, 2.0]));
        let cases = [
            (vectors(&[5], &[vec![1.0]]), "no row for individual 7"),
            (
                vectors(&[5, 7, 9], &[vec![1.0], vec![1.0], vec![1.0]]),
                "individual 9, which is not one",
            ),
            (
                vectors(&[5, 7], &[vec![1.0], vec![1.0, 2.0]]),
                "individual 7: 2 values, but individual 5 has 1",
            ),
            (
                vectors(&[5, 7], &[vec![1.0], vec![f64::NAN]]),
                "individual 7: value 0 is NaN",
            ),
            (
                vectors(&[5, 5], &[vec![1.0], vec![1.0]]),
                "individual 5 has two rows",
            ),
        ];
        for (rb, needle) in cases {
            let e = check_output(ExternalOutput::Vector, &[rb], &[5, 7]).unwrap_err();
            assert!(e.contains(needle), "{needle}: {e}");
        }
        let e = check_output(
            ExternalOutput::StateCount,
            &[vectors(&[5], &[vec![1.0]])],
            &[5],
        )
        .unwrap_err();
        assert!(e.contains("expected the state-count schema"), "{e}");
    }

    #[test]
    fn state_counts_and_bits_are_checked() {
        let sc = |ids: Vec<u32>, states: Vec<u32>, counts: Vec<f64>| {
            RecordBatch::try_from_iter([
                ("individual", Arc::new(UInt32Array::from(ids)) as ArrayRef),
                ("state", Arc::new(UInt32Array::from(states)) as ArrayRef),
                ("count", Arc::new(Float64Array::from(counts)) as ArrayRef),
            ])
            .unwrap()
        };
        let ok = check_output(
            ExternalOutput::StateCount,
            &[sc(vec![2, 1, 2], vec![9, 4, 3], vec![0.5, 1.0, 0.25])],
            &[1, 2],
        )
        .unwrap();
        assert_eq!(
            ok[1],
            Characterisation::StateCounts(StateCounts {
                states: vec![(3, 0.25), (9, 0.5)]
            })
        );
        let e = check_output(
            ExternalOutput::StateCount,
            &[sc(vec![1, 1], vec![4, 4], vec![0.5, 1.0])],
            &[1],
        )
        .unwrap_err();
        assert!(e.contains("state 4 has two rows"), "{e}");
        let e = check_output(
            ExternalOutput::StateCount,
            &[sc(vec![1], vec![4], vec![-1.0])],
            &[1],
        )
        .unwrap_err();
        assert!(e.contains("non-negative"), "{e}");
        let bits = RecordBatch::try_from_iter([
            (
                "individual",
                Arc::new(UInt32Array::from(vec![1, 2])) as ArrayRef,
            ),
            (
                "bits",
                Arc::new(BinaryArray::from(vec![&[1u8, 2][..], &[3u8][..]])) as ArrayRef,
            ),
        ])
        .unwrap();
        let e = check_output(ExternalOutput::Bits, &[bits], &[1, 2]).unwrap_err();
        assert!(e.contains("8 values, but individual 1 has 16"), "{e}");
    }

    #[test]
    fn the_setting_name_is_made_of_the_arguments() {
        let m = crate::characterise::testing::grid_measure(&["--cells", "10"]);
        assert_eq!(m.setting_name("GRID"), "external-GRID-cells-10");
        let mut odd = m.clone();
        odd.command
            .extend(["--out".into(), "a/b c".into(), "--".into()]);
        assert_eq!(
            odd.setting_name("G"),
            "external-G-cells-10-out-a_b_c",
            "made safe; an argument of dashes alone is left out"
        );
        let j = serde_json::to_value(&m).unwrap();
        assert!(j.get("timeout-s").is_none(), "{j}");
        assert_eq!(j["output"], "vector");
    }
}
