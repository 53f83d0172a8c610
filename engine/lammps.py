"""LAMMPS as the reference: the same model in stock LAMMPS styles, run through its Python module.

chainshear writes the LAMMPS input for a scene itself (:func:`lammps_input`) and runs it in this
process (:class:`LammpsRun`), so tests and the ``crosscheck``/``bench --vs-lammps`` commands can
hold the engine against an independent implementation of the same physics.  Install with
``pip install "chainshear[lammps]"`` (the ``lammps`` wheel, tested with LAMMPS 22 Jul 2025
update 4, and the ``mpich`` wheel for the ``libmpi.so.12`` it links; this module loads that
library itself, so no LD_LIBRARY_PATH is needed).

The model in stock styles (2D, ``units lj``, masses 1, one atom type per radius):

    contacts   pair_style harmonic/cut:  E = K (r_c - r)^2, K = k_g / 2, r_c = r_i + r_j
    bonds      bond_style harmonic:      E = K (r - r0)^2,  K = k_c k_g / 2, r0 = r_i + r_k;
               no contact between directly bonded beads: special_bonds lj 0.0 1.0 1.0
               (chains.bonded_contacts = true: lj 1.0 1.0 1.0)
    bending    angle_style harmonic:     E = K (theta - 180)^2, K = kappa_b / 2
    drive      the Lees-Edwards box as a deforming triclinic box, tilt xy = the offset:
               fix deform xy erate RATE remap v flip yes (atoms crossing the y boundary get
               their v_x shifted by the box velocity; no affine streaming velocities)
    dynamics   fix nve + fix viscous ETA (drag against the lab frame) + fix enforce2d:
               velocity Verlet, where chainshear uses leap-frog with mid-step damping; the two
               differ at O(dt), so trajectories agree over the deterministic window only
    stress     sigma_xy = - (the xy component of compute pressure NULL virial)

What LAMMPS cannot express faithfully here is refused (:class:`NotExpressible`): the affine
drive (damping against a streaming profile), the cyclic protocol (fix deform has no triangular
strain wave), breakable bonds (fix bond/break tests distances only every N steps and after the
force computation) and the pulled-chain model (its drag depends on each segment's extent).
"""

import ctypes
import glob
import math
import os
import sys
import sysconfig
import tempfile
import time

import numpy as np

from .errors import SceneError
from . import terms as _terms


class NotExpressible(SceneError):
    """The scene uses an option that LAMMPS' stock styles cannot run faithfully."""


class LammpsMissing(RuntimeError):
    """The lammps package (or the MPI library it links) is not installed."""


def _preload_mpi():
    """Load libmpi.so.12 from the mpich wheel (``<prefix>/lib``) globally, so that the lammps
    module's library finds it."""
    dirs = [os.path.join(sys.prefix, "lib"), sysconfig.get_config_var("LIBDIR") or ""]
    dirs += os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "libmpi.so.12*"))):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
                return path
            except OSError:
                continue
    return None


def available():
    """Whether LAMMPS can run here (the lammps and mpich wheels are installed)."""
    try:
        _lammps_module()
        return True
    except LammpsMissing:
        return False


def _lammps_module():
    try:
        import lammps
    except ImportError as err:
        raise LammpsMissing(f"the lammps package is not installed ({err}). Fix: pip install "
                            '"chainshear[lammps]" (it brings the lammps and mpich wheels)') from None
    _preload_mpi()
    return lammps


def _instance():
    lammps = _lammps_module()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        return lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    except OSError as err:
        raise LammpsMissing(f"LAMMPS' library does not load ({err}). Fix: pip install mpich "
                            "(it provides libmpi.so.12)") from None


def version():
    """LAMMPS' version number (e.g. 20250722), or None when it is not installed."""
    try:
        lmp = _instance()
    except LammpsMissing:
        return None
    try:
        return lmp.version()
    finally:
        lmp.close()


