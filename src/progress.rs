//! Progress of long runs, reported to a sink the caller gives (ripgrep's `Sink` pattern):
//! the command line draws indicatif bars, the Python binding calls a callback, tests and
//! library users pass [`Silent`]. The library itself never draws or prints.

/// Receives the phases and steps of a run. Every method has a do-nothing default.
/// Implementations must be cheap and thread-safe: `advance` is called from workers.
pub trait Progress: Sync {
    /// A new phase (e.g. "assembly", "solve", "gather", "mc") of `total` steps of `unit`.
    fn begin(&self, _phase: &str, _total: u64, _unit: &str) {}
    /// `n` more steps of the current phase are done.
    fn advance(&self, _n: u64) {}
    /// A short status of the current phase, e.g. the solver's residual.
    fn status(&self, _msg: &str) {}
    /// The current phase is over.
    fn end(&self) {}
    /// Whether the caller asks the run to stop; long loops check it between blocks and
    /// then return [`crate::Error::Cancelled`].
    fn cancelled(&self) -> bool {
        false
    }
}

/// A sink that ignores everything.
pub struct Silent;

impl Progress for Silent {}

/// `Err(Cancelled)` when the sink asks the run to stop.
pub fn check_cancelled(p: &dyn Progress) -> crate::error::Result<()> {
    if p.cancelled() {
        Err(crate::error::Error::Cancelled)
    } else {
        Ok(())
    }
}

/// Forwards only [`Progress::cancelled`] of another sink: a run nested in a longer one
/// (e.g. the coarse solve behind the error columns) stays cancellable without drawing
/// phases of its own.
pub struct CancelOnly<'a>(pub &'a dyn Progress);

impl Progress for CancelOnly<'_> {
    fn cancelled(&self) -> bool {
        self.0.cancelled()
    }
}
