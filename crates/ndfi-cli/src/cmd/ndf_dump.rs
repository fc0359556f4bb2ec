use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;
use ndfi::image::{write_image, BitDepth, Image};
use ndfi::ndf::Imposter;

#[derive(clap::Args)]
pub struct Args {
    /// Imposter file.
    pub imposter: PathBuf,
    /// View cell I,J of the octahedral grid (0-based).
    #[arg(long, value_name = "I,J", value_parser = parse_pair, default_value = "0,0")]
    pub view: (u32, u32),
    /// Pixel X,Y of the level (row 0 at the top).
    #[arg(long, value_name = "X,Y", value_parser = parse_pair)]
    pub pixel: (u32, u32),
    /// Mip level (0 is the finest).
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// Also draw the histogram as a PNG (one square per bin, brighter = more).
    #[arg(short, long, value_name = "HIST.png")]
    pub output: Option<PathBuf>,
    /// Pixels per bin side in the PNG.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub cell: u32,
}

fn parse_pair(s: &str) -> Result<(u32, u32), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}` is not A,B"))?;
    let p = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{t}` is not a non-negative integer"))
    };
    Ok((p(a)?, p(b)?))
}

pub fn run(args: Args) -> Result<()> {
    let imp = Imposter::open(&args.imposter)?;
    let info = imp.info();
    let (i, j) = args.view;
    let (x, y) = args.pixel;
    let hist = imp.histogram(args.level, (i, j), (x, y))?;
    let level = &info.levels[args.level];
    let grid = info.view_grid();
    let dir = grid.direction(i, j);
    let b = info.params.bins as usize;
    let coverage: f64 = hist.iter().map(|v| *v as f64).sum();
    let mut o = String::new();
    let _ = writeln!(
        o,
        "view ({i},{j}) ω = ({:.4}, {:.4}, {:.4}), level {} ({res}×{res}), pixel ({x},{y}), {} bins",
        dir.x,
        dir.y,
        dir.z,
        args.level,
        info.params.mapping.name(),
        res = level.res,
    );
    let _ = writeln!(o, "coverage {coverage:.6}");
    let _ = writeln!(
        o,
        "rows: n_y bins from +1 (top) to −1; columns: n_x from −1 to +1"
    );
    for row in (0..b).rev() {
        let cells: Vec<String> = (0..b)
            .map(|c| format!("{:.4}", hist[row * b + c]))
            .collect();
        let _ = writeln!(o, "  {}", cells.join(" "));
    }
    print!("{o}");
    if let Some(out) = &args.output {
        let peak = hist
            .iter()
            .cloned()
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE);
        let side = info.params.bins * args.cell;
        let mut img = Image::new(side, side, [0.0, 0.0, 0.0, 1.0]);
        for py in 0..side {
            for px in 0..side {
                // Top row of the picture is the +n_y end of the histogram.
                let (bx, by) = ((px / args.cell) as usize, b - 1 - (py / args.cell) as usize);
                let v = hist[by * b + bx] / peak;
                img.set(px, py, [v, v, v, 1.0]);
            }
        }
        write_image(out, &img, BitDepth::Eight)?;
        eprintln!(
            "{}: {side}×{side} histogram (white = {peak:.5})",
            out.display()
        );
    }
    Ok(())
}
