//! `ndfi.render` (the CLI's one render path, [`ndfi::spec::RenderRequest`])
//! and images to and from numpy and files.

use std::path::PathBuf;

use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::math::Image;
use ndfi::spec::RenderRequest;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{check_exists, ndfi_error, render_error, value_error};
use crate::options::apply_keywords;
use crate::particles::{array_of, flat, Particles};

pub(crate) fn image_array(py: Python<'_>, img: Image) -> PyResult<Bound<'_, PyAny>> {
    let (w, h) = (img.width as usize, img.height as usize);
    let flat = img.pixels.into_flattened();
    Ok(PyArray1::from_vec(py, flat).reshape([h, w, 4])?.into_any())
}

pub(crate) fn array_image(img: &Bound<'_, PyAny>) -> PyResult<Image> {
    let a = array_of::<f32>(img, "image", 3, Some(&[4]))?;
    let (h, w) = (a.shape()[0], a.shape()[1]);
    let v = flat(&a);
    let mut out = Image::new(w as u32, h as u32, [0.0; 4]);
    for (p, c) in out.pixels.iter_mut().zip(v.chunks_exact(4)) {
        *p = [c[0], c[1], c[2], c[3]];
    }
    Ok(out)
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
#[pyo3(signature = (particles, **kwargs))]
pub(crate) fn render<'py>(
    py: Python<'py>,
    particles: &Bound<'py, Particles>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut req = RenderRequest::default();
    let RenderRequest {
        render,
        view,
        shade,
        ao,
        volume,
    } = &mut req;
    apply_keywords(kwargs, &mut [render, ao, shade, view, volume], "render")?;
    let set = &particles.get().set;
    if set.is_empty() {
        return Err(value_error("the particle set is empty"));
    }
    let rendered = py.detach(|| req.draw(set, None, 0)).map_err(render_error)?;
    let img = rendered.images.into_iter().next_back().expect("one image");
    image_array(py, img)
}

/// Writes a float32 RGBA image (height, width, 4) as the CLI writes its
/// output: .png as 8-bit sRGB (16-bit with `png16`), .exr as linear float.
#[pyfunction]
#[pyo3(name = "write_image", signature = (path, image, png16 = false))]
pub(crate) fn write_image_py(path: PathBuf, image: &Bound<'_, PyAny>, png16: bool) -> PyResult<()> {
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
pub(crate) fn read_image_py(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    check_exists(&path)?;
    let img = read_image(&path).map_err(ndfi_error)?;
    image_array(py, img)
}
