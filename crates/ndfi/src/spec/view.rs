//! The view options (`--view … --distance`): where the camera looks from
//! and how it projects.

use std::fmt;

use super::options::{field, OptionDef, Options, SpecError};
use super::parse::{parse_fov, parse_list, parse_pan, parse_vec3, positive_f64};
use crate::math::Vec3;
use crate::particles::BoundingSphere;
use crate::raycast::{Camera, ViewBasis};
use crate::shade::az_el_direction;

/// Azimuth and elevation in degrees (+z up; `0,0` is +x, `90,0` is +y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AzEl {
    pub az: f64,
    pub el: f64,
}

impl AzEl {
    pub fn direction(self) -> Vec3 {
        az_el_direction(self.az, self.el)
    }
}

impl fmt::Display for AzEl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{}", self.az, self.el)
    }
}

pub fn parse_az_el(s: &str) -> Result<AzEl, String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    Ok(AzEl { az: v[0], el: v[1] })
}

/// for the CLI and the Python package alike (the viewer orbits its own).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewSpec {
    /// View direction as azimuth, elevation in degrees; `dir` overrides it.
    pub view: AzEl,
    /// View direction as a vector from the scene towards the camera.
    pub dir: Option<Vec3>,
    /// Up hint; near the poles a stable fallback is used.
    pub up: Vec3,
    /// Magnification of the framed square (orthographic only).
    pub zoom: f64,
    /// Window centre offset in frame radii along right, up (orthographic only).
    pub pan: Option<[f64; 2]>,
    /// Vertical field of view in degrees of a perspective camera.
    pub perspective: Option<f64>,
    /// Perspective eye distance from the frame centre, in frame radii.
    pub distance: f64,
}

impl Default for ViewSpec {
    fn default() -> Self {
        ViewSpec {
            view: AzEl { az: 30.0, el: 20.0 },
            dir: None,
            up: Vec3::new(0.0, 0.0, 1.0),
            zoom: 1.0,
            pan: None,
            perspective: None,
            distance: 3.0,
        }
    }
}

impl ViewSpec {
    pub fn basis(&self) -> ViewBasis {
        let omega = self.dir.unwrap_or_else(|| self.view.direction());
        ViewBasis::from_direction(omega, self.up)
    }

    /// The camera for `frame` at `width`×`height`.
    pub fn camera(&self, frame: BoundingSphere, width: u32, height: u32) -> Camera {
        let basis = self.basis();
        match self.perspective {
            Some(fov) => Camera::perspective(
                frame,
                basis,
                self.distance * frame.radius,
                fov,
                width,
                height,
            ),
            None => {
                let mut cam = Camera::ortho(frame, basis, width, height);
                if let Camera::Ortho(c) = &mut cam {
                    c.zoom = self.zoom;
                    if let Some([u, v]) = self.pan {
                        c.pan = [u * frame.radius, v * frame.radius];
                    }
                }
                cam
            }
        }
    }

    /// Whether this is the orthographic view of the whole framed dataset
    /// that imposters hold (no perspective, zoom or pan); else why not.
    pub fn whole_frame(&self) -> Result<(), SpecError> {
        if self.perspective.is_some() || self.zoom != 1.0 || self.pan.is_some() {
            return Err(SpecError::Invalid(
                "imposters are orthographic views of the whole framed dataset: \
                        perspective, zoom and pan do not apply (change the resolution to \
                        change the scale)"
                    .into(),
            ));
        }
        Ok(())
    }
}

impl Options for ViewSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value(
            "--view",
            "AZ,EL",
            "View direction as azimuth,elevation in degrees (+z up; 0,0 looks from +x).",
        )
        .default("30,20")
        .signed()
        .conflicts(&["--dir"]),
        OptionDef::value(
            "--dir",
            "X,Y,Z",
            "View direction as a vector from the scene towards the camera.",
        )
        .signed(),
        OptionDef::value(
            "--up",
            "X,Y,Z",
            "Up hint; near the poles a stable fallback is used (+y, or +z when looking along y).",
        )
        .default("0,0,1")
        .signed(),
        OptionDef::value(
            "--zoom",
            "K",
            "Magnification of the framed square (2 shows the central half).",
        )
        .default("1"),
        OptionDef::value(
            "--pan",
            "U,V",
            "Window centre offset in units of the frame radius, along right,up.",
        )
        .signed(),
        OptionDef::value(
            "--perspective",
            "DEG",
            "Perspective camera with this vertical field of view in degrees (default: orthographic).",
        ),
        OptionDef::value(
            "--distance",
            "D",
            "Perspective eye distance from the frame centre, in frame radii.",
        )
        .default("3"),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--view" => self.view = field(name, v, parse_az_el)?,
            "--dir" => self.dir = Some(field(name, v, parse_vec3)?),
            "--up" => self.up = field(name, v, parse_vec3)?,
            "--zoom" => self.zoom = field(name, v, positive_f64)?,
            "--pan" => self.pan = Some(field(name, v, parse_pan)?),
            "--perspective" => self.perspective = Some(field(name, v, parse_fov)?),
            "--distance" => self.distance = field(name, v, positive_f64)?,
            _ => return Ok(false),
        }
        Ok(true)
    }
}
