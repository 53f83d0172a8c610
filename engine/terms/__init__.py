"""Force terms, one module each, registered in :mod:`engine.terms.base`.

    contacts   harmonic repulsion of overlapping disks (every scene)
    bonds      harmonic chain bonds (scenes with chains)
    bending    harmonic angle term on consecutive bonds (chains.bending > 0)
    bond_breaking   bonds break beyond a threshold strain (chains.break_strain set)

Importing this package registers every term.  To add one (docs/extending.md): a module with its
params, kernels and a :class:`~engine.terms.base.Term` that declares its scene fields, reach,
stability share, sweep axes and LAMMPS form, registered when the module is imported -- one
import line below for a term of the engine's own; a term of your own (``tests/engine/sticky.py``
is one) registers from wherever it lives.
"""

from . import bending, bonds, breaking, contacts  # noqa: F401  (each registers itself)
from .base import (AXES, REGISTRY, Frame, Term, add_forces, assemble, compute_forces, declared, pair_frame,
                   potential_energy, reach, register, split, unregister, update_topology, virial)

__all__ = ["AXES", "REGISTRY", "Frame", "Term", "add_forces", "assemble", "compute_forces", "declared", "pair_frame",
           "potential_energy", "reach", "register", "split", "unregister", "update_topology", "virial"]
