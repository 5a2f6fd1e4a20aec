//! Running an experiment on a Slurm cluster: `swarmtrace slurm` writes (and with
//! `--submit`, submits) a job array with one task per (task, treatment, run) of a pipeline,
//! each a `swarmtrace run PIPELINE --out DIR --only …` into the shared experiment
//! directory, and a dependent (`afterok`) job that runs `swarmtrace run` over the whole
//! pipeline again (every run is current, so it only rewrites the experiment manifest, the
//! authoritative one) and writes the report.
//!
//! ```text
//! DIR/slurm/array.sbatch     the job array; index K runs entry K of its RUNS table
//! DIR/slurm/report.sbatch    the dependent job
//! DIR/slurm/logs/%A_%a.out   one log per array task (%A job id, %a index)
//! DIR/slurm/logs/report_%j.out
//! ```
//!
//! The experiment directory is opened (created, with `experiment.json` and
//! `pipeline.toml`) before anything is submitted, so the array tasks only ever find an
//! experiment directory of their pipeline. A failed task is resubmitted alone with
//! `sbatch --array=K DIR/slurm/array.sbatch`; it resumes where it stopped.
//!
//! A pipeline with external measures (`docs/external-measures.md`) has relative paths in
//! it: its commands and `files` resolve in the directory `swarmtrace` runs in. Its jobs run
//! in the directory `swarmtrace slurm` ran in ([`JobEnv`]), as a local `run` there would,
//! and each program named without a path is looked up on `PATH` when the scripts are
//! written: the directory it was found in is put first on the jobs' `PATH`, so they start
//! the same program (a virtual environment's `python3`, say) whatever shell submits them.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::experiment::{ExperimentError, open_experiment, runs};
use crate::pipeline::Pipeline;
use crate::trace::created_by;

/// Errors of writing and submitting the Slurm jobs.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// An option is out of range or malformed.
    #[error("{0}")]
    Option(String),
    /// A path cannot be written into a script.
    #[error("{what} {path}: {problem}")]
    Path {
        /// Which path (`pipeline file`, `experiment directory`, …).
        what: &'static str,
        /// The path.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// Path at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// `sbatch` failed or printed something unexpected.
    #[error("{0}")]
    Sbatch(String),
    /// An external measure's program cannot be found, so no job could start it.
    #[error(
        "treatment {treatment}: external measure program `{program}`: {problem}; the Slurm jobs could not start it"
    )]
    Program {
        /// The treatment.
        treatment: String,
        /// The program, as its `command` names it.
        program: String,
        /// What is wrong.
        problem: String,
    },
    /// Opening the experiment directory failed.
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
}

type Result<T, E = SlurmError> = std::result::Result<T, E>;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SlurmError + '_ {
    move |source| SlurmError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Resource requests of the generated jobs.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// Partition, if any.
    pub partition: Option<String>,
    /// Time limit, if any.
    pub time: Option<String>,
    /// CPUs per task (≥ 1).
    pub cpus: u32,
}