def check_expressible(scene):
    """Raise :class:`NotExpressible` naming the field if LAMMPS cannot run ``scene`` faithfully."""
    if scene.kind != "sheared_packing":
        raise NotExpressible("kind", scene.kind, "the pulled-chain model has no stock LAMMPS form (its drag "
                             "depends on each segment's extent)", "cross-check a sheared_packing study")
    if scene.drive != "boundary":
        raise NotExpressible("drive", scene.drive, "LAMMPS' fix viscous damps against the lab frame only",
                             'use drive = "boundary" for a LAMMPS cross-check')
    if scene.protocol.kind != "steady":
        raise NotExpressible("protocol.kind", scene.protocol.kind, "fix deform has no triangular strain wave",
                             'use protocol.kind = "steady" for a LAMMPS cross-check')
    if scene.protocol.ramp:
        raise NotExpressible("protocol.ramp", scene.protocol.ramp, "fix deform's erate is constant: no ramped start",
                             "use protocol.ramp = 0 for a LAMMPS cross-check")
    probe = Types(np.ones(1), np.ones(1))
    for term in _terms.declared(scene):
        if term.lammps_refusal is not None or term.lammps(scene, probe) is None:
            problem, fix = term.lammps_refusal or (
                f"the force term '{term.name}' declares no LAMMPS form, so LAMMPS would run another model",
                f"give {type(term).__name__} a lammps() method, or cross-check a scene without it")
            raise NotExpressible(term.switch or f"term {term.name}", _switch_value(scene, term),
                                 f"force term '{term.name}': {problem}", fix)


def _switch_value(scene, term):
    obj = scene
    for part in (term.switch or "").split("."):
        obj = getattr(obj, part, None) if part else None
    return obj if term.switch else term.name


class Types:
    """What a term's LAMMPS form needs of the data file: the distinct radii (one atom type
    each) and the distinct bond rest lengths (one bond type each), in type order."""

    def __init__(self, radii, rests):
        self.radii, self.rests = radii, rests


def _types(values):
    """(sorted distinct values, 1-based type of each value)."""
    u = np.unique(np.round(values, 12))
    return u, np.searchsorted(u, np.round(values, 12)) + 1


def canonical_tilt(offset, Lx):
    """The tilt in [-Lx/2, Lx/2) of the lattice with Lees-Edwards ``offset`` (the box LAMMPS'
    fix deform keeps by flipping).  LAMMPS 22 Jul 2025 accepts a data file with a larger tilt,
    but its forces are then wrong for tilts just past +-Lx/2 (measured: at +-16.1 in a 32 box
    sigma_xy flips sign; at +-17 they are right again), so chainshear never writes one."""
    t = float(offset) - Lx * math.floor(float(offset) / Lx + 0.5)
    return t


def data_file(packing, topology, offset, scene):
    """The LAMMPS data file (atom_style molecular) of a packing at Lees-Edwards ``offset``: a
    triclinic box with the canonical tilt of that offset (:func:`canonical_tilt`), positions
    mapped into its parallelogram."""
    Lx, Ly = packing.box
    offset = canonical_tilt(offset, Lx)
    radii, atype = _types(packing.rad)
    mol = np.zeros(packing.n, dtype=int)
    for c, (s, L) in enumerate(zip(topology.chain_start, topology.chain_len)):
        mol[s:s + L] = c + 1
    rests, btype = _types(topology.rest) if topology.n_bonds else (np.zeros(0), np.zeros(0, dtype=int))
    angles = topology.angles if _lists_angles(scene) else np.zeros((0, 5), int)
    x = packing.pos[:, 0] - Lx * np.floor((packing.pos[:, 0] - packing.pos[:, 1] * offset / Ly) / Lx)
    out = ["LAMMPS data file: chainshear scene", "",
           f"{packing.n} atoms", f"{topology.n_bonds} bonds", f"{len(angles)} angles",
           f"{len(radii)} atom types", f"{max(len(rests), 1)} bond types", "1 angle types", "",
           f"0.0 {Lx!r} xlo xhi", f"0.0 {Ly!r} ylo yhi", "-0.5 0.5 zlo zhi", f"{float(offset)!r} 0.0 0.0 xy xz yz", "",
           "Masses", ""]
    out += [f"{t + 1} {float(scene.mass)!r}" for t in range(len(radii))]
    out += ["", "Atoms # molecular", ""]
    out += [f"{i + 1} {mol[i]} {atype[i]} {float(x[i])!r} {float(packing.pos[i, 1])!r} 0.0" for i in range(packing.n)]
    if topology.n_bonds:
        out += ["", "Bonds", ""]
        out += [f"{b + 1} {btype[b]} {topology.bi[b] + 1} {topology.bj[b] + 1}" for b in range(topology.n_bonds)]
    if len(angles):
        out += ["", "Angles", ""]
        out += [f"{k + 1} 1 {a[0] + 1} {a[1] + 1} {a[2] + 1}" for k, a in enumerate(angles)]
    return "\n".join(out) + "\n", radii, rests


