//! `Monitor`: an LTL formula compiled to its minimal three-valued monitor, run over numpy
//! traces whose columns are named atoms.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray3};
use pyo3::prelude::*;
use tamp_engine::ltl::{LtlError, Monitor as LtlMonitor};

use crate::value_error;

/// `Monitor(formula, atoms)`: `formula` (Spot syntax) compiled to its minimal LTL3 monitor,
/// over the atoms named in `atoms` (the columns of a trace).
#[pyclass(module = "tamp._native", name = "Monitor")]
pub(crate) struct PyMonitor {
    monitor: LtlMonitor,
    /// Per monitor proposition, its column in a trace.
    columns: Vec<usize>,
    atoms: Vec<String>,
}

#[pymethods]
impl PyMonitor {
    #[new]
    fn new(formula: &str, atoms: Vec<String>) -> PyResult<PyMonitor> {
        let monitor = LtlMonitor::compile(formula).map_err(|e: LtlError| value_error(e))?;
        let mut columns = Vec::new();
        for p in monitor.propositions() {
            match atoms.iter().position(|a| a == p) {
                Some(c) => columns.push(c),
                None => {
                    return Err(value_error(format!(
                        "formula `{formula}` uses the atom `{p}`, which is not in atoms {atoms:?}"
                    )));
                }
            }
        }
        for (i, a) in atoms.iter().enumerate() {
            if atoms[..i].contains(a) {
                return Err(value_error(format!("atom `{a}` is named twice")));
            }
        }
        Ok(PyMonitor {
            monitor,
            columns,
            atoms,
        })
    }

    #[getter]
    fn formula(&self) -> &str {
        self.monitor.source()
    }

    #[getter]
    fn atoms(&self) -> Vec<String> {
        self.atoms.clone()
    }

    /// The propositions the formula uses, in its letter's bit order.
    #[getter]
    fn propositions(&self) -> Vec<String> {
        self.monitor.propositions().to_vec()
    }

    #[getter]
    fn num_states(&self) -> usize {
        self.monitor.num_states()
    }

    /// The automaton in the HOA format.
    fn to_hoa(&self) -> String {
        self.monitor.to_hoa()
    }

    /// Verdicts after each prefix of each trace: `traces [B, T, atoms]` bool ->
    /// `[B, T]` uint8 (0 accept, 1 reject, 2 undecided).
    fn verdicts_batch<'py>(
        &self,
        py: Python<'py>,
        traces: PyReadonlyArray3<'py, bool>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let t = traces.as_array();
        let (b, len, a) = t.dim();
        if a != self.atoms.len() {
            return Err(value_error(format!(
                "traces have {a} atom columns, the monitor was built over {} atoms",
                self.atoms.len()
            )));
        }
        let mut out = vec![0u8; b * len];
        for i in 0..b {
            let mut s = self.monitor.initial();
            for k in 0..len {
                let mut letter = 0u32;
                for (bit, &c) in self.columns.iter().enumerate() {
                    if t[[i, k, c]] {
                        letter |= 1 << bit;
                    }
                }
                s = self.monitor.step(s, letter);
                out[i * len + k] = self.monitor.verdict(s) as u8;
            }
        }
        let arr = PyArray1::from_vec(py, out);
        arr.reshape([b, len])
    }
}