impl SlurmOptions {
    fn check(&self) -> Result<()> {
        if self.cpus == 0 {
            return Err(SlurmError::Option("--cpus must be at least 1".into()));
        }
        if let Some(p) = &self.partition
            && (p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_-.,".contains(c)))
        {
            return Err(SlurmError::Option(format!(
                "--partition `{p}`: expected a Slurm partition name (letters, digits, _ - . ,)"
            )));
        }
        if let Some(t) = &self.time
            && (t.is_empty()
                || !t.chars().next().is_some_and(|c| c.is_ascii_digit())
                || !t
                    .chars()
                    .all(|c| c.is_ascii_digit() || c == ':' || c == '-'))
        {
            return Err(SlurmError::Option(format!(
                "--time `{t}`: expected a Slurm time limit such as HH:MM:SS or D-HH:MM:SS"
            )));
        }
        Ok(())
    }

    fn directives(&self) -> String {
        let mut s = format!(
            "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task={}\n",
            self.cpus
        );
        if let Some(p) = &self.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(t) = &self.time {
            s += &format!("#SBATCH --time={t}\n");
        }
        s
    }
}

/// What [`write_scripts`] wrote.
#[derive(Clone, Debug)]
pub struct Scripts {
    /// `DIR/slurm/array.sbatch`.
    pub array: PathBuf,
    /// `DIR/slurm/report.sbatch`.
    pub report: PathBuf,
    /// The `--only` filter of each array index, in index order.
    pub tasks: Vec<String>,
}

/// Quotes `s` for a POSIX shell (single quotes).
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `path` made absolute (and free of `.`/`..` and symlinks), as text for a script.
fn absolute(path: &Path, what: &'static str) -> Result<String> {
    let bad = |path: &Path, problem: String| SlurmError::Path {
        what,
        path: path.to_path_buf(),
        problem,
    };
    let abs =
        std::fs::canonicalize(path).map_err(|e| bad(path, format!("cannot be resolved: {e}")))?;
    let s = abs
        .to_str()
        .ok_or_else(|| bad(&abs, "not valid UTF-8".into()))?
        .to_string();
    if s.chars()
        .any(|c| c.is_whitespace() || c.is_control() || c == '%')
    {
        return Err(bad(
            &abs,
            "contains whitespace or `%`, which Slurm's #SBATCH lines cannot hold; use another path"
                .into(),
        ));
    }
    Ok(s)
}

/// Where the jobs run and what they find on `PATH`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobEnv {
    /// The jobs' working directory, absolute: the directory `swarmtrace slurm` runs in when
    /// the pipeline has external measures (their relative paths resolve there); `None`
    /// otherwise, for the experiment directory.
    pub workdir: Option<String>,
    /// Directories put first on the jobs' `PATH`, in order: where each external program
    /// named without a path was found.
    pub path_dirs: Vec<String>,
    /// Each external program once, with the first treatment that runs it and where it was
    /// found (the file, for the scripts' comments).
    pub programs: Vec<(String, String, String)>,
}

/// The executable file `program` (named without a `/`) in the first directory of `path`
/// (a `PATH` value) that holds one, as `execvp` finds it.
fn find_on_path(program: &str, path: &std::ffi::OsStr) -> Option<PathBuf> {
    std::env::split_paths(path)
        .map(|d| {
            if d.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                d
            }
        })
        .map(|d| d.join(program))
        .find(|f| is_executable(f))
}

