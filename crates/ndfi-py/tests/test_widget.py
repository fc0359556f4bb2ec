"""The notebook widget (`ndfi.show`, issue #28): run in a real Jupyter
kernel and reproduced by the printed command; its front-end module (the
one `ndfi serve`'s page imports) in a real headless Chromium; and the
widget's side of the protocol (hello, acks, errors, traits) in-process."""

import base64
import functools
import http.server
import json
import os
import shlex
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import ndfi
from ndfi import _ndfi

# What the issue allows between the widget's picture and the CLI's.
TOLERANCE = 2 / 255


@pytest.fixture(scope="module")
def valued(tmp_path_factory, cli):
    """A small slab from `ndfi gen`, rewritten with a per-particle value
    (its height), so that it can be coloured by intensity."""
    d = tmp_path_factory.mktemp("widget-data")
    gen = d / "slab.mmpld"
    cli("gen", "slab", "--n", 20000, "-o", gen)
    slab = ndfi.read(gen)
    path = d / "valued.mmpld"
    ndfi.Particles(slab.positions, radii=slab.radii, values=slab.positions[:, 2].copy()).write(path)
    return gen, path


def _without_output(cmd):
    """The words of a command line without its `-o PATH`, and that path."""
    words = shlex.split(cmd)
    i = words.index("-o")
    return words[:i] + words[i + 2:], words[i + 1]


