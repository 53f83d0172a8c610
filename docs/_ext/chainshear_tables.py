"""Reference tables generated from chainshear's own registries at build time.

The scene fields, sweep axes, observables (with every recorded variable), force terms, plot
kinds, the quantities of targets and claims and the keys of a claim are read from the code
(``engine.kinds``, the observable catalogues, ``engine.terms``, ``pipeline.plotstyles``,
``pipeline.quantities``, ``pipeline.claims``), so the user guide lists exactly what this version accepts.  Directives:

    ```{chainshear-table} axes sheared_packing
    ```

with the table name one of ``axes``, ``observables``, ``variables``, ``terms``, ``plot-styles``,
``fields``, ``quantities``, ``claim-keys`` and, where it applies, a scene kind (``sheared_packing``, ``pulled_chain``).
"""

import dataclasses

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList


def _cell(v):
    return str(v).replace("|", "\\|").replace("\n", " ")


def _table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return out


def _kind(name):
    from chainshear import engine  # noqa: F401  (registers the styles)
    from chainshear.engine import kinds

    return kinds.get(name)


def axes(kind):
    k = _kind(kind)
    return _table(["axis", "scene field", "units", "meaning"],
                  [(f"`{n}`", f"`{p}`", u, d) for n, (p, u, d) in sorted(k.axes.items())])


def observables(kind):
    k = _kind(kind)
    rows = []
    for o in k.catalogue:
        rows.append((f"`{o.name}`", o.doc, ", ".join(f"`{v.name}`" for v in o.variables),
                     ", ".join(o.needs) or "-", o.layout,
                     "on" if o.default is not None else "off"))
    return _table(["observable", "what", "variables", "needs term", "layout", "default"], rows)


def variables(kind):
    k = _kind(kind)
    rows = []
    for o in k.catalogue:
        for v in o.variables:
            rows.append((f"`{v.name}`", v.long_name, v.units or "1", ", ".join(v.dims) or "-", f"`{o.name}`"))
    return _table(["variable", "long_name", "reduced units", "extra dims of one sample", "observable"], rows)


def terms(_kind_name=None):
    from chainshear.engine import terms as t

    rows = []
    for name, term in sorted(t.REGISTRY.items(), key=lambda kv: kv[1].order):
        import sys

        module = sys.modules[type(term).__module__]
        doc = (module.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        rows.append((f"`{name}`", term.order, f"`{module.__name__}`", doc,
                     ", ".join(f"`{a}`" for a in term.axes) or "-"))
    return _table(["term", "order (summation)", "module", "what", "sweep axes it adds"], rows)


def plot_styles(_name=None):
    from chainshear.pipeline import plots  # noqa: F401  (registers the styles)
    from chainshear.pipeline import accuracy  # noqa: F401
    from chainshear.pipeline.plotstyles import CHOICES, COMMON_KEYS, KEYS, REQUIRED

    rows = []
    for name in sorted(KEYS):
        own = [k for k in KEYS[name] if k not in COMMON_KEYS]
        req = REQUIRED.get(name, ())
        ch = "; ".join(f"{k}: {', '.join(map(str, v))}" for k, v in CHOICES.get(name, {}).items())
        rows.append((f"`{name}`", ", ".join(f"`{k}`" + (" (required)" if k in req else "") for k in own) or "-",
                     ch or "-"))
    return ["Every style also takes " + ", ".join(f"`{k}`" for k in COMMON_KEYS if k != "style") + ".", ""] + \
        _table(["style", "its own keys", "allowed values"], rows)


def fields(kind):
    k = _kind(kind)
    rows = []

    def walk(cls, prefix):
        for f in dataclasses.fields(cls):
            path = prefix + f.name
            default = f.default if f.default is not dataclasses.MISSING else None
            if f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            if dataclasses.is_dataclass(default):
                if path == "observables":
                    rows.append((f"`{path}`", "table", "see the observables below"))
                    continue
                walk(type(default), path + ".")
                continue
            rows.append((f"`{path}`", type(default).__name__ if default is not None else "-", repr(default)))

    walk(k.scene_class, "")
    return _table(["field", "type", "default"], rows)


def quantities(_kind_name=None):
    from chainshear.pipeline.quantities import QUANTITIES

    units = {"variable": "the variable's", "sample": "the sample coordinate's"}
    return _table(["quantity", "parameters it needs", "may take", "what", "units", "reads a"],
                  [(f"`{q.name}`", ", ".join(f"`{k}`" for k in q.needs) or "-",
                    ", ".join(f"`{k}`" for k in q.optional) or "-", q.long_name.format("the variable"),
                    units.get(q.units, q.units), q.layout.replace("_", "-") + " variable")
                   for q in QUANTITIES.values()])


def claim_keys(_kind_name=None):
    from chainshear.pipeline import claims

    return ["A `[[claim]]` table may hold " + ", ".join(f"`{k}`" for k in claims.CLAIM_KEYS) + "; a selection "
            "(`of`, `than`, `baseline`) the study's sweep dimensions (not `seed`) and "
            + ", ".join(f"`{k}`" for k in claims.QUANTITY_KEYS) + ". Relations: "
            + ", ".join(f"`{r}`" for r in claims.RELATIONS) + f". Default confidence: {claims.CONFIDENCE:g} "
            "standard errors."]


TABLES = {"quantities": quantities, "claim-keys": claim_keys, "axes": axes, "observables": observables, "variables": variables, "terms": terms,
          "plot-styles": plot_styles, "fields": fields}


class ChainshearTable(Directive):
    required_arguments = 1
    optional_arguments = 1

    def run(self):
        name = self.arguments[0]
        if name not in TABLES:
            raise self.error(f"unknown chainshear table {name!r}: one of {', '.join(TABLES)}")
        lines = TABLES[name](*(self.arguments[1:] or [None]))
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source="chainshear-table"), self.content_offset, node)
        return node.children


def setup(app):
    app.add_directive("chainshear-table", ChainshearTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
