"""`ndfi.render`, `ndfi.bake` and `Imposter.shade` against the `ndfi`
binary with the same options: equal images (EXR, exact) and equal files."""

import threading
import time

import numpy as np
import pytest

import ndfi
from conftest import gas

SHADING = dict(brdf="blinn-phong", albedo=(0.9, 0.6, 0.3), specular=0.4,
               light=[(30, 40), (200, 10, 0.5)], ambient=0.05, exposure=0.5)
SHADING_CLI = ["--brdf", "blinn-phong", "--albedo", "0.9,0.6,0.3", "--specular", "0.4",
               "--light", "30,40", "--light", "200,10,0.5", "--ambient", "0.05",
               "--exposure", "0.5"]


@pytest.mark.parametrize(
    "py, args",
    [
        (dict(res=96, spp=2), ["--res", "96", "--spp", "2"]),
        (dict(res=80, height=56, view=(-40, 65), **SHADING),
         ["--res", "80", "--height", "56", "--view=-40,65", *SHADING_CLI]),
        (dict(res=64, method="ndf", bins=6, spp=3, **SHADING),
         ["--res", "64", "--method", "ndf", "--bins", "6", "--spp", "3", *SHADING_CLI]),
        (dict(res=64, perspective=40, distance=2.5, no_colors=True, env="cube"),
         ["--res", "64", "--perspective", "40", "--distance", "2.5", "--no-colors",
          "--env", "cube"]),
        (dict(res=64, zoom=2, pan=(0.3, -0.2), normalized=True, brdf="phong"),
         ["--res", "64", "--zoom", "2", "--pan=0.3,-0.2", "--normalized", "--brdf", "phong"]),
        (dict(res=48, method="volume", volume_grid=40, tf_color=(0.9, 0.7, 0.5),
              tf_opacity_scale=0.5, view=(10, 30)),
         ["--res", "48", "--method", "volume", "--volume-grid", "40", "--tf-color",
          "0.9,0.7,0.5", "--tf-opacity-scale", "0.5", "--view", "10,30"]),
        (dict(res=48, method="blend", blend_px=(0.5, 3), **SHADING),
         ["--res", "48", "--method", "blend", "--blend-px", "0.5,3", *SHADING_CLI]),
        (dict(res=48, spp=2, ao="rays", ao_rays=5, ao_distance=3.0, env="white",
              ao_strength=0.75),
         ["--res", "48", "--spp", "2", "--ao", "rays", "--ao-rays", "5", "--ao-distance", "3",
          "--env", "white", "--ao-strength", "0.75"]),
        (dict(res=48, method="ndf", ao="fast", env="white", perspective=40),
         ["--res", "48", "--method", "ndf", "--ao", "fast", "--env", "white",
          "--perspective", "40"]),
    ],
)
def test_render_equals_the_cli(gas_file, tmp_path, cli, py, args):
    path, _ = gas_file
    exr, png = tmp_path / "cli.exr", tmp_path / "cli.png"
    cli("render", path, "-o", exr, *args)
    cli("render", path, "-o", png, *args)
    img = ndfi.render(ndfi.read(path), **py)
    ref = ndfi.read_image(exr)
    assert img.dtype == np.float32 and img.shape == ref.shape
    np.testing.assert_array_equal(img, ref)
    # The PNG, byte for byte, through the same writer.
    mine = tmp_path / "py.png"
    ndfi.write_image(mine, img)
    assert mine.read_bytes() == png.read_bytes()


