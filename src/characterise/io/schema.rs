//! The characterisation file format: the three Arrow schemas (state counts, vectors, bit
//! sequences; described in `schemas/characterisation-*.json`), the file metadata
//! ([`CharMeta`] under [`META_KEY`](super::META_KEY)) and the writer properties of the
//! stage's outputs.

use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::characterise::{DistanceKind, ExternalMeasure, Measure, Shape};
use crate::model::task::Task;
use crate::trace::created_by;

/// The Arrow schema of a state-count characterisation file.
pub fn state_count_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new("state", DataType::UInt32, false),
        Field::new("count", DataType::Float64, false),
    ])
}

/// The item field of the `values` list column.
pub fn values_item_field() -> Field {
    Field::new("item", DataType::Float64, false)
}

/// The Arrow schema of a vector characterisation file (average state, domain).
pub fn vector_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new(
            "values",
            DataType::List(Arc::new(values_item_field())),
            false,
        ),
    ])
}

/// The Arrow schema of a Hamming characterisation file: one row per individual, its bit
/// sequence packed as bytes ([`crate::characterise::BitSeq::to_bytes`]).
pub fn bits_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new("bits", DataType::Binary, false),
    ])
}

/// Where a characterisation came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// File name (without directories, so the metadata does not depend on where it ran).
    pub file: String,
    /// blake3 hash of the file's bytes, hex.
    pub blake3: String,
    /// The source's own metadata (for a trace: its provenance without the genomes).
    pub metadata: serde_json::Value,
}

/// The measure of a characterisation or distances file: one of the table's ([`Measure`],
/// serialised as it always was, under the keys `"measure"` and `"params"`), or an external
/// one (`"measure": "external"`, `"params"` the [`ExternalMeasure`]: its command, output,
/// distance and files with their digests).
#[derive(Clone, Debug, PartialEq)]
pub enum FileMeasure {
    /// A measure of the table.
    Builtin(Measure),
    /// An external measure (`docs/external-measures.md`).
    External(ExternalMeasure),
}

impl From<Measure> for FileMeasure {
    fn from(m: Measure) -> Self {
        FileMeasure::Builtin(m)
    }
}

impl FileMeasure {
    /// The measure's name (`external` for an external one).
    pub fn name(&self) -> &'static str {
        match self {
            FileMeasure::Builtin(m) => m.name(),
            FileMeasure::External(_) => ExternalMeasure::NAME,
        }
    }

    /// The shape of its characterisations.
    pub fn shape(&self) -> Shape {
        match self {
            FileMeasure::Builtin(m) => m.shape(),
            FileMeasure::External(x) => x.shape(),
        }
    }

    /// The distance between its characterisations.
    pub fn distance(&self) -> DistanceKind {
        match self {
            FileMeasure::Builtin(m) => m.distance(),
            FileMeasure::External(x) => x.distance,
        }
    }

    /// Its parameters as JSON (the `params` of the metadata).
    pub fn params_json(&self) -> serde_json::Value {
        match self {
            FileMeasure::Builtin(m) => m.params_json(),
            FileMeasure::External(x) => x.params_json(),
        }
    }

    /// The measure of the table, if it is one.
    pub fn builtin(&self) -> Option<&Measure> {
        match self {
            FileMeasure::Builtin(m) => Some(m),
            FileMeasure::External(_) => None,
        }
    }

    /// Checks the parameters: a measure of the table's ranges, an external measure's
    /// distance one that applies to its output.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            FileMeasure::Builtin(m) => m.validate().map_err(|e| e.to_string()),
            FileMeasure::External(x) if !x.output.distances().contains(&x.distance) => {
                Err(format!(
                    "distance {} does not apply to output {}",
                    x.distance.name(),
                    x.output.name()
                ))
            }
            FileMeasure::External(_) => Ok(()),
        }
    }
}

