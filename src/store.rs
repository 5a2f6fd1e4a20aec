//! Files on disk, one mechanism for each job: atomic writes ([`AtomicFile`],
//! [`write_atomic`], [`create_new`]), content hashes ([`hash_file`]) and the exclusive lock
//! of a directory ([`DirLock`]), and the typed JSON files of run and experiment directories
//! ([`layout`]). Data layer: imports nothing of the crate; every writer of
//! an artefact goes through it, so that a reader sees a file complete or not at all.
//!
//! A temporary file is named `.NAME.XXXXXX.partial` beside its destination, with random
//! characters unique to the writer (the `tempfile` crate), so two processes writing one
//! path at once never share a temporary file: each writes its own, fsyncs it and renames
//! it into place, and the last rename wins with a complete file. The temporary name keeps
//! at most [`TEMP_NAME_KEEP`] bytes of NAME, so that it fits the file-name limit even when
//! NAME is 255 bytes long. The name is never part of an artefact (no randomness reaches
//! the results).

pub mod input;
pub mod layout;
pub mod output;
pub mod stdio;
pub mod walk;

pub use input::{TEXT_LIMIT, open_input, read_input, read_text};
pub use output::{OutputError, check_output_dir, check_output_file};

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Bytes of the destination's file name kept in a temporary name.
pub const TEMP_NAME_KEEP: usize = 200;

/// A file being written beside its destination; [`AtomicFile::commit`] fsyncs it and
/// renames it into place; dropped uncommitted, it is removed.
#[derive(Debug)]
pub struct AtomicFile {
    tmp: tempfile::NamedTempFile,
    dest: PathBuf,
}

/// The directory a path's temporary file goes into (its parent, or `.`).
fn dir_of(dest: &Path) -> &Path {
    match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The first at most `n` bytes of `s`, cut at a character boundary.
fn prefix_bytes(s: &str, n: usize) -> &str {
    let mut end = s.len().min(n);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

impl AtomicFile {
    /// Creates the temporary file for `dest`; returns it and a handle to write through
    /// (the writer may take ownership of the handle, e.g. a Parquet writer).
    ///
    /// Refuses (`InvalidInput`) a destination that exists and is not a regular file: a
    /// symbolic link, a FIFO, a device, a socket or a directory is never replaced. The file
    /// is created with mode 0666 less the process umask (0644 under the usual 022), as any
    /// file a command-line tool writes.
    pub fn create(dest: &Path) -> std::io::Result<(AtomicFile, File)> {
        if let Ok(m) = std::fs::symlink_metadata(dest)
            && !m.file_type().is_file()
        {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "is {}, not a regular file; refusing to replace it",
                    input::kind_of(&m.file_type())
                ),
            ));
        }
        let name = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{}.", prefix_bytes(&name, TEMP_NAME_KEEP)))
            .suffix(".partial")
            .rand_bytes(6)
            .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
            .tempfile_in(dir_of(dest))?;
        let handle = tmp.as_file().try_clone()?;
        Ok((
            AtomicFile {
                tmp,
                dest: dest.to_path_buf(),
            },
            handle,
        ))
    }

    /// The temporary file's path.
    pub fn temp_path(&self) -> &Path {
        self.tmp.path()
    }

    /// The destination.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Flushes the file to disk, renames it into place and fsyncs the directory, so that
    /// a crash after the call cannot lose the rename.
    pub fn commit(self) -> std::io::Result<()> {
        self.tmp.as_file().sync_all()?;
        self.tmp.persist(&self.dest).map_err(|e| e.error)?;
        sync_dir(dir_of(&self.dest))
    }
}

/// Fsyncs a directory (its entries: a rename or a link made in it).
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

/// Writes `bytes` to `path` atomically (an [`AtomicFile`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let (file, mut handle) = AtomicFile::create(path)?;
    handle.write_all(bytes)?;
    drop(handle);
    file.commit()
}

