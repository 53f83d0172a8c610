"""The plot-kind registry: each kind of ``[[plot]]`` table, the keys it takes, and its function.

Plot kinds register with :func:`kind` (``pipeline.plots`` and ``pipeline.accuracy`` hold them);
studies check their ``[[plot]]`` tables against these declarations before any task runs.  A module
of its own, so that every module defining plot kinds imports it and none imports another; it
also holds the two figure helpers every kind draws with (:func:`subplots`, :func:`cmap_colors`).
"""

KINDS = {}
#: the keys a [[plot]] table of each kind may hold (checked before any task runs)
KEYS = {}
#: kind -> function(dataset, spec, stem) -> [paths]: files a kind writes beside its figure
SIDE_OUTPUTS = {}
COMMON_KEYS = ("name", "kind", "title", "sel", "xlim", "ylim", "logx", "logy")


#: kind -> keys a table of that kind must have; kind -> {key: allowed values}
REQUIRED, CHOICES = {}, {}


def subplots(nrows=1, ncols=1, figsize=None, **kw):
    """(figure, axes) like ``pyplot.subplots``, but a bare :class:`matplotlib.figure.Figure` with
    its own Agg canvas and no pyplot state: plot kinds use it, so that the figures of one study can
    be drawn in a background thread while the next study runs (``chainshear run``), and a figure
    is freed with its last reference instead of living on in pyplot's registry."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def cmap_colors(name, values):
    """Colours of the named matplotlib colormap at ``values`` (in [0, 1])."""
    import matplotlib

    return matplotlib.colormaps[name](values)


def kind(name, keys=(), side_output=None, required=(), choices=None):
    """Register a plot kind: the keys its tables may hold (besides the common ones), the ones
    they must hold, the allowed values of some, and what it writes beside its figure."""
    def deco(fn):
        KINDS[name] = fn
        KEYS[name] = COMMON_KEYS + tuple(keys)
        REQUIRED[name] = tuple(required)
        CHOICES[name] = dict(choices or {})
        if side_output is not None:
            SIDE_OUTPUTS[name] = side_output
        return fn

    return deco
