//! Running an external measure's program on one generation ([`ExternalRun`]): started
//! before the generation is simulated, handed each simulation's traces as they are done
//! (an Arrow IPC stream on its standard input, in population order), then waited for; its
//! standard output (an Arrow IPC stream of characterisations) read and checked
//! ([`super::check_output`]). Its standard output and error are read by threads of their
//! own from the start, so no pipe fills; a watchdog kills it when it keeps swarmtrace
//! waiting longer than `timeout_s` for a batch to be taken or, after the last, to finish.

use std::io::{Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use arrow_array::RecordBatch;
use arrow_ipc::reader::StreamReader;
use arrow_ipc::writer::StreamWriter;
use arrow_schema::SchemaRef;

use super::shared::SharedFile;
use super::{ExternalInput, ExternalMeasure, check_output};
use crate::characterise::Characterisation;
use crate::model::task::Task;

/// The lines of the program's standard error an error quotes.
const STDERR_LINES: usize = 10;

/// The most of its standard error kept (the end of it).
const STDERR_KEEP: usize = 64 * 1024;

/// The most of its standard output read, bytes (a generation's characterisations are far
/// smaller).
const STDOUT_MAX: u64 = 4 << 30;

/// Who runs the program, for its environment and for the errors.
#[derive(Clone, Debug)]
pub struct RunContext {
    /// The task.
    pub task: Task,
    /// The generation (or, for `recharacterise`, the generation of the kept traces).
    pub generation: u32,
    /// The treatment's name.
    pub treatment: String,
    /// The experiment's name.
    pub experiment: String,
    /// The run index.
    pub run: u32,
    /// Simulations per individual.
    pub sims: usize,
    /// Control steps per simulation.
    pub steps: u32,
    /// The individuals the program is handed, in order.
    pub individuals: Vec<u32>,
    /// The trace's provenance metadata (the `swarmtrace.trace` key of the stream's schema).
    pub trace_metadata: serde_json::Value,
}

/// An external program's failure: what went wrong, for treatment and generation, with the
/// last lines of its standard error.
#[derive(Debug, thiserror::Error)]
#[error(
    "treatment {treatment}, generation {generation}: external measure `{command}`: {what}{}",
    stderr_tail(stderr)
)]
pub struct ExternalError {
    /// The treatment.
    pub treatment: String,
    /// The generation.
    pub generation: u32,
    /// The command, joined by spaces.
    pub command: String,
    /// What went wrong.
    pub what: String,
    /// The end of its standard error.
    pub stderr: String,
}

/// `\n` and the last [`STDERR_LINES`] lines of `stderr`, indented, or nothing.
fn stderr_tail(stderr: &str) -> String {
    let lines: Vec<&str> = stderr.lines().collect();
    if lines.is_empty() {
        return "; it wrote nothing to stderr".into();
    }
    let from = lines.len().saturating_sub(STDERR_LINES);
    let mut s = format!("; the last {} lines of its stderr:", lines.len() - from);
    for l in &lines[from..] {
        s.push_str("\n    ");
        s.push_str(l);
    }
    s
}

/// The watchdog's view: when the wait under way began, whether it is stopped, whether it
/// killed the program.
#[derive(Default)]
struct Watch {
    since: Option<Instant>,
    stop: bool,
    killed: bool,
}

/// The program once started: its child process, the threads reading its standard output
/// and error, and its watchdog.
struct Program {
    child: Child,
    stdout: Option<JoinHandle<std::io::Result<Vec<u8>>>>,
    stderr: Option<JoinHandle<Vec<u8>>>,
    watch: Arc<(Mutex<Watch>, Condvar)>,
    watchdog: Option<JoinHandle<()>>,
}

