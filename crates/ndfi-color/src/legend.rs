//! Draws a [`Legend`] onto a linear RGBA image (`ndfi render --legend`,
//! `ndfi shade --legend`): a colour bar with its title and the low, middle
//! and high values, or one swatch per type or element with its label, on a
//! semi-opaque dark backing so that it reads on any background. Text is the
//! public-domain 8×8 bitmap font of the `font8x8` crate (ASCII; anything
//! else draws as `?`), scaled by a whole factor with the image size.
//!
//! [`layout`] says where everything goes without drawing, so tests and
//! callers know the rectangle the legend changes and which colour each bar
//! column shows.

use ndfi_math::Image;

use crate::Legend;

/// A rectangle of pixels: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x: u32,
    pub y: u32,
    pub w: u32,
    pub h: u32,
}

impl Rect {
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && y >= self.y && x - self.x < self.w && y - self.y < self.h
    }
}

/// Where a legend goes on an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// The backing, clipped to the image: nothing is drawn outside it.
    pub rect: Rect,
    /// A ramp's colour bar (unclipped): column `x` shows the map at
    /// `t = (x − bar.x + 0.5) / bar.w`, so its ends are the map's ends.
    pub bar: Option<Rect>,
    /// The whole factor every size is scaled by (the font is 8×8 at 1).
    pub scale: u32,
}

/// Sizes in font pixels (×`scale`).
const PAD: u32 = 4;
const GLYPH: u32 = 8;
const GAP: u32 = 3;
const BAR_W: u32 = 128;
const BAR_H: u32 = 10;
const TICK: u32 = 3;
/// Distance of the backing from the image's bottom-right corner.
const MARGIN: u32 = 6;
/// The backing's colour and opacity, and the text's and border's colours.
const BACKING: [f32; 3] = [0.01, 0.01, 0.01];
const BACKING_ALPHA: f32 = 0.7;
const TEXT: [f32; 4] = [1.0, 1.0, 1.0, 1.0];
const BORDER: [f32; 4] = [0.35, 0.35, 0.35, 1.0];

/// A value as a short tick label: four significant digits, trailing zeros
/// dropped, exponent form outside `[1e-3, 1e5)`.
pub fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// Width of `text` in font pixels.
fn text_w(text: &str) -> u32 {
    GLYPH * text.chars().count() as u32
}

/// The three tick labels of a ramp.
fn ticks(lo: f64, hi: f64) -> [String; 3] {
    [lo, 0.5 * (lo + hi), hi].map(tick_label)
}

/// Where `legend` goes on a `width × height` image: the bottom-right corner.
pub fn layout(legend: &Legend, width: u32, height: u32) -> Layout {
    // 1 up to ~600 pixels, then one more step every 400.
    let scale = ((width.min(height) + 200) / 400).clamp(1, 6);
    let (w, h) = match legend {
        Legend::Ramp { title, lo, hi, .. } => {
            let [a, b, c] = ticks(*lo, *hi);
            let bar_w = BAR_W.max(text_w(&a) + text_w(&b) + text_w(&c) + 2 * GLYPH);
            (
                2 * PAD + bar_w.max(text_w(title)),
                2 * PAD + GLYPH + GAP + BAR_H + TICK + 1 + GLYPH,
            )
        }
        Legend::Swatches {
            title,
            entries,
            more,
        } => {
            let rows = entries.len() as u32 + (*more > 0) as u32;
            let widest = entries
                .iter()
                .map(|(l, _)| GLYPH + PAD + text_w(l))
                .chain([text_w(title), text_w(&more_label(*more))])
                .max()
                .unwrap_or(0);
            (2 * PAD + widest, 2 * PAD + GLYPH + rows * (GAP + GLYPH))
        }
    };
    let (w, h) = (w * scale, h * scale);
    let m = MARGIN * scale;
    let x = width.saturating_sub(w + m);
    let y = height.saturating_sub(h + m);
    let bar = match legend {
        Legend::Ramp { .. } => Some(Rect {
            x: x + PAD * scale,
            y: y + (PAD + GLYPH + GAP) * scale,
            w: w - 2 * PAD * scale,
            h: BAR_H * scale,
        }),
        Legend::Swatches { .. } => None,
    };
    Layout {
        rect: Rect {
            x,
            y,
            w: w.min(width - x),
            h: h.min(height - y),
        },
        bar,
        scale,
    }
}

fn more_label(more: usize) -> String {
    if more > 0 {
        format!("+{more} more")
    } else {
        String::new()
    }
}

/// Draws `legend` onto `img` (linear RGBA, after exposure, so the bar
/// shows the map's own colours) and returns where it went.
pub fn draw(img: &mut Image, legend: &Legend) -> Layout {
    let lay = layout(legend, img.width, img.height);
    let mut c = Canvas {
        img,
        clip: lay.rect,
        s: lay.scale,
    };
    c.backing();
    let s = lay.scale;
    let (x0, y0) = (lay.rect.x + PAD * s, lay.rect.y + PAD * s);
    match legend {
        Legend::Ramp { title, map, lo, hi } => {
            let bar = lay.bar.expect("a ramp has a bar");
            c.text(x0, y0, title);
            c.border(bar);
            for x in 0..bar.w {
                let t = (x as f64 + 0.5) / bar.w as f64;
                let [r, g, b] = map.eval(t);
                c.fill_px(bar.x + x, bar.y, 1, bar.h, [r, g, b, 1.0]);
            }
            let [a, m, z] = ticks(*lo, *hi);
            let ty = bar.y + bar.h;
            let ly = ty + (TICK + 1) * s;
            let right = bar.x + bar.w;
            c.fill_px(bar.x, ty, s, TICK * s, TEXT);
            c.fill_px(bar.x + bar.w / 2 - s / 2, ty, s, TICK * s, TEXT);
            c.fill_px(right - s, ty, s, TICK * s, TEXT);
            c.text(bar.x, ly, &a);
            c.text(
                (bar.x + bar.w / 2).saturating_sub(text_w(&m) * s / 2),
                ly,
                &m,
            );
            c.text(right.saturating_sub(text_w(&z) * s), ly, &z);
        }
        Legend::Swatches {
            title,
            entries,
            more,
        } => {
            c.text(x0, y0, title);
            let mut y = y0 + (GLYPH + GAP) * s;
            for (label, [r, g, b]) in entries {
                let sw = Rect {
                    x: x0,
                    y,
                    w: GLYPH * s,
                    h: GLYPH * s,
                };
                c.border(sw);
                c.fill_px(sw.x, sw.y, sw.w, sw.h, [*r, *g, *b, 1.0]);
                c.text(x0 + (GLYPH + PAD) * s, y, label);
                y += (GLYPH + GAP) * s;
            }
            if *more > 0 {
                c.text(x0, y, &more_label(*more));
            }
        }
    }
    lay
}

