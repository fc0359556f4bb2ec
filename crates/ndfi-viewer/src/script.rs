//! `--script`: scripted interaction for tests and benchmarks, one step per
//! frame, so that a scripted run goes through the same per-frame path as a
//! person dragging the mouse.
//!
//! Steps are separated by `;`; a step may end in `*N` to repeat it on `N`
//! consecutive frames (`orbit 2,0*60` orbits for 60 frames).
//!
//! | step | effect |
//! |---|---|
//! | `orbit DAZ,DEL` | turn the view by degrees |
//! | `view AZ,EL` | set the view |
//! | `zoom F` | multiply the zoom by `F` |
//! | `light AZ,EL[,I]` | set the light, as `--light` |
//! | `move-light DAZ,DEL` | turn the light by degrees |
//! | `brdf NAME`, `env NAME`, `env-intensity X`, `exposure STOPS`, `roughness R` | panel values, as the options |
//! | `mip auto\|L`, `interp nearest\|blend` | overrides |
//! | `show imposter\|direct\|split` | comparison mode |
//! | `color-by NAME`, `colormap NAME` | the colour panel, as `--color-by`, `--colormap` |
//! | `wait` | a frame with no change |

use ndfi::color::{ColorBy, Colormap};
use ndfi::ndf::{MipChoice, ViewInterp};
use ndfi::spec::{
    finite, parse_brdf, parse_env, parse_interp, parse_light, parse_list, parse_mip, positive_f32,
    BrdfKind, Env, Light,
};

use crate::state::ViewState;

/// What the central area shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Show {
    Imposter,
    /// Direct 1-spp ray casting of the particles (needs the data).
    Direct,
    /// Both side by side.
    Split,
}

