//! The shipped policies, compiled into the extension (`build.rs` embeds
//! `configs/pretrained/*.safetensors`), and exported policy files, for Python.

use std::path::Path;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use tamp::options::learned::load_policy_bytes;
use tamp_learners::Mlp;

use crate::value_error;

mod shipped {
    include!(concat!(env!("OUT_DIR"), "/pretrained.rs"));
}

/// The embedded policy `stem`'s file bytes.
fn pretrained_bytes(stem: &str) -> Option<&'static [u8]> {
    shipped::PRETRAINED
        .iter()
        .find(|(s, _)| *s == stem)
        .map(|(_, b)| *b)
}

pub(crate) fn embedded_policy(stem: &str, out_dim: usize) -> anyhow::Result<Mlp> {
    let bytes = pretrained_bytes(stem).ok_or_else(|| anyhow::anyhow!("no shipped policy `{stem}`"))?;
    load_policy_bytes(
        bytes,
        Path::new(&format!("<shipped>/{stem}.safetensors")),
        out_dim,
    )
}

/// The stems of the policies compiled into this extension (`configs/pretrained`).
#[pyfunction]
pub(crate) fn pretrained() -> Vec<&'static str> {
    shipped::PRETRAINED.iter().map(|(s, _)| *s).collect()
}

/// A policy's layers and metadata: `(weights, biases, output, scale, offset)`, weights
/// `[out, in]` float32 per layer, output "tanh" or "identity". `name` is a shipped stem or a
/// path to an exported `.safetensors` file.
#[allow(clippy::type_complexity)]
#[pyfunction]
pub(crate) fn policy<'py>(
    py: Python<'py>,
    name: &str,
) -> PyResult<(
    Vec<Bound<'py, PyAny>>,
    Vec<Bound<'py, PyArray1<f32>>>,
    &'static str,
    Vec<f32>,
    Vec<f32>,
)> {
    let mlp = match pretrained_bytes(name) {
        Some(bytes) => {
            Mlp::from_safetensors_bytes(bytes, Path::new(&format!("<shipped>/{name}.safetensors")))
        }
        None if Path::new(name).is_file() => Mlp::from_safetensors(name),
        None => {
            return Err(value_error(format!(
                "no policy `{name}`: neither a shipped one ({}) nor a file",
                pretrained().join(", ")
            )));
        }
    }
    .map_err(value_error)?;
    let mut weights = Vec::new();
    let mut biases = Vec::new();
    for l in &mlp.layers {
        let w = PyArray1::from_slice(py, &l.weight).reshape([l.out_dim, l.in_dim])?;
        weights.push(w.into_any());
        biases.push(PyArray1::from_slice(py, &l.bias));
    }
    let output = match mlp.output {
        tamp_learners::OutputActivation::Tanh => "tanh",
        tamp_learners::OutputActivation::Identity => "identity",
    };
    Ok((
        weights,
        biases,
        output,
        mlp.out_scale.clone(),
        mlp.out_offset.clone(),
    ))
}

/// The Rust forward pass of policy `name` over `x [B, in]` (the reference the numpy forward is
/// checked against).
#[pyfunction]
pub(crate) fn policy_forward<'py>(
    py: Python<'py>,
    name: &str,
    x: PyReadonlyArray2<'py, f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let mlp = match pretrained_bytes(name) {
        Some(bytes) => Mlp::from_safetensors_bytes(bytes, Path::new(name)),
        None => Mlp::from_safetensors(name),
    }
    .map_err(value_error)?;
    let x = x.as_array();
    if x.ncols() != mlp.in_dim() {
        return Err(value_error(format!(
            "x has {} columns, the policy takes {}",
            x.ncols(),
            mlp.in_dim()
        )));
    }
    let (b, o) = (x.nrows(), mlp.out_dim());
    let mut out = vec![0.0f32; b * o];
    let mut row = vec![0.0f32; mlp.in_dim()];
    for (i, r) in x.rows().into_iter().enumerate() {
        row.iter_mut().zip(r.iter()).for_each(|(d, s)| *d = *s);
        mlp.forward(&row, &mut out[i * o..(i + 1) * o]);
    }
    PyArray1::from_vec(py, out).reshape([b, o])
}
