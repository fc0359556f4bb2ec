"""The notebook widget of :func:`ndfi.show`: ndfi's live view in a Jupyter
notebook, rendered in the kernel.

A :class:`View` holds one :class:`ndfi._ndfi.LiveSession` (the session a tab
of ``ndfi serve`` drives) and a worker thread that samples and shades with
the GIL released and sends each frame to the front end as a custom widget
message (a JSON header and the encoded image as its one buffer). The front
end is ``ndfi serve``'s own module (:data:`ndfi._ndfi.VIEW_JS`): there is no
server and no port. Its messages (the mouse, the panel) change the session;
the camera, the light and the colouring are traits here too, and setting
one from Python changes the view.

At most two frames are in flight unacknowledged, and frames are never
queued: while the front end is behind, changes merge in the session and the
next frame shows the newest state. With no front end (a kernel run headless,
or a plain interpreter) nothing acknowledges, and the view is rendered to
rest all the same, so that :meth:`View.render` and :meth:`View.snapshot`
need not wait for one.
"""

from __future__ import annotations

import atexit
import contextvars
import json
import os
import threading
import time
import weakref
from contextlib import contextmanager
from typing import Any, Optional, Tuple

import anywidget
import traitlets

from . import _ndfi

__all__ = ["View"]

# Frames sent and not yet acknowledged at most (as `ndfi serve`'s WINDOW).
WINDOW = 2
# A front end that acknowledges nothing for this long is not waited for
# (its tab was closed, say); the next frame goes out anyway.
ACK_TIMEOUT = 2.0

# The traits that are the session's state, and the message each one sends.
_OPTION_OF = {"color_by": "--color-by", "colormap": "--colormap", "exposure": "--exposure"}


def _number(x: float) -> float:
    return float(x)


def _message(name: str, value: Any) -> dict:
    """The session message that sets trait `name` to `value`."""
    if name in ("view", "light"):
        az, el = value
        return {name: [_number(az), _number(el)]}
    if name == "zoom":
        return {"zoom": _number(value)}
    if name == "exposure":
        return {"options": {"--exposure": repr(_number(value))}}
    return {"options": {_OPTION_OF[name]: str(value)}}


def _traits_of(state: dict) -> dict:
    """The traits' values in the session's state (`LiveSession.state()`)."""
    opts = state.get("options", {})
    out = {
        "view": tuple(float(x) for x in state["view"]),
        "zoom": float(state["zoom"]),
        "color_by": opts.get("--color-by", ""),
        "colormap": opts.get("--colormap", ""),
        "exposure": float(opts.get("--exposure", 0.0)),
    }
    if state.get("light") is not None:
        out["light"] = tuple(float(x) for x in state["light"])
    return out


# Views whose workers are stopped at exit, before the interpreter goes.
_LIVE: "weakref.WeakSet[View]" = weakref.WeakSet()


@atexit.register
def _stop_all() -> None:
    for v in list(_LIVE):
        v._stop(join=1.0)


