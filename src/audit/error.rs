//! The errors that stop the audit before any finding can be made, and the helpers that
//! build them.

use std::path::{Path, PathBuf};

/// Errors of the audit that stop it before any finding can be made (a missing path, an
/// unreadable file); each names the file, row group or key at fault. Everything found in a
/// readable trace is a [`Finding`](super::Finding) instead.
#[derive(Debug, thiserror::Error)]
pub enum AuditError {
    /// The path to audit does not exist.
    #[error("{path}: no such file or directory")]
    NotFound {
        /// The path given.
        path: PathBuf,
    },
    /// The path exists but is neither a regular file nor a directory (a FIFO, a device, a
    /// socket).
    #[error("{path}: is {what}, expected a trace file or a directory of them")]
    NotRegular {
        /// The path given.
        path: PathBuf,
        /// What it is.
        what: &'static str,
    },
    /// A directory walk failed (it could not be listed, or it is too deep).
    #[error("{0}")]
    Walk(String),
    /// A directory holds no trace files.
    #[error("{path}: holds no trace files (traces.parquet, post-evaluation-traces.parquet)")]
    NoTraces {
        /// The directory.
        path: PathBuf,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A file is not Parquet, or its metadata cannot be read.
    #[error("{path}: not Parquet: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        source: parquet::errors::ParquetError,
    },
    /// A row group cannot be decoded.
    #[error("{path}: row group {row_group}: {source}")]
    RowGroup {
        /// The file.
        path: PathBuf,
        /// The row group.
        row_group: usize,
        /// The reader's error.
        source: parquet::errors::ParquetError,
    },
    /// A row group decodes as several record batches.
    #[error("{path}: row group {row_group}: read as {batches} batches, expected one")]
    Batches {
        /// The file.
        path: PathBuf,
        /// The row group.
        row_group: usize,
        /// Batches read.
        batches: usize,
    },
    /// A file metadata entry is missing.
    #[error("{path}: no `{key}` file metadata")]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// A file metadata entry is malformed.
    #[error("{path}: file metadata `{key}`: not a list of numbers: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A column is missing or of another type.
    #[error("{path}: no `{column}` column of the expected type")]
    Column {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
}

/// A result whose error is an [`AuditError`].
pub(super) type Result<T, E = AuditError> = std::result::Result<T, E>;

/// The error of an I/O operation on `path`.
pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AuditError + '_ {
    move |source| AuditError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The error of a Parquet reader on `path`.
pub(super) fn parquet_err(
    path: &Path,
) -> impl FnOnce(parquet::errors::ParquetError) -> AuditError + '_ {
    move |source| AuditError::Parquet {
        path: path.to_path_buf(),
        source,
    }
}
