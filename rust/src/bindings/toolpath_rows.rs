//! Bindings of the toolpath readers' core steps: plain number records, arc sampling and the row checks.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use super::guard;
use crate::arc_rows::{arc_rows as expand, ArcBuffers, BLOCK_COLUMNS};
use crate::plain_numbers::plain_numbers as parse_plain;
use crate::toolpath_checks::check_rows;

/// The comma-separated values of `text` when all are plain numbers of at
/// most `max_abs`, else None (`plain_numbers.rs`).
#[pyfunction]
fn plain_numbers(text: &str, max_abs: f64) -> PyResult<Option<Vec<f64>>> {
    guard(|| Ok(parse_plain(text, max_abs)))
}

/// The block rows (n, 8) with each arc's end row replaced by its samples
/// (see `arc_rows.rs` for the layout); arcs (m, 17).
#[pyfunction]
fn arc_rows<'py>(
    py: Python<'py>,
    blocks: PyReadonlyArray2<'py, f64>,
    arcs: PyReadonlyArray2<'py, f64>,
    end_row: PyReadonlyArray1<'py, i64>,
    steps: PyReadonlyArray1<'py, i64>,
    cos_phi: PyReadonlyArray1<'py, f64>,
    sin_phi: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let buffers = ArcBuffers {
        blocks: blocks.as_slice()?,
        arcs: arcs.as_slice()?,
        end_row: end_row.as_slice()?,
        steps: steps.as_slice()?,
        cos_phi: cos_phi.as_slice()?,
        sin_phi: sin_phi.as_slice()?,
    };
    let rows = guard(|| expand(&buffers))?;
    let n = rows.len() / BLOCK_COLUMNS;
    Ok(numpy::ndarray::Array2::from_shape_vec((n, BLOCK_COLUMNS), rows).expect("n x 8").into_pyarray(py))
}

type Found = (Option<usize>, Option<(usize, f64)>, Option<(usize, f64)>);
type Checked<'py> = (Found, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>);

/// The readers' row checks (`toolpath_checks.rs`): (non-finite row,
/// (non-unit row, |u|), (reversal row, cos)), the normalised axes (n, 3)
/// and the duplicate mask (n).
#[pyfunction]
#[pyo3(signature = (xyz, ijk, free, unit_tolerance, duplicate_tolerance, reversal_cos=None))]
fn toolpath_checks<'py>(
    py: Python<'py>,
    xyz: PyReadonlyArray2<'py, f64>,
    ijk: PyReadonlyArray2<'py, f64>,
    free: PyReadonlyArray1<'py, bool>,
    unit_tolerance: f64,
    duplicate_tolerance: f64,
    reversal_cos: Option<f64>,
) -> PyResult<Checked<'py>> {
    let (p, u, f) = (xyz.as_slice()?, ijk.as_slice()?, free.as_slice()?);
    if xyz.shape()[1] != 3 || ijk.shape() != xyz.shape() || f.len() != xyz.shape()[0] {
        return Err(pyo3::exceptions::PyValueError::new_err("xyz and ijk need shape (n, 3) and free n values"));
    }
    let c = guard(|| Ok(check_rows(p, u, f, unit_tolerance, duplicate_tolerance, reversal_cos)))?;
    let n = c.axes.len();
    let axes = numpy::ndarray::Array2::from_shape_vec((n, 3), c.axes.as_flattened().to_vec()).expect("n x 3");
    Ok(((c.non_finite, c.non_unit, c.reversal), axes.into_pyarray(py), c.duplicate.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(plain_numbers, m)?)?;
    m.add_function(wrap_pyfunction!(arc_rows, m)?)?;
    m.add_function(wrap_pyfunction!(toolpath_checks, m)?)?;
    Ok(())
}
