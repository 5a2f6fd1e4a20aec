//! The checks every writer makes on its output path before it writes anything (issue 14
//! item 2): an output is never one of the command's inputs nor inside an input directory
//! (a run or experiment), and a directory output that exists and holds anything is of the
//! command's own kind. Paths are compared after resolving them ([`resolve`]: the longest
//! existing ancestor canonicalised, links and `..` seen through) and by file identity
//! (device and inode), so a symbolic link, a hard link or `d/x/..` naming an input is seen
//! for what it is.
//!
//! Issue 32: an output never lands inside a directory another command owns (a run, an
//! experiment, a sweep, a report: a directory holding one of [`OWNER_MARKS`]), and never
//! replaces what is not a regular file. A symbolic link as the output is refused rather
//! than replaced by a new file or written through (the user names the target instead).

use std::ffi::OsString;
use std::os::unix::fs::MetadataExt;
use std::path::{Component, Path, PathBuf};

/// Why an output path is refused.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output is one of the command's inputs.
    #[error("{out}: is the input {input}; refusing to overwrite an input")]
    IsInput {
        /// The output, as given.
        out: PathBuf,
        /// The input, as given.
        input: PathBuf,
    },
    /// The output lies inside an input directory.
    #[error("{out}: lies inside the input {input}; refusing to write into an input")]
    InsideInput {
        /// The output, as given.
        out: PathBuf,
        /// The input directory, as given.
        input: PathBuf,
    },
    /// The output lies inside a directory that belongs to another command.
    #[error(
        "{out}: lies inside {kind} {owner} (it holds {mark}); refusing to write into another command's artefacts (give a path outside it)"
    )]
    Owned {
        /// The output, as given.
        out: PathBuf,
        /// The owning directory (resolved).
        owner: PathBuf,
        /// What the owner is ("a run directory", …).
        kind: &'static str,
        /// The file that marks it.
        mark: &'static str,
    },
    /// The output exists and is not a regular file (or, for a directory output, a
    /// directory).
    #[error("{out}: is {what}; refusing to replace it (give a path to a regular file)")]
    NotRegular {
        /// The output, as given.
        out: PathBuf,
        /// What it is ("a FIFO (named pipe)", "a symbolic link", …).
        what: &'static str,
    },
    /// A file output names an existing directory.
    #[error("{out}: is a directory, expected a file path")]
    IsDirectory {
        /// The output, as given.
        out: PathBuf,
    },
    /// A directory output names something that is not a directory.
    #[error("{out}: exists and is not a directory")]
    NotADirectory {
        /// The output, as given.
        out: PathBuf,
    },
    /// A directory output exists, holds something, and is not of the command's kind.
    #[error(
        "{out}: is a non-empty directory that is not {kind}; refusing to write into it (use an empty or new directory)"
    )]
    Foreign {
        /// The output, as given.
        out: PathBuf,
        /// The kind of directory the command writes.
        kind: &'static str,
    },
    /// The path has `..` after a component that does not exist, which cannot be resolved
    /// before the missing directories are made.
    #[error("{out}: `..` follows {missing}, which does not exist; give the path without it")]
    Unresolvable {
        /// The output, as given.
        out: PathBuf,
        /// The missing directory before the `..`.
        missing: PathBuf,
    },
    /// Resolving a path failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// The absolute form of `path` with every link and `..` of its existing part resolved:
/// its longest existing ancestor canonicalised, then the remaining (missing) components.
/// `.` components are dropped; `..` after a missing component is refused
/// ([`OutputError::Unresolvable`]), since where it leads depends on directories yet to be
/// made. A path that exists resolves to its canonical path.
pub fn resolve(path: &Path) -> Result<PathBuf, OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let start = if path.is_absolute() {
        PathBuf::from("/")
    } else {
        std::env::current_dir().map_err(io)?
    };
    // Walk the components while they exist (canonicalising as the system would), then
    // append the missing rest.
    let comps: Vec<Component> = path.components().collect();
    let mut base = std::fs::canonicalize(&start).map_err(io)?;
    let mut i = 0;
    while i < comps.len() {
        if comps[i] == Component::CurDir {
            i += 1;
            continue;
        }
        match std::fs::canonicalize(base.join(comps[i].as_os_str())) {
            Ok(c) => {
                base = c;
                i += 1;
            }
            Err(_) => break,
        }
    }
    let mut missing: Option<PathBuf> = None;
    for c in &comps[i..] {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                return Err(OutputError::Unresolvable {
                    out: path.to_path_buf(),
                    missing: missing.unwrap_or_else(|| base.clone()),
                });
            }
            c => {
                base.push(c.as_os_str());
                missing.get_or_insert_with(|| base.clone());
            }
        }
    }
    Ok(base)
}

/// The files that mark a directory as another command's, with what they make it: an
/// output is never written below a directory holding one ([`owner_of`]).
pub const OWNER_MARKS: &[(&str, &str)] = &[
    ("run.json", "a run directory"),
    ("experiment.json", "an experiment directory"),
    ("sweep.json", "a sweep directory"),
    ("cache.json", "a recharacterise output directory"),
    ("runs.csv", "a report directory"),
    ("sensitivity.csv", "a sensitivity report directory"),
];

