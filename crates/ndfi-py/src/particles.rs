//! `ndfi.Particles` (numpy in and out, validated as the readers validate)
//! and `ndfi.read`.

use std::path::{Path, PathBuf};

use ndfi::color::Legend;
use ndfi::particles::{ListInfo, ParticleSet, DEFAULT_RADIUS};
use ndfi::spec::{InputSpec, Options};
use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{check_exists, ndfi_error, read_error, spec_error, value_error};
use crate::options::apply_keywords;

/// A particle set: positions, radii, colours and types, validated as the
/// file readers validate theirs.
#[pyclass(module = "ndfi", name = "Particles", frozen)]
pub(crate) struct Particles {
    pub(crate) set: ParticleSet,
    /// What a colouring by type, element or value means, when read so.
    pub(crate) legend: Option<Legend>,
    /// The file it was read from (a bake records its name).
    pub(crate) source: Option<PathBuf>,
}

/// An array-like as a numpy array of `dtype` with `ndim` axes (the last of
/// a length in `last`), converting other dtypes once (numpy's `asarray`),
/// never copying one already of `dtype`.
fn checked_array<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    ndim: usize,
    last: Option<&[usize]>,
    dtype: Bound<'py, numpy::PyArrayDescr>,
) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, dtype))
        .map_err(|e| value_error(format!("{name}: not an array of numbers ({e})")))?;
    let untyped = arr.cast::<PyUntypedArray>()?;
    let shape = untyped.shape();
    let ok = untyped.ndim() == ndim && last.is_none_or(|l| l.contains(&shape[ndim - 1]));
    if !ok {
        let want = match (ndim, last) {
            (1, _) => "(N,)".to_string(),
            (_, Some(l)) => format!(
                "(N, {})",
                l.iter()
                    .map(|n| n.to_string())
                    .collect::<Vec<_>>()
                    .join(" or ")
            ),
            _ => format!("{ndim} axes"),
        };
        let got: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
        let comma = if got.len() == 1 { "," } else { "" };
        return Err(value_error(format!(
            "{name} must have shape {want}, not ({}{comma})",
            got.join(", ")
        )));
    }
    Ok(arr)
}

/// [`checked_array`] of `T`.
pub(crate) fn array_of<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    ndim: usize,
    last: Option<&[usize]>,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    let arr = checked_array(obj, name, ndim, last, numpy::dtype::<T>(obj.py()))?;
    Ok(arr.cast::<PyArrayDyn<T>>()?.readonly())
}

