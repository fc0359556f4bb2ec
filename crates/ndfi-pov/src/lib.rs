//! POV-Ray 3.7 export of the scene that [`ndfi_raycast::render`] draws: the
//! same camera window, parallel shadowless lights, a finish that reproduces
//! ndfi-shade's POV-Ray-form BRDFs term by term, and one `sphere` per particle.
//!
//! # How the terms map (POV-Ray 3.7 `lighting.cpp` semantics)
//! * POV adds `diffuse·cos θ·pigment·light` (no 1/π), ndfi adds
//!   `tint·kd/π·E·cos θ`: light colour = `E`, `diffuse = max(kd)/π`, and the
//!   pigment carries `tint ⊙ kd/max(kd)` (POV's `diffuse` is a scalar).
//! * `phong ks phong_size s` adds `ks·cos^s α·light` (mirror of the viewer
//!   vs. the light, no `n·l`): exactly [`Phong::povray`]. `specular ks
//!   roughness 1/s` adds `ks·cos^s β·light` (half vector): exactly
//!   [`BlinnPhong::povray`]. Both are untinted, as ndfi's specular lobe.
//! * `ambient A' ` with `ambient_light 1` adds `A'·pigment`; `A' = A ⊘
//!   (kd/max(kd))` so the product is ndfi's `tint ⊙ A`.
//! * `assumed_gamma 1.0` makes POV compute and store linear values (render
//!   with `File_Gamma=1.0` to get them back).
//!
//! Coordinates are written relative to the frame centre `c` (the header
//! comment states it), so POV never sees a large offset.

#![forbid(unsafe_code)]

use std::fmt::{self, Display};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use ndfi_math::Vec3;
use ndfi_particles::ParticleSet;
use ndfi_raycast::{Camera, ColorSource};
use ndfi_shade::{BlinnPhong, Brdf, Lambert, Lighting, Phong, SpecularNorm};

/// The glyph BRDFs a POV-Ray finish can express. Build it once and pass
/// [`Material::brdf`] to the renderer, so both sides see the same parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    Lambert(Lambert),
    Phong(Phong),
    BlinnPhong(BlinnPhong),
}

impl Material {
    pub fn brdf(&self) -> &dyn Brdf {
        match self {
            Material::Lambert(b) => b,
            Material::Phong(b) => b,
            Material::BlinnPhong(b) => b,
        }
    }
}

impl From<Lambert> for Material {
    fn from(b: Lambert) -> Self {
        Material::Lambert(b)
    }
}
impl From<Phong> for Material {
    fn from(b: Phong) -> Self {
        Material::Phong(b)
    }
}
impl From<BlinnPhong> for Material {
    fn from(b: BlinnPhong) -> Self {
        Material::BlinnPhong(b)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PovError {
    /// The scene uses something POV-Ray 3.7's classic finish cannot reproduce.
    #[error("POV-Ray 3.7 export: {0}")]
    Unsupported(String),
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("writing POV-Ray scene {}: {error}", path.display())]
    File { path: PathBuf, error: io::Error },
    #[error(transparent)]
    Io(#[from] io::Error),
}

fn unsupported(msg: impl Into<String>) -> PovError {
    PovError::Unsupported(msg.into())
}

/// POV's finish highlight.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Highlight {
    None,
    /// `phong amount phong_size size`.
    Phong {
        amount: f64,
        size: f64,
    },
    /// `specular amount roughness 1/exponent`.
    Specular {
        amount: f64,
        exponent: f64,
    },
}

/// A finish plus the per-channel factor the pigment has to carry.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PovFinish {
    diffuse: f64,
    /// `kd / max(kd)`: multiplies every pigment (tint).
    pigment_scale: [f64; 3],
    ambient: [f64; 3],
    highlight: Highlight,
}