def _srgb8(linear):
    """Linear float RGBA as the 8-bit sRGB a PNG holds (alpha linear)."""
    c = np.clip(linear[..., :3].astype(np.float64), 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    out = np.concatenate([s, np.clip(linear[..., 3:4], 0.0, 1.0)], axis=-1)
    return np.round(out * 255.0).astype(np.int16)


def _png_bytes_to_srgb8(data, tmp_path, name):
    p = tmp_path / name
    p.write_bytes(data)
    return _srgb8(ndfi.read_image(p))


# -- a: a real kernel ---------------------------------------------------------


def test_widget_in_a_kernel_renders_what_its_command_renders(valued, tmp_path, cli):
    """`ndfi.show` in a Jupyter kernel (nbclient, no front end): traits set
    from Python reach the session (a `state` message, new frames over the
    comm), `render` writes the picture at rest, and the command it returns,
    run by the CLI, writes the same pixels."""
    import nbformat
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    _, data = valued
    out = tmp_path / "widget.png"

    # A kernel of this interpreter, that imports this build's package.
    kdir = tmp_path / "kernels" / "ndfi-test"
    kdir.mkdir(parents=True)
    pkg_root = str(Path(ndfi.__file__).parents[1])
    pythonpath = os.pathsep.join(p for p in [pkg_root, os.environ.get("PYTHONPATH")] if p)
    (kdir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "ndfi test", "language": "python",
        "env": {"PYTHONPATH": pythonpath, "IPYTHONDIR": str(tmp_path / "ipython")},
    }))
    ksm = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")], ensure_native_kernel=False)
    km = KernelManager(kernel_name="ndfi-test", kernel_spec_manager=ksm)

    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell(
            "import json, ndfi, sys\n"
            f"w = ndfi.show({str(data)!r}, spp=2)\n"
            "print(json.dumps({'file': ndfi.__file__, 'python': sys.executable}))\n"
            "w"
        ),
        nbformat.v4.new_code_cell(
            "w.view = (50.0, 25.0)\n"
            "w.exposure = 0.5\n"
            "w.color_by = 'intensity'\n"
            "w.colormap = 'magma'\n"
            # Frames are sent in the context of the request that asked for
            # them: waiting here keeps them in this cell's output stream.
            "w.wait(60)"
        ),
        nbformat.v4.new_code_cell(
            f"cmd = w.render({str(out)!r})\n"
            "print(json.dumps({'command': cmd, 'frames_sent': w.frames_sent,\n"
            "    'view': w.view, 'exposure': w.exposure, 'color_by': w.color_by,\n"
            "    'colormap': w.colormap, 'widget_command': w.command}))"
        ),
    ]

    comm = []  # (cell, msg_type, data, buffers) of every comm message

    class Recording(NotebookClient):
        def handle_comm_msg(self, outs, msg, cell_index):
            comm.append((cell_index, msg["msg_type"], msg["content"].get("data", {}),
                         [bytes(b) for b in msg.get("buffers") or []]))
            super().handle_comm_msg(outs, msg, cell_index)

    t0 = time.monotonic()
    try:
        Recording(nb, km=km, timeout=120, kernel_name="ndfi-test", allow_errors=False).execute()
    finally:
        # nbclient leaves a kernel manager it was given running.
        if km.has_kernel:
            km.shutdown_kernel(now=True)
    took = time.monotonic() - t0

    def printed(cell):
        text = "".join(o.get("text", "") for o in nb.cells[cell].outputs if o.output_type == "stream")
        return json.loads(text.strip().splitlines()[-1])

    where = printed(0)
    assert where["python"] == sys.executable and Path(where["file"]).parent == Path(ndfi.__file__).parent
    # The widget was displayed as one.
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {})
               for o in nb.cells[0].outputs if o.output_type == "execute_result")
    # The front end travels as the widget's module: view.js itself.
    opened = [d for _, t, d, _ in comm if t == "comm_open" and "_esm" in d.get("state", {})]
    assert len(opened) == 1 and opened[0]["state"]["_esm"] == _ndfi.VIEW_JS

    result = printed(2)
    cmd = result["command"]
    assert result["frames_sent"] > 0, result
    assert result["view"] == [50.0, 25.0] and result["exposure"] == 0.5
    assert (result["color_by"], result["colormap"]) == ("intensity", "magma")
    assert "--view 50,25" in cmd and "--exposure 0.5" in cmd, cmd
    assert "--color-by intensity" in cmd and "--colormap magma" in cmd, cmd
    assert cmd.startswith("ndfi render ") and f"-o {out}" in cmd, cmd
    # `w.command` is the same line writing to its own default path:
    # `render(out)` does not change it.
    assert result["widget_command"] == cmd.replace(f"-o {out}", "-o view.png")

    # Setting the traits sent the front end their state, then frames of it.
    custom = [(c, d["content"], b) for c, t, d, b in comm
              if t == "comm_msg" and d.get("method") == "custom"]
    states = [m["state"] for c, m, _ in custom if c == 1 and m.get("type") == "state"]
    assert len(states) == 4, [m.get("type") for _, m, _ in custom]
    last = states[-1]
    assert last["view"] == [50.0, 25.0] and last["options"]["--exposure"] == "0.5"
    assert (last["options"]["--color-by"], last["options"]["--colormap"]) == ("intensity", "magma")
    frames = [(m, b) for _, m, b in custom if m.get("type") == "frame"]
    assert frames, "no frame reached the notebook"
    for m, b in frames:
        assert len(b) == 1 and len(b[0]) == m["bytes"], m
    seqs = [m["seq"] for m, _ in frames]
    assert seqs == sorted(seqs)
    final, (final_png,) = frames[-1]
    assert final["format"] == "png" and final["settled"], final
    assert final["state"]["view"] == [50.0, 25.0]
    assert _without_output(final["command"])[0] == _without_output(cmd)[0]

    # The command, run by the CLI, writes the widget's picture.
    words, _ = _without_output(cmd)
    assert words[0] == "ndfi"
    by_cli = tmp_path / "cli.png"
    cli(*words[1:], "-o", by_cli)
    a, b = ndfi.read_image(out), ndfi.read_image(by_cli)
    assert a.shape == b.shape == (480, 480, 4)  # the session's 640×480 canvas
    diff = float(np.abs(a - b).max())
    assert diff <= TOLERANCE, diff
    # And the last frame sent is that picture too.
    sent = _png_bytes_to_srgb8(final_png, tmp_path, "frame.png")
    assert int(np.abs(sent - _srgb8(a)).max()) <= 2
    print(f"kernel run {took:.1f} s, {result['frames_sent']} frames, "
          f"widget vs CLI max |diff| {diff:.3g}{' (exact)' if diff == 0 else ''}")