class View(anywidget.AnyWidget):
    """ndfi's live view of particles or an imposter, as a notebook widget.

    ``View(source, ao=False, **options)`` takes what
    :class:`ndfi._ndfi.LiveSession` takes: a particle file, an imposter file
    (.ndf), :class:`ndfi.Particles` or an :class:`ndfi.Imposter`; the input
    options of :func:`ndfi.read` (``color_by``, ``colormap``, ``range``,
    ``frame``…), the shading options (``brdf``, ``exposure``, ``light``…),
    ``view`` and ``zoom``, and the live NDF's ``bins``, ``spp`` and
    ``mapping``. :func:`ndfi.show` makes one.

    The traits :attr:`view`, :attr:`zoom`, :attr:`light`, :attr:`color_by`,
    :attr:`colormap` and :attr:`exposure` are the view's state: they follow
    the mouse and the panel, and setting one changes the view (a value the
    session rejects raises ``ValueError`` and changes nothing).
    """

    _esm = _ndfi.VIEW_JS

    view = traitlets.Tuple(traitlets.Float(), traitlets.Float(), default_value=(30.0, 20.0))
    """Camera direction (azimuth, elevation) in degrees, as ``--view``."""
    zoom = traitlets.Float(1.0)
    """Zoom: 1 fits the data's bounding sphere to the canvas's shorter side."""
    light = traitlets.Tuple(traitlets.Float(), traitlets.Float(), default_value=(60.0, 45.0))
    """The (first) light's direction (azimuth, elevation) in degrees."""
    color_by = traitlets.Unicode("file")
    """What colours the particles, as ``--color-by`` (particles only)."""
    colormap = traitlets.Unicode("viridis")
    """Colour map of values, as ``--colormap`` (particles only)."""
    exposure = traitlets.Float(0.0)
    """Exposure in stops, as ``--exposure``."""

    def __init__(self, source: Any, *, ao: bool = False, **options: Any) -> None:
        session = _ndfi.LiveSession(source, ao=ao, **options)
        super().__init__()
        self._session = session
        # Set while the traits are being brought to the session's state, so
        # that the change is not applied back.
        self._adopting = False
        self._cond = threading.Condition()
        self._kick = True  # input the worker has not looked at yet
        self._idle = False
        self._closed = False
        self._front_end = False  # a front end said hello
        self._flushing = 0  # blocking calls that need frames without acks
        self._sent_seq = 0  # seq of the newest frame sent
        self._acked = 0  # newest seq a front end acknowledged
        self._frames_sent = 0
        self._last: Optional[Tuple[dict, bytes]] = None
        # The context of the request that asked for the frames being made
        # (the kernel's parent message): frames are sent in it.
        self._context = contextvars.copy_context()
        self._adopt(json.loads(session.state()))
        self.on_msg(self._on_front_end)
        self._worker = threading.Thread(target=self._run, name="ndfi-view", daemon=True)
        _LIVE.add(self)
        self._worker.start()

    # -- what Python reads and calls ------------------------------------

    @property
    def session(self) -> "_ndfi.LiveSession":
        """The live session this widget shows."""
        return self._session

    @property
    def state(self) -> dict:
        """The session's whole state (camera, light, canvas, options)."""
        return json.loads(self._session.state())

    @property
    def command(self) -> str:
        """The ``ndfi render --method ndf …`` (or ``ndfi shade …``) line that
        writes the picture at rest."""
        return self._session.command()

    @property
    def frames_sent(self) -> int:
        """How many frames the worker has rendered and sent."""
        return self._frames_sent

    def wait(self, timeout: Optional[float] = None) -> bool:
        """Blocks until the view is at rest (the worker has nothing left to
        do); returns False if `timeout` seconds passed first. Frames are sent
        meanwhile without waiting for acknowledgements (the front end's
        cannot arrive while a cell runs)."""
        with self._flush():
            return self._wait_idle(timeout)

    def snapshot(self, timeout: Optional[float] = None) -> Any:
        """The picture at rest: float32 (height, width, 4) linear RGBA,
        exposure and legend applied, as the command's image."""
        with self._flush():
            self._wait_idle(timeout)
            return self._session.resting_image()

    def render(self, out: "os.PathLike[str] | str" = "view.png", timeout: Optional[float] = None) -> str:
        """Writes the picture at rest to `out` (as ``ndfi.write_image``: .png
        as 8-bit sRGB, .exr as linear float) and returns the command line
        that writes the same picture to `out`."""
        from . import write_image

        img = self.snapshot(timeout)
        write_image(out, img)
        return self._session.command(os.fspath(out))

    def close(self) -> None:
        self._stop(join=5.0)
        super().close()

    # -- the session's state and the traits ------------------------------

    def _adopt(self, state: dict) -> None:
        """Brings the traits to `state` without applying them back."""
        self._adopting = True
        try:
            with self.hold_trait_notifications():
                for name, value in _traits_of(state).items():
                    if getattr(self, name) != value:
                        setattr(self, name, value)
        finally:
            self._adopting = False

    @traitlets.validate(*(["view", "zoom", "light"] + list(_OPTION_OF)))
    def _apply_trait(self, proposal: Any) -> Any:
        name, value = proposal["trait"].name, proposal["value"]
        if self._adopting or not hasattr(self, "_session"):
            return value
        # ValueError (the session's message) when rejected; nothing changes.
        self._session.apply(json.dumps(_message(name, value)))
        state = json.loads(self._session.state())
        self._post({"type": "state", "state": state})
        self._wake()
        # The session's value: a view wrapped and clamped as an orbit is.
        return _traits_of(state).get(name, value)

    # -- the front end ----------------------------------------------------

    def _on_front_end(self, _widget: Any, content: Any, buffers: Any) -> None:
        """A message of the front end; a bad one is answered with an error
        message, never raised in the kernel."""
        try:
            if not isinstance(content, dict):
                raise ValueError("a message is a JSON object")
            if content.get("type") == "hello":
                with self._cond:
                    self._front_end = True
                    last = self._last
                self._post(json.loads(self._session.hello()))
                # A view opened after the image came to rest gets it too.
                if last is not None:
                    self._post(last[0], [last[1]])
                return
            if "ack" in content:
                seq = content["ack"]
                if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
                    raise ValueError(f"ack takes a frame's seq, not {seq!r}")
                with self._cond:
                    self._acked = max(self._acked, min(seq, self._sent_seq))
                    self._cond.notify_all()
            change = {k: v for k, v in content.items() if k not in ("ack", "type")}
            if change:
                self._session.apply(json.dumps(change))
                self._wake()
                self._adopt(json.loads(self._session.state()))
        except Exception as e:  # noqa: BLE001 - reported to the front end
            self._post({"type": "error", "message": str(e)})

    def _post(self, msg: dict, buffers: Optional[list] = None) -> None:
        try:
            self.send(msg, buffers=buffers)
        except Exception:  # noqa: BLE001 - a closed comm: nothing to tell
            pass

    # -- the worker ---------------------------------------------------------

    def _wake(self) -> None:
        with self._cond:
            self._context = contextvars.copy_context()
            self._kick = True
            self._idle = False
            self._cond.notify_all()

    @contextmanager
    def _flush(self):
        with self._cond:
            self._context = contextvars.copy_context()
            self._flushing += 1
            self._cond.notify_all()
        try:
            yield
        finally:
            with self._cond:
                self._flushing -= 1

    def _wait_idle(self, timeout: Optional[float]) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not (self._idle and not self._kick) and not self._closed:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def _stop(self, join: Optional[float] = None) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        w = getattr(self, "_worker", None)
        if join and w is not None and w is not threading.current_thread():
            w.join(join)

    def _may_send(self) -> bool:
        """Whether a frame may go out now (called holding the lock)."""
        return (
            not self._front_end
            or self._flushing > 0
            or self._sent_seq - self._acked < WINDOW
        )

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._kick and not self._closed:
                    self._idle = True
                    self._cond.notify_all()
                    self._cond.wait()
                if self._closed:
                    self._idle = True
                    self._cond.notify_all()
                    return
                self._kick = False
                self._idle = False
            # To rest: input that arrives meanwhile is taken up by the steps.
            while True:
                with self._cond:
                    self._kick = False
                if not self._session.busy():
                    break
                with self._cond:
                    waited_since = time.monotonic()
                    while not self._may_send() and not self._closed:
                        left = ACK_TIMEOUT - (time.monotonic() - waited_since)
                        if left <= 0:
                            break
                        self._cond.wait(left)
                    if self._closed:
                        break
                try:
                    frame = self._session.step()
                except Exception as e:  # noqa: BLE001 - a state that cannot be shaded
                    self._context.copy().run(self._post, {"type": "error", "message": str(e)})
                    break
                if frame is None:
                    # A moment after the last input (a previewed view):
                    # wait for more input, or for the pause to end.
                    pause = self._session.wait()
                    if pause:
                        with self._cond:
                            if not self._kick and not self._closed:
                                self._cond.wait(pause)
                    continue
                header = json.loads(frame[0])
                image = bytes(frame[1])
                with self._cond:
                    self._last = (header, image)
                    self._sent_seq = max(self._sent_seq, int(header["seq"]))
                    self._frames_sent += 1
                    context = self._context
                # A copy: a context is entered by one thread at a time.
                context.copy().run(self._post, header, [image])