def lammps_input(scene, packing, data_path, radii, rests, offset=0.0):
    """The LAMMPS commands that set up ``scene`` on the packing in ``data_path`` (no run): each
    declared force term writes its own styles and coefficients (:meth:`engine.terms.Term.lammps`);
    bonds and angles no term claims are switched off (``zero`` styles)."""
    check_expressible(scene)
    forms = [t.lammps(scene, Types(radii, rests)) for t in _terms.declared(scene)]
    styles = [c for f in forms for c in f["styles"]]
    coeffs = [c for f in forms for c in f["coeffs"]]
    cmds = ["units lj", "dimension 2", "boundary p p p", "atom_style molecular", "atom_modify map array sort 0 0"]
    bond = next((c for c in styles if c.startswith("bond_style")), "bond_style zero")
    angle = next((c for c in styles if c.startswith("angle_style")), "angle_style zero")
    cmds += [bond, angle, f"read_data {data_path}"] + coeffs
    if bond == "bond_style zero":
        cmds.append("bond_coeff *")
    if angle == "angle_style zero":
        cmds.append("angle_coeff *")
    cmds += [f"neighbor {scene.numerics.skin!r} bin", "neigh_modify every 1 delay 0 check yes",
             "compute p all pressure NULL virial", "variable sxy equal -c_p[4]", "variable pvir equal 0.5*(c_p[1]+c_p[2])",
             "thermo_style custom step c_p[4]", "thermo_modify norm no", f"timestep {scene.numerics.dt!r}"]
    return cmds


def _lists_angles(scene):
    """Whether a declared term's LAMMPS form reads the data file's angles."""
    return any(t.lammps(scene, Types(np.ones(1), np.ones(1))).get("angles") for t in _terms.declared(scene))


class LammpsRun:
    """One LAMMPS instance holding a scene on a packing at a Lees-Edwards offset.

        with LammpsRun(scene, packing, offset) as lr:
            f = lr.forces()             # (N, 2), in chainshear's particle order
            lr.sigma_xy(), lr.pressure()
            strain, sigma = lr.shear(every=0.01)   # sheared from rest, like chainshear.run
    """

    def __init__(self, scene, packing, offset=0.0):
        from .topology import Topology

        check_expressible(scene)
        self.scene = scene
        self.packing = packing
        self.topology = Topology.of(packing, scene)
        self.offset = canonical_tilt(offset, packing.box[0])
        self._tmp = tempfile.TemporaryDirectory(prefix="chainshear-lammps-")
        text, radii, rests = data_file(packing, self.topology, self.offset, scene)
        self.data_path = os.path.join(self._tmp.name, "packing.data")
        with open(self.data_path, "w") as fh:
            fh.write(text)
        self.commands = lammps_input(scene, packing, self.data_path, radii, rests, self.offset)
        self.lmp = _instance()
        self.lmp.commands_list(self.commands)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if getattr(self, "lmp", None) is not None:
            self.lmp.close()
            self.lmp = None
        if getattr(self, "_tmp", None) is not None:
            self._tmp.cleanup()
            self._tmp = None

    def _order(self):
        ids = np.asarray(self.lmp.numpy.extract_atom("id")).ravel()[: self.packing.n]
        return np.argsort(ids)

    def forces(self):
        """Forces (N, 2) at the current state from a zero-step run, in chainshear's order."""
        self.lmp.command("run 0")
        f = np.asarray(self.lmp.numpy.extract_atom("f"))[: self.packing.n, :2]
        return f[self._order()].copy()

    def sigma_xy(self):
        """-P_xy(virial) [force / length] after the last run."""
        return float(self.lmp.extract_variable("sxy"))

    def pressure(self):
        return float(self.lmp.extract_variable("pvir"))

    def shear(self, every=0.01):
        """Shear from rest as chainshear.run does (boundary drive, steady rate, to
        ``protocol.strain``); returns (strain samples, sigma_xy) every ``every`` strain and sets
        ``run_time`` (seconds of LAMMPS' run, set-up included)."""
        s = self.scene
        p = s.protocol
        dt = s.numerics.dt
        cmds, total = _shear_commands(s)
        k = max(1, int(round(every / (p.rate * dt)))) if every else total
        out = os.path.join(self._tmp.name, "sxy.txt")
        if every:
            cmds.append(f"fix out all ave/time 1 1 {k} v_sxy file {out}")
        t0 = time.perf_counter()
        self.lmp.commands_list(cmds)
        self.lmp.command(f"run {total}")
        self.run_time = time.perf_counter() - t0
        self.n_steps = total
        if not every:
            return None, None
        self.lmp.command("unfix out")
        rows = np.loadtxt(out, comments="#").reshape(-1, 2)
        steps, sxy = rows[:, 0], rows[:, 1]
        return steps * p.rate * dt, sxy


