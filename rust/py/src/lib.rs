//! chainstiff-py: the thin PyO3 skin over chainstiff-core. It converts types, releases the GIL
//! for real work, runs it on fork-safe thread pools where Ctrl-C can stop it ([`run`],
//! [`pool`]) and maps core errors to Python exceptions; it computes nothing itself.

use pyo3::exceptions::PyImportError;
use pyo3::prelude::*;

mod branches;
mod buckling;
mod chain;
mod convert;
mod design;
mod equilibrium;
mod errors;
mod pool;
mod results;
mod run;
mod sweep;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Load NumPy's C API now: rust-numpy loads it lazily on the first array it touches, and
    // a signal arriving during that import made the load fail with a panic.
    let py = m.py();
    py.import("numpy")?;
    let loaded = std::panic::catch_unwind(|| {
        numpy::PyArray1::<f64>::zeros(py, 0, false);
    });
    if loaded.is_err() {
        // (a signal during this import): the import fails cleanly and can be retried
        return Err(PyImportError::new_err(
            "chainstiff: could not load NumPy's C API (interrupted?); import again",
        ));
    }
    errors::register(m)?;
    chain::register(m)?;
    buckling::register(m)?;
    equilibrium::register(m)?;
    branches::register(m)?;
    sweep::register(m)?;
    m.add("MAX_THREADS", pool::MAX_THREADS)?;
    convert::register_options(m)?;
    design::register(m)?;
    Ok(())
}
