"""ndfi: scale-consistent rendering of particle datasets with NDF imposters.

Particles come from numpy arrays (:class:`Particles`) or from any file the
``ndfi`` command reads (:func:`read`). :func:`render` draws them directly or
through the live NDF of one camera; :func:`bake` writes an imposter file, and
:func:`open` opens one for :meth:`Imposter.shade` and :meth:`Imposter.ndf`.

Every shading and view option has the name and the default of the CLI's
option of the same name, with ``_`` for ``-`` (``env_intensity`` is
``--env-intensity``); they are listed in :data:`SHADING_OPTIONS` and
:data:`VIEW_OPTIONS` (and :data:`VOLUME_OPTIONS` for ``render``'s volume
methods). Values are written as on the command line or as
Python values: ``albedo=(0.9, 0.5, 0.2)``, ``view=(30, 20)``,
``light=[(30, 40), (200, 10, 0.5)]``, ``normalized=True``.

Errors are exceptions carrying ndfi's message: ``ValueError`` for bad
arrays and options, ``FileNotFoundError`` for a missing file,
``KeyboardInterrupt`` for an interrupted bake and :class:`Error` for the
rest (a corrupt file, say). Long calls release the GIL.

In a Jupyter notebook, :func:`show` gives the live view as a widget
(:class:`ndfi.widget.View`, which needs ``anywidget``), rendered in the
kernel: its camera, light and colours are traits, and ``render(path)``
writes the picture and returns the command line that reproduces it.
"""

from typing import TYPE_CHECKING, Any, Union

from ._ndfi import (
    SHADING_OPTIONS,
    VIEW_OPTIONS,
    VOLUME_OPTIONS,
    Error,
    Imposter,
    Particles,
    __version__,
    bake,
    open,
    read,
    read_image,
    render,
    write_image,
    INPUT_OPTIONS,
)
from .interop import from_ase, from_mdanalysis, from_ovito

if TYPE_CHECKING:
    from os import PathLike

    from .widget import View

# The widget's own imports (anywidget, traitlets) are the notebook's.
_WIDGET_NEEDS = ("anywidget", "ipywidgets", "traitlets", "comm")


def _widget_module():
    try:
        from . import widget
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] in _WIDGET_NEEDS:
            raise ImportError(
                f"ndfi.show needs anywidget (missing: {e.name}): pip install anywidget"
            ) from e
        raise
    return widget


def show(
    source: "Union[str, PathLike[str], Particles, Imposter]", *, ao: bool = False, **options: Any
) -> "View":
    """The live view of `source` as a notebook widget, rendered in the
    kernel (no server, no port): a particle file, an imposter file (.ndf),
    :class:`Particles` or an :class:`Imposter`.

    `options` are those of :func:`read` (``color_by``, ``colormap``,
    ``range``, ``frame``…), the shading and view options of :func:`render`
    (``brdf``, ``exposure``, ``light``, ``view``, ``zoom``…) and the live
    NDF's ``bins``, ``spp`` and ``mapping``; ``ao=True`` starts with ambient
    occlusion. The widget's traits ``view``, ``zoom``, ``light``,
    ``color_by``, ``colormap`` and ``exposure`` follow the mouse and set
    the view; ``widget.render(path)`` writes the picture at rest and returns
    the ``ndfi`` command line that writes the same picture, and
    ``widget.command`` is that line. Needs ``anywidget``.
    """
    return _widget_module().View(source, ao=ao, **options)


def __getattr__(name):
    # ndfi.View without importing anywidget at `import ndfi`.
    if name == "View":
        return _widget_module().View
    raise AttributeError(f"module 'ndfi' has no attribute {name!r}")


__all__ = [
    "INPUT_OPTIONS",
    "Error",
    "Imposter",
    "Particles",
    "SHADING_OPTIONS",
    "VIEW_OPTIONS",
    "VOLUME_OPTIONS",
    "__version__",
    "bake",
    "from_ase",
    "from_mdanalysis",
    "from_ovito",
    "open",
    "read",
    "read_image",
    "render",
    "show",
    "write_image",
]
