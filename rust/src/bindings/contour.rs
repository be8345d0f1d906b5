//! Contour error: `ContourReference` (the precomputed reference, shared by the
//! per-sample metric and the batch entry point of the searches).

use std::sync::Arc;

use numpy::{
    IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::guard;
use crate::contour::{ContourOptions, ContourReference, Tool, ToolPose};
use crate::errors::OgaError;

/// A contiguous row-major copy-free view when possible, else a copy.
fn rows6<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>) -> PyResult<std::borrow::Cow<'a, [f64]>> {
    let shape = a.shape();
    if shape[1] != 6 {
        return Err(super::to_py_err(OgaError::input(
            name,
            format!("must have shape (N, 6) [x, y, z, i, j, k], got {shape:?}"),
        )));
    }
    Ok(match a.as_slice() {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => std::borrow::Cow::Owned(a.as_array().iter().copied().collect()),
    })
}

#[pyclass(name = "ContourReference", module = "oga_rs._core", frozen)]
pub struct PyContourReference {
    pub(crate) inner: Arc<ContourReference>,
}

#[pymethods]
impl PyContourReference {
    /// Precompute the reference contact points and normals of `ref_clu` (N, 6).
    #[new]
    #[pyo3(signature = (ref_clu, tool_kind, tool_big_r, tool_r, tilt_deg, yaw_deg, estimator="exact", window_back=100, window_ahead=100, min_step=1e-6, min_chord=crate::contour::DEFAULT_MIN_CHORD, max_feed_angle_deg=45.0, drop_standstill=false, flank_height=None, cutting=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        ref_clu: PyReadonlyArray2<'_, f64>,
        tool_kind: &str,
        tool_big_r: f64,
        tool_r: f64,
        tilt_deg: f64,
        yaw_deg: f64,
        estimator: &str,
        window_back: usize,
        window_ahead: usize,
        min_step: f64,
        min_chord: f64,
        max_feed_angle_deg: f64,
        drop_standstill: bool,
        flank_height: Option<f64>,
        cutting: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<Self> {
        let cutting: Option<Vec<bool>> = cutting.map(|c| c.as_array().to_vec());
        let rows = rows6("ref_clu", &ref_clu)?;
        let kind = tool_kind.to_owned();
        let est = estimator.to_owned();
        let r = py.allow_threads(|| {
            guard(|| {
                let tool = Tool::of_kind(kind.parse()?, tool_big_r, tool_r)?;
                let opts = ContourOptions {
                    estimator: est.parse()?,
                    window_back,
                    window_ahead,
                    min_step,
                    min_chord,
                    max_feed_angle_deg,
                    drop_standstill,
                    flank_height,
                };
                match cutting {
                    Some(c) => ContourReference::with_cutting(&rows, tool, tilt_deg, yaw_deg, opts, c),
                    None => ContourReference::new(&rows, tool, tilt_deg, yaw_deg, opts),
                }
            })
        })?;
        Ok(PyContourReference { inner: Arc::new(r) })
    }

    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.n_samples()
    }
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.n_vertices()
    }
    /// The estimator used: "exact" or "thesis" (exact falls back for a whole
    /// toric/flat path when its fixed point fails).
    #[getter]
    fn estimator(&self) -> &'static str {
        self.inner.estimator().as_str()
    }
    /// Reference vertices where the exact estimator fell back to (1.10).
    #[getter]
    fn n_not_converged(&self) -> usize {
        self.inner.n_not_converged()
    }

    /// Per-sample reference contact points, normals, feed vectors, tool axes
    /// and recovered tilt (deg): dict of arrays (N, 3) / (N,).
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.clone();
        let (cc, n, f, u, tilt) = py.allow_threads(move || {
            let vs = r.vertex_of_sample();
            let mut cc = Vec::with_capacity(3 * vs.len());
            let mut n = Vec::with_capacity(3 * vs.len());
            let mut f = Vec::with_capacity(3 * vs.len());
            let mut u = Vec::with_capacity(3 * vs.len());
            let mut tilt = Vec::with_capacity(vs.len());
            for &v in vs {
                let v = v as usize;
                cc.extend_from_slice(&r.cc()[v]);
                n.extend_from_slice(&r.normals()[v]);
                f.extend_from_slice(&r.feeds()[v]);
                u.extend_from_slice(&r.tool_axes()[v]);
                tilt.push(ToolPose::recovered_tilt_deg(r.normals()[v], r.tool_axes()[v]));
            }
            (cc, n, f, u, tilt)
        });
        let d = PyDict::new(py);
        let m = tilt.len();
        d.set_item("cc", cc.into_pyarray(py).reshape([m, 3])?)?;
        d.set_item("n", n.into_pyarray(py).reshape([m, 3])?)?;
        d.set_item("f", f.into_pyarray(py).reshape([m, 3])?)?;
        d.set_item("u", u.into_pyarray(py).reshape([m, 3])?)?;
        d.set_item("tilt_deg", tilt.into_pyarray(py))?;
        Ok(d)
    }

    /// Per-sample errors of the actual path `act_clu` (N, 6): dict of arrays.
    fn evaluate<'py>(&self, py: Python<'py>, act_clu: PyReadonlyArray2<'_, f64>) -> PyResult<Bound<'py, PyDict>> {
        let rows = rows6("act_clu", &act_clu)?;
        let r = self.inner.clone();
        let res = py.allow_threads(|| guard(|| r.evaluate(&rows)))?;
        let d = PyDict::new(py);
        let m = res.eps_c.len();
        let cc: Vec<f64> = res.cc.into_flattened(); // no copy: [f64; 3] rows are contiguous
        d.set_item("eps_c", res.eps_c.into_pyarray(py))?;
        d.set_item("eps_l", res.eps_l.into_pyarray(py))?;
        d.set_item("eps_u", res.eps_u.into_pyarray(py))?;
        d.set_item("e_t", res.e_t.into_pyarray(py))?;
        d.set_item("cc", cc.into_pyarray(py).reshape([m, 3])?)?;
        let seg: Vec<i64> = res.segment.iter().map(|&s| s as i64).collect();
        d.set_item("segment", seg.into_pyarray(py))?;
        if !res.eps_f.is_empty() {
            d.set_item("eps_fl", res.eps_fl.into_pyarray(py))?;
            d.set_item("eps_fh", res.eps_fh.into_pyarray(py))?;
            d.set_item("eps_f", res.eps_f.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Per actual sample (N, 6): the most a ball cutter can move its contact
    /// there, mm (distance of the actual ball centre from the reference
    /// ball-centre path near the ε_L foot point, plus the tolerance); NaN for
    /// toric and flat tools.
    fn cutter_bounds<'py>(
        &self,
        py: Python<'py>,
        act_clu: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let rows = rows6("act_clu", &act_clu)?;
        let r = self.inner.clone();
        let b = py.allow_threads(|| guard(|| r.cutter_bounds(&rows)))?;
        Ok(b.into_pyarray(py))
    }

    /// Reference samples that do not cut (set by `cutting`).
    #[getter]
    fn n_non_cutting(&self) -> usize {
        self.inner.n_non_cutting()
    }

    /// Σ ε_C² per candidate: `candidates` (M, H, 6) are actual samples
    /// S+K..S+K+H−1, `history` (K, 6) the actual samples S..S+K−1 before them
    /// (None: K = 0), S = `start_sample`. `start_segment` seeds the tracker of the
    /// fresh state at sample S (reference vertex index of the segment start).
    #[pyo3(signature = (candidates, history=None, start_segment=0, start_sample=0))]
    fn sum_sq_batch<'py>(
        &self,
        py: Python<'py>,
        candidates: PyReadonlyArray3<'_, f64>,
        history: Option<PyReadonlyArray2<'_, f64>>,
        start_segment: usize,
        start_sample: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let shape = candidates.shape().to_vec();
        if shape[2] != 6 {
            return Err(super::to_py_err(OgaError::input(
                "candidates",
                format!("must have shape (M, H, 6), got {shape:?}"),
            )));
        }
        let cands: std::borrow::Cow<'_, [f64]> = match candidates.as_slice() {
            Ok(s) => std::borrow::Cow::Borrowed(s),
            Err(_) => std::borrow::Cow::Owned(candidates.as_array().iter().copied().collect()),
        };
        let hist = match &history {
            Some(h) => Some(rows6("history", h)?),
            None => None,
        };
        let r = self.inner.clone();
        let out = py.allow_threads(|| {
            guard(|| {
                let mut st = r.initial_state_at(start_sample, start_segment);
                if let Some(h) = &hist {
                    r.advance(&mut st, h)?;
                }
                let mut out = vec![0.0; shape[0]];
                r.sum_sq_batch(&st, &cands, shape[1], &mut out)?;
                Ok(out)
            })
        })?;
        Ok(out.into_pyarray(py))
    }
}

/// Checks a tool (kind name, outer radius `big_r` and corner radius `r`,
/// mm) as the core will use it and returns the kind's canonical name.
#[pyfunction]
fn tool_kind(kind: &str, big_r: f64, r: f64) -> PyResult<&'static str> {
    let kind: crate::tool::ToolKind = kind.parse().map_err(super::to_py_err)?;
    Tool::of_kind(kind, big_r, r).map_err(super::to_py_err)?;
    Ok(kind.as_str())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyContourReference>()?;
    m.add_function(wrap_pyfunction!(tool_kind, m)?)?;
    m.add("TOOL_KINDS", crate::tool::ToolKind::NAMES)?;
    Ok(())
}