impl Program {
    /// Starts `cmd` (its standard output and error piped, each read by a thread of its
    /// own from the start, so no pipe fills), watched for waits over `timeout`.
    fn spawn(cmd: &mut Command, timeout: Duration) -> std::io::Result<Program> {
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
        let mut out = child.stdout.take().expect("piped");
        let mut errs = child.stderr.take().expect("piped");
        let stdout = std::thread::spawn(move || {
            let mut v = Vec::new();
            (&mut out).take(STDOUT_MAX).read_to_end(&mut v)?;
            std::io::copy(&mut out, &mut std::io::sink())?;
            Ok(v)
        });
        let stderr = std::thread::spawn(move || {
            let mut keep: Vec<u8> = Vec::new();
            let mut buf = [0u8; 8192];
            while let Ok(n) = errs.read(&mut buf) {
                if n == 0 {
                    break;
                }
                keep.extend_from_slice(&buf[..n]);
                if keep.len() > 2 * STDERR_KEEP {
                    keep.drain(..keep.len() - STDERR_KEEP);
                }
            }
            keep
        });
        let watch = Arc::new((Mutex::new(Watch::default()), Condvar::new()));
        let watchdog = spawn_watchdog(watch.clone(), child.id(), timeout);
        Ok(Program {
            child,
            stdout: Some(stdout),
            stderr: Some(stderr),
            watch,
            watchdog: Some(watchdog),
        })
    }

    /// Marks the start (`Some`) or the end (`None`) of a wait the watchdog times.
    fn waiting(&self, since: Option<Instant>) {
        self.watch.0.lock().expect("watch").since = since;
    }

    /// Stops the watchdog; whether it killed the program.
    fn stop_watchdog(&mut self) -> bool {
        {
            let mut w = self.watch.0.lock().expect("watch");
            w.stop = true;
            self.watch.1.notify_all();
        }
        if let Some(h) = self.watchdog.take() {
            let _ = h.join();
        }
        self.watch.0.lock().expect("watch").killed
    }
}