/// Creates `path` with `bytes` unless it exists (then leaves it alone and returns
/// `false`): complete or absent for every reader, and exactly one of several concurrent
/// creators writes it (a hard link of a complete temporary file, which fails when the
/// name exists).
pub fn create_new(path: &Path, bytes: &[u8]) -> std::io::Result<bool> {
    let (file, mut handle) = AtomicFile::create(path)?;
    handle.write_all(bytes)?;
    handle.sync_all()?;
    drop(handle);
    match std::fs::hard_link(file.temp_path(), path) {
        Ok(()) => {
            sync_dir(dir_of(path))?;
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(e),
    }
    // `file` is dropped here, removing the temporary name.
}

/// blake3 (hex) and size in bytes of a file's contents, read in a stream.
pub fn hash_file(path: &Path) -> std::io::Result<(String, u64)> {
    let mut f = open_input(path)?;
    let mut h = blake3::Hasher::new();
    h.update_reader(&mut f)?;
    let len = f.metadata()?.len();
    Ok((h.finalize().to_hex().to_string(), len))
}

/// An exclusive lock on a directory (its `.lock` file, `File::try_lock`), released when
/// dropped or when the process dies.
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

impl DirLock {
    /// Takes the lock of `dir`; `Ok(None)` when another process holds it.
    pub fn try_take(dir: &Path) -> std::io::Result<Option<DirLock>> {
        let path = dir.join(".lock");
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)?;
        match file.try_lock() {
            Ok(()) => Ok(Some(DirLock { _file: file })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("swarmtrace-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn atomic_files_appear_complete_or_not_at_all() {
        let d = tmpdir("atomic");
        let p = d.join("a.txt");
        let (f, mut h) = AtomicFile::create(&p).unwrap();
        h.write_all(b"hello").unwrap();
        assert!(!p.exists(), "nothing under the final name before commit");
        let tmp = f.temp_path().to_path_buf();
        let n = tmp.file_name().unwrap().to_string_lossy().into_owned();
        assert!(n.starts_with(".a.txt.") && n.ends_with(".partial"), "{n}");
        drop(h);
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"hello");
        assert!(!tmp.exists());
        // Dropped uncommitted: removed, the old file untouched.
        let (f, mut h) = AtomicFile::create(&p).unwrap();
        h.write_all(b"other").unwrap();
        drop((f, h));
        assert_eq!(names(&d), ["a.txt"]);
        assert_eq!(std::fs::read(&p).unwrap(), b"hello");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn two_writers_of_one_path_never_share_a_temporary_file() {
        let d = tmpdir("two");
        let p = d.join("x.bin");
        let (a, mut ha) = AtomicFile::create(&p).unwrap();
        let (b, mut hb) = AtomicFile::create(&p).unwrap();
        assert_ne!(a.temp_path(), b.temp_path());
        ha.write_all(&[1; 1000]).unwrap();
        hb.write_all(&[2; 500]).unwrap();
        drop((ha, hb));
        a.commit().unwrap();
        b.commit().unwrap();
        assert_eq!(
            std::fs::read(&p).unwrap(),
            vec![2; 500],
            "the last rename wins whole"
        );
        assert_eq!(names(&d), ["x.bin"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn long_names_fit_and_create_new_keeps_the_first() {
        let d = tmpdir("long");
        let long = "é".repeat(127); // 254 bytes
        let p = d.join(&long);
        write_atomic(&p, b"1").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"1");
        let q = d.join("once.json");
        assert!(create_new(&q, b"first").unwrap());
        assert!(!create_new(&q, b"second").unwrap());
        assert_eq!(std::fs::read(&q).unwrap(), b"first");
        assert_eq!(names(&d).len(), 2, "{:?}", names(&d));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn hashes_and_locks() {
        let d = tmpdir("hash");
        let p = d.join("h");
        std::fs::write(&p, b"abc").unwrap();
        let (hex, len) = hash_file(&p).unwrap();
        assert_eq!(hex, blake3::hash(b"abc").to_hex().to_string());
        assert_eq!(len, 3);
        let l = DirLock::try_take(&d).unwrap();
        assert!(l.is_some());
        assert!(
            DirLock::try_take(&d).unwrap().is_none(),
            "held by the first"
        );
        drop(l);
        assert!(DirLock::try_take(&d).unwrap().is_some(), "released on drop");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
