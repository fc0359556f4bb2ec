"""Particles from numpy, validated as the readers validate files, and
round trips between numpy arrays and files."""

import numpy as np
import pytest

import ndfi
from conftest import gas


def test_arrays_round_trip_through_mmpld(tmp_path):
    pos, radii, rgb = gas()
    p = ndfi.Particles(pos, radii=radii, colors=rgb)
    assert len(p) == len(pos)
    np.testing.assert_array_equal(p.positions, pos)
    np.testing.assert_array_equal(p.radii, radii)
    np.testing.assert_array_equal(p.colors, rgb)
    path = tmp_path / "rt.mmpld"
    p.write(path)
    q = ndfi.read(path)
    assert q.positions.dtype == np.float32 and q.positions.shape == (len(pos), 3)
    np.testing.assert_array_equal(q.positions, pos)
    np.testing.assert_array_equal(q.radii, radii)
    np.testing.assert_array_equal(q.colors, rgb)


def test_float64_and_rgb_are_converted_once():
    pos, radii, rgb = gas(200)
    p = ndfi.Particles(pos.astype(np.float64), radii=0.25, colors=rgb[:, :3].astype(np.float64))
    np.testing.assert_array_equal(p.positions, pos)
    assert (p.radii == np.float32(0.25)).all()
    assert (p.colors[:, 3] == 1.0).all()
    np.testing.assert_array_equal(p.colors[:, :3], rgb[:, :3])
    # A transposed (non-contiguous) view reads the same values.
    fortran = np.ascontiguousarray(pos.T).T
    q = ndfi.Particles(fortran)
    np.testing.assert_array_equal(q.positions, pos)
    assert (q.radii == 0.5).all() and q.colors is None and q.types is None
    # Float64 in Fortran order, and strided float64 radii.
    f64 = fortran.astype(np.float64)
    assert f64.flags.f_contiguous and not f64.flags.c_contiguous
    r2 = np.repeat(radii.astype(np.float64), 2)[::2]
    q = ndfi.Particles(f64, radii=r2, values=r2)
    np.testing.assert_array_equal(q.positions, pos)
    np.testing.assert_array_equal(q.radii, radii)


def test_types_round_trip_through_a_lammps_dump(tmp_path):
    pos, _, _ = gas(50)
    types = np.arange(50) % 3 + 1
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "50",
             "ITEM: BOX BOUNDS pp pp pp", "-5 5", "-5 5", "-5 5",
             "ITEM: ATOMS id type x y z"]
    lines += [f"{i + 1} {t} {x!r} {y!r} {z!r}" for i, (t, (x, y, z)) in
              enumerate(zip(types.tolist(), pos.tolist()))]
    path = tmp_path / "t.dump"
    path.write_text("\n".join(lines) + "\n")
    q = ndfi.read(path, radius=0.3)
    np.testing.assert_array_equal(q.types, types)
    np.testing.assert_array_equal(q.positions, pos)
    assert (q.radii == np.float32(0.3)).all()
    p = ndfi.Particles(pos, types=types)
    np.testing.assert_array_equal(p.types, q.types)


def test_elements_give_vdw_radii_and_jmol_colours(tmp_path):
    pos, _, _ = gas(6)
    p = ndfi.Particles(pos, elements=["O", "H", "H", "C", "C", "O"])
    np.testing.assert_array_equal(p.types, [1, 2, 2, 3, 3, 1])
    assert p.type_labels == ["O", "H", "C"]
    # Alvarez 2013, as the PDB reader gives them.
    np.testing.assert_allclose(p.radii, [1.50, 1.20, 1.20, 1.77, 1.77, 1.50], rtol=1e-6)
    c = p.colored("element")
    assert p.colors is None
    # Jmol's oxygen (FF0D0D) in linear RGB: red channel 1.
    assert c.colors[0, 0] == 1.0 and c.colors[0, 1] < 0.01
    np.testing.assert_array_equal(c.colors[1], c.colors[2])
    # Against the reader's own element table, through an XYZ file.
    xyz = tmp_path / "e.xyz"
    xyz.write_text("6\n\n" + "".join(
        f"{e} {x!r} {y!r} {z!r}\n" for e, (x, y, z) in zip("OHHCCO", pos.tolist())))
    r = ndfi.read(xyz, color_by="element")
    np.testing.assert_array_equal(r.colors, c.colors)


