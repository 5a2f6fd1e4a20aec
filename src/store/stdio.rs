//! The standard streams, written without panicking (issue 32 item 8). `println!` panics
//! when stdout is a closed pipe (`swarmtrace … | head`) or a full device; every line the
//! crate prints goes through [`out`] and [`err`] instead (the [`outln!`](crate::outln) and
//! [`errln!`](crate::errln) macros). A closed pipe ends the output quietly: the command
//! goes on with its work (nothing it writes to files is lost) and prints nothing more. Any
//! other write error on stdout is kept ([`stdout_error`]) and the binary exits 2 with it
//! once the command is done. A write error on stderr cannot be reported anywhere and is
//! dropped.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

static STDOUT_DONE: AtomicBool = AtomicBool::new(false);
static STDOUT_ERROR: Mutex<Option<String>> = Mutex::new(None);
static STDERR_DONE: AtomicBool = AtomicBool::new(false);

fn failed(e: std::io::Error) {
    STDOUT_DONE.store(true, Ordering::Relaxed);
    if e.kind() != std::io::ErrorKind::BrokenPipe
        && let Ok(mut g) = STDOUT_ERROR.lock()
    {
        g.get_or_insert_with(|| e.to_string());
    }
}

/// Writes to stdout (and flushes: a line reaches a pipe when it is printed).
pub fn out(args: std::fmt::Arguments) {
    if STDOUT_DONE.load(Ordering::Relaxed) {
        return;
    }
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_fmt(args).and_then(|()| o.flush()) {
        failed(e);
    }
}

/// Writes to stderr; an error ends stderr output quietly.
pub fn err(args: std::fmt::Arguments) {
    if STDERR_DONE.load(Ordering::Relaxed) {
        return;
    }
    if std::io::stderr().lock().write_fmt(args).is_err() {
        STDERR_DONE.store(true, Ordering::Relaxed);
    }
}

/// Flushes stdout and returns the first write error other than a closed pipe, if any.
pub fn stdout_error() -> Option<String> {
    if !STDOUT_DONE.load(Ordering::Relaxed)
        && let Err(e) = std::io::stdout().lock().flush()
    {
        failed(e);
    }
    STDOUT_ERROR.lock().ok().and_then(|g| g.clone())
}

/// `println!` that never panics ([`out`]).
#[macro_export]
macro_rules! outln {
    () => { $crate::store::stdio::out(format_args!("\n")) };
    ($($t:tt)*) => { $crate::store::stdio::out(format_args!("{}\n", format_args!($($t)*))) };
}

/// `print!` that never panics ([`out`]).
#[macro_export]
macro_rules! out {
    ($($t:tt)*) => { $crate::store::stdio::out(format_args!($($t)*)) };
}

/// `eprintln!` that never panics ([`err`]).
#[macro_export]
macro_rules! errln {
    () => { $crate::store::stdio::err(format_args!("\n")) };
    ($($t:tt)*) => { $crate::store::stdio::err(format_args!("{}\n", format_args!($($t)*))) };
}
