//! The one declaration of every user-facing option: each spec lists its
//! options once ([`Options::OPTIONS`]: name, value, help, default), and
//! parses a value once ([`Options::set`]). The CLI and the viewer build
//! their clap arguments from these tables (crate `ndfi-args`), and the
//! Python package maps keywords onto the same `set`, so no front end can
//! spell, document or parse an option differently from another.

use std::fmt;

/// How an option takes its value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Takes {
    /// `--name VALUE`, at most once.
    Value,
    /// `--name VALUE`, any number of times, in order (`--light`).
    Repeated,
    /// `--name`, no value.
    Flag,
}

/// One of a closed set of values, with a help line where the name alone
/// does not say it.
pub type Choice = (&'static str, Option<&'static str>);

/// One option as every front end shows it.
#[derive(Clone, Copy, Debug)]
pub struct OptionDef {
    /// `--name`, as the CLI spells it (Python: `name` with `_` for `-`).
    pub name: &'static str,
    /// The value's placeholder in help (`RGB`, `AZ,EL`); empty for a flag.
    pub value_name: &'static str,
    /// The help paragraph (its first sentence is the short help).
    pub help: &'static str,
    /// The default as a value, when there is one to show; the spec's
    /// `Default` means exactly this (tested).
    pub default: Option<&'static str>,
    pub takes: Takes,
    /// A longer help text, built from the library's own lists.
    pub long_help: Option<fn() -> String>,
    /// The closed set of values, for help and suggestions.
    pub choices: Option<fn() -> Vec<Choice>>,
    /// The value may begin with `-` (negative numbers).
    pub hyphen: bool,
    /// Options of the same spec this one cannot be given with.
    pub conflicts: &'static [&'static str],
}

impl OptionDef {
    /// An option taking one value.
    pub const fn value(name: &'static str, value_name: &'static str, help: &'static str) -> Self {
        OptionDef {
            name,
            value_name,
            help,
            default: None,
            takes: Takes::Value,
            long_help: None,
            choices: None,
            hyphen: false,
            conflicts: &[],
        }
    }

    /// A flag.
    pub const fn flag(name: &'static str, help: &'static str) -> Self {
        OptionDef {
            takes: Takes::Flag,
            ..Self::value(name, "", help)
        }
    }

    pub const fn default(self, d: &'static str) -> Self {
        OptionDef {
            default: Some(d),
            ..self
        }
    }

    pub const fn long_help(self, h: fn() -> String) -> Self {
        OptionDef {
            long_help: Some(h),
            ..self
        }
    }

    pub const fn repeated(self) -> Self {
        OptionDef {
            takes: Takes::Repeated,
            ..self
        }
    }

    pub const fn choices(self, c: fn() -> Vec<Choice>) -> Self {
        OptionDef {
            choices: Some(c),
            ..self
        }
    }

    /// Allows negative numbers as the value.
    pub const fn signed(self) -> Self {
        OptionDef {
            hyphen: true,
            ..self
        }
    }

    pub const fn conflicts(self, c: &'static [&'static str]) -> Self {
        OptionDef {
            conflicts: c,
            ..self
        }
    }

    /// The name without its dashes (clap's id and long name).
    pub fn long(&self) -> &'static str {
        self.name.trim_start_matches("--")
    }

    /// The Python keyword.
    pub fn keyword(&self) -> String {
        self.long().replace('-', "_")
    }
}

/// A spec whose fields are set from options: the defaults are the spec's
/// `Default`, each given option is applied in command-line order.
pub trait Options: Default + Clone {
    /// Every option [`Options::set`] and [`Options::set_flag`] take.
    const OPTIONS: &'static [OptionDef];

    /// Sets the value option `name` (e.g. `--albedo`) from `value`;
    /// `Ok(false)` when `name` is none of this spec's value options.
    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError>;

    /// Sets the flag `name`; `false` when `name` is none of this spec's flags.
    fn set_flag(&mut self, _name: &str) -> bool {
        false
    }