/// The nearest strict ancestor of `resolved` (a path from [`resolve`]) that holds one of
/// [`OWNER_MARKS`]: the directory, what it is and its mark.
pub fn owner_of(resolved: &Path) -> Option<(PathBuf, &'static str, &'static str)> {
    resolved.ancestors().skip(1).find_map(|anc| {
        OWNER_MARKS
            .iter()
            .find(|(mark, _)| anc.join(mark).is_file())
            .map(|&(mark, kind)| (anc.to_path_buf(), kind, mark))
    })
}

/// Refuses `out` (resolved) when it lies inside a directory another command owns, unless
/// that directory's mark is one of `may_live_in`.
fn check_not_owned(out: &Path, resolved: &Path, may_live_in: &[&str]) -> Result<(), OutputError> {
    match owner_of(resolved) {
        Some((owner, kind, mark)) if !may_live_in.contains(&mark) => Err(OutputError::Owned {
            out: out.to_path_buf(),
            owner,
            kind,
            mark,
        }),
        _ => Ok(()),
    }
}

/// Device and inode of an existing path (links followed).
fn identity(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// Refuses `out` (resolved to `resolved`) when it, or any of its existing ancestors, is
/// one of `inputs` (by canonical path or device and inode). `allowed` is a resolved path
/// inside an input that the command may write anyway (e.g. an experiment's `report/`).
fn check_not_input(
    out: &Path,
    resolved: &Path,
    inputs: &[&Path],
    allowed: Option<&Path>,
) -> Result<(), OutputError> {
    for input in inputs {
        let Ok(canon) = std::fs::canonicalize(input) else {
            // A missing input is the reader's error to report, not an overlap.
            continue;
        };
        let id = identity(&canon);
        let exempt = allowed.is_some_and(|a| a == resolved && a.starts_with(&canon));
        for (depth, anc) in resolved.ancestors().enumerate() {
            let same = anc == canon || (id.is_some() && identity(anc) == id);
            if !same {
                continue;
            }
            if depth == 0 {
                return Err(OutputError::IsInput {
                    out: out.to_path_buf(),
                    input: input.to_path_buf(),
                });
            }
            if !exempt {
                return Err(OutputError::InsideInput {
                    out: out.to_path_buf(),
                    input: input.to_path_buf(),
                });
            }
        }
    }
    Ok(())
}

/// Checks a file output: not an existing directory, not one of `inputs` nor inside one,
/// not inside a directory another command owns ([`owner_of`]), and, when it exists, a
/// regular file (not a link, a FIFO, a device or a socket). Returns the resolved path
/// (for messages; writers keep writing through `out`, which names the same file).
pub fn check_output_file(out: &Path, inputs: &[&Path]) -> Result<PathBuf, OutputError> {
    check_output_file_in(out, inputs, None)
}

/// [`check_output_file`] for a command writing into a directory it owns itself (`own`,
/// e.g. `recharacterise`'s output directory): an owner that is `own` is not refused.
pub fn check_output_file_in(
    out: &Path,
    inputs: &[&Path],
    own: Option<&Path>,
) -> Result<PathBuf, OutputError> {
    let resolved = resolve(out)?;
    if let Ok(m) = std::fs::symlink_metadata(out) {
        let t = m.file_type();
        if t.is_symlink() {
            // An input named through a link is still reported as the input.
            check_not_input(out, &resolved, inputs, None)?;
        }
        if !t.is_file() && !t.is_dir() {
            return Err(OutputError::NotRegular {
                out: out.to_path_buf(),
                what: super::input::kind_of(&t),
            });
        }
    }
    if resolved.is_dir() {
        return Err(OutputError::IsDirectory {
            out: out.to_path_buf(),
        });
    }
    check_not_input(out, &resolved, inputs, None)?;
    let own = own.map(resolve).transpose()?;
    if let Some((owner, kind, mark)) = owner_of(&resolved)
        && own.as_deref() != Some(owner.as_path())
    {
        return Err(OutputError::Owned {
            out: out.to_path_buf(),
            owner,
            kind,
            mark,
        });
    }
    Ok(resolved)
}

/// Whether a directory entry's name is one of the store's own leftovers, which do not make
/// a directory non-empty: the lock (`.lock`) and temporary files (`.NAME.XXXXXX.partial`,
/// [`super::AtomicFile`]).
pub fn is_leftover(name: &str) -> bool {
    name == ".lock" || (name.starts_with('.') && name.ends_with(".partial"))
}

/// The names in a directory other than the store's leftovers ([`is_leftover`]).
pub fn entries(dir: &Path) -> Result<Vec<OsString>, OutputError> {
    let io = |source| OutputError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let name = e.map_err(io)?.file_name();
        if !is_leftover(&name.to_string_lossy()) {
            v.push(name);
        }
    }
    Ok(v)
}

