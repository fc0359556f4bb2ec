// ndfi's live view in a browser: one ES module for `ndfi serve`'s page and
// the notebook widget (anywidget's `render({ model, el })`). Everything is
// rendered where the data is; this file draws the frames it is sent and
// sends back what the mouse and the panel change (docs/design.md §9).
//
// The model is anywidget's interface, of which this uses `send(msg)` and
// `on("msg:custom", (msg, buffers) => …)`. `socketModel` gives the same
// over `ndfi serve`'s WebSocket. Messages in: `hello` (choices, state),
// `frame` (a header and one image buffer), `state` (set by the kernel),
// `error`. Messages out: a JSON object of what changed, and `{ack: seq}`
// once a frame is drawn, so that the server never queues frames.

const MIN_ZOOM = 1 / 64;
const MAX_ZOOM = 16;
// Half a degree per CSS pixel, as the desktop viewer turns.
const DEG_PER_PX = 0.5;

/** anywidget's model interface over a WebSocket of `ndfi serve`. */
export function socketModel(url) {
  const handlers = [];
  const pending = [];
  const ws = new WebSocket(url);
  ws.binaryType = "arraybuffer";
  const deliver = (msg, buffers) => handlers.forEach((h) => h(msg, buffers));
  ws.onopen = () => pending.splice(0).forEach((m) => ws.send(m));
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") {
      deliver(JSON.parse(ev.data), []);
      return;
    }
    // [u32 header length, little endian][header JSON][image]
    const view = new DataView(ev.data);
    const n = view.getUint32(0, true);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(ev.data, 4, n)));
    deliver(header, [new DataView(ev.data, 4 + n)]);
  };
  ws.onclose = (ev) =>
    deliver({ type: "error", message: `connection closed (${ev.code}${ev.reason ? ": " + ev.reason : ""})` }, []);
  return {
    socket: ws,
    send(msg) {
      const text = JSON.stringify(msg);
      if (ws.readyState === WebSocket.OPEN) ws.send(text);
      else if (ws.readyState === WebSocket.CONNECTING) pending.push(text);
    },
    on(name, cb) {
      if (name === "msg:custom") handlers.push(cb);
    },
    off(name, cb) {
      const i = handlers.indexOf(cb);
      if (i >= 0) handlers.splice(i, 1);
    },
  };
}

const STYLE = `
.ndfi-view { position: relative; width: 100%; height: 100%; min-height: 240px;
  background: #000; overflow: hidden; font: 12px system-ui, sans-serif; color: #ddd; }
.ndfi-view canvas { position: absolute; inset: 0; width: 100%; height: 100%;
  touch-action: none; cursor: grab; }
.ndfi-panel { position: absolute; top: 6px; left: 6px; background: rgba(20,20,24,.82);
  padding: 6px 8px; border-radius: 6px; display: grid; grid-template-columns: auto auto;
  gap: 3px 8px; align-items: center; max-width: 320px; }
.ndfi-panel label { white-space: nowrap; }
.ndfi-panel input[type=text], .ndfi-panel select { width: 130px; }
.ndfi-panel button { grid-column: span 1; }
.ndfi-status { position: absolute; bottom: 4px; left: 6px; right: 6px; white-space: nowrap;
  overflow: hidden; text-overflow: ellipsis; color: #bbb; text-shadow: 0 0 3px #000; }
.ndfi-error { color: #f88; }
.ndfi-command { grid-column: 1 / span 2; width: 100%; font: 11px monospace; height: 3.2em; }
`;

function element(tag, props = {}, ...children) {
  const e = document.createElement(tag);
  Object.assign(e, props);
  children.forEach((c) => e.append(c));
  return e;
}