    /// The option named `name`.
    fn option(name: &str) -> Option<&'static OptionDef> {
        Self::OPTIONS.iter().find(|d| d.name == name)
    }
}

/// Why options do not make a spec. Every kind is the caller's mistake:
/// the Python package raises `ValueError` for it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SpecError {
    /// A value the option does not take.
    BadValue {
        option: String,
        value: String,
        reason: String,
    },
    /// An option given without its value.
    MissingValue { option: String },
    /// Options each valid alone that do not go together, or parameters out
    /// of their range.
    Invalid(String),
}

impl SpecError {
    /// A bad `value` of `option`, for the reason a value parser gave.
    pub fn bad_value(option: &str, value: &str, reason: impl Into<String>) -> Self {
        SpecError::BadValue {
            option: option.into(),
            value: value.into(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SpecError::BadValue {
                option,
                value,
                reason,
            } => write!(f, "{option} {value}: {reason}"),
            SpecError::MissingValue { option } => write!(f, "{option} needs a value"),
            SpecError::Invalid(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SpecError {}

/// Applies `parse(value)` to a field, naming the option and the value in
/// the error: the one adapter between a value parser and a spec's `set`.
pub fn field<T>(
    name: &str,
    value: &str,
    parse: impl FnOnce(&str) -> Result<T, String>,
) -> Result<T, SpecError> {
    parse(value).map_err(|reason| SpecError::bad_value(name, value, reason))
}

/// Reads the options of `T` out of `args` (`--name value` or
/// `--name=value`), starting from the defaults; returns the spec and the
/// other words in order.
pub fn parse_words<T: Options, S: AsRef<str>>(args: &[S]) -> Result<(T, Vec<String>), SpecError> {
    let mut spec = T::default();
    let mut rest = Vec::new();
    let mut it = args.iter().map(AsRef::as_ref);
    while let Some(word) = it.next() {
        let (name, inline) = match word.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n, Some(v)),
            _ => (word, None),
        };
        match T::option(name).map(|d| d.takes) {
            None => rest.push(word.to_string()),
            Some(Takes::Flag) if inline.is_none() => {
                spec.set_flag(name);
            }
            Some(Takes::Flag) => {
                return Err(SpecError::Invalid(format!("{name} takes no value")));
            }
            Some(_) => {
                let value = match inline {
                    Some(v) => v,
                    None => it.next().ok_or_else(|| SpecError::MissingValue {
                        option: name.into(),
                    })?,
                };
                spec.set(name, value)?;
            }
        }
    }
    Ok((spec, rest))
}

/// Checks `T`'s table against its `set`: each option is known to it, and
/// each stated default parses to the spec's own default. The test of every
/// spec calls this, so a table and its parser cannot drift apart.
pub fn check_table<T: Options + PartialEq + fmt::Debug>() -> Result<(), String> {
    let mut seen = std::collections::HashSet::new();
    for d in T::OPTIONS {
        if !seen.insert(d.name) {
            return Err(format!("{} declared twice", d.name));
        }
        if d.takes == Takes::Flag {
            if !T::default().set_flag(d.name) {
                return Err(format!("{}: set_flag does not take it", d.name));
            }
            continue;
        }
        let probe = d.default.unwrap_or("");
        let mut t = T::default();
        match t.set(d.name, probe) {
            Ok(false) => return Err(format!("{}: set does not take it", d.name)),
            Ok(true) if d.default.is_some() && t != T::default() => {
                return Err(format!(
                    "{}: the stated default {probe:?} is not the spec's",
                    d.name
                ))
            }
            Err(e) if d.default.is_some() => return Err(format!("{}: {e}", d.name)),
            _ => {}
        }
        if let (Some(c), Some(dflt)) = (d.choices, d.default) {
            if !c().iter().any(|(n, _)| *n == dflt) {
                return Err(format!("{}: default {dflt} is not a choice", d.name));
            }
        }
    }
    Ok(())
}
