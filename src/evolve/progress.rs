//! Progress of a run on the console: a bar on a terminal, one plain line per generation
//! otherwise.

use std::io::IsTerminal;
use std::time::Instant;

use super::{GenerationSummary, Progress};
use crate::evolve::spec::RunSpec;

/// Progress on stderr: a bar on a terminal, one plain line per generation otherwise.
pub struct ConsoleProgress {
    bar: Option<indicatif::ProgressBar>,
    start: Instant,
    done: u32,
    best: f64,
}

impl ConsoleProgress {
    /// Progress for a run of `total` generations, `done` of them already complete.
    pub fn new(spec: &RunSpec, done: u32) -> Self {
        let total = spec.generations as u64;
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] gen {pos}/{len} {msg} (eta {eta})",
                )
                .expect("template")
                .progress_chars("=> "),
            );
            b.set_prefix(format!(
                "{} {} run {}",
                spec.task, spec.treatment.name, spec.run
            ));
            b.set_position(done as u64);
            b
        });
        ConsoleProgress {
            bar,
            start: Instant::now(),
            done: 0,
            best: f64::NEG_INFINITY,
        }
    }
}

impl Progress for ConsoleProgress {
    fn generation(&mut self, spec: &RunSpec, s: &GenerationSummary) {
        self.done += 1;
        self.best = self.best.max(s.post_fitness);
        let left = spec.generations.saturating_sub(s.generation + 1);
        let eta = self.start.elapsed().as_secs_f64() / self.done as f64 * left as f64;
        let msg = format!(
            "best fitness {:.4} post {:.4} (best so far {:.4}) archive {} species {}",
            s.best_fitness, s.post_fitness, self.best, s.archive, s.species
        );
        match &self.bar {
            Some(b) => {
                b.set_message(msg);
                b.set_position(s.generation as u64 + 1);
            }
            None => eprintln!(
                "{} {} run {}: gen {}/{} {msg} ({:.1} s, eta {:.0} s)",
                spec.task,
                spec.treatment.name,
                spec.run,
                s.generation + 1,
                spec.generations,
                self.start.elapsed().as_secs_f64(),
                eta
            ),
        }
    }
}

impl Drop for ConsoleProgress {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
