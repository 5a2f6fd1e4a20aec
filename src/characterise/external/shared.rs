//! The in-memory file an external program is handed its traces in (`input = "file"`): an
//! anonymous `memfd`, mapped into swarmtrace and written by plain copies, which the
//! program maps in turn (`pyarrow.memory_map`), so the traces cross with one copy and no
//! pipe. The files are pooled: a generation's file is the next one's, its pages already
//! allocated and mapped, because allocating a page costs the kernel more than copying
//! into it (`docs/external-measures.md`, "Cost").

use std::fs::File;
use std::io::Write;
use std::os::fd::{AsRawFd, FromRawFd};
use std::sync::Mutex;

/// The files not in use, each with its pages still allocated.
static POOL: Mutex<Vec<SharedFile>> = Mutex::new(Vec::new());

/// The most of a file's capacity kept when it returns to the pool (bytes): a larger one
/// is shrunk, so an idle pool holds at most this much per file.
const POOL_KEEP: usize = 8 << 30;

/// An anonymous in-memory file, mapped, written from the start; closed on exec (the
/// program opens it by its `/proc` path while swarmtrace holds it).
pub struct SharedFile {
    file: File,
    map: *mut u8,
    /// Bytes mapped (and the file's size while it is written).
    cap: usize,
    /// Bytes written.
    len: usize,
}

// SAFETY: the mapping is owned by this value alone and is only touched through `&mut self`.
unsafe impl Send for SharedFile {}

impl SharedFile {
    /// A file from the pool, or a new one; empty, ready to be written.
    pub fn take() -> std::io::Result<SharedFile> {
        let pooled = POOL.lock().map(|mut p| p.pop()).unwrap_or(None);
        let mut f = match pooled {
            Some(f) => f,
            None => SharedFile::new()?,
        };
        f.len = 0;
        // Back to its whole capacity (it was cut to what the last program read): the
        // pages below the cut are still allocated.
        f.resize(f.cap)?;
        Ok(f)
    }

    fn new() -> std::io::Result<SharedFile> {
        let name = c"swarmtrace-traces";
        // SAFETY: a valid NUL-terminated name; the descriptor returned is ours alone.
        let fd = unsafe { libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(SharedFile {
            // SAFETY: `fd` is a freshly created descriptor nothing else owns.
            file: unsafe { File::from_raw_fd(fd) },
            map: std::ptr::null_mut(),
            cap: 0,
            len: 0,
        })
    }

    /// The path the program opens it by.
    pub fn path(&self) -> String {
        format!("/proc/{}/fd/{}", std::process::id(), self.file.as_raw_fd())
    }

    /// Bytes written.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is written.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Cuts the file to what is written (the program sees exactly the stream).
    pub fn seal(&mut self) -> std::io::Result<()> {
        self.resize(self.len)
    }

    /// Returns it to the pool (shrunk to [`POOL_KEEP`] at most).
    pub fn give_back(mut self) {
        if self.cap > POOL_KEEP && self.remap(POOL_KEEP).is_err() {
            return;
        }
        if let Ok(mut p) = POOL.lock() {
            p.push(self);
        }
    }

    /// Sets the file's size (the mapping is unchanged).
    fn resize(&self, bytes: usize) -> std::io::Result<()> {
        self.file.set_len(bytes as u64)
    }

    /// Maps `cap` bytes (the file sized to them), moving the mapping if need be.
    fn remap(&mut self, cap: usize) -> std::io::Result<()> {
        self.resize(cap)?;
        // SAFETY: `map` is null or our mapping of `self.cap` bytes of this file; the new
        // mapping covers `cap` bytes of it, which exist (the file was just sized).
        let p = unsafe {
            if self.map.is_null() {
                libc::mmap(
                    std::ptr::null_mut(),
                    cap,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    self.file.as_raw_fd(),
                    0,
                )
            } else {
                libc::mremap(self.map.cast(), self.cap, cap, libc::MREMAP_MAYMOVE)
            }
        };
        if p == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        self.map = p.cast();
        self.cap = cap;
        Ok(())
    }
}

impl Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let need = self.len + buf.len();
        if need > self.cap {
            let page = 1 << 21;
            self.remap(need.max(self.cap * 2).next_multiple_of(page))?;
        }
        // SAFETY: `len + buf.len() <= cap` bytes are mapped and the file is `cap` long;
        // `buf` cannot overlap the mapping (it is ours, not lent out).
        unsafe {
            std::ptr::copy_nonoverlapping(buf.as_ptr(), self.map.add(self.len), buf.len());
        }
        self.len = need;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for SharedFile {
    fn drop(&mut self) {
        if !self.map.is_null() {
            // SAFETY: our mapping of `cap` bytes, unmapped once.
            unsafe { libc::munmap(self.map.cast(), self.cap) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn what_is_written_is_what_the_path_reads_and_a_pooled_file_starts_empty() {
        let mut f = SharedFile::take().unwrap();
        let data: Vec<u8> = (0..5_000_000u32).map(|i| (i % 251) as u8).collect();
        f.write_all(&data[..3]).unwrap();
        f.write_all(&data[3..]).unwrap();
        f.seal().unwrap();
        let mut back = Vec::new();
        File::open(f.path())
            .unwrap()
            .read_to_end(&mut back)
            .unwrap();
        assert_eq!(back, data);
        f.give_back();
        let mut g = SharedFile::take().unwrap();
        assert!(g.is_empty());
        g.write_all(b"abc").unwrap();
        g.seal().unwrap();
        let mut back = Vec::new();
        File::open(g.path())
            .unwrap()
            .read_to_end(&mut back)
            .unwrap();
        assert_eq!(back, b"abc");
    }
}
