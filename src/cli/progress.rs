//! Progress bars on the terminal: one indicatif bar per phase of a run, drawn only when
//! stderr is a terminal, `--quiet` is not given, and the phase has lasted over a second
//! (short runs and piped output stay clean).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polarad::progress::Progress;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Phases shorter than this never show a bar.
const SHOW_AFTER: Duration = Duration::from_secs(1);

pub struct TerminalProgress {
    enabled: bool,
    state: Mutex<Option<Phase>>,
}

struct Phase {
    bar: ProgressBar,
    started: Instant,
    shown: bool,
}

impl TerminalProgress {
    pub fn new(quiet: bool) -> Self {
        TerminalProgress {
            enabled: !quiet && std::io::stderr().is_terminal(),
            state: Mutex::new(None),
        }
    }

    fn with<F: FnOnce(&mut Phase)>(&self, f: F) {
        if !self.enabled {
            return;
        }
        if let Ok(mut g) = self.state.lock() {
            if let Some(p) = g.as_mut() {
                f(p);
                if !p.shown && p.started.elapsed() >= SHOW_AFTER {
                    p.shown = true;
                    p.bar.set_draw_target(ProgressDrawTarget::stderr());
                }
            }
        }
    }
}

impl Progress for TerminalProgress {
    fn begin(&self, phase: &str, total: u64, unit: &str) {
        if !self.enabled {
            return;
        }
        let bar = if total > 0 {
            ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden())
        } else {
            ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden())
        };
        let template = if total > 0 {
            format!("{phase:>9} {{bar:40}} {{human_pos}}/{{human_len}} {unit}  {{elapsed}} eta {{eta}}  {{msg}}")
        } else {
            format!("{phase:>9} {{spinner}} {{elapsed}}  {{msg}}")
        };
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style);
        }
        bar.enable_steady_tick(Duration::from_millis(250));
        if let Ok(mut g) = self.state.lock() {
            if let Some(old) = g.take() {
                old.bar.finish_and_clear();
            }
            *g = Some(Phase {
                bar,
                started: Instant::now(),
                shown: false,
            });
        }
    }

    fn advance(&self, n: u64) {
        self.with(|p| p.bar.inc(n));
    }

    fn status(&self, msg: &str) {
        let msg = msg.to_string();
        self.with(|p| p.bar.set_message(msg));
    }

    fn end(&self) {
        if let Ok(mut g) = self.state.lock() {
            if let Some(p) = g.take() {
                p.bar.finish_and_clear();
            }
        }
    }
}