impl Serialize for FileMeasure {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            FileMeasure::Builtin(m) => m.serialize(s),
            FileMeasure::External(x) => {
                use serde::ser::SerializeStruct;
                let mut st = s.serialize_struct("FileMeasure", 2)?;
                st.serialize_field("measure", ExternalMeasure::NAME)?;
                st.serialize_field("params", x)?;
                st.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for FileMeasure {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let v = serde_json::Value::deserialize(d)?;
        if v.get("measure").and_then(|m| m.as_str()) == Some(ExternalMeasure::NAME) {
            let params = v
                .get("params")
                .cloned()
                .ok_or_else(|| D::Error::missing_field("params"))?;
            return serde_json::from_value(params)
                .map(FileMeasure::External)
                .map_err(D::Error::custom);
        }
        serde_json::from_value(v)
            .map(FileMeasure::Builtin)
            .map_err(D::Error::custom)
    }
}

/// The file metadata of a characterisation file (JSON under [`META_KEY`](super::META_KEY)).
/// An external measure's file is written with [`ExternalCharMeta`] and read into this form
/// (no `elements`, no `bits_per_robot_step`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharMeta {
    /// The measure and its parameters (`"measure"` and `"params"` keys).
    #[serde(flatten)]
    pub measure: FileMeasure,
    /// The distance to use between these characterisations.
    pub distance: DistanceKind,
    /// The task of the source trace.
    pub task: Task,
    /// Element names (of one window for the average state; of the canonical vector that
    /// is hashed for the state count).
    pub elements: Vec<String>,
    /// Length of every vector (`null` for state counts); for the Hamming measure, the
    /// number of bits of every sequence (sims × sampled steps × robots × bits per
    /// robot-step).
    pub length: Option<usize>,
    /// Hamming measure: the bits per robot-step (the length of `elements`); absent for
    /// the other measures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bits_per_robot_step: Option<usize>,
    /// Every individual characterised, in file order.
    pub individuals: Vec<u32>,
    /// Software that wrote the file.
    pub software: String,
    /// The source trace.
    pub source: SourceInfo,
}

/// The file metadata of an external measure's characterisation file (a generation's
/// `characterisations.parquet`): [`CharMeta`]'s fields, with `measure` `external` and
/// `params` the measure (command, output, distance, files with their digests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExternalCharMeta {
    /// `external`.
    pub measure: String,
    /// The external measure.
    pub params: ExternalMeasure,
    /// The distance to use between these characterisations.
    pub distance: DistanceKind,
    /// The task of the source trace.
    pub task: Task,
    /// Length of every vector or bit sequence (`null` for state counts).
    pub length: Option<usize>,
    /// Every individual characterised, in file order.
    pub individuals: Vec<u32>,
    /// Software that wrote the file.
    pub software: String,
    /// The source of the traces.
    pub source: SourceInfo,
}

impl From<ExternalCharMeta> for CharMeta {
    fn from(x: ExternalCharMeta) -> Self {
        CharMeta {
            measure: FileMeasure::External(x.params),
            distance: x.distance,
            task: x.task,
            elements: Vec::new(),
            length: x.length,
            bits_per_robot_step: None,
            individuals: x.individuals,
            software: x.software,
            source: x.source,
        }
    }
}

/// Writer properties of the stage's outputs: ZSTD, pinned `created_by`, the metadata.
pub fn output_properties(kv: Vec<KeyValue>) -> WriterProperties {
    WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("level 3")))
        .set_key_value_metadata(Some(kv))
        .build()
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::characterise::{FilterStage, StateCountParams};

    pub(in crate::characterise::io) fn meta(measure: Measure) -> CharMeta {
        CharMeta {
            distance: measure.distance(),
            length: measure.vector_len(Task::Aggregation),
            bits_per_robot_step: measure.bits_per_robot_step(Task::Aggregation),
            measure: measure.into(),
            task: Task::Aggregation,
            elements: vec!["a".into()],
            individuals: vec![],
            software: created_by(),
            source: SourceInfo {
                file: "t.parquet".into(),
                blake3: "00".into(),
                metadata: serde_json::json!({"task": "aggregation"}),
            },
        }
    }

    #[test]
    fn metadata_round_trips_with_flattened_measure() {
        let m = meta(Measure::StateCount(StateCountParams {
            k: 2,
            filter: 0.5,
            filter_stage: FilterStage::PerSim,
        }));
        let j = serde_json::to_value(&m).unwrap();
        assert_eq!(j["measure"], "state-count");
        assert_eq!(j["params"]["filter-stage"], "per-sim");
        assert_eq!(j["distance"], "bray-curtis");
        let back: CharMeta = serde_json::from_value(j).unwrap();
        assert_eq!(back, m);
        let d = meta(Measure::Domain);
        let back: CharMeta = serde_json::from_str(&serde_json::to_string(&d).unwrap()).unwrap();
        assert_eq!(back, d);
    }
}
