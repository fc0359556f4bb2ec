//! Bake throughput in visible-normal samples per second, `V²·(W·S)² / time`.
//!
//! `cargo run --release -p ndfi-ndf --example bake_bench -- [N] [W] [V] [S] [KIND]`
//! (defaults: 1 000 000 particles, W 256, V 2, S 4, `sphere-sawtooth`).
//! Scene build and file writing are included in the bake time; dataset
//! generation is not.
//!
//! Measured (release, shared 2-core box, 2 rayon threads, after ecd7932 vs
//! its parent, same box and hour, median of 3): 1 000 525 sphere-sawtooth
//! particles, W 256, V 4, B 8, S 4: 16.8 M samples, 9.85 → 11.85 M samples/s
//! (scene build and the 341 MiB file write included). 48 M slab, W 256, V 8,
//! S 4 (one run each): 43.4 → 36.7 s, peak RSS 2.47 GB both (1.51 GiB scene).

use std::time::Instant;

use ndfi_ndf::{bake, BakeParams};
use ndfi_particles::synth::SynthKind;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: u64| -> u64 {
        args.get(i)
            .map(|a| a.parse().expect("numeric argument"))
            .unwrap_or(default)
    };
    let n = arg(0, 1_000_000) as usize;
    let kind_name = args.get(4).map_or("sphere-sawtooth", String::as_str);
    let params = BakeParams {
        res: arg(1, 256) as u32,
        views: arg(2, 2) as u32,
        spp: arg(3, 4) as u32,
        source: kind_name.into(),
        ..BakeParams::default()
    };
    let set = SynthKind::parse(kind_name, n).expect("dataset").generate(1);
    let out = std::env::temp_dir().join("ndfi-bake-bench.ndf");
    let t = Instant::now();
    let s = bake(&set, &params, &out, &|done, total| {
        eprintln!("view {done}/{total} at {:.2} s", t.elapsed().as_secs_f64())
    })
    .expect("bake");
    println!(
        "{} particles ({kind_name}), W {} V {} B {} S {}, {} threads: {:.3} s, \
         {:.3e} samples ({:.1}% hit), {:.2} M samples/s, file {:.1} MiB, \
         slices {:.1} MiB, scene {:.1} MiB",
        set.len(),
        params.res,
        params.views,
        params.bins,
        params.spp,
        rayon::current_num_threads(),
        s.seconds,
        s.samples as f64,
        100.0 * s.hits as f64 / s.samples as f64,
        s.samples as f64 / s.seconds / 1e6,
        s.file_bytes as f64 / (1 << 20) as f64,
        s.peak_slice_bytes as f64 / (1 << 20) as f64,
        s.scene_bytes as f64 / (1 << 20) as f64,
    );
    let _ = std::fs::remove_file(&out);
}