def test_render_options_fail_like_the_cli(gas_file):
    p = ndfi.read(gas_file[0])
    with pytest.raises(TypeError, match="unexpected keyword argument 'albedoo'"):
        ndfi.render(p, albedoo=1)
    with pytest.raises(ValueError, match=r"albedo='x': `x` is not a finite number"):
        ndfi.render(p, albedo="x")
    with pytest.raises(ValueError, match="brdf"):
        ndfi.render(p, brdf="glass")
    with pytest.raises(ValueError, match=r"spp='0': not a whole number in 1\.\.=64"):
        ndfi.render(p, spp=0)
    with pytest.raises(ValueError, match="method='splat': not one of direct, volume, blend, ndf"):
        ndfi.render(p, method="splat")
    with pytest.raises(ValueError, match="--spp apply to --method direct and ndf only"):
        ndfi.render(p, method="volume", spp=2)
    with pytest.raises(ValueError, match=r"blend_px='4,1': need 0 ≤ VOLUME_PX < PARTICLE_PX"):
        ndfi.render(p, method="blend", blend_px=(4, 1))
    imp = ndfi.bake(p, gas_file[0].with_suffix(".ndf"), res=8, views=1)
    with pytest.raises(TypeError, match="shade\\(\\) got an unexpected keyword argument 'tf_color'"):
        imp.shade(tf_color=1)
    # `ndfi shade --ao on`'s check: this file was baked without occlusion.
    with pytest.raises(ValueError, match="--ao on, but the file holds no ambient occlusion"):
        imp.shade(ao="on")
    np.testing.assert_array_equal(imp.shade(ao="off"), imp.shade())
    with pytest.raises(ValueError, match="res='0': not a whole number in 1..=16384"):
        imp.shade(res=0)
    with pytest.raises(ValueError, match="field of view must be below 180"):
        ndfi.render(p, perspective=190)
    with pytest.raises(ValueError, match="ao_rays='0': not a whole number of rays"):
        ndfi.render(p, ao="rays", ao_rays=0)
    with pytest.raises(ValueError, match="ao='x': not one of off, rays, fast"):
        ndfi.render(p, ao="x")
    with pytest.raises(ValueError, match="ao_distance='-1': not a positive distance"):
        ndfi.render(p, ao="rays", ao_distance=-1)
    with pytest.raises(ValueError, match="--ao applies to --method direct and ndf"):
        ndfi.render(p, ao="fast", method="volume")
    with pytest.raises(ValueError, match="ao_strength='2': not a strength in 0…1"):
        ndfi.render(p, ao_strength=2)


def test_bake_writes_the_cli_file_and_shades_as_ndfi_shade(gas_file, tmp_path, cli):
    path, _ = gas_file
    ref = tmp_path / "cli.ndf"
    cli("bake", path, "-o", ref, "--res", "32", "--views", "4", "--bins", "6", "--spp", "2")
    seen = []
    imp = ndfi.bake(ndfi.read(path), tmp_path / "py.ndf", res=32, views=4, bins=6, spp=2,
                    progress=lambda done, total: seen.append((done, total)))
    assert seen == [(k, 16) for k in range(1, 17)]
    assert (tmp_path / "py.ndf").read_bytes() == ref.read_bytes()
    info = imp.info
    assert (info["res"], info["views"], info["bins"], info["spp"]) == (32, 4, 6, 2)
    assert info["levels"] == [32, 16, 8, 4, 2, 1] and info["repr"] == "sparse"
    assert info["color"] is True and info["source"] == "gas.mmpld"
    assert info["particles"] == 3000
    for view, interp, extra in [((30, 20), "nearest", []), ((-75, -10), "blend", SHADING_CLI)]:
        exr = tmp_path / "shade.exr"
        cli("shade", ref, "-o", exr, "--res", "48", f"--view={view[0]},{view[1]}",
            "--interp", interp, *extra)
        kw = SHADING if extra else {}
        img = ndfi.open(ref).shade(res=48, view=view, interp=interp, **kw)
        np.testing.assert_array_equal(img, ndfi.read_image(exr))
    with pytest.raises(ValueError, match="perspective, zoom and pan do not apply"):
        imp.shade(zoom=2)
    # With ambient occlusion, the same file as `ndfi bake --ao`.
    cli("bake", path, "-o", ref, "--res", "16", "--views", "2", "--ao", "rays", "--ao-rays", "4")
    ao = ndfi.bake(ndfi.read(path), tmp_path / "ao.ndf", res=16, views=2, ao="rays", ao_rays=4)
    assert (tmp_path / "ao.ndf").read_bytes() == ref.read_bytes()
    assert ao.info["ao"] == "rays, 4 a sample" and imp.info["ao"] is None