impl Drop for Program {
    /// A program abandoned (an error elsewhere in the generation) is killed.
    fn drop(&mut self) {
        if self.watchdog.is_some() {
            self.stop_watchdog();
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Where the traces are written: the program's standard input, or the in-memory file it
/// is handed once they are all written.
enum Sink {
    Pipe(std::io::BufWriter<ChildStdin>),
    File(SharedFile),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::Pipe(w) => w.write(buf),
            Sink::File(f) => f.write(buf),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match self {
            Sink::Pipe(w) => w.write_all(buf),
            Sink::File(f) => f.write_all(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::Pipe(w) => w.flush(),
            Sink::File(f) => f.flush(),
        }
    }
}

/// A running external program (or, with `input = "file"`, one to be started once its
/// traces are written).
pub struct ExternalRun {
    command: String,
    treatment: String,
    generation: u32,
    individuals: Vec<u32>,
    output: super::ExternalOutput,
    timeout: Duration,
    /// The command to start, until it is started.
    pending: Option<Command>,
    program: Option<Program>,
    sink: Option<StreamWriter<Sink>>,
    /// The trace's schema, of the batches [`ExternalRun::write`] takes.
    trace_schema: SchemaRef,
    /// The columns of `full` handed over, when not all of them.
    projection: Option<Vec<usize>>,
    /// The schema of the stream the program reads.
    stream: SchemaRef,
    /// Time spent handing traces over (encoding and writing), and reading and checking
    /// the output.
    pub handover: Duration,
    /// The first failure to hand a batch over (the program closed its input).
    broken: Option<String>,
    /// The in-memory file of the traces (`input = "file"`), held until the program ends.
    traces: Option<SharedFile>,
}

impl Drop for ExternalRun {
    /// The program is killed (when it still runs) before its file returns to the pool.
    fn drop(&mut self) {
        drop(self.program.take());
        if let Some(f) = self.traces.take() {
            f.give_back();
        }
    }
}

impl ExternalRun {
    /// Starts `m`'s program for `ctx` (its files checked against their digests first);
    /// with `input = "file"`, makes its traces' file and starts it at
    /// [`ExternalRun::finish`].
    pub fn start(m: &ExternalMeasure, ctx: &RunContext) -> Result<ExternalRun, ExternalError> {
        let command = m.command.join(" ");
        let err = |what: String| ExternalError {
            treatment: ctx.treatment.clone(),
            generation: ctx.generation,
            command: command.clone(),
            what,
            stderr: String::new(),
        };
        let changed = m.changed_files();
        if !changed.is_empty() {
            return Err(err(format!(
                "its files changed since the pipeline was read (run it again to use them): {}",
                changed.join("; ")
            )));
        }
        let full = stream_schema(ctx);
        let projection = m.projection(&full).map_err(err)?;
        let schema = Arc::new(full.project(&projection).expect("indices of the schema"));
        let projection = (projection.len() < full.fields().len()).then_some(projection);
        let ranges = ranges(ctx, &schema);
        let (program, args) = m
            .command
            .split_first()
            .ok_or_else(|| err("no command".into()))?;
        let mut cmd = Command::new(program);
        cmd.args(args)
            .env("SWARMTRACE_TASK", ctx.task.name())
            .env("SWARMTRACE_GENERATION", ctx.generation.to_string())
            .env("SWARMTRACE_TREATMENT", &ctx.treatment)
            .env("SWARMTRACE_EXPERIMENT", &ctx.experiment)
            .env("SWARMTRACE_RUN", ctx.run.to_string())
            .env("SWARMTRACE_INDIVIDUALS", ctx.individuals.len().to_string())
            .env("SWARMTRACE_SIMS", ctx.sims.to_string())
            .env("SWARMTRACE_STEPS", ctx.steps.to_string())
            .env("SWARMTRACE_ROBOTS", ctx.task.robots().to_string())
            .env("SWARMTRACE_OUTPUT", m.output.name())
            .env("SWARMTRACE_INPUT", m.input.name())
            .env("SWARMTRACE_RANGES", ranges.to_string());
        let timeout = Duration::from_secs(u64::from(m.timeout_s.max(1)));
        let mut run = ExternalRun {
            command: command.clone(),
            treatment: ctx.treatment.clone(),
            generation: ctx.generation,
            individuals: ctx.individuals.clone(),
            output: m.output,
            timeout,
            pending: None,
            program: None,
            sink: None,
            trace_schema: full,
            projection,
            stream: schema,
            handover: Duration::ZERO,
            broken: None,
            traces: None,
        };
        let sink = match m.input {
            ExternalInput::Stdin => {
                cmd.stdin(Stdio::piped());
                let mut p = Program::spawn(&mut cmd, timeout)
                    .map_err(|e| err(format!("cannot start `{program}`: {e}")))?;
                let stdin = p.child.stdin.take().expect("piped");
                enlarge_pipe(&stdin);
                run.program = Some(p);
                Sink::Pipe(std::io::BufWriter::with_capacity(1 << 20, stdin))
            }
            ExternalInput::File => {
                let file = SharedFile::take()
                    .map_err(|e| err(format!("cannot make the traces' in-memory file: {e}")))?;
                cmd.stdin(Stdio::null())
                    .env("SWARMTRACE_TRACES", file.path());
                run.pending = Some(cmd);
                Sink::File(file)
            }
        };
        match StreamWriter::try_new(sink, &run.stream) {
            Ok(w) => run.sink = Some(w),
            Err(e) => run.broken = Some(format!("closed its input: {e}")),
        }
        Ok(run)
    }

    /// The schema of the batches it takes (the trace's, with the provenance metadata).
    pub fn schema(&self) -> &SchemaRef {
        &self.trace_schema
    }

    /// Hands one batch of traces over. A program that stops reading is not an error
    /// here: [`ExternalRun::finish`] reports how it ended.
    pub fn write(&mut self, batch: &RecordBatch) {
        if self.broken.is_some() {
            return;
        }
        let Some(w) = self.sink.as_mut() else {
            return;
        };
        let t = Instant::now();
        if let Some(p) = &self.program {
            p.waiting(Some(t));
        }
        let written = match &self.projection {
            None => w.write(batch),
            Some(p) => batch
                .project(p)
                .and_then(|b| RecordBatch::try_new(self.stream.clone(), b.columns().to_vec()))
                .and_then(|b| w.write(&b)),
        };
        if let Err(e) = written {
            self.broken = Some(format!("closed its input early ({e})"));
        }
        if let Some(p) = &self.program {
            p.waiting(None);
        }
        self.handover += t.elapsed();
    }

    /// [`ExternalRun::finish`], with the whole handover's seconds (writing, closing the
    /// input, reading and checking the output) in `handover`.
    pub fn finish_timed(self, handover: &mut f64) -> Result<Vec<Characterisation>, ExternalError> {
        let mut h = Duration::ZERO;
        let r = self.finish_into(&mut h);
        *handover = h.as_secs_f64();
        r
    }

    /// Closes its input (with `input = "file"`, starts it), waits for it (at most
    /// `timeout_s`), and returns its characterisations, checked, in the order of the
    /// individuals handed over.
    pub fn finish(self) -> Result<Vec<Characterisation>, ExternalError> {
        let mut h = Duration::ZERO;
        self.finish_into(&mut h)
    }

    /// Closes the sink: the stream's end written, the buffer flushed, the pipe (or the
    /// writer's handle of the file) closed.
    fn close_sink(&mut self) {
        let Some(mut w) = self.sink.take() else {
            return;
        };
        if let Some(p) = &self.program {
            p.waiting(Some(Instant::now()));
        }
        let closed = w
            .finish()
            .and_then(|_| w.into_inner())
            .map_err(|e| e.to_string())
            .and_then(|sink| match sink {
                Sink::Pipe(b) => b.into_inner().map(drop).map_err(|e| e.error().to_string()),
                Sink::File(mut f) => {
                    let sealed = f.seal().map_err(|e| e.to_string());
                    self.traces = Some(f);
                    sealed
                }
            });
        if let Err(e) = closed
            && self.broken.is_none()
        {
            self.broken = Some(format!("closed its input early ({e})"));
        }
    }

    /// [`ExternalRun::finish`], adding the handover's time to `handover`.
    fn finish_into(
        mut self,
        handover: &mut Duration,
    ) -> Result<Vec<Characterisation>, ExternalError> {
        let t = Instant::now();
        self.close_sink();
        self.handover += t.elapsed();
        let fail_now = |run: &ExternalRun, what: String| ExternalError {
            treatment: run.treatment.clone(),
            generation: run.generation,
            command: run.command.clone(),
            what,
            stderr: String::new(),
        };
        if let Some(mut cmd) = self.pending.take() {
            if let Some(b) = &self.broken {
                return Err(fail_now(&self, format!("cannot write its traces: {b}")));
            }
            let p = Program::spawn(&mut cmd, self.timeout).map_err(|e| {
                let program = cmd.get_program().to_string_lossy().into_owned();
                fail_now(&self, format!("cannot start `{program}`: {e}"))
            })?;
            self.program = Some(p);
        }
        let mut p = self.program.take().expect("started");
        // The wait for its exit is timed by the watchdog too.
        p.waiting(Some(Instant::now()));
        wait_unreaped(p.child.id());
        let killed = p.stop_watchdog();
        let status = p.child.wait();
        let stdout = p.stdout.take().expect("once").join();
        let stderr = p.stderr.take().expect("once").join().unwrap_or_default();
        drop(p);
        let stderr = String::from_utf8_lossy(&stderr).into_owned();
        let fail = |what: String| ExternalError {
            stderr: stderr.clone(),
            ..fail_now(&self, what)
        };
        if killed {
            return Err(fail(format!(
                "timed out: it kept swarmtrace waiting over timeout_s = {} s, and was killed",
                self.timeout.as_secs()
            )));
        }
        let status = status.map_err(|e| fail(format!("cannot wait for it: {e}")))?;
        if !status.success() {
            return Err(fail(match status.code() {
                Some(c) => format!("exited with status {c}"),
                None => format!("was ended by a signal ({status})"),
            }));
        }
        if let Some(b) = &self.broken {
            return Err(fail(format!("it {b}, before reading every batch")));
        }
        if !stderr.trim().is_empty() {
            return Err(fail(
                "it wrote to stderr (a measure's program writes nothing there when all is well)"
                    .into(),
            ));
        }
        let t = Instant::now();
        let bytes = match stdout {
            Ok(Ok(b)) => b,
            Ok(Err(e)) => return Err(fail(format!("cannot read its stdout: {e}"))),
            Err(_) => return Err(fail("cannot read its stdout".into())),
        };
        let batches = read_stream(&bytes).map_err(|e| {
            fail(format!(
                "its stdout ({} bytes) is not an Arrow IPC stream: {e}",
                bytes.len()
            ))
        })?;
        let chars = check_output(self.output, &batches, &self.individuals)
            .map_err(|e| fail(format!("its output: {e}")))?;
        self.handover += t.elapsed();
        *handover += self.handover;
        Ok(chars)
    }
}

/// Each column's range: the sensors' and effectors' from their field metadata, `x` and `y`
/// the arena's, `heading` [0, 2π).
fn ranges(ctx: &RunContext, schema: &SchemaRef) -> serde_json::Value {
    let arena = ctx.trace_metadata["params"]["arena_m"]
        .as_f64()
        .unwrap_or(crate::model::world::ARENA);
    let mut m = serde_json::Map::new();
    m.insert("x".into(), serde_json::json!([0.0, arena]));
    m.insert("y".into(), serde_json::json!([0.0, arena]));
    m.insert(
        "heading".into(),
        serde_json::json!([0.0, std::f64::consts::TAU]),
    );
    for f in schema.fields() {
        let md = f.metadata();
        if let (Some(lo), Some(hi)) = (md.get("min"), md.get("max"))
            && let (Ok(lo), Ok(hi)) = (lo.parse::<f64>(), hi.parse::<f64>())
        {
            m.insert(f.name().clone(), serde_json::json!([lo, hi]));
        }
    }
    serde_json::Value::Object(m)
}

/// The trace schema of `ctx`'s task with its provenance under `swarmtrace.trace`.
fn stream_schema(ctx: &RunContext) -> SchemaRef {
    let s = crate::trace::schema(ctx.task);
    let md: std::collections::HashMap<String, String> = [(
        "swarmtrace.trace".to_string(),
        ctx.trace_metadata.to_string(),
    )]
    .into_iter()
    .collect();
    Arc::new(s.with_metadata(md))
}

/// Every record batch of an Arrow IPC stream.
pub fn read_stream(bytes: &[u8]) -> Result<Vec<RecordBatch>, arrow_schema::ArrowError> {
    StreamReader::try_new(std::io::Cursor::new(bytes), None)?.collect()
}

/// A watchdog that kills process `pid` when a wait has lasted over `timeout`. It holds the
/// lock while it kills, and [`ExternalRun::finish`] reaps the child only after stopping
/// it, so the pid is still the child's.
fn spawn_watchdog(
    watch: Arc<(Mutex<Watch>, Condvar)>,
    pid: u32,
    timeout: Duration,
) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let (lock, cv) = &*watch;
        let mut w = lock.lock().expect("watch");
        loop {
            if w.stop {
                return;
            }
            let now = Instant::now();
            let wait = match w.since {
                Some(t) if now.duration_since(t) >= timeout => {
                    // SAFETY: kill(2) with the pid of our own child, not yet reaped.
                    unsafe {
                        libc::kill(pid as libc::pid_t, libc::SIGKILL);
                    }
                    w.killed = true;
                    return;
                }
                Some(t) => timeout - now.duration_since(t),
                None => Duration::from_millis(200),
            };
            w = cv.wait_timeout(w, wait).expect("watch").0;
        }
    })
}

/// Makes the pipe to the program 1 MiB (fewer switches between writer and reader); a
/// failure leaves it as it is.
fn enlarge_pipe(stdin: &ChildStdin) {
    use std::os::fd::AsRawFd;
    // SAFETY: fcntl on a pipe descriptor we own; F_SETPIPE_SZ only resizes its buffer.
    unsafe {
        libc::fcntl(stdin.as_raw_fd(), libc::F_SETPIPE_SZ, 1 << 20);
    }
}

/// Waits until process `pid` (our child) has exited, without reaping it (`WNOWAIT`), so the
/// watchdog cannot kill a pid that was reaped and reused.
fn wait_unreaped(pid: u32) {
    loop {
        // SAFETY: a zeroed siginfo_t is valid, and waitid only writes into it.
        let r = unsafe {
            let mut info: libc::siginfo_t = std::mem::zeroed();
            libc::waitid(
                libc::P_PID,
                pid as libc::id_t,
                &mut info,
                libc::WEXITED | libc::WNOWAIT,
            )
        };
        if r == 0 || std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            return;
        }
    }
}
