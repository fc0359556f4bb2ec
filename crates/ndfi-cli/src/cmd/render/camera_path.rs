//! `--camera-path FILE`: keyframes of the camera (view, zoom, pan) and of
//! time (the trajectory's frame), interpolated smoothly into one image a
//! `1/fps` second (docs/design.md §10).
//!
//! The file is JSON:
//!
//! ```json
//! {"fps": 24, "keyframes": [
//!   {"t": 0, "view": [30, 20], "zoom": 1, "pan": [0, 0], "frame": 0},
//!   {"t": 4, "view": [120, 35], "zoom": 2, "frame": 99}
//! ]}
//! ```
//!
//! `t` is in seconds and increases; a keyframe's missing field keeps the
//! one before it (the first's: the command line's `--view`, `--zoom`,
//! `--pan`, `--frame`). Angles, the logarithm of the zoom and the pan follow
//! a Catmull-Rom spline through the keyframes (each azimuth turned the short
//! way from the one before); the frame is interpolated linearly and
//! rounded. `fps` is optional (`--fps` otherwise).

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::Value;

use super::sequence::Shot;

/// One keyframe, every field known.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Key {
    t: f64,
    az: f64,
    el: f64,
    log_zoom: f64,
    pan: [f64; 2],
    frame: Option<f64>,
}

/// The camera the command line starts from.
#[derive(Clone, Copy, Debug)]
pub struct Start {
    pub az: f64,
    pub el: f64,
    pub zoom: f64,
    pub pan: [f64; 2],
    pub frame: Option<usize>,
}

/// Reads `path` and gives its images, one a `1/fps` second from the first
/// keyframe to the last; the file's own `fps` wins over `fps`.
pub fn shots(path: &Path, start: Start, fps: f64) -> Result<Vec<Shot>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let doc: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    plan(&doc, start, fps).with_context(|| format!("{}", path.display()))
}

fn number(v: &Value, what: &str) -> Result<f64> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .with_context(|| format!("{what} is not a finite number"))
}

fn pair(v: &Value, what: &str) -> Result<[f64; 2]> {
    match v.as_array().map(Vec::as_slice) {
        Some([a, b]) => Ok([number(a, what)?, number(b, what)?]),
        _ => bail!("{what} is [a, b]"),
    }
}

fn plan(doc: &Value, start: Start, fps: f64) -> Result<Vec<Shot>> {
    let fps = match doc.get("fps") {
        Some(f) => number(f, "fps").and_then(|f| {
            if f > 0.0 && f <= 240.0 {
                Ok(f)
            } else {
                bail!("fps {f} is outside (0, 240]")
            }
        })?,
        None => fps,
    };
    let list = doc
        .get("keyframes")
        .and_then(Value::as_array)
        .context("no \"keyframes\" list")?;
    if list.is_empty() {
        bail!("no keyframes");
    }
    let mut keys: Vec<Key> = Vec::with_capacity(list.len());
    for (i, k) in list.iter().enumerate() {
        let what = |f: &str| format!("keyframe {i}: {f}");
        let obj = k.as_object().with_context(|| what("not an object"))?;
        for name in obj.keys() {
            if !["t", "view", "zoom", "pan", "frame"].contains(&name.as_str()) {
                bail!(
                    "{}",
                    what(&format!(
                        "unknown field {name:?} (t, view, zoom, pan, frame)"
                    ))
                );
            }
        }
        let prev = keys.last().copied().unwrap_or(Key {
            t: f64::NEG_INFINITY,
            az: start.az,
            el: start.el,
            log_zoom: start.zoom.ln(),
            pan: start.pan,
            frame: start.frame.map(|f| f as f64),
        });
        let t = number(obj.get("t").with_context(|| what("no t"))?, &what("t"))?;
        if t <= prev.t {
            bail!("{}", what(&format!("t {t} does not come after {}", prev.t)));
        }
        let (az, el) = match obj.get("view") {
            Some(v) => {
                let [az, el] = pair(v, &what("view"))?;
                if !(-90.0..=90.0).contains(&el) {
                    bail!("{}", what(&format!("elevation {el} is outside ±90")));
                }
                // The short way round from the keyframe before.
                let turn = (az - prev.az).rem_euclid(360.0);
                (prev.az + if turn > 180.0 { turn - 360.0 } else { turn }, el)
            }
            None => (prev.az, prev.el),
        };
        let log_zoom = match obj.get("zoom") {
            Some(z) => {
                let z = number(z, &what("zoom"))?;
                if !(z > 0.0 && z <= 1e6) {
                    bail!("{}", what(&format!("zoom {z} is not positive")));
                }
                z.ln()
            }
            None => prev.log_zoom,
        };
        let pan = match obj.get("pan") {
            Some(p) => pair(p, &what("pan"))?,
            None => prev.pan,
        };
        let frame = match obj.get("frame") {
            Some(f) => Some(
                f.as_u64()
                    .with_context(|| what("frame is not a frame number"))? as f64,
            ),
            None => prev.frame,
        };
        keys.push(Key {
            t,
            az,
            el,
            log_zoom,
            pan,
            frame,
        });
    }
    let (t0, t1) = (keys[0].t, keys[keys.len() - 1].t);
    let n = ((t1 - t0) * fps).round() as usize + 1;
    if n > 1_000_000 {
        bail!("{n} images: over a million");
    }
    Ok((0..n)
        .map(|i| {
            let t = (t0 + i as f64 / fps).min(t1);
            let k = at(&keys, t);
            Shot {
                frame: k.frame.map(|f| f.round() as usize),
                az: k.az,
                el: Some(k.el),
                zoom: Some(k.log_zoom.exp()),
                pan: Some(k.pan),
                number: i,
            }
        })
        .collect())
}