def test_ndf_is_the_histogram_ndf_dump_prints(gas_file, tmp_path, cli):
    path, _ = gas_file
    imp = ndfi.bake(ndfi.read(path), tmp_path / "h.ndf", res=16, views=2, bins=4, spp=4)
    h = imp.ndf((1, 0), (8, 7), level=0)
    assert h.shape == (4, 4) and h.dtype == np.float32
    out = cli("ndf-dump", tmp_path / "h.ndf", "--view", "1,0", "--pixel", "8,7")
    rows = [list(map(float, l.split())) for l in out.splitlines()[-4:]]
    # ndf-dump prints n_y from +1 (top) down; the array is indexed from −1.
    np.testing.assert_allclose(h[::-1], rows, atol=5e-5)
    coverage = float(out.split("coverage ")[1].split()[0])
    assert abs(h.sum() - coverage) < 1e-5
    # Coverage sums: a mip pixel is the mean of its four children.
    kids = sum(imp.ndf((1, 0), (8 + dx, 6 + dy), 0) for dx in (0, 1) for dy in (0, 1))
    np.testing.assert_allclose(imp.ndf((1, 0), (4, 3), 1), kids / 4, atol=1e-6)
    with pytest.raises(ValueError, match="view 2,0 is outside the 2×2 view grid"):
        imp.ndf((2, 0), (0, 0))
    with pytest.raises(ValueError, match="level 9 does not exist"):
        imp.ndf((0, 0), (0, 0), level=9)
    with pytest.raises(ValueError, match="pixel 16,0 is outside level 0"):
        imp.ndf((0, 0), (16, 0))


def test_single_sphere_ndf_is_uniform_over_the_disc(tmp_path):
    # One sphere filling the frame: at the finest level every covered pixel
    # sees one normal, and the coarsest pixel holds the disc's normals,
    # uniform in projected area: each equal-area bin its share (π/4 of the
    # square is the disc).
    imp = ndfi.bake(ndfi.Particles([[0, 0, 0]], radii=1.0), tmp_path / "one.ndf",
                    res=64, views=2, bins=4, spp=8, repr="dense")
    top = imp.ndf((0, 0), (0, 0), level=len(imp.info["levels"]) - 1)
    assert abs(top.sum() - np.pi / 4) < 2e-3
    np.testing.assert_allclose(top, np.full((4, 4), top.sum() / 16), rtol=0.05)


def test_open_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        ndfi.open(tmp_path / "none.ndf")
    junk = tmp_path / "junk.ndf"
    junk.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}      ")
    with pytest.raises(ndfi.Error, match="junk.ndf"):
        ndfi.open(junk)


def test_a_failing_progress_callback_stops_the_bake_and_leaves_nothing(gas_file, tmp_path):
    out = tmp_path / "stopped.ndf"

    def progress(done, total):
        if done == 3:
            raise RuntimeError("enough")

    with pytest.raises(RuntimeError, match="enough"):
        ndfi.bake(ndfi.read(gas_file[0]), out, res=32, views=4, progress=progress)
    assert list(tmp_path.glob("stopped.ndf*")) == []


def _longest_wait_beside(call):
    """Runs `call` in a thread while this one ticks with short sleeps;
    returns the longest time this thread waited for a turn, and how long
    `call` took. A call that held the GIL throughout would make the longest
    wait about as long as the call itself."""
    done = threading.Event()
    err = []

    def work():
        try:
            call()
        except BaseException as e:  # noqa: BLE001 - reported below
            err.append(e)
        finally:
            done.set()

    t = threading.Thread(target=work)
    t0 = last = time.perf_counter()
    t.start()
    longest = 0.0
    while not done.is_set():
        time.sleep(0.001)
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
    t.join()
    assert not err, err
    return longest, time.perf_counter() - t0


@pytest.mark.parametrize("what", ["bake", "render"])
def test_long_calls_release_the_gil(tmp_path, what):
    pos, radii, _ = gas(40000, colors=False)
    p = ndfi.Particles(pos, radii=radii)
    call = {
        "bake": lambda k: ndfi.bake(p, tmp_path / "gil.ndf", res=96 * k, views=6),
        "render": lambda k: ndfi.render(p, res=1024 * k, spp=4),
    }[what]
    # Long enough to tell on any machine: double the work until it takes 0.2 s.
    for k in (1, 2, 4):
        longest, took = _longest_wait_beside(lambda: call(k))
        if took > 0.2:
            break
    assert took > 0.2, f"{what} took only {took:.3f} s: too short to tell"
    assert longest < 0.5 * took, f"{what}: a {longest:.3f} s wait in {took:.3f} s"