impl PovFinish {
    fn new(material: &Material, lighting: &Lighting) -> Result<PovFinish, PovError> {
        if lighting.env.is_some() {
            // POV would need an HDR sky and radiosity: not the same estimator.
            return Err(unsupported("environment lighting"));
        }
        let (kd, spec) = match material {
            Material::Lambert(b) => (b.albedo, None),
            Material::Phong(b) => (b.kd, Some((b.ks, b.shininess, b.norm, "phong"))),
            Material::BlinnPhong(b) => (b.kd, Some((b.ks, b.shininess, b.norm, "blinn-phong"))),
        };
        if kd.iter().any(|k| !k.is_finite() || *k < 0.0) {
            return Err(unsupported(format!("albedo {kd:?} must be finite and ≥ 0")));
        }
        let kd = kd.map(f64::from);
        let m = kd.iter().cloned().fold(0.0, f64::max);
        let pigment_scale = if m > 0.0 { kd.map(|k| k / m) } else { [1.0; 3] };
        let mut ambient = [0.0; 3];
        for c in 0..3 {
            let a = lighting.ambient[c] as f64;
            if a == 0.0 {
                continue;
            }
            if pigment_scale[c] == 0.0 {
                return Err(unsupported(format!(
                    "ambient {a} in channel {c} where the albedo is 0 (POV's ambient is scaled by the pigment)"
                )));
            }
            ambient[c] = a / pigment_scale[c];
        }
        let highlight = match spec {
            None => Highlight::None,
            Some((ks, s, norm, name)) => {
                if norm != SpecularNorm::Povray {
                    return Err(unsupported(format!(
                        "the energy-normalised {name} lobe (POV's highlights have no n·l factor; use the POV-Ray form)"
                    )));
                }
                if ks[0] != ks[1] || ks[1] != ks[2] || !ks[0].is_finite() || ks[0] < 0.0 {
                    return Err(unsupported(format!(
                        "{name} strength {ks:?}: POV's highlight is one non-negative grey value"
                    )));
                }
                if !(s.is_finite() && s > 0.0) {
                    return Err(unsupported(format!(
                        "{name} exponent {s} must be finite and > 0"
                    )));
                }
                let (amount, s) = (ks[0] as f64, s as f64);
                match (amount == 0.0, material) {
                    (true, _) => Highlight::None,
                    (false, Material::BlinnPhong(_)) => Highlight::Specular {
                        amount,
                        exponent: s,
                    },
                    (false, _) => Highlight::Phong { amount, size: s },
                }
            }
        };
        Ok(PovFinish {
            diffuse: m / std::f64::consts::PI,
            pigment_scale,
            ambient,
            highlight,
        })
    }

    fn pigment(&self, tint: [f32; 3]) -> [f64; 3] {
        [0, 1, 2].map(|c| tint[c] as f64 * self.pigment_scale[c])
    }
}

impl Display for PovFinish {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Every term explicit: POV's defaults (ambient 0.1, diffuse 0.6) differ.
        write!(
            f,
            "finish {{ ambient rgb {} emission 0 diffuse {} brilliance 1 crand 0",
            V(self.ambient),
            self.diffuse
        )?;
        match self.highlight {
            Highlight::None => write!(f, " phong 0 specular 0")?,
            Highlight::Phong { amount, size } => {
                write!(f, " phong {amount} phong_size {size} specular 0")?
            }
            Highlight::Specular { amount, exponent } => {
                write!(f, " phong 0 specular {amount} roughness {}", 1.0 / exponent)?
            }
        }
        write!(f, " metallic 0 reflection 0 }}")
    }
}

/// `<x,y,z>` with the shortest round-trip decimals (POV parses doubles).
struct V<T>([T; 3]);

impl<T: Display> Display for V<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "<{},{},{}>", self.0[0], self.0[1], self.0[2])
    }
}

fn v3(v: Vec3) -> V<f64> {
    V(v.to_array())
}

/// POV `camera` for `cam`, relative to its frame centre. The vectors are
/// given explicitly (no `look_at`, no `angle`), so POV's screen x follows
/// `right` and screen y follows `up'` whatever its handedness default.
fn write_camera(w: &mut impl Write, cam: &Camera) -> io::Result<()> {
    let (width, height) = (cam.width() as f64, cam.height() as f64);
    let short = width.min(height);
    let b = cam.basis();
    match cam {
        Camera::Ortho(c) => {
            // ndfi: the shorter side spans 2R/zoom, square pixels, window centre at pan.
            let half = c.frame.radius / c.zoom;
            let (sx, sy) = (2.0 * half * width / short, 2.0 * half * height / short);
            // Any plane in front of every sphere gives the same parallel image.
            let loc = b.right * c.pan[0] + b.up * c.pan[1] + b.omega * (2.0 * c.frame.radius);
            writeln!(
                w,
                "camera {{ orthographic location {} direction {} right {} up {} }}",
                v3(loc),
                v3(-b.omega),
                v3(b.right * sx),
                v3(b.up * sy)
            )
        }
        Camera::Perspective(c) => {
            // POV: dir = direction + x0·right + y0·up, x0, y0 ∈ [−½, ½]; the
            // height spans fov_y (so POV's horizontal `angle` is not used).
            let t = (0.5 * c.fov_y_deg.to_radians()).tan();
            writeln!(
                w,
                "camera {{ perspective location {} direction {} right {} up {} }}",
                v3(b.omega * c.distance),
                v3(-b.omega),
                v3(b.right * (2.0 * t * width / height)),
                v3(b.up * (2.0 * t))
            )
        }
    }
}

