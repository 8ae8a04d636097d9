"""Matplotlib figures written as the project's pictures (PNG, no timestamp, atomically).

The stages' picture modules (`amap.plots`, `toolpath.plots`, `verify.plots`) draw
with these: a headless backend, a legend in words at the figure's foot, and the
numbers a picture shows stored as JSON in its ``sculptcam`` text chunk (tests
read them back), the PNG written through `fileio.write_bytes`.
"""

from __future__ import annotations

import io
import json
import textwrap

from sculptcam.fileio import write_bytes


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def figure(*args, **kwargs):
    """(pyplot, a new figure) with matplotlib's ``figure`` arguments."""
    plt = pyplot()
    return plt, plt.figure(*args, **kwargs)


def legend(fig, text: str, width: int = 150) -> None:
    """``text`` at the figure's foot, each paragraph (split at newlines) wrapped at ``width``."""
    paragraphs = [textwrap.fill(p, width) for p in text.split("\n")]
    fig.text(0.01, 0.01, "\n".join(paragraphs), fontsize=7.5, va="bottom", ha="left")


def save_png(plt, fig, path, facts: dict | None = None):
    """Write ``fig`` to ``path`` as a PNG (110 dpi, no software or time stamp) with
    ``facts`` as JSON in its ``sculptcam`` text chunk, close it; `write_bytes`' result."""
    metadata = {"Software": None}
    if facts is not None:
        metadata["sculptcam"] = json.dumps(facts, sort_keys=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, metadata=metadata)
    plt.close(fig)
    return write_bytes(path, buffer.getvalue())


def top_view(ax, title: str, facts: str) -> None:
    """A part-frame top view's axes: equal scales, X and Y in mm, the picture's own
    ``title`` (if any) over the line of ``facts`` it shows."""
    ax.set_aspect("equal")
    ax.set_xlabel("X (mm, part frame)")
    ax.set_ylabel("Y (mm, part frame)")
    ax.set_title((title + "\n" if title else "") + facts, fontsize=9)
