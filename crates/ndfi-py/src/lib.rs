//! The `ndfi` Python package's native module (`ndfi._ndfi`): particles from
//! and to numpy, `render`, `bake`, and imposters opened for `shade` and
//! `ndf`. Options are parsed by the CLI's own parsers in `ndfi::spec`, from
//! keyword arguments turned into the words the CLI would read, so names,
//! defaults and error messages are the CLI's.
//!
//! Long calls run with the GIL released (`Python::detach`); a bake's
//! progress callback takes it back for each view.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use ndfi::color::Legend;
use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::math::{Image, NormalMapping};
use ndfi::ndf::{
    bake_interruptible, render_imposter, Imposter as NdfImposter, LiveNdf, LiveParams, MipChoice,
    NdfError,
};
use ndfi::particles::{ListInfo, ParticleSet, DEFAULT_RADIUS};
use ndfi::raycast::{render_occluded, ColorSource, Scene, SceneAo};
use ndfi::spec::{
    parse_interp, parse_mapping, parse_mip, AoSpec, BakeSpec, InputSpec, ShadeSpec, ViewSpec,
    VolumeSpec, NORMALIZED, VALUE_OPTIONS, VIEW_OPTIONS,
};
use ndfi::volume::Volume;
use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyKeyboardInterrupt, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyString, PyTuple};

create_exception!(
    ndfi,
    Error,
    PyException,
    "A failure inside ndfi: a file that cannot be read or written, or a \
     computation the options make impossible. The message is ndfi's own."
);

fn value_error(m: impl Into<String>) -> PyErr {
    PyValueError::new_err(m.into())
}

fn ndfi_error(m: impl std::fmt::Display) -> PyErr {
    Error::new_err(m.to_string())
}

/// Bad options and invalid parameters are the caller's (`ValueError`);
/// an interrupted bake is `KeyboardInterrupt`; the rest is [`Error`].
fn ndf_error(e: NdfError) -> PyErr {
    match e {
        NdfError::Params(_) | NdfError::OutOfRange(_) => value_error(e.to_string()),
        NdfError::Interrupted => PyKeyboardInterrupt::new_err(e.to_string()),
        e => ndfi_error(e),
    }
}

/// A missing file is `FileNotFoundError`, as Python's own `open` raises.
fn check_exists(path: &Path) -> PyResult<()> {
    if path.exists() {
        Ok(())
    } else {
        Err(PyFileNotFoundError::new_err(format!(
            "{}: No such file or directory",
            path.display()
        )))
    }
}

// ---------------------------------------------------------------------------
// Keyword options as CLI words

/// One keyword argument as the CLI's words: `albedo=(1, 0.5, 0.2)` is
/// `--albedo 1,0.5,0.2`; a list of tuples repeats the option (`light=[…]`);
/// `True` is a flag; `None` and `False` leave the default.
struct Word {
    name: String,
    values: Vec<String>,
    flag: bool,
}

fn scalar_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyString>() {
        return v.extract();
    }
    // Numbers (numpy's too) in Rust's shortest round-trip form, which the
    // CLI's parsers read back to the same bits; numpy 2 scalars' repr would
    // be `np.float64(…)`.
    if let Ok(i) = v.extract::<i64>() {
        return Ok(i.to_string());
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(f.to_string());
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(p.to_string_lossy().into_owned());
    }
    Ok(v.str()?.to_string())
}

fn is_seq(v: &Bound<'_, PyAny>) -> bool {
    v.is_instance_of::<PyTuple>() || v.is_instance_of::<PyList>()
}

/// One option value: a sequence as `a,b,c`, else the scalar's text.
fn value_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if !is_seq(v) {
        return scalar_text(v);
    }
    let items = v
        .try_iter()?
        .map(|x| scalar_text(&x?))
        .collect::<PyResult<Vec<_>>>()?;
    Ok(items.join(","))
}

