//! The one directory walk of the crate (issue 32 item 5): it terminates on any tree a user
//! can make. Symbolic links are followed, but each directory and each file is visited once,
//! by identity (device and inode), so a link to an ancestor, a cycle of links or two links
//! to one run cannot make a walk loop or count a file twice; the depth is bounded by
//! [`MAX_DEPTH`].

use std::collections::BTreeSet;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The deepest directory a walk enters, in levels below its root.
pub const MAX_DEPTH: usize = 64;

/// Why a walk failed.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// A directory could not be listed.
    #[error("{path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The tree is deeper than [`MAX_DEPTH`].
    #[error("{path}: lies {MAX_DEPTH} directories below {root}; refusing to walk deeper")]
    TooDeep {
        /// The walk's root.
        root: PathBuf,
        /// The directory too deep.
        path: PathBuf,
    },
}

/// Every file under `root` (links followed, each file and directory once, sorted by path)
/// for which `keep_file(path)` holds, entering each directory for which `enter(path)`
/// holds (the root is always entered). Entries that vanish or cannot be stat'ed while the
/// walk runs are skipped; a directory that cannot be listed is an error.
pub fn files(
    root: &Path,
    enter: impl Fn(&Path) -> bool,
    keep_file: impl Fn(&Path) -> bool,
) -> Result<Vec<PathBuf>, WalkError> {
    let mut seen_dirs: BTreeSet<(u64, u64)> = BTreeSet::new();
    let mut seen_files: BTreeSet<(u64, u64)> = BTreeSet::new();
    if let Ok(m) = std::fs::metadata(root) {
        seen_dirs.insert((m.dev(), m.ino()));
    }
    let mut out = Vec::new();
    let mut stack = vec![(root.to_path_buf(), 0usize)];
    while let Some((dir, depth)) = stack.pop() {
        let rd = std::fs::read_dir(&dir).map_err(|source| WalkError::Io {
            path: dir.clone(),
            source,
        })?;
        let mut entries: Vec<PathBuf> = Vec::new();
        for e in rd {
            let e = e.map_err(|source| WalkError::Io {
                path: dir.clone(),
                source,
            })?;
            entries.push(e.path());
        }
        entries.sort();
        for p in entries {
            let Ok(m) = std::fs::metadata(&p) else {
                continue; // a broken link, or gone
            };
            let id = (m.dev(), m.ino());
            if m.is_dir() {
                if !enter(&p) || !seen_dirs.insert(id) {
                    continue;
                }
                if depth + 1 > MAX_DEPTH {
                    return Err(WalkError::TooDeep {
                        root: root.to_path_buf(),
                        path: p,
                    });
                }
                stack.push((p, depth + 1));
            } else if keep_file(&p) && seen_files.insert(id) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles_links_to_ancestors_and_duplicates_are_walked_once() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        std::fs::create_dir_all(r.join("a/b")).unwrap();
        std::fs::write(r.join("a/b/x.parquet"), b"x").unwrap();
        std::os::unix::fs::symlink(r, r.join("a/b/up")).unwrap(); // to the root
        std::os::unix::fs::symlink(r.join("a"), r.join("again")).unwrap(); // a second way in
        std::os::unix::fs::symlink(r.join("a/b/x.parquet"), r.join("x2.parquet")).unwrap();
        std::os::unix::fs::symlink(r.join("nowhere"), r.join("broken")).unwrap();
        let got = files(
            r,
            |_| true,
            |p| p.extension().is_some_and(|e| e == "parquet"),
        )
        .unwrap();
        assert_eq!(got.len(), 1, "{got:?}");
        // Very deep trees end with an error naming the bound.
        let mut deep = r.join("deep");
        for _ in 0..=MAX_DEPTH {
            deep.push("d");
        }
        std::fs::create_dir_all(&deep).unwrap();
        let e = files(r, |_| true, |_| true).unwrap_err();
        assert!(matches!(e, WalkError::TooDeep { .. }), "{e}");
    }
}
