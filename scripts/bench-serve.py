#!/usr/bin/env python3
"""The live view in a browser and in the kernel, timed (issue #28's figures).

Starts `ndfi serve` on a generated slab, opens it in headless Chromium at a
CSS-pixel canvas of --width × --height (device scale 1), and measures in
the page (performance.now(), the same clock for the event and the drawn
frame):

* drag → first new frame: one pointer move at rest, until the frame showing
  the new camera is drawn (decoded and on the canvas);
* orbiting: a pointer move every animation frame for --seconds; frames drawn
  per second, and the bytes and server-side times of those frames;
* relight: one shift-drag move at rest, until the relit frame is drawn;
* the resting frame: its PNG bytes, and the JPEG bytes of a moving one.

Then the same through the notebook widget's session (`ndfi._ndfi.LiveSession`,
the object `ndfi.show` drives) in this process: a message applied to the
first frame encoded, orbit frames per second, relight. Without a browser on
the other end of the comm, these are the kernel's cost alone.

Usage: scripts/bench-serve.py --ndfi target/release/ndfi [--n 1000000]
       (PYTHONPATH must reach the ndfi package with a release _ndfi.so)
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def chrome(width, height):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
              f"--window-size={width},{height}", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    d.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                      {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
    d.set_script_timeout(120)
    return d


# Dispatches pointer events on the canvas and resolves with the time from
# the event to the first frame drawn after it whose state shows `key`
# changed. arguments: dx, dy, shift, key ("view" or "light").
ONE_MOVE = """
const [dx, dy, shift, key, done] = arguments;
const log = window.ndfiView, c = document.querySelector('canvas');
const r = c.getBoundingClientRect(), x = r.left + r.width / 2, y = r.top + r.height / 2;
const ev = (type, X, Y) => c.dispatchEvent(new PointerEvent(type,
  {clientX: X, clientY: Y, shiftKey: shift, pointerId: 1, isPrimary: true, bubbles: true}));
const before = JSON.stringify(log.frames.at(-1).header.state[key]);
const n = log.frames.length;
ev('pointerdown', x, y);
const t0 = performance.now();
ev('pointermove', x + dx, y + dy);
ev('pointerup', x + dx, y + dy);
const poll = () => {
  const moved = log.frames.slice(n).filter(f => JSON.stringify(f.header.state[key]) !== before);
  const f = moved[0], rest = moved.find(f => f.header.format === 'png');
  if (f && rest) done({ms: f.t - t0, rest_ms: rest.t - t0, bytes: f.header.bytes, format: f.header.format,
               width: f.header.width, sample_ms: f.header.sample_ms, shade_ms: f.header.shade_ms,
               encode_ms: f.header.encode_ms, rest_encode_ms: rest.header.encode_ms});
  else setTimeout(poll, 1);
};
poll();
"""

# Moves the pointer every animation frame for `seconds`; resolves with the
# frames drawn meanwhile.
ORBIT = """
const [seconds, done] = arguments;
const log = window.ndfiView, c = document.querySelector('canvas');
const r = c.getBoundingClientRect();
let x = r.left + r.width / 2; const y = r.top + r.height / 2;
const ev = (type) => c.dispatchEvent(new PointerEvent(type,
  {clientX: x, clientY: y, pointerId: 1, isPrimary: true, bubbles: true}));
