//! The `ndfi` Python package's native module (`ndfi._ndfi`): particles from
//! and to numpy, `render`, `bake`, and imposters opened for `shade` and
//! `ndf`. Keyword options are the CLI's, declared once in `ndfi::spec`'s
//! tables and parsed by the same `set` ([`options`]), so names, defaults
//! and error messages are the CLI's.
//!
//! Long calls run with the GIL released (`Python::detach`); a bake's
//! progress callback takes it back for each view.

#![forbid(unsafe_code)]

mod errors;
mod imposter;
mod live;
mod options;
mod particles;
mod render;

use ndfi::spec::{
    AoSpec, BakeSpec, ImposterSpec, InputSpec, OptionDef, Options, RenderSpec, ShadeSpec, ViewSpec,
    VolumeSpec,
};
use pyo3::prelude::*;

use errors::Error;
use imposter::Imposter;
use options::keywords_of;
use particles::Particles;

#[pymodule]
fn _ndfi(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Particles>()?;
    m.add_class::<Imposter>()?;
    m.add_class::<live::LiveSession>()?;
    // The widget's front end, shared with `ndfi serve`'s page.
    m.add("VIEW_JS", ndfi::live::session::VIEW_JS)?;
    m.add_function(wrap_pyfunction!(particles::read, m)?)?;
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(imposter::bake, m)?)?;
    m.add_function(wrap_pyfunction!(imposter::open, m)?)?;
    m.add_function(wrap_pyfunction!(render::write_image_py, m)?)?;
    m.add_function(wrap_pyfunction!(render::read_image_py, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("SHADING_OPTIONS", keywords_of(ShadeSpec::OPTIONS))?;
    m.add("VIEW_OPTIONS", keywords_of(ViewSpec::OPTIONS))?;
    m.add("VOLUME_OPTIONS", keywords_of(VolumeSpec::OPTIONS))?;
    m.add("INPUT_OPTIONS", keywords_of(InputSpec::OPTIONS))?;
    // The keywords each call takes as its own (keyword, default, flag), so
    // the type stubs can be checked against the tables they come from.
    let own = |tables: &[&[OptionDef]]| -> Vec<(String, Option<&'static str>, bool)> {
        tables
            .iter()
            .flat_map(|t| t.iter())
            .map(|d| (d.keyword(), d.default, d.takes == ndfi::spec::Takes::Flag))
            .collect()
    };
    let keywords = std::collections::BTreeMap::from([
        ("render", own(&[RenderSpec::OPTIONS, AoSpec::OPTIONS])),
        ("bake", own(&[BakeSpec::OPTIONS, AoSpec::OPTIONS])),
        ("Imposter.shade", own(&[ImposterSpec::OPTIONS])),
    ]);
    m.add("KEYWORDS", keywords)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
