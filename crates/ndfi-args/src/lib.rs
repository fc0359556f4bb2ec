//! The clap arguments of the ndfi binaries (`ndfi`, `ndfi-viewer`), built
//! from the option tables of [`ndfi::spec`]: each option's name, value,
//! help and default are the table's, and its value is parsed by the spec's
//! own [`Options::set`], so the CLI, the viewer and the Python package
//! cannot spell, document or read an option differently.
//!
//! `#[command(flatten)] shade: Opts<ShadeSpec>` adds the shading options
//! to a derived parser; `Opts<BakeSpec, Bake>` adds the bake's with a
//! `--bake-` prefix (the viewer bakes beside its own live NDF options).

#![forbid(unsafe_code)]

use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::parser::ValueSource;
use clap::{Arg, ArgAction, ArgMatches, Command};
use ndfi::spec::{OptionDef, Options, Takes};

/// A prefix for a spec's option names (`--bake-res` for `--res`).
pub trait Prefix {
    const PREFIX: &'static str;
    /// The heading the options are listed under in `--help`.
    const HEADING: Option<&'static str> = None;
}

/// No prefix: the options as the tables name them.
#[derive(Clone, Debug, Default)]
pub struct Plain;
impl Prefix for Plain {
    const PREFIX: &'static str = "";
}

/// `--bake-…`.
#[derive(Clone, Debug, Default)]
pub struct Bake;
impl Prefix for Bake {
    const PREFIX: &'static str = "bake-";
    const HEADING: Option<&'static str> =
        Some("Bake first (--bake-res W: bake INPUT into an imposter, as `ndfi bake` does, and view that)");
}

/// A spec filled from the command line, and which of its options were
/// given there.
#[derive(Clone, Debug)]
pub struct Opts<T, P = Plain> {
    pub spec: T,
    given: Vec<&'static str>,
    _prefix: PhantomData<P>,
}

impl<T: Default, P> Default for Opts<T, P> {
    fn default() -> Self {
        Opts {
            spec: T::default(),
            given: Vec::new(),
            _prefix: PhantomData,
        }
    }
}

impl<T, P> Deref for Opts<T, P> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.spec
    }
}

impl<T, P> DerefMut for Opts<T, P> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.spec
    }
}

impl<T: Clone, P> Opts<T, P> {
    /// The spec (a copy).
    pub fn spec(&self) -> T {
        self.spec.clone()
    }

    /// Whether the option `name` (the table's, e.g. `--res`) was given on
    /// the command line.
    pub fn given(&self, name: &str) -> bool {
        self.given.contains(&name)
    }
}

/// The clap id and long name of `d` under prefix `P`.
fn long<P: Prefix>(d: &OptionDef) -> String {
    format!("{}{}", P::PREFIX, d.long())
}

/// The help paragraph as clap's derive writes a doc comment: without its
/// final full stop.
fn help_of(d: &OptionDef) -> &'static str {
    d.help.strip_suffix('.').unwrap_or(d.help)
}

/// The clap argument of `d`, its value checked by `T::set` at parse time
/// (so the error is clap's usage error, naming the option).
fn arg_of<T: Options + Send + Sync + 'static, P: Prefix>(d: &'static OptionDef) -> Arg {
    let mut arg = Arg::new(long::<P>(d))
        .long(long::<P>(d))
        .help(help_of(d))
        .help_heading(P::HEADING);
    if let Some(h) = d.long_help {
        arg = arg.long_help(h());
    }
    // Shown as clap shows a default; only values given on the command line
    // are applied (the spec's `Default` is the default, tested to agree).
    if let Some(v) = d.default {
        arg = arg.default_value(v);
    }
    for c in d.conflicts {
        if let Some(other) = T::option(c) {
            arg = arg.conflicts_with(long::<P>(other));
        }
    }
    if d.takes == Takes::Flag {
        return arg.action(ArgAction::SetTrue);
    }
    let check = move |v: &str| -> Result<String, String> {
        let mut probe = T::default();
        match probe.set(d.name, v) {
            Ok(_) => Ok(v.to_string()),
            Err(e) => Err(match e {
                ndfi::spec::SpecError::BadValue { reason, .. } => reason,
                e => e.to_string(),
            }),
        }
    };
    arg = arg
        .value_name(d.value_name)
        .allow_hyphen_values(d.hyphen)
        .action(match d.takes {
            Takes::Repeated => ArgAction::Append,
            _ => ArgAction::Set,
        });
    match d.choices {
        Some(c) => {
            let values: Vec<PossibleValue> = c()
                .into_iter()
                .map(|(n, h)| match h {
                    Some(h) => PossibleValue::new(n).help(h),
                    None => PossibleValue::new(n),
                })
                .collect();
            arg.value_parser(PossibleValuesParser::new(values).try_map(move |s| check(&s)))
        }
        None => arg.value_parser(check),
    }
}

