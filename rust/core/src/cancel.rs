//! Cooperative cancellation of long computations.
//!
//! A [`Token`] is a shared flag. The caller that may want to stop a computation (the Python
//! binding, on Ctrl-C) creates one, installs it on the computing thread with [`scope`], and
//! sets it with [`Token::cancel`]. Long loops in the core call [`check`] every so often (every
//! Newton step, every curve point, every few thousand rows) and return
//! [`Error::Interrupted`] once the flag is set, so the work stops within a fraction of a
//! second and leaves no state behind. Without an installed token [`check`] never fails, so
//! the core used from Rust behaves as if there were no cancellation at all.
//!
//! The token lives in a thread-local: work that fans out to a thread pool reads it with
//! [`current`] before the fan-out and installs it in each task with [`scope`].

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::error::{Error, Result};

/// A cancellation flag shared between the thread that computes and the one that may cancel.
#[derive(Debug, Clone, Default)]
pub struct Token(Arc<AtomicBool>);

impl Token {
    /// A new, unset token.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every computation that watches this token to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`Token::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// `Err(Error::Interrupted)` once the token is cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Interrupted)
        } else {
            Ok(())
        }
    }
}

thread_local! {
    static CURRENT: RefCell<Option<Token>> = const { RefCell::new(None) };
}

/// Runs `f` with `token` installed as this thread's cancellation token (restoring the
/// previous one afterwards, also when `f` unwinds).
pub fn scope<R>(token: &Token, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Token>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let prev = self.0.take();
            CURRENT.with(|c| *c.borrow_mut() = prev);
        }
    }
    let prev = CURRENT.with(|c| c.borrow_mut().replace(token.clone()));
    let _restore = Restore(prev);
    f()
}

/// This thread's token, if one is installed (to hand to the tasks of a thread pool).
pub fn current() -> Option<Token> {
    CURRENT.with(|c| c.borrow().clone())
}

/// `Err(Error::Interrupted)` when this thread's token is cancelled; `Ok(())` otherwise and
/// when no token is installed. Cheap (a thread-local read and a relaxed load): call it once
/// per step of any loop whose total work may exceed a few milliseconds.
pub fn check() -> Result<()> {
    CURRENT.with(|c| match c.borrow().as_ref() {
        Some(t) => t.check(),
        None => Ok(()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_follows_the_installed_token() {
        assert!(check().is_ok());
        let t = Token::new();
        scope(&t, || {
            assert!(check().is_ok());
            t.cancel();
            assert_eq!(check(), Err(Error::Interrupted));
        });
        assert!(check().is_ok(), "the token is uninstalled after the scope");
    }
}
