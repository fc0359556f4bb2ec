"""Shared fixtures: the `ndfi` binary the package is compared with, the
repository's sample files, and small datasets written both ways."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import ndfi


@pytest.fixture(scope="session")
def ndfi_bin():
    """The CLI of the same build (set by ndfi-cli's tests/python.rs)."""
    b = os.environ.get("NDFI_BIN")
    assert b, "NDFI_BIN must name the ndfi binary (cargo test runs this suite)"
    return b


@pytest.fixture(scope="session")
def cli(ndfi_bin):
    """Runs `ndfi ARGS…` and returns its stderr; a failure fails the test."""

    def run(*args):
        r = subprocess.run(
            [ndfi_bin, *map(str, args)], capture_output=True, text=True
        )
        assert r.returncode == 0, f"ndfi {' '.join(map(str, args))}: {r.stderr}"
        return r.stdout + r.stderr

    return run


@pytest.fixture(scope="session")
def sample_mmpld():
    """A public MegaMol sample file (read-only, shared)."""
    d = Path(os.environ.get("NDFI_DATA", Path(__file__).parents[3] / "shared" / "data"))
    p = d / "mmpld-public" / "testspheres_old.mmpld"
    assert p.exists(), f"{p} is missing"
    return p


def gas(n=3000, seed=7, colors=True):
    """A random cloud with per-particle radii and colours."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-5.0, 5.0, size=(n, 3)).astype(np.float32)
    radii = rng.uniform(0.2, 0.6, size=n).astype(np.float32)
    rgb = rng.uniform(0.0, 1.0, size=(n, 4)).astype(np.float32) if colors else None
    if rgb is not None:
        rgb[:, 3] = 1.0
    return pos, radii, rgb


@pytest.fixture()
def gas_file(tmp_path):
    """The gas as an MMPLD file, and the Particles it was written from."""
    pos, radii, rgb = gas()
    p = ndfi.Particles(pos, radii=radii, colors=rgb)
    path = tmp_path / "gas.mmpld"
    p.write(path)
    return path, p


@pytest.fixture
def chrome():
    """A headless Chromium (Debian's, with its driver; `.ci/run` installs
    both), 800×600 CSS pixels at one device pixel each. Selenium is given
    the driver's path, so it never looks for one online."""
    import shutil

    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    binary = os.environ.get("NDFI_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    driver_bin = (
        os.environ.get("NDFI_CHROMEDRIVER") or shutil.which("chromedriver") or "/usr/bin/chromedriver"
    )
    assert Path(binary).exists() and Path(driver_bin).exists(), (
        "the browser tests need chromium and chromedriver (NDFI_CHROMIUM, NDFI_CHROMEDRIVER)"
    )
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--disable-gpu",
        "--window-size=800,600",
        "--force-device-scale-factor=1",
    ):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(driver_bin), options=opts)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()