/** Draws the live view into `el`, driven by `model`; returns the cleanup. */
function render({ model, el }) {
  const root = element("div", { className: "ndfi-view" });
  root.append(element("style", { textContent: STYLE }));
  if (!el.style.height && el.clientHeight === 0) root.style.height = "480px";
  const canvas = element("canvas");
  const ctx = canvas.getContext("2d");
  const panel = element("div", { className: "ndfi-panel" });
  const status = element("div", { className: "ndfi-status" });
  root.append(canvas, panel, status);
  el.append(root);

  // What this viewer shows; the server's copy is the truth for frames.
  let state = null;
  let command = "";
  let lastPng = null;
  let latest = 0; // newest frame seq drawn
  // For tests and the benchmark: what was sent and drawn, when.
  const log = { sent: [], frames: [], errors: [] };
  root.ndfi = log;
  if (typeof window !== "undefined") window.ndfiView = log;

  // One message per animation frame: the newest camera wins.
  let outbox = null;
  let scheduled = false;
  let lastSent = -Infinity;
  function change(delta) {
    outbox = Object.assign(outbox || {}, delta);
    if (delta.options) outbox.options = Object.assign({}, outbox.options || {}, delta.options);
    if (!scheduled) {
      scheduled = true;
      requestAnimationFrame(() => {
        scheduled = false;
        const msg = outbox;
        outbox = null;
        if (msg) {
          lastSent = performance.now();
          log.sent.push({ t: lastSent, msg });
          model.send(msg);
        }
      });
    }
  }

  // The canvas in device pixels, sent whenever it changes.
  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
      change({ canvas: [w, h] });
    }
  }
  const observer = new ResizeObserver(resize);
  observer.observe(canvas);

  // Panel: built from the server's hello (its choices and state).
  const controls = {};
  function option(name, label, input) {
    controls[name] = input;
    input.onchange = () => {
      const v = input.type === "checkbox" ? String(input.checked) : input.value;
      change({ options: { [name]: v } });
    };
    panel.append(element("label", { textContent: label }), input);
  }
  function select(values) {
    const s = element("select");
    values.forEach((v) => s.append(element("option", { value: v, textContent: v })));
    return s;
  }
  const cmdBox = element("textarea", { className: "ndfi-command", readOnly: true, id: "ndfi-command" });
  function buildPanel(hello) {
    panel.replaceChildren();
    const c = hello.choices;
    option("--brdf", "BRDF", select(c["--brdf"]));
    option("--env", "environment", select(c["--env"]));
    const exposure = element("input", { type: "range", min: -4, max: 4, step: 0.1 });
    option("--exposure", "exposure", exposure);
    exposure.oninput = exposure.onchange;
    if (hello.kind === "live") {
      option("--color-by", "colour by", select(c["--color-by"]));
      option("--colormap", "colour map", select(c["--colormap"]));
      option("--range", "range LO,HI", element("input", { type: "text", placeholder: "data's own" }));
      option("--frame", "frame", element("input", { type: "number", min: 0, step: 1 }));
      const ao = element("input", { type: "checkbox" });
      ao.onchange = () => change({ ao: ao.checked });
      controls.ao = ao;
      panel.append(element("label", { textContent: "ambient occlusion" }), ao);
      const strength = element("input", { type: "range", min: 0, max: 1, step: 0.05 });
      option("--ao-strength", "AO strength", strength);
      strength.oninput = strength.onchange;
    }
    const legend = element("input", { type: "checkbox" });
    legend.onchange = () => change({ legend: legend.checked });
    controls.legend = legend;
    panel.append(element("label", { textContent: "legend" }), legend);
    const copy = element("button", { textContent: "Copy command" });
    copy.onclick = async () => {
      cmdBox.select();
      try {
        await navigator.clipboard.writeText(command);
      } catch {
        document.execCommand && document.execCommand("copy");
      }
    };
    const save = element("button", { textContent: "Download PNG" });
    save.onclick = () => {
      if (!lastPng) return;
      const a = element("a", { href: URL.createObjectURL(lastPng), download: "view.png" });
      a.click();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
    };
    panel.append(copy, save, cmdBox);
    showState();
  }
  function showState() {
    if (!state) return;
    for (const [name, input] of Object.entries(controls)) {
      // Not under the user's hands.
      if (input === document.activeElement && input.type === "text") continue;
      if (name === "ao") input.checked = state.ao;
      else if (name === "legend") input.checked = state.legend;
      else if (name in state.options) input.value = state.options[name];
    }
  }

  // Mouse: drag orbits, shift-drag moves the light, the wheel zooms.
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => {
    if (!state) return;
    drag = { x: e.clientX, y: e.clientY, light: e.shiftKey || e.ctrlKey };
    // Synthetic events (tests, scripts) have no pointer to capture.
    try {
      canvas.setPointerCapture(e.pointerId);
    } catch {}
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag || !state) return;
    const daz = -DEG_PER_PX * (e.clientX - drag.x);
    const del = DEG_PER_PX * (e.clientY - drag.y);
    drag.x = e.clientX;
    drag.y = e.clientY;
    if (drag.light) {
      const [az, el] = state.light || [60, 45];
      state.light = [az - daz, Math.max(-90, Math.min(90, el - del))];
      change({ light: state.light });
    } else {
      const [az, el] = state.view;
      state.view = [az + daz, Math.max(-89, Math.min(89, el + del))];
      change({ view: state.view });
    }
  });
  const end = () => (drag = null);
  canvas.addEventListener("pointerup", end);
  canvas.addEventListener("pointercancel", end);
  canvas.addEventListener(
    "wheel",
    (e) => {
      if (!state) return;
      e.preventDefault();
      state.zoom = Math.max(MIN_ZOOM, Math.min(MAX_ZOOM, state.zoom * Math.exp(-e.deltaY / 400)));
      change({ zoom: state.zoom });
    },
    { passive: false },
  );

  // Frames: decoded off the main thread, drawn if still the newest.
  async function frame(header, buffer) {
    const blob = new Blob([buffer], { type: "image/" + header.format });
    const bitmap = await createImageBitmap(blob);
    model.send({ ack: header.seq });
    if (header.seq <= latest) {
      bitmap.close();
      return;
    }
    latest = header.seq;
    const [dw, dh] = header.display;
    const x = Math.round((canvas.width - dw) / 2);
    const y = Math.round((canvas.height - dh) / 2);
    ctx.fillStyle = "#000";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    // One image pixel a device pixel at rest: nothing to smooth.
    ctx.imageSmoothingEnabled = dw !== header.width || dh !== header.height;
    ctx.drawImage(bitmap, x, y, dw, dh);
    bitmap.close();
    command = header.command;
    cmdBox.value = command;
    if (header.format === "png") {
      lastPng = blob;
      // At rest and idle, the server's state is the truth: it wraps and
      // clamps, and another view of the same widget may have moved it.
      if (!drag && !outbox && performance.now() - lastSent > 250) {
        state = header.state;
        showState();
      }
    }
    const t = performance.now();
    log.frames.push({ t, header, x, y });
    if (log.frames.length > 1000) log.frames.splice(0, 500);
    const fps = fpsOf(log.frames);
    status.className = "ndfi-status";
    status.textContent =
      `${header.width}×${header.height} ${header.work} · sample ${header.sample_ms.toFixed(1)} ms · ` +
      `shade ${header.shade_ms.toFixed(1)} ms · ${header.format} ${(header.bytes / 1024).toFixed(0)} KiB` +
      (fps ? ` · ${fps.toFixed(1)} fps` : "") + (header.settled ? " · at rest" : "");
  }
  function fpsOf(frames) {
    const recent = frames.filter((f) => f.t > performance.now() - 1000);
    return recent.length > 1 ? (recent.length - 1) / ((recent.at(-1).t - recent[0].t) / 1000) : 0;
  }

  const onMessage = (msg, buffers) => {
    if (msg.type === "hello") {
      state = msg.state;
      buildPanel(msg);
      canvas.width = canvas.height = 0;
      resize();
    } else if (msg.type === "state") {
      state = msg.state;
      showState();
    } else if (msg.type === "frame") {
      frame(msg, buffers[0]).catch((e) => log.errors.push(String(e)));
    } else if (msg.type === "error") {
      log.errors.push(msg.message);
      status.className = "ndfi-status ndfi-error";
      status.textContent = msg.message;
    }
  };
  model.on("msg:custom", onMessage);
  // The widget's kernel answers this with its hello (the server sends it unasked).
  model.send({ type: "hello" });
  return () => {
    observer.disconnect();
    model.off && model.off("msg:custom", onMessage);
  };
}

export default { render };
