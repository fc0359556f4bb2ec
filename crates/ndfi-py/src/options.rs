//! Keyword options: each keyword is the CLI option of the same name
//! (`env_rotate=` is `--env-rotate`), turned into the words the CLI would
//! read and given to the spec that declares it ([`ndfi::spec::Options`]),
//! so names, defaults, parsing and messages are the CLI's.

use std::path::PathBuf;

use ndfi::spec::{OptionDef, Options, Takes};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyString, PyTuple};

use crate::errors::{py_name, spec_error};

/// One keyword argument as the CLI's words: `albedo=(1, 0.5, 0.2)` is
/// `--albedo 1,0.5,0.2`; a list of tuples repeats the option (`light=[…]`);
/// `True` is a flag; `None` and `False` leave the default.
pub(crate) struct Word {
    pub name: String,
    pub values: Vec<String>,
    pub flag: bool,
}

fn scalar_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyString>() {
        return v.extract();
    }
    // Numbers (numpy's too) in Rust's shortest round-trip form, which the
    // CLI's parsers read back to the same bits; numpy 2 scalars' repr would
    // be `np.float64(…)`.
    if let Ok(i) = v.extract::<i64>() {
        return Ok(i.to_string());
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(f.to_string());
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(p.to_string_lossy().into_owned());
    }
    Ok(v.str()?.to_string())
}

fn is_seq(v: &Bound<'_, PyAny>) -> bool {
    v.is_instance_of::<PyTuple>() || v.is_instance_of::<PyList>()
}

/// One option value: a sequence as `a,b,c`, else the scalar's text.
fn value_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if !is_seq(v) {
        return scalar_text(v);
    }
    let items = v
        .try_iter()?
        .map(|x| scalar_text(&x?))
        .collect::<PyResult<Vec<_>>>()?;
    Ok(items.join(","))
}

pub(crate) fn words(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<Word>> {
    let mut out = Vec::new();
    let Some(kwargs) = kwargs else {
        return Ok(out);
    };
    for (k, v) in kwargs.iter() {
        let name = format!("--{}", k.extract::<String>()?.replace('_', "-"));
        if v.is_none() {
            continue;
        }
        if v.is_instance_of::<PyBool>() {
            if v.extract::<bool>()? {
                out.push(Word {
                    name,
                    values: Vec::new(),
                    flag: true,
                });
            }
            continue;
        }
        // A list of sequences: the option once for each.
        let repeated =
            v.is_instance_of::<PyList>() && v.try_iter()?.any(|x| x.is_ok_and(|x| is_seq(&x)));
        let values = if repeated {
            v.try_iter()?
                .map(|x| value_text(&x?))
                .collect::<PyResult<Vec<_>>>()?
        } else {
            vec![value_text(&v)?]
        };
        out.push(Word {
            name,
            values,
            flag: false,
        });
    }
    Ok(out)
}

/// A spec that keywords can set, as a trait object so that one call can
/// offer its keywords to several specs in turn.
pub(crate) trait Keywords {
    /// Applies `w` if it is one of this spec's options; `Ok(false)` if not.
    fn apply(&mut self, w: &Word) -> PyResult<bool>;
    fn table(&self) -> &'static [OptionDef];
}

impl<T: Options> Keywords for T {
    fn apply(&mut self, w: &Word) -> PyResult<bool> {
        let Some(d) = T::option(&w.name) else {
            return Ok(false);
        };
        if w.flag != (d.takes == Takes::Flag) {
            let why = if w.flag {
                "takes a value, not True"
            } else {
                "is a flag: pass True or False"
            };
            return Err(crate::errors::value_error(format!(
                "{} {why}",
                py_name(&w.name)
            )));
        }
        if w.flag {
            self.set_flag(&w.name);
        }
        for v in &w.values {
            self.set(&w.name, v).map_err(spec_error)?;
        }
        Ok(true)
    }

    fn table(&self) -> &'static [OptionDef] {
        T::OPTIONS
    }
}

/// Gives each keyword of `kwargs` to the first of `specs` that declares
/// it; a keyword none declares is the `TypeError` of a call `what` that
/// does not take it, naming those it does.
pub(crate) fn apply_keywords(
    kwargs: Option<&Bound<'_, PyDict>>,
    specs: &mut [&mut dyn Keywords],
    what: &str,
) -> PyResult<()> {
    for w in words(kwargs)? {
        let mut known = false;
        for s in specs.iter_mut() {
            if s.apply(&w)? {
                known = true;
                break;
            }
        }
        if !known {
            let names: Vec<String> = specs
                .iter()
                .flat_map(|s| s.table().iter().map(OptionDef::keyword))
                .collect();
            return Err(PyTypeError::new_err(format!(
                "{what}() got an unexpected keyword argument '{}'; its options are {}",
                py_name(&w.name),
                names.join(", ")
            )));
        }
    }
    Ok(())
}

/// The keywords of a table, for the module's `*_OPTIONS` lists.
pub(crate) fn keywords_of(table: &[OptionDef]) -> Vec<String> {
    table.iter().map(OptionDef::keyword).collect()
}
