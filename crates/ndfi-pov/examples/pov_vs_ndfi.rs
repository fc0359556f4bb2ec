//! The issue's speed figure: ndfi's ground truth (256², 8×8 samples) against
//! POV-Ray rendering the exported scene at 2048² without antialiasing (the
//! thesis's method), on the same 150k-particle slab generated in-process.
//! Time each process from outside:
//!
//! ```text
//! cargo build --release -p ndfi-pov --example pov_vs_ndfi
//! /usr/bin/time -v target/release/examples/pov_vs_ndfi ndfi
//! target/release/examples/pov_vs_ndfi export /tmp/slab.pov
//! cd /tmp && /usr/bin/time -v povray +Islab.pov +Oslab.png +W2048 +H2048 -A -D -V -P +FN16 File_Gamma=1.0
//! ```

use std::path::Path;
use std::time::Instant;

use ndfi_particles::synth::SynthKind;
use ndfi_particles::ParticleSet;
use ndfi_pov::{write_scene_path, Material};
use ndfi_raycast::{render, Camera, ColorSource, Scene, ViewBasis};
use ndfi_shade::{DirectionalLight, Lambert, Lighting};

/// The shared view: the CLI's default key light above-left of the camera.
fn setup(width: u32) -> (ParticleSet, Camera, Material, Lighting) {
    let set = SynthKind::parse("slab", 150_000)
        .expect("slab kind")
        .generate(1);
    let basis = ViewBasis::from_az_el(30.0, 30.0);
    let cam = Camera::ortho(set.bounding_sphere(), basis, width, width);
    let dir = (basis.omega + basis.up * 0.6 - basis.right * 0.4).normalize();
    let lighting = Lighting::new(
        vec![DirectionalLight {
            dir,
            intensity: [std::f32::consts::PI; 3],
        }],
        [0.03; 3],
        [0.0, 0.0, 0.0, 1.0],
    );
    (set, cam, Lambert { albedo: [0.8; 3] }.into(), lighting)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["ndfi"] => {
            let t = Instant::now();
            let (set, cam, material, lighting) = setup(256);
            let t_gen = t.elapsed();
            let scene = Scene::with_frame(&set, cam.frame());
            let img = render(
                &scene,
                &cam,
                8,
                material.brdf(),
                &lighting,
                ColorSource::White,
            );
            let cover = img.pixels.iter().filter(|p| p[0] > 0.0).count();
            println!(
                "ndfi: {} particles, 256² × 8×8 spp; generate {:.3} s, build+render {:.3} s; {cover} lit pixels",
                set.len(),
                t_gen.as_secs_f64(),
                (t.elapsed() - t_gen).as_secs_f64()
            );
        }
        ["export", path] => {
            let (set, cam, material, lighting) = setup(2048);
            write_scene_path(
                Path::new(path),
                &set,
                &cam,
                &material,
                &lighting,
                ColorSource::White,
            )
            .unwrap_or_else(|e| panic!("{e}"));
            println!("wrote {path}: {} spheres, camera 2048²", set.len());
        }
        _ => eprintln!("usage: pov_vs_ndfi ndfi | pov_vs_ndfi export SCENE.pov"),
    }
}