impl<T, P> clap::FromArgMatches for Opts<T, P>
where
    T: Options + Send + Sync + 'static,
    P: Prefix,
{
    fn from_arg_matches(m: &ArgMatches) -> Result<Self, clap::Error> {
        let mut o = Opts::<T, P>::default();
        o.update_from_arg_matches(m)?;
        Ok(o)
    }

    fn update_from_arg_matches(&mut self, m: &ArgMatches) -> Result<(), clap::Error> {
        for d in T::OPTIONS {
            let id = long::<P>(d);
            if m.value_source(&id) != Some(ValueSource::CommandLine) {
                continue;
            }
            self.given.push(d.name);
            if d.takes == Takes::Flag {
                self.spec.set_flag(d.name);
                continue;
            }
            for v in m.get_many::<String>(&id).into_iter().flatten() {
                // Checked by the value parser already: this cannot fail.
                self.spec
                    .set(d.name, v)
                    .map_err(|e| clap::Error::raw(clap::error::ErrorKind::InvalidValue, e))?;
            }
        }
        Ok(())
    }
}

impl<T, P> clap::Args for Opts<T, P>
where
    T: Options + Send + Sync + 'static,
    P: Prefix,
{
    fn augment_args(cmd: Command) -> Command {
        T::OPTIONS
            .iter()
            .fold(cmd, |cmd, d| cmd.arg(arg_of::<T, P>(d)))
    }

    fn augment_args_for_update(cmd: Command) -> Command {
        Self::augment_args(cmd)
    }
}

/// The help paragraph of `T`'s option `name`, for a front end that declares
/// one option of a spec with a default of its own (the viewer's `--interp`).
///
/// # Panics
/// If `T` has no option `name` (a programming error, caught by any test
/// that builds the command).
pub fn help<T: Options>(name: &str) -> &'static str {
    help_of(T::option(name).unwrap_or_else(|| panic!("no option {name}")))
}

