//! Progress of long work (simulating, generating, smoothing), counted in samples so that one bar
//! covers simulation, rendering and writing: a batch being simulated counts as the share of its
//! substeps run (or of its cloths finished, whichever is further), so the bar moves during the
//! simulation instead of jumping when a batch is written.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// Where long work stands.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Samples done, fractional while a batch is in the simulator.
    pub done: f64,
    pub total: u64,
    /// What is happening now, e.g. "substep 320/612, 41/100 cloths done".
    pub detail: String,
}

/// Receives [`Progress`] as work goes on.
pub type ProgressFn<'a> = dyn FnMut(&Progress) + 'a;

/// Where one simulated chunk stands, after each submission of substeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkProgress {
    /// Substeps run so far.
    pub substeps: u32,
    /// The most substeps this chunk can run (every cloth at its settle cap).
    pub max_substeps: u32,
    /// Cloths of the chunk that are done.
    pub done: u32,
    pub instances: u32,
}

impl ChunkProgress {
    /// Share of the chunk's work behind it, in 0..=1: the further of substeps run and cloths done.
    pub fn fraction(&self) -> f64 {
        let by_steps = self.substeps as f64 / self.max_substeps.max(1) as f64;
        let by_cloths = self.done as f64 / self.instances.max(1) as f64;
        by_steps.max(by_cloths).min(1.0)
    }

    pub fn detail(&self) -> String {
        format!("substep {}/{}, {}/{} cloths done", self.substeps, self.max_substeps, self.done, self.instances)
    }
}

/// Progress on stderr: a bar with an ETA on a terminal; elsewhere (logs, CI) a plain line every
/// 5 % or every 10 s, whichever comes first.
pub struct Reporter {
    what: &'static str,
    bar: Option<ProgressBar>,
    start: Instant,
    last_share: f64,
    last_time: f64,
    /// The furthest `done` seen: estimates of a batch in the simulator never move the bar back.
    furthest: f64,
    /// Print nothing without a terminal.
    terminal_only: bool,
}

/// Bar resolution: positions are hundredths of a sample.
const SCALE: f64 = 100.0;

impl Reporter {
    pub fn new(what: &'static str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let pb = ProgressBar::new(0);
            pb.set_style(
                ProgressStyle::with_template("{prefix} [{bar:40}] {msg} ({elapsed}, ETA {eta})")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            pb.set_prefix(what);
            pb
        });
        Self { what, bar, start: Instant::now(), last_share: -1.0, last_time: 0.0, furthest: 0.0, terminal_only: false }
    }

    /// A bar on a terminal and nothing elsewhere (for progress within a step that logs its own lines).
    pub fn terminal_only(what: &'static str) -> Self {
        Self { terminal_only: true, ..Self::new(what) }
    }

    pub fn update(&mut self, p: &Progress) {
        self.furthest = self.furthest.max(p.done);
        let done = self.furthest;
        let share = done / p.total.max(1) as f64;
        let msg = format!("{:.0}/{} samples; {}", done.floor(), p.total, p.detail);
        if let Some(pb) = &self.bar {
            pb.set_length((p.total as f64 * SCALE) as u64);
            pb.set_position((done * SCALE) as u64);
            pb.set_message(msg);
            return;
        }
        if self.terminal_only {
            return;
        }
        let t = self.start.elapsed().as_secs_f64();
        let complete = done >= p.total as f64;
        if complete || share >= self.last_share + 0.05 || t >= self.last_time + 10.0 {
            if complete && self.last_share >= 1.0 {
                return;
            }
            self.last_share = share;
            self.last_time = t;
            eprintln!("{}: {:.0}% {msg} ({t:.1} s)", self.what, 100.0 * share);
        }
    }

    /// Clears the bar (the caller prints its own summary).
    pub fn finish(&self) {
        if let Some(pb) = &self.bar {
            pb.finish_and_clear();
        }
    }

    /// Starts counting afresh (the next epoch, say).
    pub fn restart(&mut self) {
        self.furthest = 0.0;
        self.last_share = -1.0;
    }

    /// A line above the bar, or on stdout without one.
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(pb) => pb.println(line),
            None => println!("{line}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chunk_counts_the_further_of_substeps_and_cloths() {
        let p = ChunkProgress { substeps: 100, max_substeps: 400, done: 0, instances: 10 };
        assert_eq!(p.fraction(), 0.25);
        let p = ChunkProgress { done: 5, ..p };
        assert_eq!(p.fraction(), 0.5);
        let p = ChunkProgress { substeps: 500, ..p };
        assert_eq!(p.fraction(), 1.0);
    }
}