fn words(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<Word>> {
    let mut out = Vec::new();
    let Some(kwargs) = kwargs else {
        return Ok(out);
    };
    for (k, v) in kwargs.iter() {
        let name = format!("--{}", k.extract::<String>()?.replace('_', "-"));
        if v.is_none() {
            continue;
        }
        if v.is_instance_of::<PyBool>() {
            if v.extract::<bool>()? {
                out.push(Word {
                    name,
                    values: Vec::new(),
                    flag: true,
                });
            }
            continue;
        }
        // A list of sequences: the option once for each.
        let repeated =
            v.is_instance_of::<PyList>() && v.try_iter()?.any(|x| x.is_ok_and(|x| is_seq(&x)));
        let values = if repeated {
            v.try_iter()?
                .map(|x| value_text(&x?))
                .collect::<PyResult<Vec<_>>>()?
        } else {
            vec![value_text(&v)?]
        };
        out.push(Word {
            name,
            values,
            flag: false,
        });
    }
    Ok(out)
}

/// The shading, view and (for `render`) volume options of a call.
#[derive(Default)]
struct Options {
    shade: ShadeSpec,
    view: ViewSpec,
    volume: VolumeSpec,
}

/// Parses `kwargs` into shading, view and, where `volume`, volume options
/// (the CLI's parsers and defaults); any other name is an error naming
/// what the call takes.
fn options(kwargs: Option<&Bound<'_, PyDict>>, volume: bool, what: &str) -> PyResult<Options> {
    let mut o = Options::default();
    let takes = || option_names(volume);
    for w in words(kwargs)? {
        if w.flag {
            if w.name == NORMALIZED {
                o.shade.normalized = true;
                continue;
            }
            return Err(unknown(&w.name, what, &takes()));
        }
        for v in &w.values {
            let bad = |e: String| option_error(&w.name, v, e);
            let known = o.shade.set(&w.name, v).map_err(bad)?
                || o.view.set(&w.name, v).map_err(bad)?
                || (volume && o.volume.set(&w.name, v).map_err(bad)?);
            if !known {
                return Err(unknown(&w.name, what, &takes()));
            }
        }
    }
    Ok(o)
}

/// A parser's `--name value: why` as the keyword the caller wrote.
fn option_error(name: &str, value: &str, e: String) -> PyErr {
    let why = e
        .strip_prefix(&format!("{name} {value}: "))
        .unwrap_or(&e)
        .to_string();
    value_error(format!("{}='{value}': {why}", py_name(name)))
}

fn py_name(cli: &str) -> String {
    cli.trim_start_matches("--").replace('-', "_")
}

/// The TypeError of a keyword `name` the call `what` does not take.
fn unknown(name: &str, what: &str, takes: &[&str]) -> PyErr {
    let names: Vec<String> = takes.iter().map(|n| py_name(n)).collect();
    PyTypeError::new_err(format!(
        "{what}() got an unexpected keyword argument '{}'; its options are {}",
        py_name(name),
        names.join(", ")
    ))
}

/// The shading options with the flag.
fn shading_names() -> Vec<&'static str> {
    let mut n: Vec<&str> = VALUE_OPTIONS.to_vec();
    n.push(NORMALIZED);
    n
}

/// Every keyword option of `render` (`volume`) or `shade`.
fn option_names(volume: bool) -> Vec<&'static str> {
    let mut n = shading_names();
    n.extend(VIEW_OPTIONS);
    if volume {
        n.extend(VolumeSpec::OPTIONS);
    }
    n
}

// ---------------------------------------------------------------------------
// Particles

