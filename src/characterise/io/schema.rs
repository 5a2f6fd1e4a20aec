//! The characterisation file format: the three Arrow schemas (state counts, vectors, bit
//! sequences; described in `schemas/characterisation-*.json`), the file metadata
//! ([`CharMeta`] under [`META_KEY`](super::META_KEY)) and the writer properties of the
//! stage's outputs.

use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use crate::characterise::{DistanceKind, ExternalMeasure, Measure};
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

/// The file metadata of a characterisation file (JSON under [`META_KEY`](super::META_KEY)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharMeta {
    /// The measure and its parameters (`"measure"` and `"params"` keys).
    #[serde(flatten)]
    pub measure: Measure,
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
            measure,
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
