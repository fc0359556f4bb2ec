use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;
use ndfi::ndf::{BakeParams, Dtype, EffectiveBrdf, Imposter, Repr, SparseForm};
use ndfi::particles::{ParticleSet, Scale};

use crate::common::{InputArgs, ReadInput};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed) or imposter (.ndf).
    pub file: PathBuf,
    #[command(flatten)]
    pub input: InputArgs,
    /// Output resolution for the particles-per-pixel figure.
    #[arg(long, default_value_t = 256, value_name = "W")]
    pub res: u32,
}

pub fn run(args: Args) -> Result<()> {
    if is_imposter(&args.file) {
        if let Some(eff) = EffectiveBrdf::try_open(&args.file)? {
            println!("file:        {}", args.file.display());
            println!("format:      ndfi effective-BRDF table (safetensors)");
            println!(
                "views:       {}×{} octahedral{}",
                eff.views.v,
                eff.views.v,
                if eff.views.hemisphere {
                    " (upper hemisphere)"
                } else {
                    ""
                }
            );
            println!("pixels:      {}×{}", eff.res, eff.res);
            println!(
                "lights:      {}×{} octahedral directions over the sphere",
                eff.lights.v, eff.lights.v
            );
            println!(
                "data:        {:.2} MiB",
                eff.memory_bytes() as f64 / 1048576.0
            );
            return Ok(());
        }
        let imp = Imposter::open(&args.file)?;
        print!("{}", describe_imposter(&imp));
        return Ok(());
    }
    let set = args.input.read_set(&args.file)?;
    print!(
        "{}",
        describe(&args.file.display().to_string(), &set, args.res)
    );
    Ok(())
}

/// The thesis's scale of a view (§1.4), by particles per pixel footprint.
pub fn scale_name(ppp: f64) -> &'static str {
    Scale::of(ppp).name()
}

/// A human-readable description of a particle set, shared by `info` and `demo`.
pub fn describe(name: &str, set: &ParticleSet, res: u32) -> String {
    let mut o = String::new();
    let src = &set.source;
    let _ = writeln!(o, "file:        {name}");
    let _ = writeln!(
        o,
        "format:      {}{}",
        src.format,
        src.version
            .as_ref()
            .map(|v| format!(" {v}"))
            .unwrap_or_default()
    );
    let _ = writeln!(
        o,
        "frames:      {} (showing frame {})",
        src.frames, src.frame
    );
    for (k, v) in &src.notes {
        let _ = writeln!(o, "  {k}: {v}");
    }
    let _ = writeln!(o, "particles:   {}", set.len());
    let _ = writeln!(o, "lists:       {}", set.lists.len());
    const SHOWN: usize = 16;
    for (i, l) in set.lists.iter().enumerate().take(SHOWN) {
        let mut line = format!("  list {i}: {} particles, {}", l.range.len(), l.description);
        if set.radius.is_none() {
            let _ = write!(line, ", radius {}", l.radius);
        }
        if let Some(c) = l.color {
            let _ = write!(
                line,
                ", colour ({:.3}, {:.3}, {:.3}, {:.3})",
                c[0], c[1], c[2], c[3]
            );
        }
        if let Some(b) = l.stated_bbox {
            let _ = write!(line, ", stated box {}", fmt_box6(&b));
        }
        let _ = writeln!(o, "{line}");
    }
    if set.lists.len() > SHOWN {
        let _ = writeln!(o, "  … {} more lists", set.lists.len() - SHOWN);
    }
    let attrs: Vec<&str> = [
        (set.radius.is_some(), "radius"),
        (set.color.is_some(), "colour"),
        (set.intensity.is_some(), "intensity"),
        (set.kind.is_some(), "type"),
        (set.elements.is_some(), "element"),
    ]
    .iter()
    .filter(|(has, _)| *has)
    .map(|(_, n)| *n)
    .collect();
    let _ = writeln!(
        o,
        "per-particle: {}",
        if attrs.is_empty() {
            "position only".to_string()
        } else {
            format!("position, {}", attrs.join(", "))
        }
    );
    if let Some(b) = src.stated_bbox {
        let _ = writeln!(o, "stated box:  {}", fmt_box6(&b));
    }
    if set.is_empty() {
        return o;
    }
    let (lo, hi) = set.bounding_box();
    let _ = writeln!(
        o,
        "bounds:      ({:.4}, {:.4}, {:.4}) – ({:.4}, {:.4}, {:.4})  (spheres, radii included)",
        lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
    );
    let (clo, chi) = set.center_box();
    let _ = writeln!(
        o,
        "centres:     ({}, {}, {}) – ({}, {}, {})",
        clo.x as f32, clo.y as f32, clo.z as f32, chi.x as f32, chi.y as f32, chi.z as f32
    );
    let bs = set.bounding_sphere();
    let _ = writeln!(
        o,
        "framing:     centre ({:.4}, {:.4}, {:.4}), radius {:.4}",
        bs.center.x, bs.center.y, bs.center.z, bs.radius
    );
    if let Some((rmin, rmean, rmax)) = set.radius_stats() {
        let _ = writeln!(o, "radius:      min {rmin}, mean {rmean:.4}, max {rmax}");
    }
    let ppp = set.particles_per_pixel(res);
    let _ = writeln!(
        o,
        "scale:       {ppp:.3} particles per pixel at {res}×{res} ({}; mean over the framed disc)",
        scale_name(ppp)
    );
    o
}

