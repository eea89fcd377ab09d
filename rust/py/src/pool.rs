//! The binding's rayon thread pools: reused, bounded in number and size, and rebuilt in a
//! forked child.
//!
//! Every computation that may run in parallel is run on one of these pools (never on rayon's
//! global pool), for two reasons:
//! - **fork**: a forked child has only the thread that called `fork()`; the workers of any
//!   pool built in the parent do not exist there, so a parallel call on such a pool would
//!   wait for them forever. The cache remembers the process id it was built in; in a child
//!   (a new id) it forgets the parent's pools without dropping them (dropping would signal
//!   workers that are not there) and builds fresh ones. A pool holds a few kB, so the leak is
//!   bounded by [`CACHED_POOLS`] per fork.
//! - **bounded threads**: a pool has at most [`MAX_THREADS`] workers, and the cache keeps at
//!   most [`CACHED_POOLS`] pools with at most [`MAX_THREADS`] workers in all (the most
//!   recently used pool is always kept; least recently used dropped first; a dropped pool's
//!   workers exit once idle). So the library holds at most `MAX_THREADS` idle threads, plus
//!   those of pools still busy in calls from other Python threads. `threads=None` is the
//!   pool of `std::thread::available_parallelism()` workers.
//! - **no queueing between callers**: a call takes a pool no other call is using (building
//!   another of the same size when all are busy), so concurrent calls from several Python
//!   threads run side by side.

use std::sync::{Arc, Mutex};

use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use rayon::ThreadPool;

use crate::errors::{invalid, Result};

/// Largest accepted `threads=`; larger values are an `InvalidInputError` (the results never
/// depend on the thread count, so a larger pool only costs start-up time and memory).
pub const MAX_THREADS: usize = 256;

/// Pools kept alive at once (least recently used evicted first).
pub const CACHED_POOLS: usize = 4;

struct Cache {
    pid: u32,
    /// Most recently used last.
    pools: Vec<(usize, Arc<ThreadPool>)>,
}

static CACHE: Mutex<Cache> = Mutex::new(Cache {
    pid: 0,
    pools: Vec::new(),
});

fn lock() -> std::sync::MutexGuard<'static, Cache> {
    let mut g = CACHE.lock().unwrap_or_else(|p| p.into_inner());
    let pid = std::process::id();
    if g.pid != pid {
        // First use, or a forked child: the pools of the parent have no workers here.
        std::mem::forget(std::mem::take(&mut g.pools));
        g.pid = pid;
    }
    g
}

/// Worker count of `threads=None`.
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(MAX_THREADS)
}

/// Validates a `threads=` argument (`None` or `1..=MAX_THREADS`).
pub fn check_threads(threads: Option<i64>) -> Result<Option<usize>> {
    match threads {
        None => Ok(None),
        Some(t) if (1..=MAX_THREADS as i64).contains(&t) => Ok(Some(t as usize)),
        Some(t) => Err(invalid(format!(
            "threads must be None or between 1 and {MAX_THREADS}, got {t}"
        ))),
    }
}

/// A pool of `threads` workers (`None`: [`default_threads`]) that no other call is using,
/// built on first use. Concurrent calls (Python threads, a Dask worker's tasks) get pools of
/// their own: two `threads=1` calls at once run side by side instead of queueing on one
/// worker. A pool is idle when only the cache holds it.
pub fn get(threads: Option<usize>) -> PyResult<Arc<ThreadPool>> {
    let t = threads
        .unwrap_or_else(default_threads)
        .clamp(1, MAX_THREADS);
    {
        let mut g = lock();
        if let Some(i) = g
            .pools
            .iter()
            .position(|(n, p)| *n == t && Arc::strong_count(p) == 1)
        {
            let e = g.pools.remove(i);
            let p = e.1.clone();
            g.pools.push(e);
            return Ok(p);
        }
    }
    // Built outside the lock: starting hundreds of threads takes a while.
    let p = rayon::ThreadPoolBuilder::new()
        .num_threads(t)
        .thread_name(|i| format!("chainstiff-{i}"))
        .build()
        .map_err(|e| PyOSError::new_err(format!("could not start {t} worker threads: {e}")))?;
    let p = Arc::new(p);
    let evicted = {
        let mut g = lock();
        g.pools.push((t, p.clone()));
        let mut evicted = Vec::new();
        while g.pools.len() > 1
            && (g.pools.len() > CACHED_POOLS
                || g.pools.iter().map(|(n, _)| n).sum::<usize>() > MAX_THREADS)
        {
            evicted.push(g.pools.remove(0));
        }
        evicted
    };
    drop(evicted);
    Ok(p)
}

/// Drops `pool` from the cache (its workers exit when their current job ends); the next call
/// builds a fresh one. Used when a job that cannot be cancelled is left running on it.
pub fn evict(pool: &Arc<ThreadPool>) {
    let evicted = {
        let mut g = lock();
        g.pools
            .iter()
            .position(|(_, q)| Arc::ptr_eq(q, pool))
            .map(|i| g.pools.remove(i))
    };
    drop(evicted);
}