/// A particle set: positions, radii, colours and types, validated as the
/// file readers validate theirs.
#[pyclass(module = "ndfi", name = "Particles", frozen)]
struct Particles {
    set: ParticleSet,
    /// What a colouring by type, element or value means, when read so.
    legend: Option<Legend>,
    /// The file it was read from (a bake records its name).
    source: Option<PathBuf>,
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
fn array_of<'py, T: Element>(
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
fn flat<'a, T: Element + Copy>(a: &'a PyReadonlyArrayDyn<'_, T>) -> std::borrow::Cow<'a, [T]> {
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
            spec.set(name, &value)
                .map(drop)
                .map_err(|e| option_error(name, &value, e))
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
fn read(
    py: Python<'_>,
    path: PathBuf,
    frame: usize,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Particles> {
    let mut spec = InputSpec {
        frame: Some(frame),
        ..Default::default()
    };
    for w in words(kwargs)? {
        if w.flag {
            return Err(unknown(&w.name, "read", &InputSpec::OPTIONS));
        }
        for v in &w.values {
            let known = spec
                .set(&w.name, v)
                .map_err(|e| option_error(&w.name, v, e))?;
            if !known {
                return Err(unknown(&w.name, "read", &InputSpec::OPTIONS));
            }
        }
    }
    check_exists(&path)?;
    let (set, legend) = py.detach(|| spec.read(&path)).map_err(ndfi_error)?;
    Ok(Particles::from_set(set, legend, Some(path)))
}

// ---------------------------------------------------------------------------
// Images

fn image_array(py: Python<'_>, img: Image) -> PyResult<Bound<'_, PyAny>> {
    let (w, h) = (img.width as usize, img.height as usize);
    let flat = img.pixels.into_flattened();
    Ok(PyArray1::from_vec(py, flat).reshape([h, w, 4])?.into_any())
}

fn array_image(img: &Bound<'_, PyAny>) -> PyResult<Image> {
    let a = array_of::<f32>(img, "image", 3, Some(&[4]))?;
    let (h, w) = (a.shape()[0], a.shape()[1]);
    let v = flat(&a);
    let mut out = Image::new(w as u32, h as u32, [0.0; 4]);
    for (p, c) in out.pixels.iter_mut().zip(v.chunks_exact(4)) {
        *p = [c[0], c[1], c[2], c[3]];
    }
    Ok(out)
}

fn normal_mapping(s: &str) -> PyResult<NormalMapping> {
    // The CLI's parser ("not one of …"), in a keyword's words.
    parse_mapping(s).map_err(|e| value_error(format!("mapping '{s}' is {e}")))
}

fn in_range(name: &str, v: u32, hi: u32) -> PyResult<u32> {
    if (1..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(value_error(format!("{name} = {v} is outside 1..={hi}")))
    }
}

/// Renders `particles` as `ndfi render` does and returns the linear float32
/// RGBA image, shape (height, width, 4), exposure applied (what the CLI
/// writes to an .exr).
///
/// `method`: "direct" (sphere glyphs, `spp`×`spp` samples a pixel, default
/// 1), "ndf" (the live NDF of exactly this camera, `bins`×`bins` normal
/// bins, default `spp` 4), "volume" (a Gaussian-splatted density volume,
/// ray marched) or "blend" (the volume where particles are small, glyphs
/// where they are large). The other keywords are the CLI's shading, view
/// and volume options (`brdf`, `albedo`, `light`, …, `view`, `dir`, `up`,
/// `zoom`, `pan`, `perspective`, `distance`, `volume_grid`, `tf_color`,
/// `blend_px`, …) with its defaults.
#[pyfunction]
#[pyo3(signature = (particles, *, res = 512, height = None, spp = None, method = "direct", bins = 8, mapping = "equal-area", no_colors = false, ao = None, ao_rays = None, ao_distance = None, **kwargs))]
#[allow(clippy::too_many_arguments)]
fn render<'py>(
    py: Python<'py>,
    particles: &Bound<'py, Particles>,
    res: u32,
    height: Option<u32>,
    spp: Option<u32>,
    method: &str,
    bins: u32,
    mapping: &str,
    no_colors: bool,
    ao: Option<&str>,
    ao_rays: Option<u32>,
    ao_distance: Option<f32>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let o = options(kwargs, true, "render")?;
    // The CLI's words and checks (`--ao`, `--ao-rays`, `--ao-distance`).
    let mut spec = AoSpec::default();
    for (name, value) in ao_words(ao, ao_rays, ao_distance) {
        if let Some(v) = value {
            spec.set(name, &v).map_err(|e| option_error(name, &v, e))?;
        }
    }
    let ao = spec.params().map_err(value_error)?;
    if ao.is_some() && matches!(method, "volume" | "blend") {
        return Err(value_error("ao applies to method direct and ndf only"));
    }
    let width = in_range("res", res, 65536)?;
    let height = in_range("height", height.unwrap_or(res), 65536)?;
    if let Some(s) = spp {
        in_range("spp", s, 64)?;
    }
    let p = particles.get();
    let set = &p.set;
    if set.is_empty() {
        return Err(value_error("the particle set is empty"));
    }
    /// What draws the image, as `--method` chooses.
    enum Draw {
        Direct(u32),
        Ndf(LiveParams),
        Volume { blend: bool },
    }
    let draw = match method {
        "direct" => Draw::Direct(spp.unwrap_or(1)),
        "ndf" => Draw::Ndf(LiveParams {
            bins: in_range("bins", bins, 64)?,
            spp: spp.unwrap_or(LiveParams::default().spp),
            mapping: normal_mapping(mapping)?,
        }),
        "volume" | "blend" => {
            if spp.is_some_and(|s| s > 1) {
                return Err(value_error("spp applies to method direct and ndf only"));
            }
            Draw::Volume {
                blend: method == "blend",
            }
        }
        m => {
            return Err(value_error(format!(
                "method '{m}' is not one of direct, ndf, volume, blend"
            )))
        }
    };
    let colors = ColorSource::of(set, !no_colors);
    let img = py.detach(|| -> PyResult<Image> {
        let scene = Scene::with_frame(set, set.bounding_sphere());
        let ao = ao.map(|p| SceneAo::new(&scene, p));
        let occlusion = ao.as_ref().map(|a| a.occlusion(&scene));
        let cam = o.view.camera(scene.frame(), width, height);
        let glyph = o.shade.glyph();
        let lighting = o
            .shade
            .lighting(cam.basis(), read_image)
            .map_err(ndfi_error)?;
        let mut img = match &draw {
            Draw::Direct(spp) => render_occluded(
                &scene,
                &cam,
                *spp,
                glyph.brdf(),
                &lighting,
                colors,
                occlusion.as_ref(),
            ),
            Draw::Ndf(params) => {
                let live = LiveNdf::of_scene(&scene, &cam, params, &colors, ao.as_ref())
                    .map_err(ndf_error)?;
                live.shade(width, height, glyph.brdf(), &lighting, MipChoice::Auto)
            }
            Draw::Volume { blend } => {
                let vol = Volume::build(set, &o.volume.params())
                    .map_err(|e| value_error(format!("volume: {e}")))?;
                o.volume
                    .draw(&vol, &scene, set, &cam, glyph.brdf(), &lighting, *blend)
            }
        };
        o.shade.expose(&mut img);
        Ok(img)
    })?;
    image_array(py, img)
}

/// Writes a float32 RGBA image (height, width, 4) as the CLI writes its
/// output: .png as 8-bit sRGB (16-bit with `png16`), .exr as linear float.
#[pyfunction]
#[pyo3(name = "write_image", signature = (path, image, png16 = false))]
fn write_image_py(path: PathBuf, image: &Bound<'_, PyAny>, png16: bool) -> PyResult<()> {
    let img = array_image(image)?;
    let depth = if png16 {
        BitDepth::Sixteen
    } else {
        BitDepth::Eight
    };
    write_image(&path, &img, depth).map_err(ndfi_error)
}

/// Reads a .png, .exr or .hdr image as linear float32 RGBA (height, width, 4).
#[pyfunction]
#[pyo3(name = "read_image")]
fn read_image_py(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    check_exists(&path)?;
    let img = read_image(&path).map_err(ndfi_error)?;
    image_array(py, img)
}

// ---------------------------------------------------------------------------
// Imposters

/// An imposter file, memory-mapped: shade it from any direction, read its
/// histograms, or look at `info`.
#[pyclass(module = "ndfi", name = "Imposter", frozen)]
struct Imposter {
    imp: NdfImposter,
}

#[pymethods]
impl Imposter {
    fn __repr__(&self) -> String {
        let p = &self.imp.info().params;
        format!(
            "<ndfi.Imposter {}: {}² px, {}² views, {}² bins, {}>",
            self.imp.path().display(),
            p.res,
            p.views,
            p.bins,
            p.repr.name()
        )
    }

    /// The file's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.imp.path().to_path_buf()
    }

    /// What the file holds: the bake's parameters, the levels' sizes, the
    /// framing sphere, the dataset's particle count and checksum, and the
    /// file's metadata (a dict).
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.imp.info();
        let p = &i.params;
        let d = PyDict::new(py);
        d.set_item("res", p.res)?;
        d.set_item("views", p.views)?;
        d.set_item("hemisphere", p.hemisphere)?;
        d.set_item("bins", p.bins)?;
        d.set_item("spp", p.spp)?;
        d.set_item("mapping", p.mapping.name())?;
        d.set_item("repr", p.repr.name())?;
        d.set_item("dtype", p.dtype.arg())?;
        d.set_item("color", p.color)?;
        // How the occlusion sums were estimated, `None` without them.
        d.set_item("ao", p.ao.map(|a| a.describe()))?;
        d.set_item("source", &p.source)?;
        d.set_item("levels", i.levels.iter().map(|l| l.res).collect::<Vec<_>>())?;
        d.set_item(
            "frame",
            (
                (i.frame.center.x, i.frame.center.y, i.frame.center.z),
                i.frame.radius,
            ),
        )?;
        d.set_item("particles", i.particles)?;
        d.set_item("checksum", format!("{:016x}", i.dataset_checksum))?;
        d.set_item("ndfi_version", &i.ndfi_version)?;
        d.set_item("metadata", self.imp.metadata().clone())?;
        Ok(d)
    }

    /// Shades the imposter as `ndfi shade` does: float32 RGBA (res, res, 4),
    /// exposure applied. `view` is azimuth, elevation in degrees (or `dir`
    /// a vector); `mip` "auto" or a level; `interp` "nearest" or "blend";
    /// the other keywords are the CLI's shading options with its defaults.
    #[pyo3(signature = (*, res = 256, mip = "auto", interp = "nearest", **kwargs))]
    fn shade<'py>(
        &self,
        py: Python<'py>,
        res: u32,
        mip: &str,
        interp: &str,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let o = options(kwargs, false, "shade")?;
        o.view.whole_frame().map_err(value_error)?;
        let res = in_range("res", res, 16384)?;
        let mip = parse_mip(mip).map_err(|e| value_error(format!("mip: {e}")))?;
        let interp = parse_interp(interp).map_err(|e| value_error(format!("interp: {e}")))?;
        let imp = &self.imp;
        let img = py.detach(|| -> PyResult<Image> {
            let basis = o.view.basis();
            let lighting = o.shade.lighting(&basis, read_image).map_err(ndfi_error)?;
            let glyph = o.shade.glyph();
            let mut img =
                render_imposter(imp, basis.omega, res, glyph.brdf(), &lighting, mip, interp);
            o.shade.expose(&mut img);
            Ok(img)
        })?;
        image_array(py, img)
    }

