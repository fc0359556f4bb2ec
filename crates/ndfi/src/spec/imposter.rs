//! The options of shading an imposter file (`ndfi shade`, Python's
//! `Imposter.shade`, the viewer): the output size, the mip level, the
//! interpolation between baked views and whether baked occlusion is shaded.
//! [`ImposterSpec::draw`] is their one shading path.

use super::options::{field, Choice, OptionDef, Options, SpecError};
use super::parse::{one_of, parse_mip};
use super::shade::ShadeSpec;
use crate::math::{Image, Vec3};
use crate::ndf::{render_imposter, Channel, Imposter, MipChoice, ViewInterp};
use crate::shade::Lighting;

/// Whether baked ambient occlusion is shaded (`--ao auto|on|off`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Toggle {
    /// Where the file holds it.
    Auto,
    /// Required: an error for a file without it.
    On,
    Off,
}

impl Toggle {
    pub const ALL: [Toggle; 3] = [Toggle::Auto, Toggle::On, Toggle::Off];

    pub fn name(self) -> &'static str {
        match self {
            Toggle::Auto => "auto",
            Toggle::On => "on",
            Toggle::Off => "off",
        }
    }
}

/// Largest output side of a shaded imposter.
pub const MAX_SHADE_SIDE: u32 = 16384;

/// How an imposter is shaded, beside the view and the shading options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImposterSpec {
    /// Output side in pixels (any size: the mip level follows the footprint).
    pub res: u32,
    pub mip: MipChoice,
    pub interp: ViewInterp,
    pub ao: Toggle,
}

impl Default for ImposterSpec {
    fn default() -> Self {
        ImposterSpec {
            res: 256,
            mip: MipChoice::Auto,
            interp: ViewInterp::Nearest,
            ao: Toggle::Auto,
        }
    }
}

fn interp_choices() -> Vec<Choice> {
    ViewInterp::ALL.map(|i| (i.name(), Some(i.help()))).to_vec()
}

fn toggle_choices() -> Vec<Choice> {
    Toggle::ALL.map(|t| (t.name(), None)).to_vec()
}

impl Options for ImposterSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value(
            "--res",
            "W",
            "Output size in pixels (any size: the mip level follows the footprint).",
        )
        .default("256"),
        OptionDef::value(
            "--mip",
            "auto|LEVEL",
            "Mip level: `auto` (from the footprint, blending two levels) or a level number.",
        )
        .default("auto"),
        OptionDef::value("--interp", "INTERP", "Directions between baked views.")
            .default("nearest")
            .choices(interp_choices),
        OptionDef::value(
            "--ao",
            "auto|on|off",
            "Ambient occlusion: auto (the file's, where it was baked with --ao), on (an error \
             for a file without occlusion sums) or off (shade without them).",
        )
        .default("auto")
        .choices(toggle_choices),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--res" => {
                self.res = field(name, v, |s| match s.parse::<u32>() {
                    Ok(n) if (1..=MAX_SHADE_SIDE).contains(&n) => Ok(n),
                    _ => Err(format!("not a whole number in 1..={MAX_SHADE_SIDE}")),
                })?
            }
            "--mip" => self.mip = field(name, v, parse_mip)?,
            "--interp" => self.interp = field(name, v, super::parse::parse_interp)?,
            "--ao" => self.ao = field(name, v, |s| one_of(&Toggle::ALL, Toggle::name, s))?,
            _ => return Ok(false),
        }
        Ok(true)
    }
}

impl ImposterSpec {
    /// Applies `--ao` to `imp`: switches its occlusion off, or requires it.
    pub fn apply(&self, imp: &mut Imposter) -> Result<(), SpecError> {
        match self.ao {
            Toggle::On if !imp.has(Channel::Occlusion) => Err(SpecError::Invalid(format!(
                "{}: --ao on, but the file holds no ambient occlusion (bake it with --ao rays|fast)",
                imp.path().display()
            ))),
            Toggle::Off => {
                imp.set_occlusion(false);
                Ok(())
            }
            _ => {
                imp.set_occlusion(true);
                Ok(())
            }
        }
    }

    /// `imp` seen from `omega`, shaded by `shade` under `lighting`, exposed:
    /// the one shading path of an imposter (after [`Self::apply`]).
    pub fn draw(
        &self,
        imp: &Imposter,
        omega: Vec3,
        shade: &ShadeSpec,
        lighting: &Lighting,
    ) -> Image {
        let glyph = shade.glyph();
        let mut img = render_imposter(
            imp,
            omega,
            self.res,
            glyph.brdf(),
            lighting,
            self.mip,
            self.interp,
        );
        shade.expose(&mut img);
        img
    }
}
