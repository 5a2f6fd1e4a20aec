//! The checks every reader makes on an input before it reads it (issue 32 item 4): an input
//! that must be a file is a regular file (a FIFO, a device or a socket is refused at once,
//! never opened for a blocking read), and a text input is read only up to a bound
//! ([`TEXT_LIMIT`]), so that no file a user names can hang a command or fill its memory.

use std::fs::{File, FileType};
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The largest text input read (pipeline and setting TOML, genome and JSON metadata
/// files): 64 MiB. The largest the project writes is a run's `state.json`, a few MB for a
/// paper-scale population.
pub const TEXT_LIMIT: u64 = 64 << 20;

/// What a file type is, for messages ("a FIFO", "a directory", …).
pub fn kind_of(t: &FileType) -> &'static str {
    if t.is_file() {
        "a regular file"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_char_device() {
        "a character device"
    } else {
        "not a regular file"
    }
}

fn not_regular(t: &FileType) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("is {}, expected a regular file", kind_of(t)),
    )
}

/// Opens an input that must be a regular file (links followed). A FIFO, a device, a
/// socket or a directory is refused (`InvalidInput`, "is a FIFO (named pipe), expected a
/// regular file") without blocking: the file is opened non-blocking and checked on its
/// handle, then read as usual.
pub fn open_input(path: impl AsRef<Path>) -> std::io::Result<File> {
    let path = path.as_ref();
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    let t = f.metadata()?.file_type();
    if !t.is_file() {
        return Err(not_regular(&t));
    }
    // A regular file reads the same with or without O_NONBLOCK, but clear it anyway so the
    // handle is an ordinary one.
    // SAFETY: fcntl on a file descriptor this function owns, with integer arguments.
    unsafe {
        use std::os::fd::AsRawFd;
        let fd = f.as_raw_fd();
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
    Ok(f)
}

/// Reads a whole input of at most `limit` bytes ([`open_input`]); a longer file is refused
/// (`InvalidData`, "is N bytes, over the limit of L") before any of it is read.
pub fn read_input(path: impl AsRef<Path>, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut f = open_input(path)?;
    let len = f.metadata()?.len();
    if len > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("is {len} bytes, over the limit of {limit} bytes for this input"),
        ));
    }
    let mut v = Vec::with_capacity(len as usize);
    // `take` bounds a file that grows while it is read.
    (&mut f).take(limit.saturating_add(1)).read_to_end(&mut v)?;
    if v.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("grew over the limit of {limit} bytes for this input while it was read"),
        ));
    }
    Ok(v)
}

/// Reads a UTF-8 text input of at most [`TEXT_LIMIT`] bytes ([`read_input`]).
pub fn read_text(path: impl AsRef<Path>) -> std::io::Result<String> {
    String::from_utf8(read_input(path, TEXT_LIMIT)?).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "is not valid UTF-8 text".to_string(),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifos_and_directories_are_refused_without_blocking() {
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("f");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid C string path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        let e = open_input(&fifo).unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
        let e = read_text(d.path()).unwrap_err();
        assert!(e.to_string().contains("a directory"), "{e}");
        let f = d.path().join("t.txt");
        std::fs::write(&f, "hello").unwrap();
        assert_eq!(read_text(&f).unwrap(), "hello");
        let e = read_input(&f, 4).unwrap_err();
        assert!(e.to_string().contains("over the limit of 4"), "{e}");
        assert_eq!(
            read_input(&f, u64::MAX).unwrap(),
            b"hello",
            "no limit at all"
        );
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_text(&f).unwrap_err().to_string().contains("UTF-8"));
    }
}
