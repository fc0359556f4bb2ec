//! `ndfi.Imposter` (an imposter file, memory-mapped), `ndfi.open` and
//! `ndfi.bake`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use ndfi::image::read_image;
use ndfi::math::Image;
use ndfi::ndf::{bake_interruptible, Imposter as NdfImposter};
use ndfi::spec::{AoSpec, BakeSpec, ImposterSpec, ShadeSpec, ViewSpec};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{check_exists, ndf_error, ndfi_error, spec_error, value_error};
use crate::options::apply_keywords;
use crate::particles::Particles;
use crate::render::image_array;

/// An imposter file, memory-mapped: shade it from any direction, read its
/// histograms, or look at `info`.
#[pyclass(module = "ndfi", name = "Imposter", frozen)]
pub(crate) struct Imposter {
    /// Locked only to switch occlusion for one `shade` call (`ao=`).
    imp: Mutex<NdfImposter>,
}

impl Imposter {
    /// The file's path (the `path` property's value).
    pub(crate) fn file_path(&self) -> PathBuf {
        self.imp().path().to_path_buf()
    }

    fn imp(&self) -> std::sync::MutexGuard<'_, NdfImposter> {
        // A panic mid-shade leaves the file as it was: the lock's data is sound.
        self.imp.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl Imposter {
    fn __repr__(&self) -> String {
        let imp = self.imp();
        let p = &imp.info().params;
        format!(
            "<ndfi.Imposter {}: {}² px, {}² views, {}² bins, {}>",
            imp.path().display(),
            p.res,
            p.views,
            p.bins,
            p.repr.name()
        )
    }

    /// The file's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.file_path()
    }

    /// What the file holds: the bake's parameters, the levels' sizes, the
    /// framing sphere, the dataset's particle count and checksum, and the
    /// file's metadata (a dict).
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let imp = self.imp();
        let i = imp.info();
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
        d.set_item("metadata", imp.metadata().clone())?;
        Ok(d)
    }

    /// Shades the imposter as `ndfi shade` does: float32 RGBA (res, res, 4),
    /// exposure applied. `view` is azimuth, elevation in degrees (or `dir`
    /// a vector); `res` the side (default 256); `mip` "auto" or a level;
    /// `interp` "nearest" or "blend"; `ao` "auto" (the file's occlusion,
    /// where baked), "on" (required) or "off"; the other keywords are the
    /// CLI's shading options with its defaults.
    #[pyo3(signature = (**kwargs))]
    fn shade<'py>(
        &self,
        py: Python<'py>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut opts = ImposterSpec::default();
        let (mut shade, mut view) = (ShadeSpec::default(), ViewSpec::default());
        apply_keywords(kwargs, &mut [&mut opts, &mut shade, &mut view], "shade")?;
        view.whole_frame().map_err(spec_error)?;
        let mut imp = self.imp();
        opts.apply(&mut imp).map_err(spec_error)?;
        let imp = &*imp;
        let img = py.detach(|| -> PyResult<Image> {
            let basis = view.basis();
            let lighting = shade.lighting(&basis, read_image).map_err(ndfi_error)?;
            Ok(opts.draw(imp, basis.omega, &shade, &lighting))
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
        let h = self
            .imp()
            .histogram(level, view, pixel)
            .map_err(ndf_error)?;
        let b = self.imp().info().params.bins as usize;
        PyArray1::from_vec(py, h).reshape([b, b])
    }
}

/// Opens an imposter file (from `ndfi bake` or `ndfi.bake`).
#[pyfunction]
pub(crate) fn open(py: Python<'_>, path: PathBuf) -> PyResult<Imposter> {
    check_exists(&path)?;
    let imp = py.detach(|| NdfImposter::open(&path)).map_err(ndf_error)?;
    Ok(Imposter {
        imp: Mutex::new(imp),
    })
}

/// Bakes `particles` into the imposter file `path`, as `ndfi bake` does
/// with the same options, and opens it. An option left `None` takes `ndfi
/// bake`'s default (`ndfi::spec::BakeSpec`: res 256, views 8, bins 8, spp
/// 4, mapping "equal-area", repr "sparse", dtype "f32"). `progress`, if
/// given, is called as `progress(done, total)` after each view; an
/// exception it raises stops the bake (as does Ctrl-C) and removes the
/// unfinished file. The GIL is released while the bake runs.
#[pyfunction]
#[pyo3(signature = (particles, path, *, progress = None, **kwargs))]
pub(crate) fn bake(
    py: Python<'_>,
    particles: &Bound<'_, Particles>,
    path: PathBuf,
    progress: Option<Py<PyAny>>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Imposter> {
    // `ndfi bake`'s options, names, defaults and messages.
    let (mut spec, mut ao) = (BakeSpec::default(), AoSpec::default());
    apply_keywords(kwargs, &mut [&mut spec, &mut ao], "bake")?;
    spec.ao = ao;
    let p = particles.get();
    let set = &p.set;
    if set.is_empty() {
        return Err(value_error("the particle set is empty"));
    }
    // As `ndfi bake` records its input file's name.
    let source = p.source.clone().unwrap_or_default();
    let params = spec
        .params(&spec.colors(set), &source, p.legend.as_ref())
        .map_err(spec_error)?;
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
