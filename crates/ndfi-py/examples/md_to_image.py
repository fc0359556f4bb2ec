"""From an MD tool's data to ndfi pictures in a few lines.

    python md_to_image.py FILE [--tool ndfi|ovito|mdanalysis|ase] [--out DIR]

Reads FILE with the chosen tool (ndfi's own readers by default), colours the
atoms by element where they have elements, and writes to DIR:

- direct.png: sphere glyphs, 2×2 samples a pixel;
- ndf.png: the live NDF of the same camera, shaded (what stays right when
  the atoms are far smaller than a pixel);
- data.ndf: a baked imposter, and orbit-NNN.png: eight views of it, each
  shaded in milliseconds with a relit material.

The core, for an OVITO pipeline, is three lines:

    particles = ndfi.from_ovito(import_file("dump.lammps")).colored("element")
    image = ndfi.render(particles, res=512, spp=2, view=(30, 20))
    ndfi.write_image("direct.png", image)
"""

import argparse
import time
from pathlib import Path

import ndfi


def load(path, tool):
    """The particles of `path` as `tool` reads them."""
    if tool == "ovito":
        from ovito.io import import_file

        return ndfi.from_ovito(import_file(str(path)))
    if tool == "mdanalysis":
        import MDAnalysis as mda

        return ndfi.from_mdanalysis(mda.Universe(str(path)))
    if tool == "ase":
        import ase.io

        return ndfi.from_ase(ase.io.read(str(path)))
    return ndfi.read(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", type=Path)
    ap.add_argument("--tool", choices=["ndfi", "ovito", "mdanalysis", "ase"], default="ndfi")
    ap.add_argument("--out", type=Path, default=Path("ndfi-python-example"))
    ap.add_argument("--res", type=int, default=512)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    particles = load(args.file, args.tool)
    if particles.type_labels:
        particles = particles.colored("element")
    print(f"{particles}, framed by sphere {particles.bounding_sphere}")

    t = time.perf_counter()
    image = ndfi.render(particles, res=args.res, spp=2, view=(30, 20))
    ndfi.write_image(args.out / "direct.png", image)
    image = ndfi.render(particles, res=args.res, method="ndf", view=(30, 20))
    ndfi.write_image(args.out / "ndf.png", image)
    print(f"direct.png, ndf.png: {time.perf_counter() - t:.2f} s")

    def progress(done, total):
        print(f"\rbaking: view {done}/{total}", end="", flush=True)

    imposter = ndfi.bake(particles, args.out / "data.ndf", res=args.res // 2, progress=progress)
    print(f"\n{imposter}")
    t = time.perf_counter()
    for k, az in enumerate(range(0, 360, 45)):
        image = imposter.shade(res=args.res, view=(az, 25), brdf="blinn-phong",
                               specular=0.3, shininess=30, light=[(az + 40, 50)])
        ndfi.write_image(args.out / f"orbit-{k:03}.png", image)
    print(f"orbit-000..007.png: {time.perf_counter() - t:.2f} s for 8 shaded views")


if __name__ == "__main__":
    main()
