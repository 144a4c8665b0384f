//! Progress, Ctrl-C and the GIL: long runs on a thread of their own.

use crate::errors::{to_py, FailureError};
use polarad::error::Error;
use polarad::progress::Progress;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

#[derive(Default)]
struct State {
    phase: String,
    total: u64,
    done: u64,
    status: String,
}

/// The sink the library reports to. Workers only touch this state; Python is called
/// by the waiting thread alone.
#[derive(Default)]
struct Watch {
    stop: AtomicBool,
    state: Mutex<State>,
}

impl Progress for Watch {
    fn begin(&self, phase: &str, total: u64, _unit: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.phase = phase.to_string();
            s.total = total;
            s.done = 0;
            s.status.clear();
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(mut s) = self.state.lock() {
            s.done += n;
        }
    }
    fn status(&self, msg: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.status = msg.to_string();
        }
    }
    fn cancelled(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// How often the waiting thread looks for Ctrl-C and calls the callback.
const POLL: Duration = Duration::from_millis(50);
const CALLBACK_EVERY: Duration = Duration::from_millis(200);

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Runs `f` without the GIL on a thread of its own, watching for Ctrl-C and calling
/// `callback(phase, done, total, status)`. A panic becomes `FailureError`; an exception
/// from the callback stops the run and is raised.
pub(crate) fn run_long<T: Send>(
    py: Python<'_>,
    callback: Option<&Py<PyAny>>,
    f: impl FnOnce(&dyn Progress) -> polarad::error::Result<T> + Send,
) -> PyResult<T> {
    let watch = Watch::default();
    let mut raised: Option<PyErr> = None;
    let outcome = py.detach(|| {
        std::thread::scope(|s| {
            let (tx, rx) = mpsc::channel();
            let w = &watch;
            s.spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(w)));
                let _ = tx.send(r);
            });
            let mut last_call: Option<Instant> = None;
            let mut last_seen = (String::new(), u64::MAX, String::new());
            let mut poll = |finished: bool, raised: &mut Option<PyErr>| {
                Python::attach(|py| {
                    if raised.is_none() && !finished {
                        if let Err(e) = py.check_signals() {
                            *raised = Some(e);
                            watch.stop.store(true, Ordering::Relaxed);
                            return;
                        }
                    }
                    let Some(cb) = callback else { return };
                    if raised.is_some() {
                        return;
                    }
                    if !finished && last_call.is_some_and(|t| t.elapsed() < CALLBACK_EVERY) {
                        return;
                    }
                    let (phase, done, total, status) = match watch.state.lock() {
                        Ok(s) => (s.phase.clone(), s.done, s.total, s.status.clone()),
                        Err(_) => return,
                    };
                    if phase.is_empty()
                        || (last_seen.0 == phase && last_seen.1 == done && last_seen.2 == status)
                    {
                        return;
                    }
                    last_call = Some(Instant::now());
                    last_seen = (phase.clone(), done, status.clone());
                    if let Err(e) = cb.call1(py, (phase, done, total, status)) {
                        *raised = Some(e);
                        watch.stop.store(true, Ordering::Relaxed);
                    }
                });
            };
            loop {
                match rx.recv_timeout(POLL) {
                    Ok(r) => {
                        poll(true, &mut raised);
                        return r;
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => poll(false, &mut raised),
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(
                            Box::new("the worker thread vanished") as Box<dyn std::any::Any + Send>
                        )
                    }
                }
            }
        })
    });
    match outcome {
        Err(p) => Err(FailureError::new_err(format!(
            "internal error (a panic in polarad): {}",
            panic_message(p)
        ))),
        Ok(Ok(v)) => match raised {
            // A Ctrl-C that came after the run finished is still the user's.
            Some(e) => Err(e),
            None => Ok(v),
        },
        Ok(Err(e)) => match (e, raised) {
            (Error::Cancelled, Some(pe)) => Err(pe),
            (e, _) => Err(to_py(py, e)),
        },
    }
}
