//! chainstiff-py: the thin PyO3 skin over chainstiff-core. It converts types, releases the GIL
//! for real work and maps core errors to Python exceptions; it computes nothing itself.

use pyo3::prelude::*;

mod buckling;
mod chain;
mod convert;
mod design;
mod equilibrium;
mod errors;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    chain::register(m)?;
    buckling::register(m)?;
    equilibrium::register(m)?;
    design::register(m)?;
    Ok(())
}