ev('pointerdown');
const n = log.frames.length, t0 = performance.now();
const step = () => {
  x += 2; ev('pointermove');
  if (performance.now() - t0 < seconds * 1000) requestAnimationFrame(step);
  else {
    ev('pointerup');
    const t1 = performance.now();
    done({seconds: (t1 - t0) / 1000, frames: log.frames.slice(n).filter(f => f.t <= t1)
      .map(f => ({bytes: f.header.bytes, format: f.header.format, sample_ms: f.header.sample_ms,
                  shade_ms: f.header.shade_ms, encode_ms: f.header.encode_ms, work: f.header.work}))});
  }
};
requestAnimationFrame(step);
"""

RESTING = """
const log = window.ndfiView;
if (!log || !log.frames.length) return null;
const f = log.frames.at(-1);
return f.header.format === 'png' ? f.header : null;
"""


def wait_rest(d, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        h = d.execute_script(RESTING)
        if h:
            return h
        time.sleep(0.05)
    raise SystemExit("the view never came to rest")


def browser(args, data):
    proc = subprocess.Popen([args.ndfi, "serve", str(data), "--port", "0", "--zoom", str(args.zoom),
                             "--preview", str(args.preview)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = proc.stdout.readline().strip()
    d = chrome(args.width, args.height)
    try:
        d.get(url)
        rest = wait_rest(d)
        out = {"canvas": d.execute_script(
            "const c = document.querySelector('canvas'); return [c.width, c.height];"),
            "image": [rest["width"], rest["height"]], "resting_png_bytes": rest["bytes"]}
        drags, relights = [], []
        for i in range(args.events):
            drags.append(d.execute_async_script(ONE_MOVE, 6, 0, False, "view"))
            wait_rest(d)
            relights.append(d.execute_async_script(ONE_MOVE, 6, 0, True, "light"))
            wait_rest(d)
        orbit = d.execute_async_script(ORBIT, args.seconds)
        out["drag_ms"] = [x["ms"] for x in drags]
        out["drag_rest_ms"] = [x["rest_ms"] for x in drags]
        out["relight_rest_ms"] = [x["rest_ms"] for x in relights]
        out["drag_first_frame"] = drags[0]
        out["relight_ms"] = [x["ms"] for x in relights]
        out["relight_first_frame"] = relights[0]
        fr = orbit["frames"]
        out["orbit_fps"] = len(fr) / orbit["seconds"]
        out["orbit_jpeg_bytes"] = median([f["bytes"] for f in fr if f["format"] == "jpeg"])
        out["orbit_server_ms"] = {k: median([f[k] for f in fr]) for k in ("sample_ms", "shade_ms", "encode_ms")}
        out["errors"] = d.execute_script("return window.ndfiView.errors")
        return out
    finally:
        d.quit()
        proc.terminate()
        proc.wait()


def kernel(args, data):
    from ndfi import _ndfi

    s = _ndfi.LiveSession(str(data))
    s.apply(json.dumps({"canvas": [args.width, args.height], "zoom": args.zoom}))

    def frame():
        t0 = time.perf_counter()
        f = s.step()
        return (time.perf_counter() - t0) * 1e3, f

    def rest():
        while s.busy():
            s.step()

    rest()
    view = json.loads(s.state())["view"]
    light = json.loads(s.state())["light"]
    drags, relights = [], []
    for i in range(args.events):
        t0 = time.perf_counter()
        view[0] += 3
        s.apply(json.dumps({"view": view}))
        f = s.step()
        drags.append((time.perf_counter() - t0) * 1e3)
        rest()
        t0 = time.perf_counter()
        light[0] += 3
        s.apply(json.dumps({"light": light}))
        s.step()
        relights.append((time.perf_counter() - t0) * 1e3)
        rest()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < args.seconds:
        view[0] += 1
        s.apply(json.dumps({"view": view}))
        if s.step():
            n += 1
    return {"drag_ms": drags, "relight_ms": relights, "orbit_fps": n / (time.perf_counter() - t0),
            "resting_png_bytes": json.loads(rest_frame(s, args.zoom * 1.0001)[0])["bytes"]}


def comm(args, data, tmp):
    """The widget in a real kernel, driven over its comm as a front end
    drives it (jupyter_client playing the browser: it sends the page's
    messages and acknowledges each frame, but decodes nothing)."""
    import os
    import ndfi
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    kdir = Path(tmp) / "kernels" / "ndfi-bench"
    kdir.mkdir(parents=True)
    pkg = str(Path(ndfi.__file__).parents[1])
    (kdir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "ndfi bench", "language": "python",
        "env": {"PYTHONPATH": os.pathsep.join([pkg, os.environ.get("PYTHONPATH", "")])},
    }))
    ksm = KernelSpecManager(kernel_dirs=[str(Path(tmp) / "kernels")], ensure_native_kernel=False)
    km = KernelManager(kernel_name="ndfi-bench", kernel_spec_manager=ksm)
    km.start_kernel()
    kc = km.client()
    kc.start_channels()
    try:
        kc.wait_for_ready(timeout=60)
        kc.execute(f"import ndfi\nw = ndfi.show({str(data)!r}, zoom={args.zoom})\nw")
        comm_id = None
        while comm_id is None:
            m = kc.get_iopub_msg(timeout=120)
            # The view's own comm (its layout has one too).
            if m["msg_type"] == "comm_open" and "_esm" in m["content"]["data"].get("state", {}):
                comm_id = m["content"]["comm_id"]

        def send(content):
            msg = kc.session.msg("comm_msg", {"comm_id": comm_id,
                                              "data": {"method": "custom", "content": content}})
            kc.shell_channel.send(msg)

        def frames():
            """Frames as they arrive, each acknowledged."""
            while True:
                m = kc.get_iopub_msg(timeout=120)
                if m["msg_type"] != "comm_msg":
                    continue
                c = m["content"]["data"].get("content") or {}
                if c.get("type") == "frame":
                    send({"ack": c["seq"]})
                    yield time.perf_counter(), c, sum(len(b) for b in m.get("buffers", []))

        stream = frames()
        send({"type": "hello"})
        send({"canvas": [args.width, args.height]})

        def until(pred):
            for t, c, n in stream:
                if pred(c):
                    return t, c, n

        state = until(lambda c: c["format"] == "png")[1]["state"]

        def move(key):
            """Turns `key` (view or light) by 3° at rest: ms to the moved frame."""
            state[key] = [state[key][0] + 3, state[key][1]]
            t0 = time.perf_counter()
            send({key: state[key]})
            t = until(lambda c: c["state"][key] == state[key])[0]
            until(lambda c: c["format"] == "png")
            return (t - t0) * 1e3

        drags, relights = [], []
        for i in range(args.events):
            drags.append(move("view"))
            relights.append(move("light"))
        view = state["view"]
        # Orbiting, closed loop: the next move as soon as a moved frame came.
        n_frames, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            # Small steps: the session wraps the azimuth at ±180°.
            view = [view[0] + 0.25, view[1]]
            send({"view": view})
            until(lambda c: c["state"]["view"] == view)
            n_frames += 1
        fps = n_frames / (time.perf_counter() - t0)
        rest = until(lambda c: c["format"] == "png")
        return {"drag_ms": drags, "relight_ms": relights, "orbit_fps": fps, "resting_png_bytes": rest[2]}
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)


def rest_frame(s, args_zoom=1.0):
    """The lossless frame at rest (after one more change)."""
    s.apply(json.dumps({"zoom": args_zoom}))
    last = None
    while s.busy():
        f = s.step()
        last = f or last
    return last


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ndfi", required=True)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--events", type=int, default=15)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--zoom", type=float, default=1.0,
                    help="billboard size relative to the canvas; 1.7778 fills 1280×720 with the data")
    ap.add_argument("--preview", type=int, default=2, help="ndfi serve --preview (1: moving frames full size)")
    ap.add_argument("--skip-kernel", action="store_true")
    ap.add_argument("--skip-browser", action="store_true")
    ap.add_argument("--comm", action="store_true",
                    help="also drive the widget in a real kernel over its comm")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "slab.mmpld"
        subprocess.run([args.ndfi, "gen", "slab", "--n", str(args.n), "-o", str(data)], check=True,
                       capture_output=True)
        if not args.skip_browser:
            b = browser(args, data)
            print(f"browser, {args.n} particles, canvas {b['canvas']}, image {b['image']}:")
            print(f"  drag → first new frame drawn: median {median(b['drag_ms']):.1f} ms "
                  f"(min {min(b['drag_ms']):.1f}, max {max(b['drag_ms']):.1f}; first frame {b['drag_first_frame']})")
            print(f"  orbiting: {b['orbit_fps']:.1f} frames/s drawn; JPEG median {b['orbit_jpeg_bytes']/1024:.0f} KiB; "
                  f"server median {b['orbit_server_ms']}")
            print(f"  relight → frame drawn: median {median(b['relight_ms']):.1f} ms "
                  f"(min {min(b['relight_ms']):.1f}, max {max(b['relight_ms']):.1f}; {b['relight_first_frame']})")
            print(f"  to the full-size resting PNG: after a drag median {median(b['drag_rest_ms']):.1f} ms, "
                  f"after a relight median {median(b['relight_rest_ms']):.1f} ms")
            print(f"  resting frame: PNG {b['resting_png_bytes']/1024:.0f} KiB")
            if b["errors"]:
                print("  errors:", b["errors"])
        if args.comm:
            c = comm(args, data, tmp)
            print(f"notebook widget in a real kernel, over its comm (jupyter_client as the front end):")
            print(f"  message → first frame received: median {median(c['drag_ms']):.1f} ms "
                  f"(min {min(c['drag_ms']):.1f}, max {max(c['drag_ms']):.1f})")
            print(f"  orbiting (closed loop, a move per frame): {c['orbit_fps']:.1f} frames/s")
            print(f"  relight → frame received: median {median(c['relight_ms']):.1f} ms")
            print(f"  resting frame: PNG {c['resting_png_bytes']/1024:.0f} KiB")
        if not args.skip_kernel:
            k = kernel(args, data)
            print(f"notebook widget's session (kernel side, no comm), canvas {args.width}×{args.height}:")
            print(f"  message → first frame encoded: median {median(k['drag_ms']):.1f} ms")
            print(f"  orbiting: {k['orbit_fps']:.1f} frames/s")
            print(f"  relight → frame encoded: median {median(k['relight_ms']):.1f} ms")
            print(f"  resting frame: PNG {k['resting_png_bytes']/1024:.0f} KiB")


if __name__ == "__main__":
    sys.exit(main())
