//! The `swarmtrace` binary: a thin wrapper over [`swarmtrace::cli`].

fn main() -> std::process::ExitCode {
    swarmtrace::cli::main()
}