/// A value parser of `T`'s option `name` that reads the value with `T::set`
/// into a default spec and returns the field `get` picks: one option of a
/// spec, parsed as the spec parses it.
pub fn field_parser<T, V>(name: &'static str, get: fn(&T) -> V) -> impl TypedValueParser<Value = V>
where
    T: Options + Send + Sync + 'static,
    V: Clone + Send + Sync + 'static,
{
    clap::builder::StringValueParser::new().try_map(move |v| {
        let mut t = T::default();
        match t.set(name, &v) {
            Ok(true) => Ok(get(&t)),
            Ok(false) => Err(format!("{name} is no option of this spec")),
            Err(ndfi::spec::SpecError::BadValue { reason, .. }) => Err(reason),
            Err(e) => Err(e.to_string()),
        }
    })
}

/// A parser for one of a library enum's values, by the names and help lines
/// the library defines, for the few options that are no spec's (the CLI's
/// `--split`, `--interp`, …).
pub fn choice_parser<T: Copy + Send + Sync + 'static>(
    all: &[T],
    name: fn(T) -> &'static str,
    help: fn(T) -> Option<&'static str>,
) -> impl TypedValueParser<Value = T> {
    let all = all.to_vec();
    let values: Vec<PossibleValue> = all
        .iter()
        .map(|&v| {
            let p = PossibleValue::new(name(v));
            match help(v) {
                Some(h) => p.help(h),
                None => p,
            }
        })
        .collect();
    PossibleValuesParser::new(values).map(move |s| {
        *all.iter()
            .find(|&&v| name(v) == s)
            .expect("the parser accepts only these names")
    })
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use ndfi::spec::{
        parse_words, AoSpec, BakeSpec, InputSpec, RenderSpec, ShadeSpec, ViewSpec, VolumeSpec,
    };

    use super::*;

    #[derive(Parser, Debug)]
    struct All {
        #[command(flatten)]
        shade: Opts<ShadeSpec>,
        #[command(flatten)]
        view: Opts<ViewSpec>,
        #[command(flatten)]
        input: Opts<InputSpec>,
        #[command(flatten)]
        ao: Opts<AoSpec>,
        #[command(flatten)]
        volume: Opts<VolumeSpec>,
        #[command(flatten)]
        bake: Opts<BakeSpec, Bake>,
    }

    fn parse(w: &[&str]) -> Result<All, clap::Error> {
        All::try_parse_from(std::iter::once("t").chain(w.iter().copied()))
    }

    /// No options: every spec's own default.
    #[test]
    fn defaults_are_the_specs() {
        let a = parse(&[]).unwrap();
        assert_eq!(a.shade.spec, ShadeSpec::default());
        assert_eq!(a.view.spec, ViewSpec::default());
        assert_eq!(a.input.spec, InputSpec::default());
        assert_eq!(a.ao.spec, AoSpec::default());
        assert_eq!(a.volume.spec, VolumeSpec::default());
        assert_eq!(a.bake.spec, BakeSpec::default());
        assert!(!a.bake.given("--res"));
    }

    /// clap and the spec's own word parser read the same words to the same
    /// spec, repeated options in order, inline values and flags included.
    #[test]
    fn clap_reads_what_the_spec_reads() {
        let words = [
            "--brdf=blinn-phong",
            "--normalized",
            "--albedo",
            "0.1,0.30000001,1e-45",
            "--light=-179.99999999999997,-0.0,0.1",
            "--light",
            "90,45",
            "--env",
            "sky map.hdr",
            "--env-rotate",
            "-33.333333333333336",
            "--background",
            "0.2,0.4,0.6,0.99999994",
            "--exposure",
            "-1.5",
            "--ao-strength",
            "0.25",
        ];
        let a = parse(&words).unwrap();
        let (spec, rest) = parse_words::<ShadeSpec, _>(&words).unwrap();
        assert!(rest.is_empty());
        assert_eq!(format!("{:?}", a.shade.spec), format!("{spec:?}"));
        assert_eq!(a.shade.lights.len(), 2);
        let view = ["--view=-12.5,80", "--zoom", "2.5", "--pan=0.25,-0.5"];
        let v = parse(&view).unwrap();
        assert_eq!(v.view.spec, parse_words::<ViewSpec, _>(&view).unwrap().0);
        let input = ["--frame", "3", "--color-by", "intensity", "--range=-1,2"];
        let i = parse(&input).unwrap();
        assert_eq!(i.input.spec, parse_words::<InputSpec, _>(&input).unwrap().0);
    }

    /// A prefixed spec takes its options under the prefix only, and says
    /// which were given.
    #[test]
    fn prefixed_options_and_given() {
        let a = parse(&["--bake-res", "64", "--bake-hemisphere"]).unwrap();
        assert_eq!(a.bake.res, 64);
        assert!(a.bake.hemisphere && a.bake.given("--res") && !a.bake.given("--views"));
        assert!(parse(&["--res", "64"]).is_err());
    }

    /// Bad values and conflicts are clap's usage errors, with the spec's
    /// reason.
    #[test]
    fn bad_values_are_usage_errors() {
        let e = parse(&["--roughness", "0"]).unwrap_err();
        assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation);
        assert!(e.to_string().contains("must be a positive number"), "{e}");
        let e = parse(&["--brdf", "lambrt"]).unwrap_err();
        assert_eq!(e.kind(), clap::error::ErrorKind::InvalidValue);
        assert!(parse(&["--view", "1,2", "--dir", "1,0,0"]).is_err());
        // A default is no conflict.
        assert_eq!(parse(&["--dir", "1,0,0"]).unwrap().view.dir.unwrap().x, 1.0);
        assert!(parse(&["--zoom", "1", "--zoom", "2"]).is_err());
    }

    /// The render options parse too (the CLI flattens them into `render`).
    #[test]
    fn render_options() {
        #[derive(Parser)]
        struct R {
            #[command(flatten)]
            r: Opts<RenderSpec>,
        }
        let r = R::try_parse_from(["t", "--method", "ndf", "--spp", "2", "--no-colors"]).unwrap();
        assert_eq!(r.r.method, ndfi::spec::Method::Ndf);
        assert_eq!(r.r.live_params().spp, 2);
        assert!(r.r.no_colors);
        assert!(R::try_parse_from(["t", "--spp", "65"]).is_err());
    }
}