impl Show {
    pub fn parse(s: &str) -> Option<Show> {
        match s {
            "imposter" => Some(Show::Imposter),
            "direct" => Some(Show::Direct),
            "split" => Some(Show::Split),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Orbit(f64, f64),
    View(f64, f64),
    Zoom(f64),
    Light(Light),
    MoveLight(f64, f64),
    Brdf(BrdfKind),
    Env(Env),
    EnvIntensity(f32),
    Exposure(f32),
    Roughness(f32),
    Mip(MipChoice),
    Interp(ViewInterp),
    Show(Show),
    /// The colour panel's choices; the app applies them to the particles.
    ColorBy(ColorBy),
    Colormap(Colormap),
    Wait,
}

impl Step {
    /// Applies the step; `show` is the viewer's comparison mode.
    pub fn apply(&self, s: &mut ViewState, show: &mut Show) {
        match self {
            Step::Orbit(a, e) => s.orbit(*a, *e),
            Step::View(a, e) => {
                s.view.az = 0.0;
                s.view.el = 0.0;
                s.orbit(*a, *e);
            }
            Step::Zoom(f) => s.zoom = (s.zoom * f).clamp(MIN_ZOOM, MAX_ZOOM),
            Step::Light(l) => {
                *s.light_mut() = Light {
                    az: 0.0,
                    el: 0.0,
                    ..*l
                };
                s.move_light(l.az, l.el);
            }
            Step::MoveLight(a, e) => s.move_light(*a, *e),
            Step::Brdf(b) => s.shade.brdf = *b,
            Step::Env(e) => s.shade.env = e.clone(),
            Step::EnvIntensity(x) => s.shade.env_intensity = *x,
            Step::Exposure(x) => s.shade.exposure = *x,
            Step::Roughness(r) => s.shade.roughness = *r,
            Step::Mip(m) => s.mip = *m,
            Step::Interp(i) => s.interp = *i,
            Step::Show(v) => *show = *v,
            // Colours belong to the particles, not the view: see `ViewerApp`.
            Step::ColorBy(_) | Step::Colormap(_) | Step::Wait => {}
        }
    }
}

/// Zoom range: from a billboard 1/64 of the image area (coarse mips) to 16×.
pub use ndfi::live::session::{MAX_ZOOM, MIN_ZOOM};
/// Most frames one `*N` may repeat a step (a typo must not queue billions).
pub const MAX_REPEAT: usize = 100_000;

/// Parses a script into one step per frame.
pub fn parse(script: &str) -> Result<Vec<Step>, String> {
    let mut out = Vec::new();
    for (k, raw) in script.split(';').enumerate() {
        let raw = raw.trim();
        if raw.is_empty() {
            continue;
        }
        let err = |m: String| format!("script step {} `{raw}`: {m}", k + 1);
        let (body, times) = match raw.rsplit_once('*') {
            Some((b, n)) => {
                let n: usize = n
                    .trim()
                    .parse()
                    .map_err(|_| err("bad repeat count".into()))?;
                if !(1..=MAX_REPEAT).contains(&n) {
                    return Err(err(format!("repeat must be in 1..={MAX_REPEAT}")));
                }
                (b.trim(), n)
            }
            None => (raw, 1),
        };
        let step = parse_step(body).map_err(err)?;
        out.extend(std::iter::repeat_n(step, times));
    }
    Ok(out)
}

fn parse_step(s: &str) -> Result<Step, String> {
    let (verb, arg) = s.split_once(char::is_whitespace).unwrap_or((s, ""));
    let arg = arg.trim();
    let nums = |min, max| parse_list::<f64>(arg, min, max);
    let positive = || -> Result<f64, String> {
        let v = nums(1, 1)?[0];
        if v > 0.0 {
            Ok(v)
        } else {
            Err("expected a positive number".into())
        }
    };
    Ok(match verb {
        "orbit" => {
            let v = nums(2, 2)?;
            Step::Orbit(v[0], v[1])
        }
        "view" => {
            let v = nums(2, 2)?;
            Step::View(v[0], v[1])
        }
        "zoom" => Step::Zoom(positive()?),
        "light" => Step::Light(parse_light(arg)?),
        "move-light" => {
            let v = nums(2, 2)?;
            Step::MoveLight(v[0], v[1])
        }
        "brdf" => Step::Brdf(parse_brdf(arg)?),
        "env" => Step::Env(parse_env(arg)?),
        "env-intensity" => Step::EnvIntensity(finite::<f32>(arg)?.max(0.0)),
        "exposure" => Step::Exposure(finite(arg)?),
        "roughness" => Step::Roughness(positive_f32(arg)?),
        "mip" => Step::Mip(parse_mip(arg)?),
        "interp" => Step::Interp(parse_interp(arg)?),
        "show" => Step::Show(Show::parse(arg).ok_or("expected imposter, direct or split")?),
        "color-by" => Step::ColorBy(ColorBy::parse(arg)?),
        "colormap" => Step::Colormap(
            Colormap::from_name(arg).ok_or_else(|| format!("`{arg}` is not a colour map"))?,
        ),
        "wait" => Step::Wait,
        _ => return Err(format!("unknown step `{verb}`")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_repeat_and_apply_in_order() {
        let steps = parse("orbit 20,10; zoom 2 ; light 45,30,2; orbit 1,0*3;").unwrap();
        assert_eq!(steps.len(), 6);
        let (mut s, mut show) = (ViewState::default(), Show::Imposter);
        for st in &steps {
            st.apply(&mut s, &mut show);
        }
        assert_eq!((s.view.az, s.view.el, s.zoom), (53.0, 30.0, 2.0));
        assert_eq!(
            s.shade.lights,
            [Light {
                az: 45.0,
                el: 30.0,
                intensity: 2.0
            }]
        );
        // As `--light`: an omitted intensity is 1, exposure is in stops.
        let mut s = ViewState::default();
        for st in &parse("light 10,20; exposure -1.5; brdf ggx").unwrap() {
            st.apply(&mut s, &mut show);
        }
        assert_eq!(s.shade.lights[0].intensity, 1.0);
        assert_eq!((s.shade.exposure, s.shade.brdf), (-1.5, BrdfKind::Ggx));
    }

    #[test]
    fn bad_steps_name_the_step() {
        let e = parse("orbit 1,2; fly 3").unwrap_err();
        assert!(e.contains("step 2 `fly 3`"), "{e}");
        assert!(parse("orbit 1").is_err());
        assert!(parse("zoom -1").is_err());
        assert!(parse("wait*0").is_err());
        assert!(parse("wait*1000000000").is_err());
    }
}