fn fmt_box6(b: &[f32; 6]) -> String {
    format!(
        "({}, {}, {}) – ({}, {}, {})",
        b[0], b[1], b[2], b[3], b[4], b[5]
    )
}

/// An imposter (or effective-BRDF table) is recognised by its extension or
/// by the `ndfi-…` format its safetensors header states.
fn is_imposter(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "ndf")
        || ndfi::ndf::format_of(path).is_some_and(|f| f.starts_with("ndfi-"))
}

/// A description of an imposter file for `ndfi info`.
pub fn describe_imposter(imp: &Imposter) -> String {
    let i = imp.info();
    let mut o = String::new();
    let _ = writeln!(o, "file:        {}", imp.path().display());
    let _ = writeln!(
        o,
        "format:      ndfi imposter (safetensors), written by ndfi {}",
        i.ndfi_version
    );
    let _ = writeln!(
        o,
        "views:       {}×{} octahedral over the {}",
        i.params.views,
        i.params.views,
        if i.params.hemisphere {
            "upper hemisphere"
        } else {
            "full sphere"
        }
    );
    let _ = writeln!(
        o,
        "pixels:      {}×{} at level 0, {} levels",
        i.params.res,
        i.params.res,
        i.levels.len()
    );
    let _ = writeln!(
        o,
        "bins:        {}×{} ({})",
        i.params.bins,
        i.params.bins,
        i.params.mapping.name()
    );
    let _ = writeln!(
        o,
        "samples:     {}×{} per pixel",
        i.params.spp, i.params.spp
    );
    let dense_f32 = BakeParams {
        dtype: Dtype::F32,
        repr: Repr::Dense,
        ..i.params.clone()
    }
    .file_data_bytes()
    .unwrap_or(0);
    let total: u64 = i
        .levels
        .iter()
        .chain(i.channel_levels.iter().flat_map(|(_, l)| l))
        .map(|l| l.bytes)
        .sum();
    let ratio = dense_f32 as f64 / total.max(1) as f64;
    let _ = match i.params.repr {
        Repr::Dense => writeln!(
            o,
            "storage:     dense {} (every bin; {ratio:.2}× smaller than dense f32)",
            i.params.dtype.arg()
        ),
        Repr::Sparse => writeln!(
            o,
            "storage:     sparse CSR of exact integer counts{} ({ratio:.1}× smaller than dense f32)",
            if i.params.color {
                format!(", colour sums in {}", i.params.dtype.arg())
            } else {
                String::new()
            }
        ),
    };
    let [r, g, b] = i.params.tint;
    let tint = format!("one colour for every particle, a tint of linear RGB ({r}, {g}, {b})");
    let _ = writeln!(
        o,
        "colour:      {}",
        match (i.params.color, i.params.repr) {
            (false, _) if i.params.tint != [1.0; 3] => tint.as_str(),
            (false, _) => "none",
            (true, Repr::Dense) =>
                "per-bin albedo sums (RGB), tensors color0…: [V, V, W, W, 3, B, B]",
            (true, Repr::Sparse) =>
                "per-bin albedo sums (RGB) of each entry, tensor level0.color: [n, 3]",
        }
    );
    let _ = writeln!(
        o,
        "occlusion:   {}",
        match &i.params.ao {
            None => "none".to_string(),
            Some(ao) => format!(
                "per-bin ambient occlusion sums{} ({}; ndfi shade --ao off shades without)",
                if i.params.color {
                    " and occlusion × albedo sums"
                } else {
                    ""
                },
                ao.describe()
            ),
        }
    );
    if let Some(text) = &i.params.color_legend {
        let line = match ndfi::color::Legend::from_metadata(text) {
            Ok(ndfi::color::Legend::Ramp { title, map, lo, hi }) => {
                format!("`{title}` through {} over {lo} … {hi}", map.name())
            }
            Ok(ndfi::color::Legend::Swatches {
                title,
                entries,
                more,
            }) => format!(
                "one colour per {title}: {}{}",
                entries
                    .iter()
                    .map(|(l, _)| l.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                if more > 0 {
                    format!(" (+{more} more)")
                } else {
                    String::new()
                }
            ),
            Err(e) => format!("unreadable ({e})"),
        };
        let _ = writeln!(o, "legend:      {line}");
    }
    let _ = writeln!(
        o,
        "framing:     centre ({:.4}, {:.4}, {:.4}), radius {:.4}, up ({}, {}, {})",
        i.frame.center.x,
        i.frame.center.y,
        i.frame.center.z,
        i.frame.radius,
        i.up.x,
        i.up.y,
        i.up.z
    );
    let _ = writeln!(
        o,
        "dataset:     {} particles from `{}`, checksum {:016x}",
        i.particles, i.params.source, i.dataset_checksum
    );
    let _ = writeln!(
        o,
        "data:        {:.2} MiB (+ {} header bytes)",
        total as f64 / 1048576.0,
        i.header_bytes
    );
    let (v, b) = (i.params.views, i.params.bins);
    if let Some(sp) = i.sparse {
        let bins = (v as u64 * i.params.res as u64).pow(2) * (b as u64).pow(2);
        let _ = writeln!(
            o,
            "  level0: {}×{} pixels, {} {} ({} form; {:.2} per cent of the {bins} bins' worth), \
             {:.2} MiB at offset {}",
            i.params.res,
            i.params.res,
            sp.entries,
            match sp.form {
                SparseForm::Samples => "hit samples",
                SparseForm::Counts => "non-empty bins",
            },
            sp.form.name(),
            100.0 * sp.entries as f64 / bins.max(1) as f64,
            total as f64 / 1048576.0,
            i.levels[0].offset
        );
        let _ = writeln!(
            o,
            "  levels 1–{}: summed from level 0 when read (exact: count / (S²·4^l))",
            i.levels.len() - 1
        );
        return o;
    }
    for (k, l) in i.levels.iter().enumerate() {
        let sums: u64 = i
            .channel_levels
            .iter()
            .filter_map(|(_, c)| c.get(k))
            .map(|c| c.bytes)
            .sum();
        let mib = (l.bytes + sums) as f64 / 1048576.0;
        let _ = writeln!(
            o,
            "  level{k}: {}×{} pixels, shape [{v}, {v}, {}, {}, {b}, {b}], {mib:.2} MiB at offset {}",
            l.res, l.res, l.res, l.res, l.offset
        );
    }
    o
}
