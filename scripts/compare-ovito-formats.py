#!/usr/bin/env python3
"""Frame counts, atom counts and centre bounds of ndfi's readers against OVITO's.

Writes a PDB (2 models, HETATM), an mmCIF (2 models), a 43,480-atom GROMACS .gro
(2 frames) and a LAMMPS dump with an element column (gzip-compressed too), reads each
with `ndfi info` and with OVITO's import_file, and prints both side by side.
Usage: python compare-ovito-formats.py NDFI_BINARY OUT_DIR   (needs `pip install ovito`)
"""
import gzip, os, random, re, subprocess, sys

ndfi, out = sys.argv[1], sys.argv[2]
os.makedirs(out, exist_ok=True)
rng = random.Random(7)

def pdb(path, n, models):
    with open(path, "w") as f:
        f.write("HEADER    OVITO COMPARISON\nCRYST1   80.000   80.000   80.000  90.00  90.00  90.00 P 1           1\n")
        base = [(rng.uniform(0, 79), rng.uniform(0, 79), rng.uniform(0, 79)) for _ in range(n)]
        names = [(" N  ", "N"), (" CA ", "C"), (" C  ", "C"), (" O  ", "O"), (" SG ", "S")]
        for m in range(models):
            f.write(f"MODEL     {m + 1:4}\n")
            for i, (x, y, z) in enumerate(base):
                rec = "HETATM" if i % 97 == 0 else "ATOM  "
                name, el = names[i % 5]
                f.write(f"{rec}{i + 1:5} {name} ALA A{i // 5 + 1:4}    {x + m:8.3f}{y:8.3f}{z:8.3f}  1.00  0.00          {el:>2}\n")
            f.write("ENDMDL\n")
        f.write("END\n")
    return base

def cif(path, base, models):
    cols = ["group_PDB", "id", "type_symbol", "label_atom_id", "label_alt_id", "label_comp_id",
            "label_asym_id", "label_entity_id", "label_seq_id", "pdbx_PDB_ins_code", "Cartn_x",
            "Cartn_y", "Cartn_z", "occupancy", "B_iso_or_equiv", "auth_seq_id", "auth_comp_id",
            "auth_asym_id", "auth_atom_id", "pdbx_PDB_model_num"]
    with open(path, "w") as f:
        f.write("data_CMP\n#\nloop_\n" + "".join(f"_atom_site.{c}\n" for c in cols))
        names = [("N", "N"), ("CA", "C"), ("C", "C"), ("O", "O"), ("SG", "S")]
        for m in range(models):
            for i, (x, y, z) in enumerate(base):
                name, el = names[i % 5]
                g = "HETATM" if i % 97 == 0 else "ATOM"
                seq = i // 5 + 1
                f.write(f"{g} {i + 1} {el} {name} . ALA A 1 {seq} ? {x + m:.3f} {y:.3f} {z:.3f} 1.00 0.00 {seq} ALA A {name} {m + 1}\n")
        f.write("#\n")

def gro(path, n, frames):
    base = [(rng.uniform(0, 9.9), rng.uniform(0, 9.9), rng.uniform(0, 9.9)) for _ in range(n)]
    with open(path, "w") as f:
        for t in range(frames):
            f.write(f"membrane protein in water t= {t * 10.0:.5f}\n{n:5}\n")
            for i, (x, y, z) in enumerate(base):
                res, name = [("SOL", "OW"), ("SOL", "HW1"), ("SOL", "HW2"), ("POPC", "C21"), ("NA", "NA")][i % 5]
                f.write(f"{(i // 5 + 1) % 100000:5}{res:<5}{name:>5}{(i + 1) % 100000:5}{x + 0.01 * t:8.3f}{y:8.3f}{z:8.3f}\n")
            f.write("  10.00000  10.00000  10.00000\n")

def dump(path, n):
    with open(path, "w") as f:
        f.write(f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 50\n0 50\n0 50\nITEM: ATOMS id type element x y z\n")
        for i in range(n):
            t = 1 + i % 2
            f.write(f"{i + 1} {t} {['Al', 'O'][t - 1]} {rng.uniform(0, 50):.4f} {rng.uniform(0, 50):.4f} {rng.uniform(0, 50):.4f}\n")

files = []
base = pdb(f"{out}/protein.pdb", 10000, 2); files.append("protein.pdb")
cif(f"{out}/protein.cif", base, 2); files.append("protein.cif")
gro(f"{out}/membrane.gro", 43480, 2); files.append("membrane.gro")
dump(f"{out}/oxide.dump", 20000); files.append("oxide.dump")
with open(f"{out}/oxide.dump", "rb") as a, gzip.open(f"{out}/oxide.dump.gz", "wb") as b:
    b.write(a.read())
files.append("oxide.dump.gz")

from ovito.io import import_file
print("| file | frames ndfi / OVITO | atoms ndfi / OVITO | centre box min, ndfi / OVITO | centre box max, ndfi / OVITO | same |")
print("| --- | --: | --: | --- | --- | --- |")
for name in files:
    path = f"{out}/{name}"
    info = subprocess.run([ndfi, "info", path], capture_output=True, text=True, check=True).stdout
    frames = int(re.search(r"frames:\s+(\d+)", info).group(1))
    atoms = int(re.search(r"particles:\s+(\d+)", info).group(1))
    c = re.search(r"centres:\s+\(([^)]*)\) – \(([^)]*)\)", info)
    nlo = [float(v) for v in c.group(1).split(",")]
    nhi = [float(v) for v in c.group(2).split(",")]
    try:
        p = import_file(path)
        d = p.compute(0)
    except Exception as e:
        print(f"| {name} | {frames} / — | {atoms} / — | OVITO: {str(e).splitlines()[0]} | | — |")
        continue
    import numpy as np
    pos = np.asarray(d.particles.positions)
    olo, ohi = [float(v) for v in pos.min(axis=0)], [float(v) for v in pos.max(axis=0)]
    same = p.source.num_frames == frames and d.particles.count == atoms and all(
        abs(a - b) <= 1e-4 * max(1, abs(b)) for a, b in zip(nlo + nhi, olo + ohi))
    fmt = lambda v: "(" + ", ".join(f"{x:.3f}" for x in v) + ")"
    print(f"| {name} | {frames} / {p.source.num_frames} | {atoms} / {d.particles.count} | {fmt(nlo)} / {fmt(olo)} | {fmt(nhi)} / {fmt(ohi)} | {'yes' if same else 'NO'} |")