# -- b: the front-end module in a real browser --------------------------------

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"></head>
<body style="margin:0;background:#333">
<div id="el" style="width:640px;height:480px"></div>
<script type="module">
import view from "./view.js";
// anywidget's model, as far as view.js uses it: send and msg:custom.
const handlers = [];
window.sent = [];
const model = {
  send(msg) { window.sent.push(JSON.parse(JSON.stringify(msg))); },
  on(name, cb) { if (name === "msg:custom") handlers.push(cb); },
  off(name, cb) { const i = handlers.indexOf(cb); if (i >= 0) handlers.splice(i, 1); },
};
// What the kernel sends: a message and its buffers (base64 here), which
// anywidget hands over as DataViews.
window.deliver = (msg, buffers) => {
  const views = (buffers || []).map((b64) => {
    const bin = atob(b64);
    const u = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return new DataView(u.buffer);
  });
  handlers.forEach((h) => h(msg, views));
};
window.pixels = (x, y, w, h) => {
  const c = document.querySelector(".ndfi-view canvas");
  const d = c.getContext("2d").getImageData(x, y, w, h).data;
  let s = "";
  for (let i = 0; i < d.length; i += 0x8000) s += String.fromCharCode.apply(null, d.subarray(i, i + 0x8000));
  return btoa(s);
};
window.cleanup = view.render({ model, el: document.getElementById("el") });
window.ready = true;
</script></body></html>
"""


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture()
def page(tmp_path):
    """view.js and a page that renders it with a fake model, served on
    127.0.0.1 (module imports from file:// are refused)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "view.js").write_text(_ndfi.VIEW_JS)
    (site / "index.html").write_text(PAGE)
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_Quiet, directory=str(site)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/index.html"
    finally:
        server.shutdown()
        server.server_close()


def _until(predicate, what, timeout=15.0):
    deadline = time.monotonic() + timeout
    while True:
        v = predicate()
        if v:
            return v
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


class _Kernel:
    """The kernel's part, played by the test: the page's messages go to a
    LiveSession, its frames back to the page."""

    def __init__(self, driver, session):
        self.driver, self.session, self.seen = driver, session, 0

    def sent(self):
        return self.driver.execute_script("return window.sent")

    def pump(self):
        """Applies what the page sent since last time (not hello, acks)."""
        sent = self.sent()
        for m in sent[self.seen:]:
            if m.get("type") != "hello" and "ack" not in m:
                self.session.apply(json.dumps(m))
        self.seen = len(sent)
        return sent

    def deliver(self, msg, buffers=()):
        self.driver.execute_script(
            "window.deliver(arguments[0], arguments[1])", msg,
            [base64.b64encode(b).decode() for b in buffers])

    def frames_to_rest(self):
        """Steps the session to rest; delivers every frame; returns them."""
        out = []
        while self.session.busy():
            f = self.session.step()
            if f is not None:
                header, image = json.loads(f[0]), bytes(f[1])
                self.deliver(header, [image])
                out.append((header, image))
        return out

    def drawn(self, seq):
        return _until(lambda: self.driver.execute_script(
            "return window.ndfiView.frames.find((f) => f.header.seq === arguments[0]) || null", seq),
            f"frame {seq} drawn")


def test_front_end_module_draws_frames_and_sends_the_mouse(valued, page, chrome, tmp_path):
    """view.js in headless Chromium, with a fake anywidget model: it says
    hello, sends its canvas, draws a PNG frame pixel for pixel where the
    header says, acknowledges it, shows the command, adopts a state the
    kernel sets, and sends a drag as a change of azimuth."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    gen, _ = valued
    t0 = time.monotonic()
    chrome.get(page)
    _until(lambda: chrome.execute_script("return window.ready === true"), "the module")
    k = _Kernel(chrome, _ndfi.LiveSession(str(gen), spp=2))

    assert {"type": "hello"} in _until(k.sent, "hello"), k.sent()
    hello = json.loads(k.session.hello())
    k.deliver(hello)
    # After the hello, the canvas in device pixels (dpr 1: its CSS size).
    _until(lambda: any(m.get("canvas") == [640, 480] for m in k.sent()), "the canvas size")
    k.pump()
    assert json.loads(k.session.state())["canvas"] == [640, 480]

    frames = k.frames_to_rest()
    assert [h["format"] for h, _ in frames][-1] == "png"
    header, png = frames[-1]
    assert header["settled"] and header["display"] == [480, 480]
    drawn = k.drawn(header["seq"])
    w, h = header["width"], header["height"]
    assert (drawn["x"], drawn["y"]) == ((640 - w) // 2, (480 - h) // 2) == (80, 0)

    got = np.frombuffer(base64.b64decode(chrome.execute_script(
        "return window.pixels(arguments[0], arguments[1], arguments[2], arguments[3])",
        drawn["x"], drawn["y"], w, h)), np.uint8).reshape(h, w, 4).astype(np.int16)
    want = _png_bytes_to_srgb8(png, tmp_path, "frame.png")
    pixel_diff = int(np.abs(got - want).max())
    assert pixel_diff <= 2, pixel_diff  # of 255
    # Outside the image, the canvas is cleared to black.
    left = np.frombuffer(base64.b64decode(chrome.execute_script(
        "return window.pixels(0, 0, 80, 480)")), np.uint8).reshape(480, 80, 4)
    assert (left[..., :3] == 0).all() and (left[..., 3] == 255).all()

    # Every frame delivered is acknowledged by its seq.
    acks = {m["ack"] for m in k.sent() if "ack" in m}
    assert {f["seq"] for f, _ in frames} <= acks, acks
    assert chrome.find_element(By.ID, "ndfi-command").get_attribute("value") == header["command"]

    # A state the kernel sets is adopted by the panel.
    state = json.loads(k.session.state())
    state["options"]["--brdf"] = "phong"
    k.deliver({"type": "state", "state": state})
    brdf = chrome.execute_script("return document.querySelector('.ndfi-panel select').value")
    assert brdf == "phong"
    k.session.apply(json.dumps({"options": {"--brdf": "phong"}}))

    # A drag to the left turns the camera by half a degree per pixel.
    canvas = chrome.find_element(By.CSS_SELECTOR, ".ndfi-view canvas")
    before = len(k.sent())
    (ActionChains(chrome)
     .move_to_element_with_offset(canvas, 200, 100)  # right of the panel
     .click_and_hold().move_by_offset(-20, 0).move_by_offset(-20, 0).release().perform())
    views = _until(lambda: [m["view"] for m in k.sent()[before:] if "view" in m], "a view message")
    az, el = views[-1]
    assert abs(az - (hello["state"]["view"][0] + 20.0)) < 1e-6 and el == hello["state"]["view"][1], views
    k.pump()
    moved = k.frames_to_rest()
    last, _ = moved[-1]
    assert last["state"]["view"] == [50.0, 20.0], last["state"]
    assert "--view 50,20" in last["command"] and "--brdf phong" in last["command"]
    k.drawn(last["seq"])
    assert chrome.find_element(By.ID, "ndfi-command").get_attribute("value") == last["command"]

    # An error message is shown and logged.
    k.deliver({"type": "error", "message": "boom"})
    assert chrome.execute_script("return window.ndfiView.errors") == ["boom"]
    assert "boom" in chrome.find_element(By.CSS_SELECTOR, ".ndfi-status").text
    print(f"browser run {time.monotonic() - t0:.1f} s, canvas vs PNG max |diff| {pixel_diff}/255")


# -- c: the widget's side of the protocol, in-process -------------------------


class _Recorder:
    def __init__(self, widget):
        self.msgs = []
        self.lock = threading.Lock()
        widget.send = self.send  # what would go to the front end

    def send(self, content, buffers=None):
        with self.lock:
            self.msgs.append((content, [bytes(b) for b in buffers or []]))

    def of(self, kind):
        with self.lock:
            return [(m, b) for m, b in self.msgs if m.get("type") == kind]


def test_widget_protocol_hello_acks_errors_and_traits(valued):
    """The widget's handling of the front end's messages, with the
    messages a front end sends delivered as the kernel delivers them."""
    gen, _ = valued
    w = ndfi.show(str(gen), spp=2)
    try:
        # No front end: rendered to rest all the same.
        assert w.wait(30) and w.frames_sent >= 1
        rec = _Recorder(w)
        headless = w.frames_sent

        # Hello: the session's hello, and the frame at rest again (a view
        # opened after the image came to rest shows it).
        w._handle_custom_msg({"type": "hello"}, [])
        (hello, _), = rec.of("hello")
        assert hello["kind"] == "live" and hello["particles"] == 20000
        assert hello["state"]["view"] == [30.0, 20.0]
        (again, buf), = rec.of("frame")
        assert again["format"] == "png" and again["settled"] and len(buf[0]) == again["bytes"]
        w._handle_custom_msg({"ack": again["seq"]}, [])

        # The front end's changes reach the traits, without coming back.
        seen = []
        w.observe(lambda ch: seen.append(ch["new"]), names="view")
        w._handle_custom_msg({"canvas": [200, 150], "view": [80.0, 10.0]}, [])
        assert w.view == (80.0, 10.0) and seen == [(80.0, 10.0)]
        assert not rec.of("state") and not rec.of("error")
        # Two frames unacknowledged at most: the moving one and the one at rest.
        _until(lambda: len(rec.of("frame")) >= 3, "two new frames")
        time.sleep(0.3)
        new = [m for m, _ in rec.of("frame")[1:]]
        assert [m["format"] for m in new] == ["jpeg", "png"], new
        # While they are unacknowledged, changes merge: no frame is sent…
        w._handle_custom_msg({"view": [100.0, 10.0]}, [])
        w._handle_custom_msg({"view": [120.0, 15.0]}, [])
        time.sleep(0.5)
        assert len(rec.of("frame")) == 3
        # …until an ack, and then the newest state is shown.
        w._handle_custom_msg({"ack": new[-1]["seq"]}, [])
        _until(lambda: len(rec.of("frame")) >= 4, "a frame after the ack")
        assert rec.of("frame")[3][0]["state"]["view"] == [120.0, 15.0]
        assert w.view == (120.0, 15.0)

        # Bad messages are answered, never raised, and change nothing.
        for bad in ({"zoom": 1000}, {"view": "up"}, {"bogus": 1}, ["not", "an", "object"],
                    {"options": {"--color-by": "nonsense"}}, {"ack": "x"}):
            w._handle_custom_msg(bad, [])
        errors = [m["message"] for m, _ in rec.of("error")]
        assert len(errors) == 6 and "zoom" in errors[0], errors
        assert w.zoom == 1.0 and w.view == (120.0, 15.0) and w.color_by == "file"

        # A trait set from Python is sent as state, then drawn.
        w.exposure = 1.0
        (state, _), = rec.of("state")
        assert state["state"]["options"]["--exposure"] == "1"
        with pytest.raises(ValueError, match="zoom"):
            w.zoom = 100.0
        assert w.zoom == 1.0
        w.view = (400.0, 15.0)  # wrapped as an orbit is
        assert w.view == (40.0, 15.0)

        # render and snapshot do not wait for acks (none come while a cell runs).
        img = w.snapshot(timeout=30)
        assert img.shape == (150, 150, 4) and img.dtype == np.float32
        last, _ = rec.of("frame")[-1]
        assert last["settled"] and last["format"] == "png" and last["state"]["view"] == [40.0, 15.0]
        assert "--exposure 1 " in w.command and "--view 40,15" in w.command
        assert w.frames_sent == headless + len(rec.of("frame")) - 1  # the hello's was a repeat
    finally:
        w.close()


def test_show_takes_an_imposter_and_explains_a_missing_anywidget(valued, tmp_path, cli, monkeypatch):
    gen, _ = valued
    ndf = tmp_path / "slab.ndf"
    cli("bake", gen, "-o", ndf, "--res", 64, "--views", 2, "--spp", 1)
    w = ndfi.show(ndfi.open(ndf))
    try:
        assert w.wait(30) and w.frames_sent >= 1
        assert w.color_by == "" and w.command.startswith("ndfi shade ")
        with pytest.raises(ValueError, match="baked"):
            w.color_by = "type"
        out = tmp_path / "shaded.png"
        cmd = w.render(out)
        words, _ = _without_output(cmd)
        by_cli = tmp_path / "cli.png"
        cli(*words[1:], "-o", by_cli)
        assert float(np.abs(ndfi.read_image(out) - ndfi.read_image(by_cli)).max()) <= TOLERANCE
    finally:
        w.close()

    monkeypatch.setitem(sys.modules, "anywidget", None)
    monkeypatch.delitem(sys.modules, "ndfi.widget")
    monkeypatch.delattr(ndfi, "widget")
    with pytest.raises(ImportError, match="pip install anywidget"):
        ndfi.show(gen)
