//! `tamp._native`: the Rust half of the Python package `tamp` (python/tamp wraps it in
//! Gymnasium's classes).
//!
//! - `Worlds`: `N` worlds of one environment stepped together, its outputs in buffers that
//!   never move, which Python reads as numpy views without copies (`views`);
//! - `Monitor`: an LTL formula compiled to its three-valued monitor;
//! - the shipped policies, compiled into the extension (`pretrained`, `policy`).
//!
//! Errors cross as `ValueError` (the caller's input) or `RuntimeError`; nothing here panics on
//! input, and the GIL is released while worlds step.

mod monitor;
mod policies;
mod worlds;

use std::path::PathBuf;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use tamp_engine::{FEATURES, Predicate, ScenarioSet};

pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub(crate) fn runtime_error(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(format!("{e:#}"))
}

/// The scenario names of the embedded scenario set (or of the file `scenarios`).
#[pyfunction]
#[pyo3(signature = (scenarios=None))]
fn scenario_names(scenarios: Option<PathBuf>) -> PyResult<Vec<(String, String)>> {
    let set = match &scenarios {
        Some(p) => ScenarioSet::from_file(p).map_err(value_error)?,
        None => ScenarioSet::default(),
    };
    Ok(set
        .scenarios
        .iter()
        .map(|(n, s)| (n.clone(), s.description.clone()))
        .collect())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<worlds::Worlds>()?;
    m.add_class::<monitor::PyMonitor>()?;
    m.add_function(wrap_pyfunction!(policies::pretrained, m)?)?;
    m.add_function(wrap_pyfunction!(policies::policy, m)?)?;
    m.add_function(wrap_pyfunction!(policies::policy_forward, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_names, m)?)?;
    m.add("FEATURES", FEATURES)?;
    m.add("FEATURE_NAMES", tamp_engine::features::names())?;
    m.add(
        "PREDICATES",
        Predicate::ALL.iter().map(|p| p.name()).collect::<Vec<_>>(),
    )?;
    m.add(
        "OPTIONS",
        tamp::options::learned::all_specs()
            .iter()
            .map(|s| s.name())
            .collect::<Vec<_>>(),
    )?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
