"""Interop: LAMMPS data files for packings and extended-XYZ snapshots for OVITO.

``write_lammps_data(path_or_file, packing)`` writes ``atom_style bond`` (atom-ID molecule-ID
atom-type x y z), a 2D triclinic box (tilt xy = the Lees-Edwards offset, 0 for a fresh
packing), one atom type per distinct radius and one bond type.  LAMMPS' ``atom_style bond``
carries no radius, so the radius of each type is written in a header comment that
``read_lammps_data`` reads back; in LAMMPS use ``pair_style soft``-like harmonic pairs with
per-type cut-offs r_i + r_j, and ``bond_style harmonic`` with K = k_c k_g / 2 (LAMMPS' K
includes the 1/2).

``write_extxyz(file, pos, rad, box, ...)`` appends one frame of extended XYZ, which OVITO
and ASE open directly (cell vectors a = (Lx, 0, 0), b = (offset, Ly, 0): the Lees-Edwards
offset tilts the cell, so the periodic images across the sliding plane are the sheared ones).
Species are element symbols, because readers such as ASE accept nothing else: H for the small
disks, He for the large ones, C for chain beads; the ``radius`` column carries the real size.
"""

import io

import numpy as np

from .packing import Packing


def _open(target, mode):
    if isinstance(target, (str, bytes)) or hasattr(target, "__fspath__"):
        return open(target, mode), True
    return target, False


def write_lammps_data(target, packing, offset=0.0, title="chainshear packing"):
    radii = np.unique(packing.rad)
    types = np.searchsorted(radii, packing.rad) + 1
    mol = np.zeros(packing.n, dtype=int)
    for c, (s, L) in enumerate(zip(packing.chain_start, packing.chain_len)):
        mol[s:s + L] = c + 1
    bonds = packing.bonds()
    nb = 0 if bonds is None else bonds[0].size
    Lx, Ly = packing.box
    fh, close = _open(target, "w")
    try:
        fh.write(f"LAMMPS data file: {title}\n")
        fh.write("# chainshear radii " + " ".join(f"{t + 1}:{float(r)!r}" for t, r in enumerate(radii)) + "\n\n")
        fh.write(f"{packing.n} atoms\n{nb} bonds\n{len(radii)} atom types\n1 bond types\n\n")
        fh.write(f"0.0 {float(Lx)!r} xlo xhi\n0.0 {float(Ly)!r} ylo yhi\n-0.5 0.5 zlo zhi\n{float(offset)!r} 0.0 0.0 xy xz yz\n\n")
        fh.write("Masses\n\n" + "".join(f"{t + 1} 1.0\n" for t in range(len(radii))) + "\n")
        fh.write("Atoms # bond\n\n")
        for i in range(packing.n):
            fh.write(f"{i + 1} {mol[i]} {types[i]} {float(packing.pos[i, 0])!r} {float(packing.pos[i, 1])!r} 0.0\n")
        if nb:
            fh.write("\nBonds\n\n")
            for b in range(nb):
                fh.write(f"{b + 1} 1 {bonds[0][b] + 1} {bonds[1][b] + 1}\n")
    finally:
        if close:
            fh.close()


def read_lammps_data(source):
    """Read a file written by :func:`write_lammps_data` back into a :class:`Packing`."""
    fh, close = _open(source, "r")
    try:
        text = fh.read()
    finally:
        if close:
            fh.close()
    lines = text.splitlines()
    radius = {}
    for ln in lines:
        if ln.startswith("# chainshear radii"):
            for tok in ln.split()[3:]:
                t, r = tok.split(":")
                radius[int(t)] = float(r)
    if not radius:
        raise ValueError("no '# chainshear radii' header: radii per atom type are unknown")
    box = {}
    for ln in lines:
        parts = ln.split()
        if ln.endswith("xlo xhi"):
            box["x"] = float(parts[1]) - float(parts[0])
        elif ln.endswith("ylo yhi"):
            box["y"] = float(parts[1]) - float(parts[0])

    def section(name):
        start = next(i for i, ln in enumerate(lines) if ln.split("#")[0].strip() == name)
        out = []
        for ln in lines[start + 2:]:
            if not ln.strip():
                break
            out.append(ln.split())
        return out

    atoms = sorted(section("Atoms"), key=lambda p: int(p[0]))
    pos = np.array([[float(p[3]), float(p[4])] for p in atoms])
    rad = np.array([radius[int(p[2])] for p in atoms])
    mol = np.array([int(p[1]) for p in atoms])
    starts, lens = [], []
    for m in sorted(set(mol) - {0}):
        idx = np.flatnonzero(mol == m)
        starts.append(int(idx[0]))
        lens.append(int(idx.size))
    return Packing(pos=pos, rad=rad, box=(box["x"], box["y"]), chain_start=np.array(starts, dtype=np.int64),
                   chain_len=np.array(lens, dtype=np.int64))


def write_extxyz(target, pos, rad, box, offset=0.0, vel=None, chain=None, info=None):
    """Append one extended-XYZ frame.  ``chain``: per-particle chain index (-1 for monomers)."""
    n = pos.shape[0]
    Lx, Ly = float(box[0]), float(box[1])
    offset = float(offset)
    props = "species:S:1:pos:R:3:radius:R:1"
    if vel is not None:
        props += ":velo:R:3"
    if chain is not None:
        props += ":chain:I:1"
    extra = " ".join(f"{k}={v!r}" for k, v in (info or {}).items())
    buf = io.StringIO()
    buf.write(f"{n}\n")
    buf.write(f'Lattice="{Lx!r} 0.0 0.0 {offset!r} {Ly!r} 0.0 0.0 0.0 1.0" Properties={props} pbc="T T F" {extra}\n')
    for i in range(n):
        sp = "C" if chain is not None and chain[i] >= 0 else ("H" if rad[i] <= rad.min() + 1e-12 else "He")
        row = f"{sp} {float(pos[i, 0])!r} {float(pos[i, 1])!r} 0.0 {float(rad[i])!r}"
        if vel is not None:
            row += f" {float(vel[i, 0])!r} {float(vel[i, 1])!r} 0.0"
        if chain is not None:
            row += f" {int(chain[i])}"
        buf.write(row + "\n")
    fh, close = _open(target, "a")
    try:
        fh.write(buf.getvalue())
    finally:
        if close:
            fh.close()


def read_extxyz(source):
    """Read all frames of an extended-XYZ file written by :func:`write_extxyz` (for tests)."""
    fh, close = _open(source, "r")
    try:
        lines = fh.read().splitlines()
    finally:
        if close:
            fh.close()
    frames, k = [], 0
    while k < len(lines):
        n = int(lines[k])
        header = lines[k + 1]
        rows = [ln.split() for ln in lines[k + 2:k + 2 + n]]
        pos = np.array([[float(r[1]), float(r[2])] for r in rows])
        rad = np.array([float(r[4]) for r in rows])
        frames.append({"header": header, "pos": pos, "rad": rad})
        k += 2 + n
    return frames
