"""Figures written to files, built without pyplot.

A ``matplotlib.figure.Figure`` made directly renders with the Agg canvas when it
is saved, so nothing here selects a backend, opens a window or registers a figure
with pyplot: a notebook user's inline plots and backend stay as they were.
matplotlib is imported only when a figure is made.
"""

from __future__ import annotations


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, **kwargs):
    """(Figure, axes) like ``pyplot.subplots``, without pyplot's global state."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)