/// Checks a directory output: not one of `inputs` nor inside one (but for `allowed`, a
/// path inside an input the command owns, given as the user would), not inside a
/// directory another command owns ([`owner_of`]; but for `allowed` and owners marked by
/// one of `may_live_in`), not a symbolic link, and, when it exists and holds anything but
/// the store's leftovers, of the command's own `kind` (`own`, given the directory's
/// resolved path). Returns the resolved path.
pub fn check_output_dir(
    out: &Path,
    inputs: &[&Path],
    allowed: Option<&Path>,
    may_live_in: &[&str],
    kind: &'static str,
    own: impl Fn(&Path) -> bool,
) -> Result<PathBuf, OutputError> {
    if let Ok(m) = std::fs::symlink_metadata(out)
        && !m.file_type().is_dir()
        && !m.file_type().is_symlink()
    {
        return Err(OutputError::NotADirectory {
            out: out.to_path_buf(),
        });
    }
    let resolved = resolve(out)?;
    let allowed = match allowed {
        Some(a) => Some(resolve(a)?),
        None => None,
    };
    check_not_input(out, &resolved, inputs, allowed.as_deref())?;
    if allowed.as_deref() != Some(resolved.as_path()) {
        check_not_owned(out, &resolved, may_live_in)?;
    }
    if resolved.exists() {
        if !resolved.is_dir() {
            return Err(OutputError::NotADirectory {
                out: out.to_path_buf(),
            });
        }
        if !entries(&resolved)?.is_empty() && !own(&resolved) {
            return Err(OutputError::Foreign {
                out: out.to_path_buf(),
                kind,
            });
        }
    }
    Ok(resolved)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("swarmtrace-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::canonicalize(&d).unwrap()
    }

    #[test]
    fn resolve_sees_through_links_and_dots() {
        let d = tmpdir("resolve");
        std::fs::create_dir(d.join("a")).unwrap();
        std::os::unix::fs::symlink(d.join("a"), d.join("l")).unwrap();
        assert_eq!(resolve(&d.join("l/./x/y")).unwrap(), d.join("a/x/y"));
        assert_eq!(resolve(&d.join("a/../l")).unwrap(), d.join("a"));
        assert!(matches!(
            resolve(&d.join("a/nope/..")),
            Err(OutputError::Unresolvable { .. })
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn inputs_and_their_insides_are_refused() {
        let d = tmpdir("inputs");
        let t = d.join("t.parquet");
        std::fs::write(&t, b"x").unwrap();
        std::fs::hard_link(&t, d.join("h.parquet")).unwrap();
        std::os::unix::fs::symlink(&t, d.join("s.parquet")).unwrap();
        for out in ["t.parquet", "h.parquet", "s.parquet", "./t.parquet"] {
            let e = check_output_file(&d.join(out), &[&t]).unwrap_err();
            assert!(matches!(e, OutputError::IsInput { .. }), "{out}: {e}");
        }
        assert!(check_output_file(&d.join("c.parquet"), &[&t]).is_ok());
        let run = d.join("run");
        std::fs::create_dir(&run).unwrap();
        std::fs::write(run.join("run.json"), b"{}").unwrap();
        let e = check_output_file(&run.join("gen-0000/x.parquet"), &[&run]).unwrap_err();
        assert!(matches!(e, OutputError::InsideInput { .. }), "{e}");
        let own = |p: &Path| p.join("cache.json").exists();
        let e = check_output_dir(&run, &[&run], None, &[], "k", own).unwrap_err();
        assert!(matches!(e, OutputError::IsInput { .. }), "{e}");
        let e = check_output_dir(&run.join("r"), &[&run], None, &[], "k", own).unwrap_err();
        assert!(matches!(e, OutputError::InsideInput { .. }), "{e}");
        // The one allowed path inside an input, but nothing below it.
        let rep = run.join("report");
        assert!(check_output_dir(&rep, &[&run], Some(&rep), &[], "k", own).is_ok());
        let e = check_output_dir(&rep.join("x"), &[&run], Some(&rep), &[], "k", own).unwrap_err();
        assert!(matches!(e, OutputError::InsideInput { .. }), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn non_empty_directories_of_another_kind_are_refused() {
        let d = tmpdir("kinds");
        let own = |p: &Path| p.join("run.json").exists();
        assert!(check_output_dir(&d.join("new"), &[], None, &[], "a run", own).is_ok());
        std::fs::write(d.join(".lock"), b"").unwrap();
        std::fs::write(d.join(".x.abc123.partial"), b"").unwrap();
        assert!(
            check_output_dir(&d, &[], None, &[], "a run", own).is_ok(),
            "leftovers only"
        );
        std::fs::write(d.join("notes.txt"), b"mine").unwrap();
        let e = check_output_dir(&d, &[], None, &[], "a run", own).unwrap_err();
        assert!(matches!(e, OutputError::Foreign { .. }), "{e}");
        std::fs::write(d.join("run.json"), b"{}").unwrap();
        assert!(check_output_dir(&d, &[], None, &[], "a run", own).is_ok());
        let e = check_output_dir(&d.join("notes.txt"), &[], None, &[], "a run", own).unwrap_err();
        assert!(matches!(e, OutputError::NotADirectory { .. }), "{e}");
        let e = check_output_file(&d, &[]).unwrap_err();
        assert!(matches!(e, OutputError::IsDirectory { .. }), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
