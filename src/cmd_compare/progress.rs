//! Progress on stderr: a bar on a terminal, otherwise a line every few
//! seconds (logs and pipes see long runs advance too, issue 22 item 15).

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

pub struct Progress {
    bar: Option<ProgressBar>,
    every: f64,
    start: Instant,
    last: Option<Instant>,
}

impl Progress {
    /// `every`: seconds between lines when stderr is not a terminal.
    pub fn new(every: f64) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(1000);
            if let Ok(style) = ProgressStyle::with_template("{msg:>34} [{bar:40}] {percent:>3}% {elapsed_precise} (eta {eta})") {
                b.set_style(style.progress_chars("=> "));
            }
            b
        });
        Progress { bar, every, start: Instant::now(), last: None }
    }

    fn due(&mut self) -> bool {
        let now = Instant::now();
        let due = self.last.map_or(true, |l| now.duration_since(l).as_secs_f64() >= self.every);
        if due {
            self.last = Some(now);
        }
        due
    }

    /// A new phase or job (printed when a line is due, so that a long job
    /// follows a line saying what it is).
    pub fn note(&mut self, msg: &str) {
        match &self.bar {
            Some(b) => b.set_message(msg.to_string()),
            None => {
                if self.due() {
                    eprintln!("impactobs compare: {} ({:.0} s elapsed)", msg, self.start.elapsed().as_secs_f64());
                }
            }
        }
    }

    /// Fraction of the simulated time done.
    pub fn fraction(&mut self, f: f64, duration: f64) {
        match &self.bar {
            Some(b) => b.set_position((1000.0 * f) as u64),
            None => {
                if self.due() {
                    eprintln!(
                        "impactobs compare: truth and observers {:.0} % ({:.1} of {} s simulated, {:.0} s elapsed)",
                        100.0 * f,
                        f * duration,
                        duration,
                        self.start.elapsed().as_secs_f64()
                    );
                }
            }
        }
    }

    pub fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