/// Writes a POV-Ray 3.7 scene that renders what
/// `ndfi_raycast::render(&Scene::with_frame(set, cam.frame()), cam, s, material.brdf(), lighting, colors)`
/// computes, up to sampling (render it at `s·W × s·H` without antialiasing
/// and box-reduce, or with POV's own antialiasing). `w` should be buffered:
/// this writes one short line per particle. Nothing is written when the
/// scene cannot be expressed.
pub fn write_scene<W: Write>(
    w: &mut W,
    set: &ParticleSet,
    cam: &Camera,
    material: &Material,
    lighting: &Lighting,
    colors: ColorSource,
) -> Result<(), PovError> {
    let finish = PovFinish::new(material, lighting)?;
    let frame = cam.frame();
    if !(frame.radius.is_finite() && frame.radius > 0.0 && frame.center.is_finite()) {
        return Err(unsupported(format!(
            "degenerate frame (centre {:?}, radius {})",
            frame.center, frame.radius
        )));
    }
    if let ColorSource::Particles(cs) = colors {
        if cs.len() != set.len() {
            return Err(unsupported(format!(
                "colour set has {} particles, scene set {}",
                cs.len(),
                set.len()
            )));
        }
    }
    let c = frame.center;
    writeln!(w, "// ndfi export: {} spheres; all coordinates are relative to the frame centre c = {} (R = {}).", set.len(), v3(c), frame.radius)?;
    writeln!(w, "// Render linear: povray +W{} +H{} File_Gamma=1.0 (supersample: render S× larger without antialiasing and box-reduce S×S, as the tests do).", cam.width(), cam.height())?;
    writeln!(w, "#version 3.7;")?;
    // Radiosity stays off (never declared): ambient is the constant term.
    writeln!(
        w,
        "global_settings {{ assumed_gamma 1.0 ambient_light rgb 1 max_trace_level 1 }}"
    )?;
    write_camera(w, cam)?;
    let bg = lighting.background;
    if bg[3] >= 1.0 {
        writeln!(w, "background {{ rgb {} }}", V([bg[0], bg[1], bg[2]]))?;
    } else {
        writeln!(
            w,
            "background {{ rgbt <{},{},{},{}> }}",
            bg[0],
            bg[1],
            bg[2],
            1.0 - bg[3]
        )?;
    }
    // POV 3.7 treats `shadowless` lights as fill lights that make no
    // highlights, so with a highlight the lights stay ordinary and every
    // sphere gets `no_shadow` instead (the shadow rays then find nothing).
    let highlights = finish.highlight != Highlight::None;
    let (light_mod, sphere_mod) = if highlights {
        ("", " no_shadow")
    } else {
        (" shadowless", "")
    };
    for l in &lighting.lights {
        // Parallel: rays along point_at − location everywhere; placed outside the frame.
        writeln!(
            w,
            "light_source {{ {} color rgb {} parallel point_at <0,0,0>{light_mod} }}",
            v3(l.dir.normalize() * (4.0 * frame.radius)),
            V(l.intensity)
        )?;
    }
    let uniform = match colors {
        ColorSource::White => Some([1.0; 3]),
        ColorSource::Uniform(t) => Some(t),
        ColorSource::Particles(_) => None,
    };
    // Spheres without their own pigment take the default texture's.
    let pigment = V(finish.pigment(uniform.unwrap_or([1.0; 3])));
    writeln!(
        w,
        "#default {{ texture {{ pigment {{ rgb {pigment} }} {finish} }} }}"
    )?;
    let radii = set.radii();
    for i in 0..set.len() {
        // The ray caster's own f64 offset, rounded to f32 as in its Scene.
        let p = set.position(i);
        let rel = [
            (p[0] as f64 - c.x) as f32,
            (p[1] as f64 - c.y) as f32,
            (p[2] as f64 - c.z) as f32,
        ];
        let r = radii[i];
        if !(rel.iter().all(|x| x.is_finite()) && r.is_finite() && r >= 0.0) {
            return Err(unsupported(format!(
                "particle {i}: position {p:?} / radius {r} not finite"
            )));
        }
        match colors {
            ColorSource::Particles(cs) => {
                let t = cs.color_of(i);
                writeln!(
                    w,
                    "sphere{{{},{r} pigment{{rgb {}}}{sphere_mod}}}",
                    V(rel),
                    V(finish.pigment([t[0], t[1], t[2]]))
                )?
            }
            _ => writeln!(w, "sphere{{{},{r}{sphere_mod}}}", V(rel))?,
        }
    }
    Ok(())
}