/// Whether `f` is a file that may be executed.
fn is_executable(f: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(f).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The jobs' environment for `p`: for a pipeline with external measures, the current
/// directory and, for each program named without a path, the directory of `PATH` it is
/// found in now; a program found nowhere (or, named by a path, not an executable file
/// relative to the current directory) is an error.
pub fn job_env(p: &Pipeline) -> Result<JobEnv> {
    let externals: Vec<(&str, &str)> = p
        .treatments
        .iter()
        .filter_map(|t| {
            Some((
                t.name.as_str(),
                t.external.as_ref()?.command.first()?.as_str(),
            ))
        })
        .collect();
    if externals.is_empty() {
        return Ok(JobEnv {
            workdir: None,
            path_dirs: Vec::new(),
            programs: Vec::new(),
        });
    }
    let cwd = std::env::current_dir().map_err(io_err(Path::new(".")))?;
    let workdir = absolute(
        &cwd,
        "working directory (where the external measures' paths resolve)",
    )?;
    let path = std::env::var_os("PATH").unwrap_or_default();
    let (mut path_dirs, mut programs) = (Vec::new(), Vec::<(String, String, String)>::new());
    for (treatment, program) in externals {
        if programs.iter().any(|(p, _, _)| p == program) {
            continue;
        }
        let missing = |problem: String| SlurmError::Program {
            treatment: treatment.to_string(),
            program: program.to_string(),
            problem,
        };
        let found = if program.contains('/') {
            let f = cwd.join(program);
            if !is_executable(&f) {
                return Err(missing(format!(
                    "{} is not an executable file",
                    f.display()
                )));
            }
            f
        } else {
            let f = find_on_path(program, &path).ok_or_else(|| {
                missing(format!(
                    "not found on PATH ({}); put it on PATH, or give its path in `command`",
                    path.to_string_lossy()
                ))
            })?;
            let d = absolute(f.parent().unwrap_or(Path::new(".")), "PATH directory")?;
            if !path_dirs.contains(&d) {
                path_dirs.push(d.clone());
            }
            Path::new(&d).join(program)
        };
        programs.push((
            program.to_string(),
            treatment.to_string(),
            found.to_string_lossy().into_owned(),
        ));
    }
    Ok(JobEnv {
        workdir: Some(workdir),
        path_dirs,
        programs,
    })
}

impl JobEnv {
    /// Header comment lines about the working directory and the programs.
    fn comment(&self) -> String {
        let Some(workdir) = &self.workdir else {
            return String::new();
        };
        let mut s = format!(
            "# External measures: their commands and files resolve in the directory `swarmtrace\n\
             # slurm` ran in, the jobs' working directory (every node must see it too):\n\
             #   {workdir}\n\
             # Their programs, as found then (a directory of PATH comes first on the jobs' PATH):\n"
        );
        for (program, treatment, found) in &self.programs {
            s += &format!("#   {program} (treatment {treatment}): {found}\n");
        }
        s
    }

    /// The script lines that enter the working directory `workdir`, put the programs'
    /// directories first on `PATH`, and stop (exit 2) when a program is not found there.
    /// `script` names the script in the message.
    fn setup(&self, script: &str, workdir: &str) -> String {
        let mut s = format!("cd {}\n", sh_quote(workdir));
        if !self.path_dirs.is_empty() {
            let dirs: Vec<String> = self.path_dirs.iter().map(|d| sh_quote(d)).collect();
            s += &format!("export PATH={}:\"$PATH\"\n", dirs.join(":"));
        }
        for (program, treatment, _) in &self.programs {
            let msg = format!(
                "{script}: `{program}`, the program of treatment {treatment}, is not found (PATH="
            );
            s += &format!(
                "command -v {} >/dev/null || {{ echo {}\"$PATH)\" >&2; exit 2; }}\n",
                sh_quote(program),
                sh_quote(&msg)
            );
        }
        s
    }
}

/// What both scripts share.
struct Common {
    header: String,
    name: String,
    directives: String,
    cpus: u32,
    dir_abs: String,
    bin_q: String,
    pipe_q: String,
    dir_q: String,
    workdir: String,
    env: JobEnv,
}

impl Common {
    /// What both scripts have after their job name: the Slurm directives, the working
    /// directory and log `DIR/slurm/logs/LOG` of `script`, strict mode, then the jobs'
    /// setup (`cd`, PATH, each external program checked).
    fn preamble(&self, script: &str, log: &str) -> String {
        format!(
            "{directives}\
             #SBATCH --chdir={workdir}\n\
             #SBATCH --output={dir_abs}/slurm/logs/{log}\n\
             set -euo pipefail\n\
             {setup}",
            directives = self.directives,
            workdir = self.workdir,
            dir_abs = self.dir_abs,
            setup = self.env.setup(script, &self.workdir),
        )
    }
}

/// Opens (creates) the experiment directory `dir` of `p`, then writes
/// `dir/slurm/array.sbatch` and `dir/slurm/report.sbatch` running `binary`.
pub fn write_scripts(
    p: &Pipeline,
    pipeline_file: &Path,
    dir: &Path,
    binary: &Path,
    opts: &SlurmOptions,
) -> Result<Scripts> {
    opts.check()?;
    let all = runs(p);
    if all.is_empty() {
        return Err(SlurmError::Option(format!(
            "pipeline `{}` has no runs",
            p.name
        )));
    }
    let pipeline_abs = absolute(pipeline_file, "pipeline file")?;
    let bin = absolute(binary, "swarmtrace binary")?;
    // Before the experiment directory is created: a program no job could start is refused.
    let env = job_env(p)?;
    // Before anything else is written into it: the array tasks then find an experiment
    // directory of this pipeline (a directory of another pipeline is refused here).
    open_experiment(p, Path::new(&pipeline_abs), dir)?;
    let dir_abs = absolute(dir, "experiment directory")?;
    let sdir = Path::new(&dir_abs).join("slurm");
    let logs = sdir.join("logs");
    std::fs::create_dir_all(&logs).map_err(io_err(&logs))?;
    let tasks: Vec<String> = all
        .iter()
        .map(|r| {
            format!(
                "task={},treatment={},run={}",
                r.spec.task.name(),
                r.spec.treatment.name,
                r.spec.run
            )
        })
        .collect();
    let c = Common {
        header: format!(
            "# Generated by `swarmtrace slurm` ({}) for experiment `{}` (pipeline hash {}).\n\
             # Paths are absolute: DIR must be on storage that every node sees.\n{}",
            created_by(),
            p.name,
            p.hash(),
            env.comment()
        ),
        name: p.name.clone(),
        directives: opts.directives(),
        cpus: opts.cpus,
        bin_q: sh_quote(&bin),
        pipe_q: sh_quote(&pipeline_abs),
        dir_q: sh_quote(&dir_abs),
        workdir: env.workdir.clone().unwrap_or_else(|| dir_abs.clone()),
        dir_abs,
        env,
    };
    let array_path = sdir.join("array.sbatch");
    let report_path = sdir.join("report.sbatch");
    write_script(
        &array_path,
        &array_script(&c, &tasks, &array_path, &report_path),
    )?;
    write_script(&report_path, &report_script(&c))?;
    Ok(Scripts {
        array: array_path,
        report: report_path,
        tasks,
    })
}

/// The job array's script: index K runs `swarmtrace run --only RUNS[K]`.
fn array_script(c: &Common, tasks: &[String], array_path: &Path, report_path: &Path) -> String {
    let mut table = String::new();
    for (k, t) in tasks.iter().enumerate() {
        table += &format!("  {}  # {k}\n", sh_quote(t));
    }
    format!(
        "#!/bin/bash\n\
         {header}\
         # One array task per (task, treatment, run): index K runs `swarmtrace run --only RUNS[K]`.\n\
         # Resubmit failed tasks alone (they resume): sbatch --array=K[,L...] {array_q}\n\
         # then the report job again: sbatch {report_q}\n\
         #SBATCH --job-name=swarmtrace-{name}\n\
         #SBATCH --array=0-{last}\n\
         {preamble}\
         RUNS=(\n{table})\n\
         K=\"${{SLURM_ARRAY_TASK_ID:-}}\"\n\
         if ! [[ \"$K\" =~ ^[0-9]+$ ]] || [ \"$K\" -ge \"${{#RUNS[@]}}\" ]; then\n\
         \x20 echo \"array.sbatch: SLURM_ARRAY_TASK_ID '$K' is not an index 0..{last}\" >&2\n\
         \x20 exit 2\n\
         fi\n\
         export RAYON_NUM_THREADS={cpus}\n\
         echo \"swarmtrace array task $K on $(hostname): ${{RUNS[$K]}}\"\n\
         exec {bin_q} run {pipe_q} --out {dir_q} --only \"${{RUNS[$K]}}\"\n",
        header = c.header,
        array_q = sh_quote(&array_path.to_string_lossy()),
        report_q = sh_quote(&report_path.to_string_lossy()),
        name = c.name,
        last = tasks.len() - 1,
        preamble = c.preamble("array.sbatch", "%A_%a.out"),
        cpus = c.cpus,
        bin_q = c.bin_q,
        pipe_q = c.pipe_q,
        dir_q = c.dir_q,
    )
}

/// The dependent job's script: the whole pipeline again, then the report.
fn report_script(c: &Common) -> String {
    format!(
        "#!/bin/bash\n\
         {header}\
         # Runs after every array task succeeded (sbatch --dependency=afterok:ARRAY_JOB_ID).\n\
         # Every run is current, so `run` skips them all and rewrites DIR/manifest.json: this\n\
         # job's manifest is the authoritative one. Then the report, if this binary has it.\n\
         #SBATCH --job-name=swarmtrace-{name}-report\n\
         {preamble}\
         export RAYON_NUM_THREADS={cpus}\n\
         {bin_q} run {pipe_q} --out {dir_q}\n\
         help=\"$({bin_q} --help)\"\n\
         if grep -qE '^ +report( |$)' <<<\"$help\"; then\n\
         \x20 {bin_q} report {dir_q}\n\
         fi\n",
        header = c.header,
        name = c.name,
        preamble = c.preamble("report.sbatch", "report_%j.out"),
        cpus = c.cpus,
        bin_q = c.bin_q,
        pipe_q = c.pipe_q,
        dir_q = c.dir_q,
    )
}

fn write_script(path: &Path, text: &str) -> Result<()> {
    crate::experiment::write_atomic(path, text)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
            .map_err(io_err(path))?;
    }
    Ok(())
}

/// Runs `sbatch --parsable ARGS…` and returns the job id it prints.
pub fn sbatch(args: &[&str]) -> Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| {
            SlurmError::Sbatch(format!(
                "running sbatch (is Slurm installed and on PATH?): {e}"
            ))
        })?;
    if !out.status.success() {
        return Err(SlurmError::Sbatch(format!(
            "sbatch {} failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    // `--parsable` prints `JOBID` or `JOBID;CLUSTER`.
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError::Sbatch(format!(
            "sbatch {}: unexpected output `{}`",
            args.join(" "),
            text.trim()
        )));
    }
    Ok(id)
}