def test_values_through_a_colour_map():
    pos, _, _ = gas(5)
    p = ndfi.Particles(pos, values=[0.0, 1.0, 2.0, 3.0, 4.0]).colored("intensity", colormap="magma")
    assert p.colors.shape == (5, 4)
    # The map's ends at the values' own range.
    assert p.colors[0, :3].sum() < 0.01 and p.colors[4, :3].sum() > 2.0
    lo = ndfi.Particles(pos, values=[0.0] * 5).colored("intensity", range=(0.0, 1.0))
    assert (lo.colors == lo.colors[0]).all()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(positions=np.zeros((4, 2))), "positions must have shape (N, 3), not (4, 2)"),
        (dict(positions=np.zeros(12)), "positions must have shape (N, 3), not (12,)"),
        (dict(positions=[[0, 0, float("nan")]]), "particle 0 has a non-finite position"),
        (dict(positions=[[0, 0, 0], [1, float("inf"), 0]]), "particle 1 has a non-finite position"),
        (dict(positions=np.zeros((3, 3)), radii=[1.0, -2.0, 1.0]), "particle 1 has radius -2"),
        (dict(positions=np.zeros((3, 3)), radii=0.0), "list radius 0 is not a positive"),
        (dict(positions=np.zeros((3, 3)), radii=[1.0, 2.0]), "radii has 2 values for 3 positions"),
        (dict(positions=np.zeros((3, 3)), colors=np.full((3, 3), 2.0)), "colors[0, 0] = 2 is outside [0, 1]"),
        (dict(positions=np.zeros((3, 3)), colors=np.zeros((3, 5))), "colors must have shape (N, 3 or 4)"),
        (dict(positions=np.zeros((3, 3)), types=[1, -1, 2]), "types[1] = -1 is not a non-negative"),
        (dict(positions=[["a", "b", "c"]]), "positions: not an array of numbers"),
        (dict(positions=np.zeros((2, 3)), elements=["C"]), "elements has 1 entries for 2 positions"),
    ],
)
def test_bad_arrays_raise_value_error(kwargs, message):
    with pytest.raises(ValueError) as e:
        ndfi.Particles(**kwargs)
    assert message in str(e.value)


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.mmpld"):
        ndfi.read(tmp_path / "missing.mmpld")
    bad = tmp_path / "cut.mmpld"
    pos, radii, rgb = gas(100)
    ndfi.Particles(pos, radii=radii).write(bad)
    bad.write_bytes(bad.read_bytes()[:500])
    with pytest.raises(ndfi.Error, match=r"cut\.mmpld.*offset"):
        ndfi.read(bad)
    with pytest.raises(TypeError, match="unexpected keyword argument 'radious'"):
        ndfi.read(bad, radious=1)
    with pytest.raises(ValueError, match="radius=.*-1.*positive"):
        ndfi.read(bad, radius=-1)


def test_real_sample_reads_as_the_cli_reports(sample_mmpld, cli):
    p = ndfi.read(sample_mmpld)
    info = cli("info", sample_mmpld)
    assert f"{len(p)} particles" in info, info
    assert np.isfinite(p.positions).all() and (p.radii > 0).all()


def test_the_type_stubs_match_the_module():
    """_ndfi.pyi declares every public function and method, with the
    parameter names and defaults the module itself reports."""
    import ast
    import inspect
    from pathlib import Path

    from ndfi import _ndfi

    stub = ast.parse((Path(ndfi.__file__).parent / "_ndfi.pyi").read_text())

    def stub_params(fn):
        a = fn.args
        pos = a.posonlyargs + a.args
        defaults = [None] * (len(pos) - len(a.defaults)) + a.defaults
        pairs = list(zip(pos, defaults)) + list(zip(a.kwonlyargs, a.kw_defaults))
        return [(x.arg, None if d is None else ast.literal_eval(d))
                for x, d in pairs if x.arg != "self"]

    def table_default(default, flag):
        # The tables state defaults as the CLI's words; a flag's is False.
        if flag:
            return False
        return None if default is None else str(default)

    def runtime_params(obj, name):
        sig = inspect.signature(obj)
        params = [(n, None if p.default is p.empty else p.default)
                  for n, p in sig.parameters.items()
                  if p.kind != p.VAR_KEYWORD and n != "self"]
        # A call whose keywords are a spec's: the table's names and defaults.
        own = _ndfi.KEYWORDS.get(name, [])
        return params + [(k, table_default(d, f)) for k, d, f in own]

    def as_words(params):
        # Stub defaults in the tables' words (256 -> "256", 1e999 -> "inf").
        return [(n, d if d is None or isinstance(d, bool) else str(d)) for n, d in params]

    declared = {}
    for node in stub.body:
        if isinstance(node, ast.FunctionDef):
            declared[node.name] = stub_params(node)
        elif isinstance(node, ast.ClassDef):
            for f in node.body:
                if isinstance(f, ast.FunctionDef) and not f.decorator_list:
                    declared[f"{node.name}.{f.name}"] = stub_params(f)
    checked = 0
    for name in dir(_ndfi):
        obj = getattr(_ndfi, name)
        if name.startswith("_") or not callable(obj):
            continue
        if isinstance(obj, type):
            if issubclass(obj, BaseException):
                continue
            for m, f in vars(obj).items():
                if not m.startswith("_") and callable(f):
                    key = f"{name}.{m}"
                    assert sorted(as_words(declared[key])) == sorted(
                        as_words(runtime_params(getattr(obj, m), key))), m
                    checked += 1
            if "__init__" in {k.split(".")[-1] for k in declared if k.startswith(name)}:
                assert declared[f"{name}.__init__"] == runtime_params(obj, name), name
                checked += 1
        else:
            assert sorted(as_words(declared[name])) == sorted(
                as_words(runtime_params(obj, name))), name
            checked += 1
    assert checked >= 11
