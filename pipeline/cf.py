"""CF conventions for every dataset the pipeline writes (assembled, per-particle, per-task).

The engine declares units in the model's reduced units ("length" = small-disk radii, "time",
"force / length", ...), which UDUNITS cannot parse.  In the files, such a variable gets
``units = "1"`` (a reduced-unit value is a pure number: the quantity over its unit scale) and keeps
the declared dimension, machine-readable, in ``reduced_units``; the global attributes state the
unit system.  Units UDUNITS knows ("1", "s", "degree") stay as they are.  Besides: no
``_FillValue`` on coordinate variables, 32-bit integers (CF-1.8 has no int64), a ``history``
line, a ``title``, and ``Conventions = "CF-1.8"``.

No dimension is called ``time``: CF (and the checker, section 5.1) takes a dimension of that
name for calendar time, wanting ``standard_name = "time"`` and units "<unit> since <epoch>",
which xarray would then decode into dates -- the model's reduced time would be lost for every
user who opens the file.  So the pulled chain's sample dimension is ``pull_time`` (time since
the pull began, in reduced units), and ``time`` appears only as a non-dimension coordinate
(beside ``strain`` in sheared datasets).  Every dataset passes with no error.
"""

import time

import numpy as np

#: units written as they are (UDUNITS parses them); every other declared unit is reduced
CF_UNITS = ("1", "s", "degree")
UNIT_SYSTEM = ("reduced units of the model: length in small-disk radii r, mass in disk masses m, force in "
               "k_g r (contact stiffness k_g = contact_stiffness of the scene), time such that k_g = "
               "contact_stiffness force/length; each variable's dimension in these units is its reduced_units "
               "attribute, its units are '1'")


def _fix_attrs(var):
    attrs = dict(var.attrs)  # a new dict: the caller's dataset keeps its own attributes
    u = attrs.get("units")
    if u is not None and u not in CF_UNITS:
        attrs["reduced_units"] = u
        attrs["units"] = "1"
    var.attrs = attrs


def to_cf(ds, history=None, title=None):
    """(a CF-valid copy of ``ds``, its netCDF encoding)."""
    ds = ds.copy(deep=False)
    ds.attrs = dict(ds.attrs)
    encoding = {}
    for name in list(ds.variables):
        var = ds.variables[name]
        _fix_attrs(var)
        enc = {}
        if var.dtype.kind in "iu" and var.dtype.itemsize == 8:
            if var.size and (np.abs(var.values).max() >= 2**31):
                raise ValueError(f"{name}: values beyond 32-bit integers cannot be written under CF-1.8")
            enc["dtype"] = "int32"
        if name in ds.coords:
            enc["_FillValue"] = None
        elif var.dtype.kind in "fiu":
            enc.update(zlib=True, complevel=1)
        encoding[name] = enc
    ds.attrs["Conventions"] = "CF-1.8"
    ds.attrs.setdefault("title", title or "chainshear dataset")
    ds.attrs.setdefault("unit_system", UNIT_SYSTEM)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    line = f"{stamp}: {history or 'written by chainshear'}"
    ds.attrs["history"] = (ds.attrs["history"] + "\n" + line) if ds.attrs.get("history") else line
    return ds, encoding
