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
"""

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
    "write_image",
]
