"""The plot-style registry: each style of ``[[plot]]`` table, the keys it takes, and its function.

Plot styles register with :func:`style` (``pipeline.plots`` and ``pipeline.accuracy`` hold them);
studies check their ``[[plot]]`` tables against these declarations before any task runs.  A module
of its own, so that every module defining plot styles imports it and none imports another; it
also holds the two figure helpers every style draws with (:func:`subplots`, :func:`cmap_colors`).
(A figure's *style*, so that *kind* means one thing: the scene kind a study runs.)
"""

STYLES = {}
#: the keys a [[plot]] table of each style may hold (checked before any task runs)
KEYS = {}
#: style -> function(dataset, spec, stem) -> [paths]: files a style writes beside its figure
SIDE_OUTPUTS = {}
COMMON_KEYS = ("name", "style", "title", "sel", "xlim", "ylim", "logx", "logy")


#: style -> keys a table of that style must have; style -> {key: allowed values}
REQUIRED, CHOICES = {}, {}


def subplots(nrows=1, ncols=1, figsize=None, **kw):
    """(figure, axes) like ``pyplot.subplots``, but a bare :class:`matplotlib.figure.Figure` with
    its own Agg canvas and no pyplot state: plot styles use it, so that the figures of one study can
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


def style(name, keys=(), side_output=None, required=(), choices=None):
    """Register a plot style: the keys its tables may hold (besides the common ones), the ones
    they must hold, the allowed values of some, and what it writes beside its figure."""
    def deco(fn):
        STYLES[name] = fn
        KEYS[name] = COMMON_KEYS + tuple(keys)
        REQUIRED[name] = tuple(required)
        CHOICES[name] = dict(choices or {})
        if side_output is not None:
            SIDE_OUTPUTS[name] = side_output
        return fn

    return deco
