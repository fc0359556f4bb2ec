//! `ndfi bench compact`: compact forms of an NDF imposter side by side.
//!
//! Each candidate is measured on the slices the bake hands over view by view
//! ([`bake_views`], so memory stays at about one view): its bytes with every
//! mip level, the shading loss against the dense f32 slices (PSNR) and
//! against the ground truth, for the linear forms the mip-consistency
//! error, and the time to encode it. A first bake pass accumulates the PCA
//! covariance; the second measures.
//!
//! **Shading.** For every view, 16 lights over its visible hemisphere (a
//! Fibonacci spiral in the view frame, uniform in solid angle, elevations
//! from 1.8° to 75.6°), Blinn-Phong (POV-Ray form, kd 0.7, ks 0.3) with
//! exponents 1, 16 and 64, irradiance 2, no ambient, black transparent
//! background. A candidate's slice is decoded to dense f32 and the
//! difference `decoded − dense` of the covered pixels (coverage > 0, packed
//! into rows) is shaded with `ndfi_shade::shade_blocks_into` and the view's
//! `bin_radiance`: by linearity (and the zero background) that image is
//! `shade(decoded) − shade(dense)` up to f32 rounding. PSNR is over linear
//! RGB, peak 1, over the covered pixels; empty pixels, which every form
//! keeps empty, are left out so they do not inflate it. Levels 0, 2 and 4
//! are shaded. On four views the ground truth of the same samples
//! (`ndfi_raycast::render`, coarser levels by 2×2 means of its image) is
//! rendered for every light and exponent, and dense f32 and each decoded
//! candidate are shaded with `shade_slice_into` and compared with it.
//!
//! **Sizes** are what a file of that form would hold, computed from the
//! encoded data: the sparse forms count their non-zeros (per level, or
//! level 0 only as ndfi-ndf's sparse file does); the fixed forms keep
//! every pixel of every level, empty ones included, and are also given
//! for storing only the covered pixels behind a 1-bit mask.

mod codec;
mod gauss;
mod geom;
mod lean;
mod linear;
mod measure;
mod metric;
mod quant;
mod sparse;
mod table;
#[cfg(test)]
mod tests;

use anyhow::Result;
use ndfi::particles::synth::SynthKind;

use crate::Ctx;
use measure::{measure, Config};

/// `ndfi bench compact`: slab, gas and the V-groove sphere at 1M particles,
/// W 256, V 8, B 8, S 4 (`--quick`: 100k, W 128, V 4). The sets can be
/// narrowed with `NDFI_BENCH_COMPACT_SETS=slab,gas`.
pub fn compact(ctx: &Ctx, markdown: bool) -> Result<()> {
    let n = ctx.size(1_000_000, 100_000);
    let cfg = Config {
        res: ctx.size(256, 128),
        views: ctx.size(8, 4),
        bins: 8,
        spp: 4,
        pca_k: vec![4, 8, 16],
        hsh_orders: vec![1, 2, 3],
        gauss: true,
    };
    let sets = std::env::var("NDFI_BENCH_COMPACT_SETS")
        .unwrap_or_else(|_| "slab,gas,sphere-vgroove".into());
    for kind in sets.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let set = SynthKind::parse(kind, n)?.generate(1);
        let table = measure(&set, kind, &cfg)?;
        table.print(markdown);
    }
    let notes = [
        "bytes: every mip level of every view as the form would store it; the sparse forms count their non-zero bins: every level as CSR (indptr u32 × (W_l²+1), index u8, counts in the smallest of u8/u16/u32 holding S²·4^l), or level 0 only with mips summed on read (indptr u32 a pixel; counts form: index and count per non-zero bin; samples form: one index a hit sample); the fixed forms store every pixel, empty ones included (\"covered pixels only + mask\": the same forms storing only the pixels with a hit, plus a 1-bit occupancy mask per pixel of every level; 8-bit tile scales spread over the tile); `+ cov` forms keep coverage exact as a hit count of the same width",
        "PSNR: linear RGB, peak 1, over the covered pixels, of shading the difference (decoded − dense f32) of the covered pixels with shade_blocks_into (the per-pixel dot product of shade_slice_into), per view × 16 lights × Blinn-Phong exponents 1, 16, 64; median and worst image",
        "mip err: largest |decoded level l+1 − 2×2 mean of decoded level l| in bin value (linear forms; LEAN's moments are means too, but its lobe is not linear)",
        "encode: seconds over all views, measured inside the bake's consumer while the next view is sampled beside it (a noisy 2-core machine)",
    ];
    for n in notes {
        if markdown {
            println!("- {n}");
        } else {
            println!("  note: {n}");
        }
    }
    Ok(())
}
