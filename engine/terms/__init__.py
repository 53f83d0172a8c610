"""Force terms, one module each, registered in :mod:`engine.terms.base`.

    contacts   harmonic repulsion of overlapping disks (every scene)
    bonds      harmonic chain bonds (scenes with chains)
    bending    harmonic angle term on consecutive bonds (chains.bending > 0)
    bond_breaking   bonds break beyond a threshold strain (chains.break_strain set)

Importing this package registers every term.  To add one, see the README's "Adding a force
term": a module here with its params, kernels and a :class:`~engine.terms.base.Term`, one import
line below, and its scene field.
"""

from . import bending, bonds, breaking, contacts  # noqa: F401  (each registers itself)
from .base import (REGISTRY, Frame, Term, add_forces, assemble, compute_forces, declared, pair_frame,
                   potential_energy, register, split, update_topology, virial)

__all__ = ["REGISTRY", "Frame", "Term", "add_forces", "assemble", "compute_forces", "declared", "pair_frame",
           "potential_energy", "register", "split", "update_topology", "virial"]