/// Drawing inside a clip rectangle (the legend's), so a legend larger than
/// the image is cut off rather than written out of bounds.
struct Canvas<'a> {
    img: &'a mut Image,
    clip: Rect,
    s: u32,
}

impl Canvas<'_> {
    fn put(&mut self, x: u32, y: u32, v: [f32; 4]) {
        if self.clip.contains(x, y) && x < self.img.width && y < self.img.height {
            self.img.set(x, y, v);
        }
    }

    fn fill_px(&mut self, x: u32, y: u32, w: u32, h: u32, v: [f32; 4]) {
        for yy in y..y.saturating_add(h) {
            for xx in x..x.saturating_add(w) {
                self.put(xx, yy, v);
            }
        }
    }

    /// The backing over the whole clip rectangle, composited over what is
    /// there (alpha too, so a transparent background gets an opaque-ish key).
    fn backing(&mut self) {
        let r = self.clip;
        for y in r.y..r.y + r.h {
            for x in r.x..r.x + r.w {
                let p = self.img.get(x, y);
                let k = 1.0 - BACKING_ALPHA;
                self.img.set(
                    x,
                    y,
                    [
                        p[0] * k + BACKING[0] * BACKING_ALPHA,
                        p[1] * k + BACKING[1] * BACKING_ALPHA,
                        p[2] * k + BACKING[2] * BACKING_ALPHA,
                        p[3] * k + BACKING_ALPHA,
                    ],
                );
            }
        }
    }

    /// A frame one unit wide just outside `r`, so dark colours stand out
    /// from the dark backing.
    fn border(&mut self, r: Rect) {
        let s = self.s;
        let (x, y) = (r.x.saturating_sub(s), r.y.saturating_sub(s));
        self.fill_px(x, y, r.w + 2 * s, r.h + 2 * s, BORDER);
    }

    /// `text` with its top-left corner at `(x, y)`.
    fn text(&mut self, x: u32, y: u32, text: &str) {
        let s = self.s;
        for (i, ch) in text.chars().enumerate() {
            let code = if (' '..='~').contains(&ch) { ch } else { '?' } as usize;
            let glyph = font8x8::legacy::BASIC_LEGACY[code];
            let gx = x + i as u32 * GLYPH * s;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8u32 {
                    // Bit 0 is the leftmost pixel.
                    if bits >> col & 1 == 1 {
                        self.fill_px(gx + col * s, y + row as u32 * s, s, s, TEXT);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Colormap;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(-3.5), "-3.5");
        assert_eq!(tick_label(2.0), "2");
        assert_eq!(tick_label(1.0 / 3.0), "0.3333");
        assert_eq!(tick_label(1234.5678), "1235");
        assert_eq!(tick_label(123456.0), "1.23e5");
        assert_eq!(tick_label(-0.0001234), "-1.23e-4");
    }

    #[test]
    fn a_legend_larger_than_the_image_is_clipped_not_a_panic() {
        let legend = Legend::Ramp {
            title: "a very long title that does not fit".into(),
            map: Colormap::Turbo,
            lo: -1.0,
            hi: 1.0,
        };
        for (w, h) in [(1, 1), (20, 300), (300, 7)] {
            let mut img = Image::new(w, h, [0.5; 4]);
            let lay = draw(&mut img, &legend);
            assert!(lay.rect.x + lay.rect.w <= w && lay.rect.y + lay.rect.h <= h);
        }
        let many = Legend::Swatches {
            title: "type".into(),
            entries: (0..30).map(|i| (i.to_string(), [1.0, 0.0, 0.0])).collect(),
            more: 5,
        };
        draw(&mut Image::new(64, 64, [0.0; 4]), &many);
    }

    /// A note (ambient occlusion on) follows the title and widens the key
    /// to fit it; the swatches are unchanged.
    #[test]
    fn a_note_follows_the_title_and_the_key_makes_room() {
        let key = Legend::Swatches {
            title: "type".into(),
            entries: vec![("1".into(), [1.0, 0.0, 0.0]), ("2".into(), [0.0, 0.0, 1.0])],
            more: 0,
        };
        let noted = key.clone().with_note("AO rays, 16 a sample");
        match &noted {
            Legend::Swatches { title, entries, .. } => {
                assert_eq!(title, "type; AO rays, 16 a sample");
                assert_eq!(entries.len(), 2);
            }
            other => panic!("{other:?}"),
        }
        let (a, b) = (layout(&key, 512, 512), layout(&noted, 512, 512));
        assert!(b.rect.w > a.rect.w && b.rect.h == a.rect.h);
    }
}
