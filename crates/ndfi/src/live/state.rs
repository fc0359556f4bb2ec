//! What the viewer shows, as plain data: every value that decides the shaded
//! image, and its exact `ndfi shade` (imposter) or `ndfi render --method
//! ndf` (live NDF) command line.
//!
//! The shading part is an [`crate::spec::ShadeSpec`], so its meanings and
//! its printed options are exactly those commands'.

use std::path::{Path, PathBuf};

use crate::ndf::{LiveParams, MipChoice, ViewInterp, UP};
use crate::particles::ReadOptions;
use crate::raycast::{Camera, ViewBasis};
use crate::spec::{interp_arg, mip_arg, shell_quote, AzEl, InputSpec, Light, ShadeSpec};

/// A particle file and how it is read: the options every particle-reading
/// `ndfi` command takes, as the library's one [`InputSpec`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DataSource {
    pub path: PathBuf,
    pub input: InputSpec,
}

impl DataSource {
    /// What the readers take (`ndfi`'s `InputArgs` gives the same).
    pub fn read_options(&self) -> ReadOptions {
        self.input.read_options()
    }

    /// The options given, as `ndfi` command-line words.
    pub fn to_args(&self) -> Vec<String> {
        self.input.to_args()
    }
}

/// Everything that decides the image (apart from its size).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// View direction in world degrees (docs/design.md §2).
    pub view: AzEl,
    /// Billboard size on screen relative to the image area (1 = fits).
    pub zoom: f64,
    /// BRDF, lights, environment, background and exposure; `lights[0]` is
    /// the one the mouse moves.
    pub shade: ShadeSpec,
    pub mip: MipChoice,
    pub interp: ViewInterp,
    /// Ambient occlusion in the live NDF (`--ao fast`, docs/design.md
    /// §4.10); its strength is the shading's `ao_strength`.
    pub ao: bool,
}

/// The light the viewer starts with when none is given: above and left of
/// the default view, in world axes so that orbiting does not move it.
pub const DEFAULT_LIGHT: Light = Light {
    az: 60.0,
    el: 45.0,
    intensity: 1.0,
};

impl Default for ViewState {
    /// `ndfi shade`'s defaults (view 30,20), with [`DEFAULT_LIGHT`].
    fn default() -> Self {
        ViewState {
            view: AzEl { az: 30.0, el: 20.0 },
            zoom: 1.0,
            shade: ShadeSpec {
                lights: vec![DEFAULT_LIGHT],
                ..ShadeSpec::default()
            },
            mip: MipChoice::Auto,
            interp: ViewInterp::Blend,
            ao: false,
        }
    }
}

/// Most elevation the orbit reaches: at ±90° the view basis switches to its
/// pole fallback, which would spin the image under the cursor.
pub const MAX_VIEW_EL: f64 = 89.0;

impl ViewState {
    /// Unit direction from the scene towards the camera.
    pub fn omega(&self) -> crate::math::Vec3 {
        self.view.direction()
    }

    /// The camera axes `ndfi shade` uses for this view (up hint +z).
    pub fn basis(&self) -> ViewBasis {
        ViewBasis::from_direction(self.omega(), UP)
    }

    /// Turns the view by degrees, azimuth wrapped to `(-180, 180]`,
    /// elevation clamped to `±MAX_VIEW_EL`.
    pub fn orbit(&mut self, daz: f64, del: f64) {
        self.view.az = wrap_deg(self.view.az + daz);
        self.view.el = (self.view.el + del).clamp(-MAX_VIEW_EL, MAX_VIEW_EL);
    }

    /// The light the mouse moves (added when the spec has none).
    pub fn light_mut(&mut self) -> &mut Light {
        if self.shade.lights.is_empty() {
            self.shade.lights.push(DEFAULT_LIGHT);
        }
        &mut self.shade.lights[0]
    }

    /// Moves the light by degrees (elevation clamped to ±90).
    pub fn move_light(&mut self, daz: f64, del: f64) {
        let l = self.light_mut();
        l.az = wrap_deg(l.az + daz);
        l.el = (l.el + del).clamp(-90.0, 90.0);
    }

    /// The `ndfi shade` command line that writes this view of `imposter` at
    /// `res × res` to `out`; it parses back to this state bit for bit.
    pub fn shade_command(&self, imposter: &Path, out: &Path, res: u32) -> String {
        format!(
            "ndfi shade {} -o {} --res {res} --view {} {} --mip {} --interp {}",
            shell_quote(&imposter.display().to_string()),
            shell_quote(&out.display().to_string()),
            self.view,
            self.shade.to_command_line(),
            mip_arg(self.mip),
            interp_arg(self.interp),
        )
    }
}

