//! Running a core computation from Python: with the GIL released, on the binding's thread
//! pool ([`crate::pool`]) and interruptible by Ctrl-C.
//!
//! A long call runs as a job on the pool with a fresh [`cancel::Token`] installed; the calling
//! thread waits for it on a channel, and every [`POLL`] it re-attaches to the interpreter and
//! runs the pending signal handlers (`py.check_signals()`). When one raises (Ctrl-C:
//! `KeyboardInterrupt`), the token is cancelled, the core's loops return
//! `Error::Interrupted` at their next `cancel::check()` (within milliseconds) and the call
//! raises the handler's exception. The process stays usable: the job leaves no state behind.
//!
//! Some kernels cannot poll (a dense eigensolver call is one LAPACK-like routine of O(n^3)
//! work). [`owned`] jobs, whose inputs are moved into the job, are therefore *abandoned*
//! when they have not stopped [`GRACE`] after the cancel: the call raises at once and the
//! job finishes in the background, its result dropped; its pool is evicted from the cache so
//! that later calls get free workers. [`borrowed`] jobs (that read numpy arrays in place)
//! must be waited for; they are used only for batch loops that poll between rows.
//!
//! Short calls skip all this: thread hand-off and polling cost about 20 us, more than a small
//! critical force (under 1 us), so [`Work`] picks the mode from an estimate of the cost.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use chainstiff_core::cancel::{self, Token};
use pyo3::prelude::*;

use crate::pool;

/// How often a waiting call checks for signals.
pub const POLL: Duration = Duration::from_millis(20);
/// How long an interrupted [`owned`] job may take to stop before it is abandoned.
pub const GRACE: Duration = Duration::from_millis(50);

/// How a call is run, from its estimated cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Work {
    /// Under ~20 us: on the calling thread, holding the GIL (must not use rayon).
    Inline,
    /// Under ~0.5 ms: GIL released, on the pool, not interruptible.
    Short,
    /// Longer: GIL released, on the pool, interruptible.
    Long,
}

impl Work {
    /// The mode for an estimated cost of `ns` nanoseconds.
    pub fn from_cost_ns(ns: f64) -> Work {
        if ns < 2e4 {
            Work::Inline
        } else if ns < 5e5 {
            Work::Short
        } else {
            Work::Long
        }
    }
}

type Sent<R> = std::thread::Result<R>;

/// A job that watches `token` and sends its value (or its panic) on `tx`.
fn job<R>(token: &Token, f: impl FnOnce() -> R, tx: mpsc::Sender<Sent<R>>) {
    let r = catch_unwind(AssertUnwindSafe(|| cancel::scope(token, f)));
    let _ = tx.send(r);
}

/// Something the waiting thread runs, with the GIL, every [`POLL`] of a long call (a
/// progress bar's update); an error stops the call like a signal handler's.
pub type Tick<'a> = &'a mut (dyn FnMut(Python<'_>) -> PyResult<()> + Send);

/// Waits for the job's value, checking for signals (and running `tick`) every [`POLL`].
/// `Err` is the exception of a signal handler or of `tick`; the token is then cancelled.
fn wait<R>(
    rx: &Receiver<Sent<R>>,
    token: &Token,
    mut tick: Option<Tick<'_>>,
) -> Result<Sent<R>, PyErr> {
    loop {
        match rx.recv_timeout(POLL) {
            Ok(r) => return Ok(r),
            Err(RecvTimeoutError::Timeout) => {
                let polled = Python::attach(|py| {
                    py.check_signals()?;
                    match tick.as_mut() {
                        Some(t) => t(py),
                        None => Ok(()),
                    }
                });
                if let Err(e) = polled {
                    token.cancel();
                    return Err(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                // Unreachable: the job always sends (panics are caught); report rather than hang.
                return Ok(Err(Box::new(
                    "chainstiff: the worker job ended without a result",
                )));
            }
        }
    }
}

fn value<R>(r: Sent<R>) -> R {
    match r {
        Ok(v) => v,
        // A bug in the core: re-raised on the calling thread, where PyO3 turns it into a
        // PanicException.
        Err(p) => resume_unwind(p),
    }
}

/// Runs `f`, which may borrow from the caller (numpy views), on the pool of `threads`
/// workers. Interruptible for [`Work::Long`] as long as `f` polls `cancel::check()` (the
/// call waits for it to return).
pub fn borrowed<R: Send>(
    py: Python<'_>,
    work: Work,
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
) -> PyResult<R> {
    borrowed_ticking(py, work, threads, f, None)
}

/// [`borrowed`], running `tick` every [`POLL`] while a [`Work::Long`] job runs (shorter work
/// never calls it).
pub fn borrowed_ticking<R: Send>(
    py: Python<'_>,
    work: Work,
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
    tick: Option<Tick<'_>>,
) -> PyResult<R> {
    if work == Work::Inline {
        return Ok(f());
    }
    let pool = pool::get(threads)?;
    if work == Work::Short {
        return Ok(py.detach(|| pool.install(f)));
    }
    let token = Token::new();
    let out = py.detach(|| {
        let (tx, rx) = mpsc::channel();
        pool.in_place_scope(|s| {
            let token = &token;
            s.spawn(move |_| job(token, f, tx));
            wait(&rx, token, tick)
            // Leaving the scope waits for the job, which stops at its next check.
        })
    })?;
    Ok(value(out))
}

/// Runs `f`, which owns its inputs, on the pool of `threads` workers; after a signal, raises
/// within [`GRACE`] even when `f` does not poll (the job is then abandoned).
pub fn owned<R: Send + 'static>(
    py: Python<'_>,
    work: Work,
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send + 'static,
) -> PyResult<R> {
    if work != Work::Long {
        return borrowed(py, work, threads, f);
    }
    let pool = pool::get(threads)?;
    let token = Token::new();
    let (tx, rx) = mpsc::channel();
    {
        let token = token.clone();
        pool.spawn(move || job(&token, f, tx));
    }
    let out = py.detach(move || match wait(&rx, &token, None) {
        Ok(r) => Ok(r),
        Err(e) => {
            if rx.recv_timeout(GRACE).is_err() {
                // Still running (a kernel that does not poll): leave it to finish alone.
                pool::evict(&pool);
            }
            Err(e)
        }
    })?;
    Ok(value(out))
}
