"""Particles from the Python MD tools' own objects, without importing them:
each function reads the attributes those packages document, so ndfi needs
none of them installed.

Element names become ndfi's types (``Particles.type_labels``), whose van der
Waals radii are the default radii and whose Jmol colours
``Particles.colored("element")`` applies.
"""

from __future__ import annotations

import numpy as np

from ._ndfi import Particles

__all__ = ["from_ase", "from_mdanalysis", "from_ovito"]


def from_ase(atoms, radii=None) -> Particles:
    """An ``ase.Atoms``: its positions (Å) and chemical symbols."""
    return Particles(
        np.asarray(atoms.get_positions()),
        radii=radii,
        elements=atoms.get_chemical_symbols(),
    )


def from_mdanalysis(atoms, radii=None) -> Particles:
    """An MDAnalysis ``Universe`` or ``AtomGroup`` at its current frame:
    positions (Å) and elements, else the atom types (which MDAnalysis
    guesses from the names for formats that state no element, GRO say)."""
    group = getattr(atoms, "atoms", atoms)
    labels = None
    for attr in ("elements", "types"):
        try:
            labels = [str(x) for x in getattr(group, attr)]
        except (AttributeError, Exception):  # MDAnalysis raises NoDataError
            continue
        if any(labels):
            break
        labels = None
    return Particles(np.asarray(group.positions), radii=radii, elements=labels)


def from_ovito(data, radii=None) -> Particles:
    """An OVITO ``DataCollection`` (or a ``Pipeline``, computed at frame 0):
    positions, the ``Radius`` property where set, else each particle type's
    radius where set, else the element radii of the type names."""
    if hasattr(data, "compute"):
        data = data.compute()
    parts = data.particles
    pos = np.asarray(parts.positions)
    labels = None
    types = getattr(parts, "particle_types", None)
    per_type_radius = None
    if types is not None:
        ids = np.asarray(types)
        name = {t.id: (t.name or f"type{t.id}") for t in types.types}
        labels = [name.get(int(i), f"type{int(i)}") for i in ids]
        r = {t.id: float(getattr(t, "radius", 0.0)) for t in types.types}
        if all(v > 0 for v in r.values()):
            per_type_radius = np.array([r[int(i)] for i in ids], dtype=np.float32)
    if radii is None:
        own = parts.get("Radius") if hasattr(parts, "get") else None
        if own is not None and (np.asarray(own) > 0).all():
            radii = np.asarray(own)
        elif per_type_radius is not None:
            radii = per_type_radius
    return Particles(pos, radii=radii, elements=labels)