impl ViewState {
    /// The `ndfi render --method ndf` command line that writes the
    /// converged live NDF of `cam` (this state's view, seen through the
    /// viewer's window) shaded with this state to `out`: `--height` and
    /// `--zoom` only where they are not the defaults (a square at zoom 1).
    pub fn render_command(
        &self,
        data: &DataSource,
        out: &Path,
        cam: &Camera,
        params: &LiveParams,
    ) -> String {
        let (w, h) = (cam.width(), cam.height());
        let mut words: Vec<String> = vec![
            "ndfi".into(),
            "render".into(),
            data.path.display().to_string(),
            "--method".into(),
            "ndf".into(),
            "--res".into(),
            w.to_string(),
        ];
        if h != w {
            words.extend(["--height".into(), h.to_string()]);
        }
        if let Camera::Ortho(c) = cam {
            if c.zoom != 1.0 {
                words.extend(["--zoom".into(), c.zoom.to_string()]);
            }
        }
        words.extend([
            "--view".into(),
            self.view.to_string(),
            "--spp".into(),
            params.spp.to_string(),
            "--bins".into(),
            params.bins.to_string(),
            "--mapping".into(),
            params.mapping.name().into(),
        ]);
        if self.ao {
            words.extend(["--ao".into(), "fast".into()]);
        }
        words.extend(self.shade.to_args());
        words.extend(data.to_args());
        words.extend(["-o".into(), out.display().to_string()]);
        let quoted: Vec<String> = words.iter().map(|w| shell_quote(w)).collect();
        quoted.join(" ")
    }
}

fn wrap_deg(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_wraps_azimuth_and_clamps_elevation() {
        let mut s = ViewState::default();
        s.orbit(170.0, 100.0);
        assert_eq!(s.view.az, -160.0);
        assert_eq!(s.view.el, MAX_VIEW_EL);
        s.orbit(-20.0, -300.0);
        assert_eq!((s.view.az, s.view.el), (180.0, -MAX_VIEW_EL));
    }

    #[test]
    fn command_line_parses_back_to_the_state() {
        let mut s = ViewState::default();
        s.orbit(0.1, 1.0 / 3.0);
        s.move_light(1.0 / 7.0, 0.0);
        s.shade.exposure = -0.3;
        s.mip = MipChoice::Level(2);
        let cmd = s.shade_command(Path::new("a b.ndf"), Path::new("o.png"), 77);
        assert!(cmd.starts_with("ndfi shade 'a b.ndf' -o o.png --res 77 --view "));
        let words: Vec<&str> = cmd.split(' ').collect();
        let (shade, rest) = ShadeSpec::parse_args(&words).unwrap();
        assert_eq!(shade, s.shade);
        let at = |name: &str| rest[rest.iter().position(|w| w == name).unwrap() + 1].clone();
        assert_eq!(crate::spec::parse_az_el(&at("--view")).unwrap(), s.view);
        assert_eq!(crate::spec::parse_mip(&at("--mip")).unwrap(), s.mip);
        assert!(cmd.ends_with("--mip 2 --interp blend"));
    }

    #[test]
    fn render_command_carries_the_window_the_binning_and_the_input_options() {
        let mut s = ViewState::default();
        s.orbit(0.1, 1.0 / 3.0);
        s.shade.exposure = 1.5;
        let data = DataSource {
            path: "dump 1.gz".into(),
            input: InputSpec {
                frame: Some(2),
                radius: Some(1.43),
                radius_by_type: vec![
                    (crate::particles::TypeKey::Number(1), 1.43),
                    (crate::particles::TypeKey::Number(2), 0.7),
                ],
                ..InputSpec::default()
            },
        };
        let frame = crate::particles::BoundingSphere {
            center: crate::math::Vec3::new(1.0, 2.0, 3.0),
            radius: 4.0,
        };
        let params = LiveParams::default();
        let win = crate::live::window(810.0, [540.0, 560.0], 1024);
        let cam = crate::live::camera(frame, s.view, &win);
        let cmd = s.render_command(&data, Path::new("o.png"), &cam, &params);
        assert!(
            cmd.starts_with(
                "ndfi render 'dump 1.gz' --method ndf --res 540 --height 560 --zoom 1.5 --view "
            ),
            "{cmd}"
        );
        assert!(
            cmd.ends_with(" --radius 1.43 --radius-by-type 1:1.43,2:0.7 --frame 2 -o o.png"),
            "{cmd}"
        );
        assert!(cmd.contains(" --spp 4 --bins 8 --mapping equal-area --brdf lambert "));
        let words: Vec<&str> = cmd.split(' ').collect();
        let (shade, rest) = ShadeSpec::parse_args(&words).unwrap();
        assert_eq!(shade, s.shade);
        let at = |name: &str| rest[rest.iter().position(|w| w == name).unwrap() + 1].clone();
        assert_eq!(crate::spec::parse_az_el(&at("--view")).unwrap(), s.view);
        assert_eq!(
            crate::particles::RadiusRule::parse_by_type(&at("--radius-by-type")).unwrap(),
            data.input.radius_by_type
        );
        // A square that fits: neither --height nor --zoom.
        let cam = crate::live::camera(
            frame,
            s.view,
            &crate::live::window(300.0, [540.0, 560.0], 1024),
        );
        let cmd = s.render_command(&DataSource::default(), Path::new("o.png"), &cam, &params);
        assert!(!cmd.contains("--height") && !cmd.contains("--zoom") && !cmd.contains("--radius"));
    }
}
