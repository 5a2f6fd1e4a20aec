//! Files of the characterisation stage: reading only the columns a measure needs from a
//! trace, and writing and reading characterisation files.
//!
//! A characterisation file is Parquet with one of three schemas (described in
//! `schemas/characterisation-state-count.json`, `schemas/characterisation-vector.json` and
//! `schemas/characterisation-bits.json`): state counts as long rows (`individual`,
//! `state`, `count`) sorted by individual then state; vectors as (`individual`,
//! `values`); Hamming bit sequences as (`individual`, `bits`), the packed bytes of
//! [`super::BitSeq::to_bytes`]. The file metadata key [`META_KEY`] holds a
//! [`CharMeta`] (measure, parameters, distance, element names, the individuals in file
//! order — an individual whose state map was filtered empty has no rows but is listed —
//! and the source trace's file name, blake3 hash and metadata summary).
//!
//! One file per direction, as arrow-rs's `parquet::arrow` splits its reader and writer:
//!
//! - [`trace`]: the trace's projected columns, row group by row group ([`ProjectedTrace`]);
//! - [`schema`]: the three schemas, the file metadata ([`CharMeta`]) and the writer
//!   properties;
//! - [`writer`]: [`CharWriter`], one individual at a time;
//! - [`reader`]: [`read_characterisations`], every row checked.
//!
//! This file holds what they share: the metadata key, the stage's error type and its
//! helpers.

use std::path::{Path, PathBuf};

use crate::trace::TraceError;

pub mod reader;
pub mod schema;
pub mod trace;
pub mod writer;

pub(crate) use reader::open_with_metadata;
pub use reader::{CharFile, Characterisations, read_characterisations};
pub use schema::{
    CharMeta, ExternalCharMeta, FileMeasure, SourceInfo, bits_schema, output_properties,
    state_count_schema, values_item_field, vector_schema,
};
pub use trace::{ProjectedTrace, ROWS_HINT, measure_columns};
pub use writer::{CharWriter, write_external};

/// File metadata key of a characterisation file.
pub const META_KEY: &str = "swarmtrace.characterisation";

/// Errors of the characterisation stage; each names the file and, where it applies, the
/// row group, column or metadata field at fault.
#[derive(Debug, thiserror::Error)]
pub enum CharacteriseError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    OutputPath(#[from] crate::store::OutputError),
    /// The trace could not be opened or is not a swarmtrace trace.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// A file could not be read, created or renamed into place.
    #[error("{path}: {error}")]
    Io {
        /// File at fault.
        path: PathBuf,
        /// Underlying error (shown in the message, not chained).
        error: std::io::Error,
    },
    /// The Parquet layer refused the file.
    #[error("{path}: not a readable Parquet file: {message}")]
    Parquet {
        /// File at fault.
        path: PathBuf,
        /// What the Parquet layer said.
        message: String,
    },
    /// The file is readable but not of the expected shape.
    #[error("{path}: {what}")]
    Schema {
        /// File at fault.
        path: PathBuf,
        /// What is wrong, naming the column, field or key.
        what: String,
    },
    /// A row group's rows do not have the shape a characterisation needs.
    #[error("{path}: row group {row_group}: {error}")]
    Rows {
        /// File at fault.
        path: PathBuf,
        /// Row group at fault.
        row_group: usize,
        /// What is wrong.
        error: super::InputError,
    },
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] super::ParamError),
    /// The windows do not divide the trace's steps.
    #[error(
        "{path}: file metadata `{key}` field `steps` = {steps} is not divisible by \
         --windows {windows}"
    )]
    Windows {
        /// The trace.
        path: PathBuf,
        /// The metadata key.
        key: &'static str,
        /// Steps per simulation.
        steps: u64,
        /// Windows requested.
        windows: u32,
    },
    /// An output path is unusable.
    #[error("--out {path}: {what}")]
    Output {
        /// The path given.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

pub(crate) fn parquet_err(path: &Path, e: impl std::fmt::Display) -> CharacteriseError {
    CharacteriseError::Parquet {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CharacteriseError + '_ {
    move |error| CharacteriseError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Refuses a directory or a path whose parent directory does not exist.
pub fn check_output_path(out: &Path) -> Result<(), CharacteriseError> {
    let err = |what: String| CharacteriseError::Output {
        path: out.to_path_buf(),
        what,
    };
    if out.is_dir() {
        return Err(err("is a directory, expected a .parquet file path".into()));
    }
    if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !p.is_dir()
    {
        return Err(err(format!("directory {} does not exist", p.display())));
    }
    Ok(())
}

/// blake3 hash (hex) of a file's bytes.
pub fn file_blake3(path: &Path) -> Result<String, CharacteriseError> {
    Ok(crate::store::hash_file(path).map_err(io_err(path))?.0)
}
