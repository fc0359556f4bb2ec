/// A linear-light RGBA f32 image, row 0 at the top. Every renderer and the
/// NDF shader produce this; encoders (PNG as sRGB, EXR as linear) consume it.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 4]>,
}

impl Image {
    pub fn new(width: u32, height: u32, fill: [f32; 4]) -> Self {
        Image {
            width,
            height,
            pixels: vec![fill; width as usize * height as usize],
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, v: [f32; 4]) {
        self.pixels[y as usize * self.width as usize + x as usize] = v;
    }

    /// 2×2 box filter (the thesis's pyramid step, §3.2.2). Odd sizes drop the
    /// last row/column, so every output pixel is the mean of exactly four.
    pub fn downsample2x2(&self) -> Image {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let mut out = Image::new(w, h, [0.0; 4]);
        if self.width < 2 || self.height < 2 {
            // Degenerate: nothing to pair with; keep what there is.
            out.pixels.copy_from_slice(&self.pixels[..(w * h) as usize]);
            return out;
        }
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0.0f32; 4];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let p = self.get(2 * x + dx, 2 * y + dy);
                    for c in 0..4 {
                        acc[c] += p[c];
                    }
                }
                out.set(x, y, acc.map(|v| v * 0.25));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_is_the_mean_of_four() {
        let mut im = Image::new(2, 2, [0.0; 4]);
        im.set(0, 0, [1.0, 0.0, 0.0, 1.0]);
        im.set(1, 1, [0.0, 1.0, 0.0, 1.0]);
        let d = im.downsample2x2();
        assert_eq!((d.width, d.height), (1, 1));
        assert_eq!(d.get(0, 0), [0.25, 0.25, 0.0, 0.5]);
    }
}