    /// The normal histogram of pixel `pixel` = (x, y) (row 0 at the top) of
    /// view cell `view` = (i, j) at mip level `level`: float32 (B, B),
    /// indexed [n_y bin, n_x bin] from −1 to +1, summing to the pixel's
    /// coverage.
    #[pyo3(signature = (view, pixel, level = 0))]
    fn ndf<'py>(
        &self,
        py: Python<'py>,
        view: (u32, u32),
        pixel: (u32, u32),
        level: usize,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let h = self.imp.histogram(level, view, pixel).map_err(ndf_error)?;
        let b = self.imp.info().params.bins as usize;
        PyArray1::from_vec(py, h).reshape([b, b])
    }
}

/// Opens an imposter file (from `ndfi bake` or `ndfi.bake`).
#[pyfunction]
fn open(py: Python<'_>, path: PathBuf) -> PyResult<Imposter> {
    check_exists(&path)?;
    let imp = py.detach(|| NdfImposter::open(&path)).map_err(ndf_error)?;
    Ok(Imposter { imp })
}

/// Bakes `particles` into the imposter file `path`, as `ndfi bake` does
/// with the same options, and opens it. An option left `None` takes `ndfi
/// bake`'s default (`ndfi::spec::BakeSpec`: res 256, views 8, bins 8, spp
/// 4, mapping "equal-area", repr "sparse", dtype "f32"). `progress`, if
/// given, is called as `progress(done, total)` after each view; an
/// exception it raises stops the bake (as does Ctrl-C) and removes the
/// unfinished file. The GIL is released while the bake runs.
#[pyfunction]
#[pyo3(signature = (particles, path, *, res = None, views = None, bins = None, spp = None, mapping = None, hemisphere = false, repr = None, dtype = None, no_colors = false, ao = None, ao_rays = None, ao_distance = None, progress = None))]
#[allow(clippy::too_many_arguments)]
fn bake(
    py: Python<'_>,
    particles: &Bound<'_, Particles>,
    path: PathBuf,
    res: Option<u32>,
    views: Option<u32>,
    bins: Option<u32>,
    spp: Option<u32>,
    mapping: Option<&str>,
    hemisphere: bool,
    repr: Option<&str>,
    dtype: Option<&str>,
    no_colors: bool,
    ao: Option<&str>,
    ao_rays: Option<u32>,
    ao_distance: Option<f32>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Imposter> {
    let p = particles.get();
    let set = &p.set;
    if set.is_empty() {
        return Err(value_error("the particle set is empty"));
    }
    // The CLI's words, so names, defaults and messages are `ndfi bake`'s.
    let mut spec = BakeSpec::default();
    let n = |v: Option<u32>| v.map(|v| v.to_string());
    let s = |v: Option<&str>| v.map(str::to_string);
    for (name, value) in [
        ("--res", n(res)),
        ("--views", n(views)),
        ("--bins", n(bins)),
        ("--spp", n(spp)),
        ("--mapping", s(mapping)),
        ("--repr", s(repr)),
        ("--dtype", s(dtype)),
    ]
    .into_iter()
    .chain(ao_words(ao, ao_rays, ao_distance))
    {
        if let Some(v) = value {
            spec.set(name, &v).map_err(|e| option_error(name, &v, e))?;
        }
    }
    spec.hemisphere = hemisphere;
    spec.no_colors = no_colors;
    // As `ndfi bake` records its input file's name.
    let source = p.source.clone().unwrap_or_default();
    let params = spec
        .params(&spec.colors(set), &source, p.legend.as_ref())
        .map_err(value_error)?;
    params.validate().map_err(ndf_error)?;
    let stop = AtomicBool::new(false);
    let failure: Mutex<Option<PyErr>> = Mutex::new(None);
    let report = |done: usize, total: usize| {
        Python::attach(|py| {
            let r = py.check_signals().and_then(|()| match &progress {
                Some(f) => f.call1(py, (done, total)).map(drop),
                None => Ok(()),
            });
            if let Err(e) = r {
                *failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                stop.store(true, Ordering::Relaxed);
            }
        })
    };
    let result = py.detach(|| bake_interruptible(set, &params, &path, &report, &stop));
    if let Some(e) = failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    result.map_err(ndf_error)?;
    open(py, path)
}

/// The `ao`, `ao_rays` and `ao_distance` keywords as the CLI's words.
fn ao_words(
    ao: Option<&str>,
    rays: Option<u32>,
    distance: Option<f32>,
) -> [(&'static str, Option<String>); 3] {
    [
        ("--ao", ao.map(str::to_string)),
        ("--ao-rays", rays.map(|r| r.to_string())),
        ("--ao-distance", distance.map(|d| d.to_string())),
    ]
}

#[pymodule]
fn _ndfi(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Particles>()?;
    m.add_class::<Imposter>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(bake, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(write_image_py, m)?)?;
    m.add_function(wrap_pyfunction!(read_image_py, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    let names = |v: &[&str]| v.iter().map(|n| py_name(n)).collect::<Vec<_>>();
    m.add("SHADING_OPTIONS", names(&shading_names()))?;
    m.add("VIEW_OPTIONS", names(&VIEW_OPTIONS))?;
    m.add("VOLUME_OPTIONS", names(&VolumeSpec::OPTIONS))?;
    m.add("INPUT_OPTIONS", names(&InputSpec::OPTIONS))?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