/// [`write_scene`] to `path`, atomically: a temporary name in the same
/// directory, renamed over `path` only when complete.
pub fn write_scene_path(
    path: &Path,
    set: &ParticleSet,
    cam: &Camera,
    material: &Material,
    lighting: &Lighting,
    colors: ColorSource,
) -> Result<(), PovError> {
    if path.file_name().is_none() {
        return Err(unsupported(format!(
            "{} is not a file path",
            path.display()
        )));
    }
    let file_err = |error| PovError::File {
        path: path.to_path_buf(),
        error,
    };
    ndfi_atomic::write_atomic(path, |w| {
        write_scene(w, set, cam, material, lighting, colors)
    })
    .map_err(|e| match e {
        ndfi_atomic::WriteError::Io(e) | ndfi_atomic::WriteError::Write(PovError::Io(e)) => {
            file_err(e)
        }
        ndfi_atomic::WriteError::Write(e) => e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi_shade::DirectionalLight;

    fn lighting(ambient: [f32; 3]) -> Lighting {
        Lighting {
            lights: vec![DirectionalLight {
                dir: Vec3::Z,
                intensity: [1.0; 3],
            }],
            ambient,
            background: [0.0, 0.0, 0.0, 1.0],
            env: None,
            ao_strength: 1.0,
        }
    }

    #[test]
    fn finish_terms_reproduce_the_povray_forms() {
        let f = PovFinish::new(
            &Phong::povray([0.4, 0.2, 0.0], [0.3; 3], 25.0).into(),
            &lighting([0.1, 0.05, 0.0]),
        )
        .unwrap();
        assert_eq!(f.diffuse, 0.4f32 as f64 / std::f64::consts::PI);
        assert_eq!(f.pigment_scale, [1.0, 0.5, 0.0]);
        // pigment ⊙ ambient' = ndfi's ambient for a white tint.
        for c in 0..2 {
            assert!((f.ambient[c] * f.pigment_scale[c] - [0.1f32, 0.05][c] as f64).abs() < 1e-9);
        }
        assert_eq!(
            f.highlight,
            Highlight::Phong {
                amount: 0.3f32 as f64,
                size: 25.0
            }
        );
        let b = PovFinish::new(
            &BlinnPhong::povray([0.5; 3], [0.25; 3], 8.0).into(),
            &lighting([0.0; 3]),
        )
        .unwrap();
        assert!(b.to_string().contains("specular 0.25 roughness 0.125"));
    }

    #[test]
    fn inexpressible_materials_are_refused() {
        let l = lighting([0.0; 3]);
        for m in [
            Material::from(Phong::normalized([0.5; 3], [0.5; 3], 10.0)),
            BlinnPhong::normalized([0.5; 3], [0.5; 3], 10.0).into(),
            Phong::povray([0.5; 3], [0.5, 0.4, 0.5], 10.0).into(),
            Phong::povray([0.5; 3], [0.5; 3], 0.0).into(),
            Lambert {
                albedo: [-0.1, 0.5, 0.5],
            }
            .into(),
        ] {
            assert!(
                matches!(PovFinish::new(&m, &l), Err(PovError::Unsupported(_))),
                "{m:?}"
            );
        }
        // Ambient in a channel the albedo zeroes cannot go through the pigment.
        let zero_red = Lambert {
            albedo: [0.0, 0.5, 0.5],
        };
        assert!(PovFinish::new(&zero_red.into(), &lighting([0.1, 0.0, 0.0])).is_err());
        assert!(PovFinish::new(&zero_red.into(), &lighting([0.0, 0.1, 0.1])).is_ok());
    }
}
