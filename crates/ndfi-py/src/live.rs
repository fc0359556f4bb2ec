//! `ndfi._ndfi.LiveSession`: the live view of the notebook widget
//! (`ndfi.show`), the same [`ndfi::live::session::Session`] a tab of
//! `ndfi serve` drives, here driven by the kernel. Sampling and encoding
//! run with the GIL released.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use ndfi::live::session::{Library, Session};
use ndfi::live::state::{DataSource, ViewState};
use ndfi::ndf::Imposter as NdfImposter;
use ndfi::spec::{InputSpec, RenderSpec, ShadeSpec, ViewSpec};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde_json::Value;

use crate::errors::{check_exists, ndfi_error, value_error};
use crate::imposter::Imposter;
use crate::options::apply_keywords;
use crate::particles::Particles;
use crate::render::image_array;

/// One live view: particles (a path or `Particles`) or an imposter, a
/// camera, shading and colouring set by JSON messages, and the frames
/// they give.
#[pyclass(module = "ndfi._ndfi", name = "LiveSession", frozen)]
pub(crate) struct LiveSession {
    session: Mutex<Session>,
}

impl LiveSession {
    /// Runs `f` on the session without the GIL: the lock may be waited
    /// for (another thread's step), and a step samples.
    fn with<R: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut Session) -> R + Send) -> R {
        py.detach(|| {
            let mut s: MutexGuard<'_, Session> =
                self.session.lock().unwrap_or_else(|e| e.into_inner());
            f(&mut s)
        })
    }
}

#[pymethods]
impl LiveSession {
    /// `source`: a particle file, an imposter file (.ndf), `Particles` or
    /// an `Imposter`. Keywords: the input options of `ndfi.read` (for a
    /// path), the shading options of `ndfi.render`, `view` and `zoom`, and
    /// the live NDF's `bins`, `spp` and `mapping`; `ao=True` starts with
    /// ambient occlusion.
    #[new]
    #[pyo3(signature = (source, ao = false, **kwargs))]
    fn new(
        py: Python<'_>,
        source: &Bound<'_, PyAny>,
        ao: bool,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let (mut input, mut shade, mut view, mut render) = (
            InputSpec::default(),
            ShadeSpec::default(),
            ViewSpec::default(),
            RenderSpec::default(),
        );
        apply_keywords(
            kwargs,
            &mut [&mut input, &mut shade, &mut view, &mut render],
            "show",
        )?;
        let live_only = RenderSpec {
            bins: render.bins,
            spp: render.spp,
            mapping: render.mapping,
            ..RenderSpec::default()
        };
        if render != live_only {
            return Err(value_error(
                "show() takes bins, spp and mapping of the render options; \
                 the widget sizes the image itself",
            ));
        }
        let start = ViewState {
            view: view.view,
            zoom: view.zoom,
            shade,
            ao,
            ..ViewState::default()
        };
        let params = render.live_params();
        let lib = if let Ok(p) = source.cast::<Particles>() {
            let p = p.get();
            let data = DataSource {
                path: p.source.clone().unwrap_or_else(|| "PARTICLES".into()),
                input,
            };
            let set = p.set.clone();
            py.detach(|| Library::from_set(set, data, params, start))
                .map_err(ndfi_error)?
        } else if let Ok(imp) = source.cast::<Imposter>() {
            let path = imp.get().file_path();
            let imp = py
                .detach(|| NdfImposter::open(&path))
                .map_err(|e| ndfi_error(format!("cannot open imposter: {e}")))?;
            Library::imposter(imp, start)
        } else {
            let path: PathBuf = source
                .extract()
                .map_err(|_| value_error("show() takes a path, Particles or an Imposter"))?;
            check_exists(&path)?;
            if path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ndf"))
            {
                let imp = py
                    .detach(|| NdfImposter::open(&path))
                    .map_err(|e| ndfi_error(format!("cannot open imposter: {e}")))?;
                Library::imposter(imp, start)
            } else {
                let data = DataSource { path, input };
                py.detach(|| Library::particles(data, params, start))
                    .map_err(ndfi_error)?
            }
        };
        let mut session = Session::new(Arc::new(lib));
        // A kernel renders before any front end exists (a headless
        // notebook has none): at the session's own canvas, until the
        // front end sends its size.
        let [w, h] = [640, 480];
        session
            .apply(&serde_json::json!({ "canvas": [w, h] }))
            .map_err(value_error)?;
        Ok(LiveSession {
            session: Mutex::new(session),
        })
    }

    /// Applies a JSON message (the front end's, or the widget's traits);
    /// a bad one raises `ValueError` and changes nothing.
    fn apply(&self, py: Python<'_>, message: &str) -> PyResult<()> {
        let msg: Value =
            serde_json::from_str(message).map_err(|e| value_error(format!("not JSON: {e}")))?;
        self.with(py, |s| s.apply(&msg)).map_err(value_error)
    }

    /// The next frame: `(header JSON, image bytes)`, or None when the
    /// image sent last is still the one to show.
    fn step<'py>(&self, py: Python<'py>) -> PyResult<Option<(String, Bound<'py, PyBytes>)>> {
        let frame = self.with(py, |s| s.step()).map_err(ndfi_error)?;
        Ok(frame.map(|f| (f.header.to_string(), PyBytes::new(py, &f.image))))
    }

    /// Whether a step may have work (input arrived, or not yet at rest).
    fn busy(&self, py: Python<'_>) -> bool {
        self.with(py, |s| s.busy())
    }

    /// Seconds to wait before the next step has work (a moment after the
    /// last input, before a previewed view's full-size rounds), or None.
    fn wait(&self, py: Python<'_>) -> Option<f64> {
        self.with(py, |s| s.wait()).map(|d| d.as_secs_f64())
    }

    /// The hello message: the data, the panel's choices and the state.
    fn hello(&self, py: Python<'_>) -> String {
        self.with(py, |s| s.hello().to_string())
    }

    /// The state, as JSON.
    fn state(&self, py: Python<'_>) -> String {
        self.with(py, |s| s.state_json().to_string())
    }

    /// The `ndfi render --method ndf` (or `ndfi shade`) line that writes
    /// the image at rest to `out`.
    #[pyo3(signature = (out = None))]
    fn command(&self, py: Python<'_>, out: Option<PathBuf>) -> String {
        self.with(py, |s| match out {
            Some(o) => s.command_to(&o),
            None => s.command(),
        })
    }

    /// The image at rest (converged), linear float32 RGBA, exposure and
    /// legend applied: what the command writes.
    fn resting_image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let img = self
            .with(py, |s| s.resting_image().cloned())
            .map_err(ndfi_error)?;
        image_array(py, img)
    }
}
