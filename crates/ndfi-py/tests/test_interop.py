"""Particles from ASE and MDAnalysis objects (both installed by .ci/run),
and from OVITO's data layout."""

from types import SimpleNamespace

import numpy as np

import ndfi


def test_ase_atoms():
    from ase.build import molecule

    water = molecule("H2O")
    p = ndfi.from_ase(water)
    np.testing.assert_array_equal(p.positions, water.get_positions().astype(np.float32))
    assert p.type_labels == ["O", "H"]
    np.testing.assert_allclose(p.radii, [1.50, 1.20, 1.20], rtol=1e-6)
    img = ndfi.render(p.colored("element"), res=32)
    assert img.shape == (32, 32, 4) and img[..., 3].max() == 1.0


def test_mdanalysis_universe_reads_as_ndfi_reads_the_file(tmp_path):
    import MDAnalysis as mda

    pdb = tmp_path / "m.pdb"
    pdb.write_text(
        "ATOM      1  N   ALA A   1       1.000   2.000   3.000  1.00  0.00           N\n"
        "ATOM      2  CA  ALA A   1       2.500   2.000   3.000  1.00  0.00           C\n"
        "ATOM      3  O   HOH A   2      -1.250   0.500   4.000  1.00  0.00           O\n"
        "END\n"
    )
    u = mda.Universe(str(pdb))
    p = ndfi.from_mdanalysis(u)
    q = ndfi.read(pdb)
    np.testing.assert_array_equal(p.positions, q.positions)
    np.testing.assert_array_equal(p.radii, q.radii)
    assert p.type_labels == ["N", "C", "O"]
    sub = ndfi.from_mdanalysis(u.select_atoms("resname HOH"))
    assert len(sub) == 1 and sub.type_labels == ["O"]


def _ovito_like(positions, type_ids, types, radius=None):
    """The attributes ndfi.from_ovito reads, laid out as OVITO 3 has them."""

    class Types(np.ndarray):
        pass

    t = np.asarray(type_ids).view(Types)
    t.types = [SimpleNamespace(id=i, name=n, radius=r) for i, n, r in types]
    props = {} if radius is None else {"Radius": np.asarray(radius)}
    parts = SimpleNamespace(positions=np.asarray(positions), particle_types=t, get=props.get)
    return SimpleNamespace(particles=parts)


def test_ovito_data_collection():
    pos = [[0, 0, 0], [1, 0, 0], [0, 2, 0]]
    # Named element types, radius unset (0): the element radii.
    p = ndfi.from_ovito(_ovito_like(pos, [1, 2, 1], [(1, "C", 0.0), (2, "O", 0.0)]))
    assert p.type_labels == ["C", "O"]
    np.testing.assert_allclose(p.radii, [1.77, 1.50, 1.77], rtol=1e-6)
    # Type radii where every type has one; a Radius property wins.
    p = ndfi.from_ovito(_ovito_like(pos, [1, 2, 1], [(1, "C", 0.7), (2, "", 0.3)]))
    np.testing.assert_allclose(p.radii, [0.7, 0.3, 0.7], rtol=1e-6)
    assert p.type_labels == ["C", "type2"]
    p = ndfi.from_ovito(_ovito_like(pos, [1, 1, 1], [(1, "Cu", 1.2)], radius=[0.1, 0.2, 0.3]))
    np.testing.assert_allclose(p.radii, [0.1, 0.2, 0.3], rtol=1e-6)


def test_the_example_script_runs(tmp_path, monkeypatch):
    """examples/md_to_image.py end to end with ASE (installed in CI) on a
    small crystal, so the README's example cannot rot."""
    import importlib.util
    from pathlib import Path

    from ase.build import bulk

    xyz = tmp_path / "cu.xyz"
    bulk("Cu", "fcc", a=3.6, cubic=True).repeat((4, 4, 4)).write(str(xyz))
    script = Path(__file__).parents[1] / "examples" / "md_to_image.py"
    spec = importlib.util.spec_from_file_location("md_to_image", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "out"
    mod.main([str(xyz), "--tool", "ase", "--out", str(out), "--res", "64"])
    names = sorted(p.name for p in out.iterdir())
    assert names == ["data.ndf", "direct.png", "ndf.png"] + [f"orbit-{k:03}.png" for k in range(8)]
    img = ndfi.read_image(out / "direct.png")
    assert img.shape == (64, 64, 4) and img[..., 3].max() == 1.0
    assert ndfi.open(out / "data.ndf").info["res"] == 32