def _shear_commands(scene):
    """(the fixes of chainshear's boundary drive, steps to ``protocol.strain``)."""
    p = scene.protocol
    total = int(round(p.strain / (p.rate * scene.numerics.dt)))
    return [f"fix shear all deform 1 xy erate {p.rate!r} remap v flip yes", "fix nve all nve",
            f"fix drag all viscous {scene.damping!r}", "fix 2d all enforce2d"], total


def shear_on_ranks(scene, packing, ranks):
    """Seconds of LAMMPS' whole run of ``scene`` on ``packing`` (as :meth:`LammpsRun.shear`
    without output) on ``ranks`` MPI ranks: ``mpiexec -np ranks lmp`` (the mpich and lammps
    wheels' launchers beside this Python), start-up and the data file's reading included.
    None when a launcher is missing."""
    import shutil
    import subprocess

    from .topology import Topology

    check_expressible(scene)
    here = os.path.dirname(sys.executable)
    mpiexec, lmp = (shutil.which(n, path=here) or shutil.which(n) for n in ("mpiexec", "lmp"))
    if mpiexec is None or lmp is None:
        return None
    with tempfile.TemporaryDirectory(prefix="chainshear-lammps-") as tmp:
        text, radii, rests = data_file(packing, Topology.of(packing, scene), 0.0, scene)
        data = os.path.join(tmp, "packing.data")
        with open(data, "w") as fh:
            fh.write(text)
        fixes, total = _shear_commands(scene)
        if ranks > 1 and _terms.REGISTRY["bonds"].declared(scene):
            # a bond's partner must be a ghost of the rank holding the other bead: in a tilted box
            # just flipped, LAMMPS' default ghost cut-off (the pair cut-off plus the skin) missed
            # bead pairs of an N = 65536 chain ("bond atoms missing"); two of it are enough
            fixes.insert(0, f"comm_modify cutoff {2.0 * (2.0 * float(packing.rad.max()) + scene.numerics.skin)!r}")
        script = os.path.join(tmp, "in.shear")
        with open(script, "w") as fh:
            fh.write("\n".join(lammps_input(scene, packing, data, radii, rests) + fixes + [f"run {total}"]) + "\n")
        env = dict(os.environ, OMP_NUM_THREADS="1")
        t0 = time.perf_counter()
        r = subprocess.run([mpiexec, "-np", str(ranks), lmp, "-in", script, "-log", "none", "-nocite"], cwd=tmp,
                           env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if r.returncode != 0:
        errors = [ln for ln in (r.stdout + r.stderr).splitlines() if "ERROR" in ln] or [(r.stderr or r.stdout)[-300:]]
        raise RuntimeError(f"LAMMPS on {ranks} ranks failed: {errors[0]}")
    return wall


def agreement_window(strain, a, b, tol):
    """The largest strain up to which |a - b| <= tol x max |b| at every sample (nan if never)."""
    scale = max(float(np.abs(b).max()), 1e-300)
    bad = np.flatnonzero(np.abs(np.asarray(a) - np.asarray(b)) > tol * scale)
    if bad.size == 0:
        return float(strain[-1])
    return float(strain[bad[0] - 1]) if bad[0] > 0 else math.nan
