//! ndfi against the renderers the thesis and its users compare with:
//! whole processes each, so file loading and start-up count on both sides.

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result};
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::ViewBasis;

use crate::data::set_as_dump;
use crate::report::{median, run_process, Figure, Section};
use crate::{Ctx, Scratch, Which};

/// The shared view of both comparisons.
const VIEW: &str = "30,30";

/// Wall seconds of `runs` whole runs of `cmd` in `dir`; fails with the
/// command's stderr if one exits non-zero.
fn time_process(runs: usize, dir: &Path, cmd: &mut dyn FnMut() -> Command) -> Result<Vec<f64>> {
    (0..runs)
        .map(|_| {
            let mut c = cmd();
            c.current_dir(dir);
            Ok(run_process(c)?.0)
        })
        .collect()
}

/// `ndfi render` of `data` at 256², 8×8 spp: the ground truth, as a child
/// process of this very binary.
fn ndfi_render(runs: usize, dir: &Path, data: &str) -> Result<Vec<f64>> {
    ndfi_render_with(runs, dir, data, &["--res", "256", "--spp", "8"])
}

/// `ndfi render` of `data` from [`VIEW`] with `extra` options.
fn ndfi_render_with(runs: usize, dir: &Path, data: &str, extra: &[&str]) -> Result<Vec<f64>> {
    let exe = std::env::current_exe().context("locating the ndfi binary")?;
    time_process(runs, dir, &mut || {
        let mut c = Command::new(&exe);
        c.args(["render", data, "-o", "ndfi.png", "--view", VIEW])
            .args(extra);
        c
    })
}

/// The 150k-particle slab of the comparison, written as MMPLD.
fn slab_file(dir: &Scratch) -> Result<ParticleSet> {
    slab_file_of(dir, 1)
}

/// [`slab_file`] of generator seed `seed`.
fn slab_file_of(dir: &Scratch, seed: u64) -> Result<ParticleSet> {
    let set = SynthKind::parse("slab", 150_000)?.generate(seed);
    mmpld::write(&dir.path("slab.mmpld"), &set, &WriteOptions::default())?;
    Ok(set)
}

fn unavailable(title: &str, why: String) -> Section {
    let mut s = Section::new(title);
    s.note(why);
    s
}

