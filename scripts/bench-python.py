#!/usr/bin/env python3
"""The Python package's figures (BENCHMARKS.md, run PY), side by side with the
CLI of the same commit, interleaved, medians of REPS.

    python3 -m venv /tmp/pyvenv && /tmp/pyvenv/bin/pip install ./crates/ndfi-py
    cargo build --release -p ndfi-cli
    /tmp/pyvenv/bin/python scripts/bench-python.py --ndfi target/release/ndfi

1. `ndfi.Particles` from numpy arrays of N atoms (float32 C-order and
   float64): wall time, and the resident memory it adds (the one conversion
   is ndfi's own 12 B a position, 4 B a radius).
2. `ndfi.render` against `ndfi render` on the same file and options: the
   CLI's whole process (read, build, render, write the PNG) against the same
   steps in Python (`read`, `render`, `write_image`), and each one's render
   alone (the CLI prints its own; Python's is timed around `render`).
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ndfi


def status_bytes(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return 0


def rss_bytes():
    return status_bytes("VmRSS")


def reset_peak():
    """Linux: writing 5 to clear_refs resets the peak RSS (VmHWM) to now."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def median(xs):
    return statistics.median(xs)


def from_numpy(n, reps):
    rng = np.random.default_rng(1)
    pos32 = rng.uniform(-100, 100, size=(n, 3)).astype(np.float32)
    radii = rng.uniform(0.5, 1.5, size=n).astype(np.float32)
    pos64 = pos32.astype(np.float64)
    rows = []
    for label, pos in [("float32 positions + radii", pos32), ("float64 positions + radii", pos64)]:
        times, grown, peak = [], [], []
        for _ in range(reps):
            before = rss_bytes()
            reset_peak()
            t = time.perf_counter()
            p = ndfi.Particles(pos, radii=radii)
            times.append(time.perf_counter() - t)
            grown.append(rss_bytes() - before)
            peak.append(status_bytes("VmHWM") - before)
            assert len(p) == n
            del p
        rows.append((label, median(times), median(grown), median(peak)))
    print(f"\n### Particles from numpy: {n} atoms, median of {reps}\n")
    print("| input | time | resident memory added | per atom | peak while converting, per atom |")
    print("| --- | --: | --: | --: | --: |")
    for label, t, g, pk in rows:
        print(f"| {label} | {t * 1e3:.1f} ms | {g / 2**20:.1f} MiB | {g / n:.1f} B | {pk / n:.1f} B |")


def render_vs_cli(ndfi_bin, data, args, reps):
    py_kw = {}
    it = iter(args)
    for a in it:
        name = a.lstrip("-").replace("-", "_")
        py_kw[name] = int(v) if (v := next(it)).isdigit() else v
    cli_wall, cli_render, py_wall, py_render = [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        out_cli, out_py = Path(d) / "cli.png", Path(d) / "py.png"
        for _ in range(reps):
            t = time.perf_counter()
            r = subprocess.run([ndfi_bin, "render", str(data), "-o", str(out_cli), *args],
                               capture_output=True, text=True, check=True)
            cli_wall.append(time.perf_counter() - t)
            m = re.search(r"scene built in ([0-9.]+) s, rendered in ([0-9.]+) s", r.stderr)
            cli_render.append(float(m.group(1)) + float(m.group(2)))
            t = time.perf_counter()
            p = ndfi.read(data)
            t1 = time.perf_counter()
            img = ndfi.render(p, **py_kw)
            py_render.append(time.perf_counter() - t1)
            ndfi.write_image(out_py, img)
            py_wall.append(time.perf_counter() - t)
            del p, img
        same = out_cli.read_bytes() == out_py.read_bytes()
    n = len(ndfi.read(data))
    print(f"\n### render: {data.name} ({n} particles), `{' '.join(args)}`, median of {reps}\n")
    print("| | CLI | Python | Python / CLI |")
    print("| --- | --: | --: | --: |")
    print(f"| read + render + write PNG | {median(cli_wall):.3f} s (whole process) | "
          f"{median(py_wall):.3f} s | {median(py_wall) / median(cli_wall):.3f} |")
    print(f"| scene build + render | {median(cli_render):.2f} s (as it prints them) | "
          f"{median(py_render):.3f} s | {median(py_render) / median(cli_render):.3f} |")
    print(f"\nPNG files identical: {same}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ndfi", required=True, help="the release ndfi binary of the same commit")
    ap.add_argument("--n", type=int, default=10_000_000)
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args()
    print(f"ndfi {ndfi.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    from_numpy(a.n, a.reps)
    with tempfile.TemporaryDirectory() as d:
        for kind, n in [("slab", 1_000_000), ("gas", 10_000_000)]:
            data = Path(d) / f"{kind}.mmpld"
            subprocess.run([a.ndfi, "gen", kind, "--n", str(n), "-o", str(data)],
                           check=True, capture_output=True)
            render_vs_cli(a.ndfi, data, ["--res", "1024", "--spp", "2"], a.reps)


if __name__ == "__main__":
    main()