/// Floating-point input as given: float64 stays float64 until ndfi's own
/// f32 copy is made, so that copy is the only conversion; anything else is
/// converted to float32 by numpy first.
enum Floats<'py> {
    F32(PyReadonlyArrayDyn<'py, f32>),
    F64(PyReadonlyArrayDyn<'py, f64>),
}

impl<'py> Floats<'py> {
    fn of(
        obj: &Bound<'py, PyAny>,
        name: &str,
        ndim: usize,
        last: Option<&[usize]>,
    ) -> PyResult<Self> {
        let f64_given = obj
            .cast::<PyUntypedArray>()
            .is_ok_and(|a| a.dtype().is_equiv_to(&numpy::dtype::<f64>(obj.py())));
        Ok(if f64_given {
            Floats::F64(array_of::<f64>(obj, name, ndim, last)?)
        } else {
            Floats::F32(array_of::<f32>(obj, name, ndim, last)?)
        })
    }

    fn shape(&self) -> &[usize] {
        match self {
            Floats::F32(a) => a.shape(),
            Floats::F64(a) => a.shape(),
        }
    }

    /// Calls `f` with each row of `k` values, in C order, as f32.
    fn rows(&self, k: usize, mut f: impl FnMut(&[f32])) {
        match self {
            Floats::F32(a) => match flat(a) {
                std::borrow::Cow::Borrowed(v) => v.chunks_exact(k).for_each(f),
                std::borrow::Cow::Owned(v) => v.chunks_exact(k).for_each(f),
            },
            Floats::F64(a) => {
                let mut row = vec![0.0f32; k];
                for r in flat(a).chunks_exact(k) {
                    for (o, v) in row.iter_mut().zip(r) {
                        *o = *v as f32;
                    }
                    f(&row);
                }
            }
        }
    }

    /// The values as f32, in C order.
    fn to_vec(&self) -> Vec<f32> {
        match self {
            Floats::F32(a) => flat(a).into_owned(),
            Floats::F64(a) => flat(a).iter().map(|&v| v as f32).collect(),
        }
    }
}

/// Element symbols (any sequence of str) as 1-based types and their
/// labels, in order of first appearance.
fn type_labels(symbols: &Bound<'_, PyAny>, n: usize) -> PyResult<(Vec<u32>, Vec<String>)> {
    let mut labels: Vec<String> = Vec::new();
    let mut kinds = Vec::with_capacity(n);
    let mut last: Option<(String, u32)> = None;
    for s in symbols.try_iter()? {
        let s: String = s?
            .extract()
            .map_err(|_| value_error("elements must be strings (element symbols)"))?;
        // Atoms of one element come in runs: skip the search within one.
        let k = match &last {
            Some((l, k)) if *l == s => *k,
            _ => {
                let k = match labels.iter().position(|l| *l == s) {
                    Some(i) => i as u32 + 1,
                    None => {
                        labels.push(s.clone());
                        labels.len() as u32
                    }
                };
                last = Some((s, k));
                k
            }
        };
        kinds.push(k);
    }
    if kinds.len() != n {
        return Err(value_error(format!(
            "elements has {} entries for {n} positions",
            kinds.len()
        )));
    }
    Ok((kinds, labels))
}

/// The values of `a` in C order, borrowed when C-contiguous (numpy's
/// `as_slice` also takes Fortran order, whose memory order is not ours).
pub(crate) fn flat<'a, T: Element + Copy>(
    a: &'a PyReadonlyArrayDyn<'_, T>,
) -> std::borrow::Cow<'a, [T]> {
    if a.is_c_contiguous() {
        if let Ok(s) = a.as_slice() {
            return std::borrow::Cow::Borrowed(s);
        }
    }
    std::borrow::Cow::Owned(a.as_array().iter().copied().collect())
}

/// The source named in validation messages of arrays from Python.
const FROM_NUMPY: &str = "<numpy arrays>";

impl Particles {
    fn from_set(set: ParticleSet, legend: Option<Legend>, source: Option<PathBuf>) -> Self {
        Particles {
            set,
            legend,
            source,
        }
    }
}