/// Whether `program` can be started at all.
fn runs_at_all(program: &str, args: &[&str]) -> bool {
    Command::new(program)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Ground truth at 256² with 8×8 spp vs POV-Ray at 2048² without
/// antialiasing (the thesis's method, §3.2.2) of the exported scene.
pub fn povray(ctx: &Ctx) -> Result<Section> {
    let title = "povray: 150k slab, ndfi 256² 8×8 spp vs POV-Ray 2048² no AA";
    if Command::new("povray")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_err()
    {
        return Ok(unavailable(
            title,
            "POV-Ray not available (`povray` is not on PATH)".into(),
        ));
    }
    let runs = ctx.runs(Which::Povray);
    let dir = Scratch::new("povray")?;
    let set = slab_file(&dir)?;
    let exe = std::env::current_exe()?;
    time_process(1, dir.dir(), &mut || {
        let mut c = Command::new(&exe);
        c.args([
            "export-pov",
            "slab.mmpld",
            "-o",
            "slab.pov",
            "--res",
            "2048",
            "--view",
            VIEW,
        ]);
        c
    })?;
    let ndfi = ndfi_render(runs, dir.dir(), "slab.mmpld")?;
    let pov = time_process(runs, dir.dir(), &mut || {
        let mut c = Command::new("povray");
        c.args([
            "+Islab.pov",
            "+Opov.png",
            "+W2048",
            "+H2048",
            "-A",
            "-D",
            "-P",
            "-V",
            "+FN16",
            "File_Gamma=sRGB",
        ]);
        c
    })?;
    let mut s = Section::new(title);
    let n = set.len();
    let ratio: Vec<f64> = pov.iter().map(|p| p / median(&ndfi)).collect();
    s.push(Figure::new(
        format!("ndfi render ({n} particles, whole process)"),
        "s",
        ndfi,
    ));
    s.push(Figure::new(
        "povray of the exported scene (whole process)",
        "s",
        pov,
    ));
    s.push(Figure::new("  POV-Ray time / ndfi time", "×", ratio).at_least(10.0));
    s.note("view az,el 30,30, Lambert 0.8 with the CLI's default light; both use every core");
    Ok(s)
}

/// The same scene through OVITO's Tachyon renderer: 256², 64 antialiasing
/// samples, no shadows, no ambient occlusion. Its python is
/// `$NDFI_BENCH_PYTHON` (default `python3`), which must import `ovito`.
pub fn ovito(ctx: &Ctx) -> Result<Section> {
    ovito_against(
        ctx,
        "ovito: 150k slab, ndfi 256² 8×8 spp vs OVITO Tachyon 256² 64 AA",
        1,
        &["--res", "256", "--spp", "8"],
        ["256", "64", "0"],
    )
}

/// The occluded ground truth against OVITO's Tachyon with ambient
/// occlusion, on a slab none of ndfi's defaults were tuned on (seed 7):
/// 512², 16 samples a pixel, 16 occlusion rays a sample, on both sides.
pub fn ovito_ao(ctx: &Ctx) -> Result<Section> {
    ovito_against(
        ctx,
        "ovito-ao: held-out 150k slab, ndfi --ao rays 512² 4×4 spp 16 rays vs OVITO Tachyon AO 512² 16 AA 16 AO samples",
        7,
        &["--res", "512", "--spp", "4", "--ao", "rays", "--ao-rays", "16"],
        ["512", "16", "16"],
    )
}

/// ndfi's `render` with `ndfi_args` against OVITO's Tachyon at `[size, AA
/// samples, AO samples (0: off)]`, whole processes, on the 150k slab of
/// generator seed `seed` written as a LAMMPS dump.
fn ovito_against(
    ctx: &Ctx,
    title: &str,
    seed: u64,
    ndfi_args: &[&str],
    tachyon: [&str; 3],
) -> Result<Section> {
    let python = std::env::var("NDFI_BENCH_PYTHON").unwrap_or_else(|_| "python3".into());
    if !runs_at_all(&python, &["-c", "import ovito"]) {
        return Ok(unavailable(
            title,
            format!("OVITO not available (`{python} -c 'import ovito'` fails; set NDFI_BENCH_PYTHON to a python with `pip install ovito`)"),
        ));
    }
    let runs = ctx.runs(Which::Ovito);
    let dir = Scratch::new("ovito")?;
    let set = slab_file_of(&dir, seed)?;
    std::fs::write(dir.path("slab.dump"), set_as_dump(&set))?;
    let frame = set.bounding_sphere();
    let (az, el) = (30.0, 30.0);
    let f = -ViewBasis::from_az_el(az, el).omega;
    let c = frame.center;
    let mut args: Vec<String> = [c.x, c.y, c.z, frame.radius, f.x, f.y, f.z]
        .iter()
        .map(|v| v.to_string())
        .collect();
    args.extend(tachyon.iter().map(|s| s.to_string()));
    let ovito = time_process(runs, dir.dir(), &mut || {
        let mut cmd = Command::new(&python);
        cmd.args(["-c", OVITO_SCRIPT, "slab.dump", "ovito.png"])
            .args(&args);
        cmd
    })?;
    // ndfi reads the same dump OVITO reads, so both pay text parsing.
    let ndfi = ndfi_render_with(runs, dir.dir(), "slab.dump", ndfi_args)?;
    let mut s = Section::new(title);
    let ratio: Vec<f64> = ovito.iter().map(|o| o / median(&ndfi)).collect();
    s.push(Figure::new(
        format!(
            "ndfi render {} of the LAMMPS dump ({} particles, whole process)",
            ndfi_args.join(" "),
            set.len()
        ),
        "s",
        ndfi,
    ));
    s.push(Figure::new(
        "OVITO Tachyon (python3 -c, whole process)",
        "s",
        ovito,
    ));
    s.push(Figure::new("  OVITO time / ndfi time", "×", ratio).at_least(5.0));
    s.note(
        "OVITO's time includes `import ovito`; view az,el 30,30 framed by the same bounding sphere",
    );
    Ok(s)
}

/// argv: dump, output, centre x y z, frame radius, view direction x y z,
/// image side, antialiasing samples, ambient occlusion samples (0: off).
const OVITO_SCRIPT: &str = r#"
import sys
from ovito.io import import_file
from ovito.vis import Viewport, TachyonRenderer
path, out = sys.argv[1], sys.argv[2]
cx, cy, cz, r, dx, dy, dz = map(float, sys.argv[3:10])
side, aa, ao = map(int, sys.argv[10:13])
pipe = import_file(path)
pipe.add_to_scene()
vp = Viewport(type=Viewport.Type.Ortho, camera_pos=(cx, cy, cz), camera_dir=(dx, dy, dz), fov=r)
renderer = TachyonRenderer(shadows=False, ambient_occlusion=ao > 0, ambient_occlusion_samples=max(ao, 1), antialiasing=True, antialiasing_samples=aa)
vp.render_image(size=(side, side), filename=out, background=(0, 0, 0), renderer=renderer)
"#;