/// The keyframes at time `t`: a uniform Catmull-Rom spline through them
/// (the ends repeated), the frame linear between its two keyframes. At a
/// keyframe's own time it is exactly that keyframe.
fn at(keys: &[Key], t: f64) -> Key {
    let j = keys.partition_point(|k| k.t <= t).clamp(1, keys.len()) - 1;
    if j + 1 == keys.len() || keys[j].t == t {
        return keys[j];
    }
    let (p1, p2) = (keys[j], keys[j + 1]);
    let p0 = if j > 0 { keys[j - 1] } else { p1 };
    let p3 = keys.get(j + 2).copied().unwrap_or(p2);
    let s = (t - p1.t) / (p2.t - p1.t);
    let spline = |f: fn(&Key) -> f64| {
        let (a, b, c, d) = (f(&p0), f(&p1), f(&p2), f(&p3));
        let (m1, m2) = ((c - a) / 2.0, (d - b) / 2.0);
        let (s2, s3) = (s * s, s * s * s);
        (2.0 * s3 - 3.0 * s2 + 1.0) * b
            + (s3 - 2.0 * s2 + s) * m1
            + (-2.0 * s3 + 3.0 * s2) * c
            + (s3 - s2) * m2
    };
    Key {
        t,
        az: spline(|k| k.az),
        el: spline(|k| k.el).clamp(-90.0, 90.0),
        log_zoom: spline(|k| k.log_zoom),
        pan: [spline(|k| k.pan[0]), spline(|k| k.pan[1])],
        frame: match (p1.frame, p2.frame) {
            (Some(a), Some(b)) => Some(a + (b - a) * s),
            (a, _) => a,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const START: Start = Start {
        az: 30.0,
        el: 20.0,
        zoom: 1.0,
        pan: [0.0, 0.0],
        frame: None,
    };

    #[test]
    fn keyframes_are_hit_exactly_and_interpolated_between() {
        let doc = json!({"fps": 4, "keyframes": [
            {"t": 0, "view": [10, 20], "frame": 0},
            {"t": 1, "view": [100, 20], "zoom": 2, "frame": 8}
        ]});
        let s = plan(&doc, START, 24.0).unwrap();
        assert_eq!(s.len(), 5);
        assert_eq!(
            (s[0].az, s[0].el, s[0].zoom, s[0].frame),
            (10.0, Some(20.0), Some(1.0), Some(0))
        );
        assert_eq!(
            (s[4].az, s[4].zoom, s[4].frame),
            (100.0, Some(2.0), Some(8))
        );
        // Between two keyframes the spline's midpoint is their mean.
        assert_eq!(s[2].az, 55.0);
        assert_eq!(s[2].frame, Some(4));
        assert!((s[2].zoom.unwrap() - 2f64.sqrt()).abs() < 1e-12);
        let az: Vec<f64> = s.iter().map(|x| x.az).collect();
        assert!(az.windows(2).all(|w| w[0] < w[1]), "{az:?}");
    }

    #[test]
    fn the_azimuth_turns_the_short_way_and_fields_carry_over() {
        let doc = json!({"keyframes": [
            {"t": 0, "view": [170, 10]},
            {"t": 0.5, "view": [-170, 10]},
            {"t": 1}
        ]});
        let s = plan(&doc, START, 2.0).unwrap();
        assert_eq!(
            s.iter().map(|x| x.az).collect::<Vec<_>>(),
            [170.0, 190.0, 190.0]
        );
        assert_eq!(s[2].zoom, Some(1.0));
        for bad in [
            json!({"keyframes": []}),
            json!({"keyframes": [{"t": 1}, {"t": 1}]}),
            json!({"keyframes": [{"t": 0, "view": [0, 95]}]}),
            json!({"keyframes": [{"t": 0, "zoom": 0}]}),
            json!({"keyframes": [{"t": 0, "spin": 1}]}),
            json!({"fps": 0, "keyframes": [{"t": 0}]}),
        ] {
            assert!(plan(&bad, START, 24.0).is_err(), "{bad}");
        }
    }
}