#[pymethods]
impl Particles {
    /// Particles from arrays: `positions` (N, 3); `radii` one number or
    /// (N,) (default 0.5); `colors` (N, 3) or (N, 4) linear RGB[A] in [0, 1]; `types`
    /// (N,) non-negative integers (LAMMPS-style atom types), or `elements`
    /// (N,) element symbols instead (their van der Waals radii then are
    /// the default radii); `values` (N,) a number per particle for
    /// `colored("intensity")`. Float64 input
    /// is converted to float32 once; float32 C-order positions are read in
    /// place. Raises ValueError for a wrong shape, a non-finite position or
    /// a radius that is not positive, with the readers' message.
    #[new]
    #[pyo3(signature = (positions, radii = None, colors = None, types = None, elements = None, values = None))]
    fn new(
        positions: &Bound<'_, PyAny>,
        radii: Option<&Bound<'_, PyAny>>,
        colors: Option<&Bound<'_, PyAny>>,
        types: Option<&Bound<'_, PyAny>>,
        elements: Option<&Bound<'_, PyAny>>,
        values: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let pos = Floats::of(positions, "positions", 2, Some(&[3]))?;
        let n = pos.shape()[0];
        let mut set = ParticleSet::new();
        set.reserve(n);
        // The one conversion: numpy's interleaved rows into ndfi's columns.
        pos.rows(3, |p| {
            set.x.push(p[0]);
            set.y.push(p[1]);
            set.z.push(p[2]);
        });
        let global = match radii.map(|r| (r, r.extract::<f32>())) {
            None => DEFAULT_RADIUS,
            Some((_, Ok(r))) => r,
            Some((radii, Err(_))) => {
                let r = Floats::of(radii, "radii", 1, None)?;
                if r.shape()[0] != n {
                    return Err(value_error(format!(
                        "radii has {} values for {n} positions",
                        r.shape()[0]
                    )));
                }
                set.radius = Some(r.to_vec());
                1.0
            }
        };
        if let Some(c) = colors {
            let c = Floats::of(c, "colors", 2, Some(&[3, 4]))?;
            let k = c.shape()[1];
            if c.shape()[0] != n {
                return Err(value_error(format!(
                    "colors has {} rows for {n} positions",
                    c.shape()[0]
                )));
            }
            let mut rgba = Vec::with_capacity(n);
            let mut bad = None;
            c.rows(k, |c| {
                if bad.is_none() {
                    if let Some(j) = c.iter().position(|x| !(0.0..=1.0).contains(x)) {
                        bad = Some((rgba.len(), j, c[j]));
                    }
                }
                rgba.push([c[0], c[1], c[2], if k == 4 { c[3] } else { 1.0 }]);
            });
            if let Some((i, j, v)) = bad {
                return Err(value_error(format!(
                    "colors[{i}, {j}] = {v} is outside [0, 1] (linear RGB[A])"
                )));
            }
            set.color = Some(rgba);
        }
        if let Some(t) = types {
            let t = array_of::<i64>(t, "types", 1, None)?;
            if t.len() != n {
                return Err(value_error(format!(
                    "types has {} values for {n} positions",
                    t.len()
                )));
            }
            let v = flat(&t);
            if let Some(i) = v.iter().position(|&t| !(0..=u32::MAX as i64).contains(&t)) {
                return Err(value_error(format!(
                    "types[{i}] = {} is not a non-negative 32-bit integer",
                    v[i]
                )));
            }
            set.kind = Some(v.iter().map(|&t| t as u32).collect());
        }
        if let Some(e) = elements {
            if set.kind.is_some() {
                return Err(value_error(
                    "give types or elements, not both (elements name the types)",
                ));
            }
            let (kinds, labels) = type_labels(e, n)?;
            set.kind = Some(kinds);
            set.kind_labels = Some(labels);
        }
        if let Some(v) = values {
            let v = Floats::of(v, "values", 1, None)?;
            if v.shape()[0] != n {
                return Err(value_error(format!(
                    "values has {} entries for {n} positions",
                    v.shape()[0]
                )));
            }
            set.intensity = Some(v.to_vec());
        }
        set.lists.push(ListInfo {
            range: 0..n,
            radius: global,
            color: None,
            description: "numpy arrays".into(),
            stated_bbox: None,
        });
        set.source.format = "numpy".into();
        set.source.frames = 1;
        if radii.is_none() {
            // As the readers do for element-labelled types.
            ndfi::particles::elements::radii_from_labels(&mut set);
        }
        set.validate(Path::new(FROM_NUMPY))
            .map_err(|e| value_error(e.to_string()))?;
        Ok(Particles::from_set(set, None, None))
    }

    fn __len__(&self) -> usize {
        self.set.len()
    }

    fn __repr__(&self) -> String {
        let s = &self.set;
        let mut extra = String::new();
        if s.color.is_some() || s.lists.iter().any(|l| l.color.is_some()) {
            extra.push_str(", colors");
        }
        if s.kind.is_some() {
            extra.push_str(", types");
        }
        let from = match &self.source {
            Some(p) => format!(" from {}", p.display()),
            None => String::new(),
        };
        format!("<ndfi.Particles: {} particles{extra}{from}>", s.len())
    }

