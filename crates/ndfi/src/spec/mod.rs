//! The meaning of every user-facing option, in one place. Each spec
//! ([`ShadeSpec`], [`ViewSpec`], [`InputSpec`], [`AoSpec`], [`BakeSpec`],
//! [`VolumeSpec`], [`RenderSpec`], [`ImposterSpec`]) declares its options once in a table
//! ([`Options::OPTIONS`]: name, value, help, default) and parses them once
//! ([`Options::set`]); the CLI and the viewer build their clap arguments
//! from the tables (crate `ndfi-args`), and the Python package maps its
//! keywords onto the same `set`. [`render::draw`] is the one render path
//! of particles, [`ImposterSpec::draw`] the one shading path of an imposter.
//!
//! [`ShadeSpec::to_args`] prints every field with Rust's shortest
//! round-trip float form, and [`parse_words`] reads those options back, so
//! a printed command line reproduces the spec bit for bit.

mod bake;
mod imposter;
mod input;
mod options;
mod parse;
pub mod render;
mod shade;
mod view;
mod volume;

pub use bake::{
    parse_ao, parse_ao_distance, parse_ao_rays, parse_dtype, parse_mapping, parse_repr, repr_help,
    AoSpec, BakeSpec,
};
pub use imposter::{ImposterSpec, Toggle, MAX_SHADE_SIDE};
pub use input::{InputSpec, ReadError};
pub use options::{check_table, field, parse_words, Choice, OptionDef, Options, SpecError, Takes};
pub use parse::{
    finite, interp_arg, mip_arg, parse_blend, parse_fov, parse_interp, parse_list, parse_mip,
    parse_pan, parse_range, parse_rgb, parse_rgba, parse_vec3, positive_f32, positive_f64,
    shell_quote,
};
pub use render::{Method, Prepared, RenderError, RenderRequest, RenderSpec, RenderStats, Rendered};
pub use shade::{
    parse_ao_strength, parse_brdf, parse_env, parse_light, parse_light_frame, BrdfKind, Env,
    EnvSourceError, Glyph, Light, LightFrame, ShadeSpec,
};
pub use view::{parse_az_el, AzEl, ViewSpec};
pub use volume::VolumeSpec;

#[cfg(test)]
mod tests {
    use super::*;

    /// Every table agrees with its parser: names known, defaults the
    /// spec's own, no option declared twice.
    #[test]
    fn option_tables_match_their_parsers() {
        check_table::<ShadeSpec>().unwrap();
        check_table::<ViewSpec>().unwrap();
        check_table::<InputSpec>().unwrap();
        check_table::<AoSpec>().unwrap();
        check_table::<BakeSpec>().unwrap();
        check_table::<VolumeSpec>().unwrap();
        check_table::<RenderSpec>().unwrap();
        check_table::<ImposterSpec>().unwrap();
    }

    /// A wrong default in a table fails the check (the check can fail).
    #[test]
    fn a_table_default_that_lies_is_caught() {
        #[derive(Clone, Default, Debug, PartialEq)]
        struct Lies(u32);
        impl Options for Lies {
            const OPTIONS: &'static [OptionDef] =
                &[OptionDef::value("--n", "N", "A count.").default("3")];
            fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
                if name != "--n" {
                    return Ok(false);
                }
                self.0 = field(name, value, |v| v.parse().map_err(|_| "no".to_string()))?;
                Ok(true)
            }
        }
        assert!(check_table::<Lies>()
            .unwrap_err()
            .contains("not the spec's"));
    }

    /// The errors say which option and value, in fields (Python rephrases
    /// them as keywords without parsing the message).
    #[test]
    fn bad_values_are_typed() {
        let mut s = ShadeSpec::default();
        assert_eq!(
            s.set("--roughness", "0"),
            Err(SpecError::bad_value(
                "--roughness",
                "0",
                "0 must be a positive number"
            ))
        );
        assert_eq!(
            parse_words::<ViewSpec, _>(&["--zoom"]).unwrap_err(),
            SpecError::MissingValue {
                option: "--zoom".into()
            }
        );
    }
}
