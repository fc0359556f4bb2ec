//! Value parsers shared by the option tables: numbers, lists, colours,
//! ranges. Each returns the reason a value is wrong, which
//! [`super::SpecError::BadValue`] puts beside the option and the value.

use std::fmt;
use std::str::FromStr;

use crate::math::Vec3;
use crate::ndf::{MipChoice, ViewInterp};

/// Parses `a,b[,c…]` into between `min` and `max` finite numbers (parsed
/// as `T` directly, so an `f32` round-trips without passing through `f64`).
pub fn parse_list<T: FromStr + Into<f64> + Copy>(
    s: &str,
    min: usize,
    max: usize,
) -> Result<Vec<T>, String> {
    let v: Vec<T> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<T>()
                .ok()
                .filter(|x| (*x).into().is_finite())
                .ok_or_else(|| format!("`{p}` is not a finite number"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() < min || v.len() > max {
        return Err(if min == max {
            format!("expected {min} comma-separated numbers, got {}", v.len())
        } else {
            format!(
                "expected {min} to {max} comma-separated numbers, got {}",
                v.len()
            )
        });
    }
    Ok(v)
}

/// One finite number.
pub fn finite<T: FromStr + Into<f64> + Copy>(s: &str) -> Result<T, String> {
    Ok(parse_list(s, 1, 1)?[0])
}

pub fn positive_f32(s: &str) -> Result<f32, String> {
    positive(s)
}

pub fn positive_f64(s: &str) -> Result<f64, String> {
    positive(s)
}

fn positive<T: FromStr + Into<f64> + Copy + fmt::Display>(s: &str) -> Result<T, String> {
    let v: T = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    let x: f64 = v.into();
    if x.is_finite() && x > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

/// `X,Y,Z`, not the zero vector (it is used as a direction).
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v = parse_list::<f64>(s, 3, 3)?;
    let d = Vec3::new(v[0], v[1], v[2]);
    if d.length() == 0.0 {
        return Err("the zero vector has no direction".into());
    }
    Ok(d)
}

/// `R,G,B[,A]` in linear [0,1] (a single value means grey, alpha 1).
pub fn parse_rgba(s: &str) -> Result<[f32; 4], String> {
    let v = parse_list::<f32>(s, 1, 4)?;
    let c = match v.len() {
        1 => [v[0], v[0], v[0], 1.0],
        3 => [v[0], v[1], v[2], 1.0],
        4 => [v[0], v[1], v[2], v[3]],
        _ => return Err("expected 1, 3 or 4 components".into()),
    };
    if c.iter().any(|x| *x < 0.0) || c[3] > 1.0 {
        return Err("components must be ≥ 0 (alpha ≤ 1)".into());
    }
    Ok(c)
}

/// `R,G,B` or one grey value.
pub fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    if s.split(',').count() == 4 {
        return Err("expected 1 or 3 components".into());
    }
    let c = parse_rgba(s)?;
    Ok([c[0], c[1], c[2]])
}

/// `--mip auto|LEVEL`.
pub fn parse_mip(s: &str) -> Result<MipChoice, String> {
    if s == "auto" {
        return Ok(MipChoice::Auto);
    }
    s.parse::<usize>()
        .map(MipChoice::Level)
        .map_err(|_| format!("`{s}` is neither `auto` nor a level number"))
}

/// The `--mip` value that parses back to `m`.
pub fn mip_arg(m: MipChoice) -> String {
    match m {
        MipChoice::Auto => "auto".into(),
        MipChoice::Level(k) => k.to_string(),
    }
}

/// `--interp nearest|blend`.
pub fn parse_interp(s: &str) -> Result<ViewInterp, String> {
    ViewInterp::from_name(s).ok_or_else(|| format!("`{s}` is neither `nearest` nor `blend`"))
}

pub fn interp_arg(i: ViewInterp) -> &'static str {
    i.name()
}

/// `--pan U,V`.
pub fn parse_pan(s: &str) -> Result<[f64; 2], String> {
    let v = parse_list(s, 2, 2)?;
    Ok([v[0], v[1]])
}

/// `--perspective DEG`: a field of view in (0, 180).
pub fn parse_fov(s: &str) -> Result<f64, String> {
    let v = positive_f64(s)?;
    if v >= 180.0 {
        return Err("field of view must be below 180 degrees".into());
    }
    Ok(v)
}

/// `--blend-px V,P`: `0 ≤ V < P`.
pub fn parse_blend(s: &str) -> Result<(f32, f32), String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    if !(v[0] >= 0.0 && v[1] > v[0]) {
        return Err("need 0 ≤ VOLUME_PX < PARTICLE_PX".into());
    }
    Ok((v[0] as f32, v[1] as f32))
}

/// `--range LO,HI` of a colour map: finite, `LO < HI`.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    if v.iter().any(|x| !x.is_finite()) || v[0] >= v[1] {
        return Err("need finite LO < HI".into());
    }
    Ok((v[0], v[1]))
}

/// The value of `all` that `name` spells `s`, or "not one of …" listing
/// them: the parser of every closed set of names (`--method`, `--dtype`).
pub fn one_of<T: Copy>(all: &[T], name: fn(T) -> &'static str, s: &str) -> Result<T, String> {
    all.iter().copied().find(|&v| name(v) == s).ok_or_else(|| {
        let names: Vec<&str> = all.iter().map(|&v| name(v)).collect();
        format!("not one of {}", names.join(", "))
    })
}

/// A word as a POSIX shell reads it back: single quotes when it holds
/// anything a shell would split or expand.
pub fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+,:=@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}