    /// (N, 3) float32 positions (a new array).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let s = &self.set;
        let mut v = Vec::with_capacity(3 * s.len());
        for i in 0..s.len() {
            v.extend_from_slice(&[s.x[i], s.y[i], s.z[i]]);
        }
        PyArray1::from_vec(py, v).reshape([s.len(), 3])
    }

    /// (N,) float32 radii: each particle's own, or its list's.
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.set.radii().into_owned())
    }

    /// (N, 4) float32 linear RGBA, or None when the particles have no colour.
    #[getter]
    fn colors<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        let s = &self.set;
        if !s.has_colors() {
            return Ok(None);
        }
        let v: Vec<f32> = (0..s.len()).flat_map(|i| s.color_of(i)).collect();
        Ok(Some(PyArray1::from_vec(py, v).reshape([s.len(), 4])?))
    }

    /// (N,) uint32 atom types, or None when the source has none.
    #[getter]
    fn types<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<u32>>> {
        self.set
            .kind
            .as_ref()
            .map(|k| PyArray1::from_vec(py, k.clone()))
    }

    /// The sphere that frames every view: ((x, y, z), radius).
    #[getter]
    fn bounding_sphere(&self) -> ((f64, f64, f64), f64) {
        let b = self.set.bounding_sphere();
        ((b.center.x, b.center.y, b.center.z), b.radius)
    }

    /// The element or name of each type (type t at index t − 1), or None.
    #[getter]
    fn type_labels(&self) -> Option<Vec<String>> {
        self.set.kind_labels.clone()
    }

    /// These particles coloured as `ndfi --color-by BY` colours them:
    /// "type" (a palette entry per type), "element" (Jmol's colour of each
    /// type's element), "intensity" (`values` through `colormap` over
    /// `range`, default the values' own), or "file" (unchanged). A bake of
    /// the result records the legend.
    #[pyo3(signature = (by, colormap = "viridis", range = None))]
    fn colored(&self, by: &str, colormap: &str, range: Option<(f64, f64)>) -> PyResult<Particles> {
        let mut spec = InputSpec::default();
        let mut set_opt = |name: &str, value: String| -> PyResult<()> {
            spec.set(name, &value).map(drop).map_err(spec_error)
        };
        set_opt("--color-by", by.to_string())?;
        set_opt("--colormap", colormap.to_string())?;
        if let Some((lo, hi)) = range {
            set_opt("--range", format!("{lo:?},{hi:?}"))?;
        }
        let mut set = self.set.clone();
        let legend = spec
            .color
            .apply(&mut set)
            .map_err(|e| value_error(e.to_string()))?;
        Ok(Particles::from_set(set, legend, self.source.clone()))
    }

    /// Writes the particles as a one-frame MMPLD file (positions, radii and
    /// colours; MMPLD has no types), atomically.
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let set = &self.set;
        py.detach(|| ndfi::particles::mmpld::write(&path, set, &Default::default()))
            .map_err(ndfi_error)
    }
}

/// Reads a particle file as `ndfi` reads it (every format and compression
/// of the CLI). `frame` is the frame, timestep or model (0-based); the
/// keyword options are the CLI's input options: `topology`, `radius`,
/// `radius_by_type`, `color_by`, `colormap`, `range`.
#[pyfunction]
#[pyo3(signature = (path, frame = 0, **kwargs))]
pub(crate) fn read(
    py: Python<'_>,
    path: PathBuf,
    frame: usize,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Particles> {
    let mut spec = InputSpec {
        frame: Some(frame),
        ..Default::default()
    };
    apply_keywords(kwargs, &mut [&mut spec], "read")?;
    check_exists(&path)?;
    let (set, legend) = py.detach(|| spec.read(&path)).map_err(read_error)?;
    Ok(Particles::from_set(set, legend, Some(path)))
}
