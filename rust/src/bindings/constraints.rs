//! Constraint utilisation bindings.

use numpy::{IntoPyArray, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;

use super::guard;
use super::machine::PyMachine;
use crate::constraints::{per_sample_utilisation, AxisLimits};

/// Per-sample utilisation (N, 5) = [v, a, j, i, di] of one axis response.
#[pyfunction]
fn response_utilisation<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    axis: &str,
    te: f64,
    x: PyReadonlyArray1<'py, f64>,
    i_util: PyReadonlyArray1<'py, f64>,
    di_abs: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let id = machine.inner.axis_id(axis).map_err(super::to_py_err)?;
    let lim = AxisLimits::of(&machine.inner, id);
    let (x, iu, di) = (x.as_slice()?.to_vec(), i_util.as_slice()?.to_vec(), di_abs.as_slice()?.to_vec());
    let rows = py.allow_threads(move || guard(move || per_sample_utilisation(&lim, te, &x, &iu, &di)))?;
    let n = rows.len();
    let flat: Vec<f64> = rows.into_iter().flatten().collect();
    Ok(numpy::ndarray::Array2::from_shape_vec((n, 5), flat).expect("n x 5").into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(response_utilisation, m)?)?;
    Ok(())
}
