//! Progress of a run on the console: a bar on a terminal (alone, or under the `run`
//! command's overall bar), one plain line per generation otherwise.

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
    /// Cleared from the screen when done (a bar of a [`indicatif::MultiProgress`]).
    clear: bool,
}

impl ConsoleProgress {
    /// Progress for a run of `total` generations, `done` of them already complete.
    pub fn new(spec: &RunSpec, done: u32) -> Self {
        let bar = std::io::stderr()
            .is_terminal()
            .then(|| Self::bar(spec, done));
        ConsoleProgress {
            bar,
            start: Instant::now(),
            done: 0,
            best: f64::NEG_INFINITY,
            clear: false,
        }
    }

    /// Progress for a run as a bar of `multi` (below the bars already in it), cleared when
    /// the run is done; `None` for `multi` prints plain lines, as off a terminal.
    pub fn in_multi(spec: &RunSpec, done: u32, multi: Option<&indicatif::MultiProgress>) -> Self {
        ConsoleProgress {
            bar: multi.map(|m| m.add(Self::bar(spec, done))),
            start: Instant::now(),
            done: 0,
            best: f64::NEG_INFINITY,
            clear: true,
        }
    }

    fn bar(spec: &RunSpec, done: u32) -> indicatif::ProgressBar {
        let b = indicatif::ProgressBar::new(spec.generations as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} generations done {msg} (eta {eta})",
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
    }

    /// The best post-evaluated fitness seen so far (−∞ before the first generation).
    pub fn best_post(&self) -> f64 {
        self.best
    }
}

impl Progress for ConsoleProgress {
    fn resumed(&mut self, _spec: &RunSpec, done: u32, best_post: Option<f64>) {
        if let Some(b) = best_post {
            self.best = self.best.max(b);
        }
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
        }
    }

    fn generation(&mut self, spec: &RunSpec, s: &GenerationSummary) {
        self.done += 1;
        self.best = self.best.max(s.post_fitness);
        let left = spec.generations.saturating_sub(s.generation + 1);
        let eta = self.start.elapsed().as_secs_f64() / self.done as f64 * left as f64;
        // Under NEAT4J the compatibility threshold can fall to about 3e-17 and then
        // alternates with 0.1, so every other generation is one species per individual:
        // said where the count is printed (docs/neat4j.md has the arithmetic).
        let one_each = spec.neat.flavour == crate::evolve::neat::Flavour::Neat4j
            && s.species as u32 == spec.neat.population
            && s.species > 1;
        let msg = format!(
            "best fitness {:.4} post {:.4} (best so far {:.4}) archive {} species {}{}",
            s.best_fitness,
            s.post_fitness,
            self.best,
            s.archive,
            s.species,
            if one_each {
                " (one per individual: NEAT4J's threshold at ~0, see docs/neat4j.md)"
            } else {
                ""
            }
        );
        match &self.bar {
            Some(b) => {
                b.set_message(msg);
                b.set_position(s.generation as u64 + 1);
            }
            // Generations count from 0 (the directory's number); the count done is
            // beside it.
            None => crate::errln!(
                "{} {} run {}: gen {} ({} of {}) {msg} ({:.1} s, eta {:.0} s)",
                spec.task,
                spec.treatment.name,
                spec.run,
                s.generation,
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
            if self.clear {
                b.finish_and_clear();
            } else {
                b.finish();
            }
        }
    }
}
