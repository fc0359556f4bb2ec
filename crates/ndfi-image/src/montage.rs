use ndfi_math::Image;

/// Lays images out in a grid (`rows[r][c]`), each cell as large as the
/// largest image, separated by `gap` pixels of `fill`. Images are placed at
/// the top-left of their cell; nothing is resampled, so every pixel of the
/// montage is a pixel of an input.
pub fn montage(rows: &[Vec<&Image>], gap: u32, fill: [f32; 4]) -> Image {
    let cell_w = rows.iter().flatten().map(|i| i.width).max().unwrap_or(0);
    let cell_h = rows.iter().flatten().map(|i| i.height).max().unwrap_or(0);
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let n_rows = rows.len() as u32;
    let span = |n: u32, cell: u32| (n * cell + n.saturating_sub(1) * gap).max(1);
    let mut out = Image::new(span(cols, cell_w), span(n_rows, cell_h), fill);
    for (r, row) in rows.iter().enumerate() {
        for (c, img) in row.iter().enumerate() {
            let (x0, y0) = (c as u32 * (cell_w + gap), r as u32 * (cell_h + gap));
            for y in 0..img.height {
                for x in 0..img.width {
                    out.set(x0 + x, y0 + y, img.get(x, y));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_placed_on_the_grid_with_gaps() {
        let a = Image::new(2, 2, [1.0; 4]);
        let b = Image::new(1, 3, [0.5; 4]);
        let m = montage(&[vec![&a, &b], vec![&b]], 1, [0.0; 4]);
        // Cells are 2×3; two columns and two rows with a 1-pixel gap.
        assert_eq!((m.width, m.height), (5, 7));
        assert_eq!(m.get(1, 1), [1.0; 4]);
        assert_eq!(m.get(2, 0), [0.0; 4]); // gap column
        assert_eq!(m.get(3, 2), [0.5; 4]);
        assert_eq!(m.get(0, 6), [0.5; 4]);
        assert_eq!(m.get(1, 6), [0.0; 4]); // outside b in its cell
    }
}
