"""`ndfi serve` in a real browser (headless Chromium): the page shows the
data, a scripted drag comes to rest on exactly the image of the command it
offers, tabs keep cameras of their own, the token is needed for the page
and the socket, and all of it works through a forwarded port (the SSH
tunnel's situation: the browser is not on the server's machine)."""

import base64
import io
import shlex
import socket
import subprocess
import threading
import time

import numpy as np
import pytest
from PIL import Image
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By


@pytest.fixture(scope="module")
def served(tmp_path_factory, ndfi_bin):
    """A server on a free port over a generated slab; its URL and data."""
    d = tmp_path_factory.mktemp("serve")
    data = d / "slab.mmpld"
    subprocess.run(
        [ndfi_bin, "gen", "slab", "--n", "30000", "-o", str(data)],
        check=True,
        capture_output=True,
    )
    proc = subprocess.Popen(
        [ndfi_bin, "serve", str(data), "--port", "0", "--spp", "2", "--bins", "6"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = proc.stdout.readline().strip()
    assert url.startswith("http://127.0.0.1:") and "?token=" in url, url
    yield url, data
    proc.terminate()
    _, err = proc.communicate(timeout=10)
    assert "panic" not in err, err


def wait_for(driver, script, timeout=60):
    """Polls a JS expression until it is truthy; returns its value."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = driver.execute_script(script)
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for: {script}")


RESTING = """
const log = window.ndfiView;
if (!log) return null;
const f = log.frames.filter(f => f.header.format === 'png').at(-1);
return f && f.header.seq === log.frames.at(-1).header.seq ? f : null;
"""


def canvas_pixels(driver, frame):
    """The canvas's pixels where `frame` was drawn, as uint8 RGBA."""
    h = frame["header"]
    data = driver.execute_script(
        """
        const [x, y, w, h] = arguments;
        const c = document.querySelector('canvas');
        const d = c.getContext('2d').getImageData(x, y, w, h).data;
        let s = ''; for (let i = 0; i < d.length; i++) s += String.fromCharCode(d[i]);
        return btoa(s);
        """,
        frame["x"],
        frame["y"],
        h["width"],
        h["height"],
    )
    a = np.frombuffer(base64.b64decode(data), np.uint8)
    return a.reshape(h["height"], h["width"], 4)


def rendered(cli, command, out):
    """Runs the page's command (`ndfi render …`) writing to `out`."""
    words = shlex.split(command)
    assert words[:2] == ["ndfi", "render"] and words[words.index("-o") + 1] == "view.png"
    words[words.index("-o") + 1] = str(out)
    cli(*words[1:])
    return np.asarray(Image.open(out).convert("RGBA"))


def test_a_drag_rests_on_the_image_of_the_copied_command(served, chrome, cli, tmp_path):
    url, _ = served
    chrome.get(url)
    first = wait_for(chrome, RESTING)
    img = canvas_pixels(chrome, first)
    # The canvas shows the data: a good part of the framed square is lit.
    lit = (img[..., :3].max(axis=2) > 40).mean()
    assert lit > 0.15, f"only {lit:.0%} of the image is lit"
    view0 = first["header"]["state"]["view"]
    canvas = chrome.find_element(By.TAG_NAME, "canvas")
    ActionChains(chrome).move_to_element(canvas).click_and_hold().move_by_offset(
        40, 0
    ).move_by_offset(40, 24).release().perform()
    rest = wait_for(
        chrome,
        RESTING.replace("return f &&", f"return f && f.header.seq > {first['header']['seq']} &&"),
    )
    view1 = rest["header"]["state"]["view"]
    # Dragging right turns the camera by half a degree a pixel (as the
    # desktop viewer does); down raises it.
    assert view1[0] == pytest.approx(view0[0] - 40.0, abs=1e-9)
    assert view1[1] == pytest.approx(view0[1] + 12.0, abs=1e-9)
    command = chrome.find_element(By.ID, "ndfi-command").get_attribute("value")
    assert command == rest["header"]["command"]
    want = rendered(cli, command, tmp_path / "cli.png")
    got = canvas_pixels(chrome, rest)
    assert got.shape == want.shape
    diff = np.abs(got.astype(int) - want.astype(int)).max()
    assert diff <= 2, f"the resting canvas differs from `{command}` by {diff}/255"


def test_each_tab_has_its_own_camera(served, chrome):
    url, _ = served
    chrome.get(url)
    a = wait_for(chrome, RESTING)
    canvas = chrome.find_element(By.TAG_NAME, "canvas")
    ActionChains(chrome).move_to_element(canvas).click_and_hold().move_by_offset(
        -60, 0
    ).release().perform()
    wait_for(chrome, RESTING.replace("return f &&", f"return f && f.header.seq > {a['header']['seq']} &&"))
    chrome.switch_to.new_window("tab")
    chrome.get(url)
    b = wait_for(chrome, RESTING)
    assert b["header"]["state"]["view"] == a["header"]["state"]["view"], "a new tab starts at the server's view"


def test_without_the_token_page_and_socket_are_refused(served, chrome):
    url, _ = served
    base = url.split("/?")[0]
    chrome.get(base + "/")
    assert "403" in chrome.find_element(By.TAG_NAME, "body").text
    chrome.get(base + "/?token=not-the-token")
    assert "403" in chrome.find_element(By.TAG_NAME, "body").text
    # A socket from the (refused) page's origin, with no token and no cookie.
    chrome.delete_all_cookies()
    result = chrome.execute_async_script(
        """
        const done = arguments[arguments.length - 1];
        const ws = new WebSocket(arguments[0]);
        let opened = false;
        ws.onopen = () => { opened = true; };
        ws.onclose = (e) => done({opened, code: e.code});
        """,
        base.replace("http:", "ws:") + "/ws",
    )
    assert result == {"opened": False, "code": 1006}


class Forwarder:
    """A plain TCP forwarder, as `ssh -L PORT:localhost:PORT host` is: the
    browser talks to a port that is not the server's."""

    def __init__(self, target):
        self.target = target
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.bytes = 0
        threading.Thread(target=self.accept, daemon=True).start()

    def accept(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            s = socket.create_connection(self.target)
            for a, b in ((c, s), (s, c)):
                threading.Thread(target=self.pipe, args=(a, b), daemon=True).start()

    def pipe(self, a, b):
        try:
            while data := a.recv(65536):
                self.bytes += len(data)
                b.sendall(data)
        except OSError:
            pass
        finally:
            for x in (a, b):
                try:
                    x.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


def test_the_page_works_through_a_forwarded_port(served, chrome):
    url, _ = served
    host_port = url.split("//")[1].split("/")[0]
    fwd = Forwarder(("127.0.0.1", int(host_port.split(":")[1])))
    tunnelled = url.replace(host_port, f"localhost:{fwd.port}")
    chrome.get(tunnelled)
    f = wait_for(chrome, RESTING)
    assert f["header"]["settled"] and fwd.bytes > f["header"]["bytes"]
    assert not chrome.execute_script("return window.ndfiView.errors")


def test_the_panel_reshades_and_the_command_follows(served, chrome, cli, tmp_path):
    from selenium.webdriver.support.ui import Select

    url, _ = served
    chrome.get(url)
    first = wait_for(chrome, RESTING)
    assert "--brdf lambert" in first["header"]["command"]
    Select(chrome.find_elements(By.CSS_SELECTOR, ".ndfi-panel select")[0]).select_by_value("phong")
    rest = wait_for(
        chrome,
        RESTING.replace(
            "return f &&",
            f"return f && f.header.seq > {first['header']['seq']} && f.header.command.includes('--brdf phong') &&",
        ),
    )
    # Only re-shaded: the NDF at rest was not sampled again.
    works = chrome.execute_script(
        f"return window.ndfiView.frames.filter(f => f.header.seq > {first['header']['seq']}).map(f => f.header.work)"
    )
    assert set(works) <= {"reshade", "mips"}, works
    command = rest["header"]["command"]
    want = rendered(cli, command, tmp_path / "phong.png")
    diff = np.abs(canvas_pixels(chrome, rest).astype(int) - want.astype(int)).max()
    assert diff <= 2, f"the re-shaded canvas differs from `{command}` by {diff}/255"
