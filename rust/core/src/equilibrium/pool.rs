//! Reuse of the O(n) buffers of the bordered KKT kernels within a curve.
//!
//! Every Newton step, tangent and stability test of a long chain allocates a few vectors of
//! `n` values (link projections, pivots, solutions) and frees them at once: at `n = 10^5`
//! that is tens of megabytes a curve point, which the system allocator maps and unmaps (a
//! page fault per 4 KB each time). Inside a [`Scope`] (one per curve) large buffers that die
//! are kept on this thread and handed out again; the outermost scope's end frees them. Outside
//! a scope nothing is kept. Buffers below [`MIN_LEN`] values go straight to the allocator.

use std::cell::RefCell;

use crate::alloc;
use crate::error::Result;

/// Buffers shorter than this (values) are not kept.
pub(crate) const MIN_LEN: usize = 4096;

/// Most bytes kept on one thread.
const MAX_BYTES: usize = 512 << 20;

#[derive(Default)]
struct Pool {
    depth: usize,
    free: Vec<Vec<f64>>,
    bytes: usize,
}

thread_local! {
    static POOL: RefCell<Pool> = RefCell::new(Pool::default());
}

/// While alive, buffers given back on this thread are kept for reuse.
pub(crate) struct Scope(());

/// Opens a scope (nested scopes share the outermost one's buffers).
pub(crate) fn scope() -> Scope {
    POOL.with(|p| p.borrow_mut().depth += 1);
    Scope(())
}

impl Drop for Scope {
    fn drop(&mut self) {
        POOL.with(|p| {
            let mut p = p.borrow_mut();
            p.depth -= 1;
            if p.depth == 0 {
                p.free = Vec::new();
                p.bytes = 0;
            }
        });
    }
}

/// An empty buffer with room for `n` values (`what` and `n` name an allocation that fails):
/// a kept one where there is one, else a new one ([`alloc::try_with_capacity`]).
pub(crate) fn take(what: &'static str, n: usize) -> Result<Vec<f64>> {
    if n >= MIN_LEN {
        let kept = POOL.with(|p| {
            let mut p = p.borrow_mut();
            let at = p.free.iter().position(|v| v.capacity() >= n)?;
            let v = p.free.swap_remove(at);
            p.bytes -= 8 * v.capacity();
            Some(v)
        });
        if let Some(mut v) = kept {
            v.clear();
            return Ok(v);
        }
    }
    alloc::try_with_capacity(what, n, n)
}

/// Gives a buffer back: kept inside a scope (if large and there is room), else freed.
pub(crate) fn give(v: Vec<f64>) {
    if v.capacity() < MIN_LEN {
        return;
    }
    POOL.with(|p| {
        let mut p = p.borrow_mut();
        let bytes = 8 * v.capacity();
        if p.depth > 0 && p.bytes + bytes <= MAX_BYTES {
            p.bytes += bytes;
            p.free.push(v);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_are_reused_inside_a_scope_only() {
        let v = take("a test buffer", 5000).unwrap();
        let at = v.as_ptr();
        give(v);
        // outside a scope: freed, nothing kept
        POOL.with(|p| assert!(p.borrow().free.is_empty()));
        {
            let _s = scope();
            let mut v = take("a test buffer", 5000).unwrap();
            v.extend([1.0, 2.0]);
            let at = v.as_ptr();
            give(v);
            let w = take("a test buffer", 4500).unwrap();
            assert_eq!(w.as_ptr(), at);
            assert!(w.is_empty() && w.capacity() >= 4500);
            give(w);
            // too small to keep
            give(Vec::with_capacity(10));
            POOL.with(|p| assert_eq!(p.borrow().free.len(), 1));
        }
        POOL.with(|p| assert!(p.borrow().free.is_empty() && p.borrow().bytes == 0));
        let _ = at;
    }
}
