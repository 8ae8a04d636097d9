"""Pictures: the polar S-map (Fig. 2 / 8c) and the tool paths (Fig. 9a/b).

matplotlib with the Agg backend; PNG bytes are written atomically. Figures
carry no timestamps (``metadata={"Software": None}``), so reruns give the same
file for the same data.
"""

from __future__ import annotations

import io

import numpy as np


def _figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.figure(*args, **kwargs)


def _save(plt, fig, path) -> None:
    from sculptcam.fileio import write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    write_bytes(path, buf.getvalue())


def plot_smap(path, smap, title: str = "") -> None:
    """Polar S-map: radius PCR (1/mm) against β (from +X), the best and worst marked."""
    plt, fig = _figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    beta = np.radians(np.arange(0.0, 360.5, 0.5))
    ax.plot(beta, smap.along(beta), color="tab:blue", lw=1.5)
    ax.plot(smap.beta, smap.pcr, ".", color="tab:gray", ms=2)
    (bb, bp), (wb, wp) = smap.best(), smap.worst()
    ax.plot([bb], [bp], "o", color="tab:green", label=f"min {bp:.4f} at {np.degrees(bb):.1f}°")
    ax.plot([wb], [wp], "s", color="tab:red", label=f"max {wp:.4f} at {np.degrees(wb):.1f}°")
    ax.set_title(title or "S-map: PCR (1/mm) along β", fontsize=10)
    ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.12))
    _save(plt, fig, path)


def plot_paths(path, tp, surface_points=None, *, needles: int = 8, title: str = "") -> None:
    """Top view and 3-D view of the passes; the initial pass in black; tool axes as
    needles at every ``needles``-th CC point.

    surface_points : (nu, nv, 3) float or None, a grid of the surface for context
    """
    plt, fig = _figure(figsize=(13, 6))
    top = fig.add_subplot(1, 2, 1)
    iso = fig.add_subplot(1, 2, 2, projection="3d")
    span = float(np.ptp(tp.cc, axis=0).max()) if len(tp.cc) else 1.0
    needle = 0.06 * span
    if surface_points is not None:
        S = np.asarray(surface_points)
        top.contourf(S[..., 0], S[..., 1], S[..., 2], levels=20, cmap="Greys", alpha=0.35)
        iso.plot_surface(
            S[..., 0], S[..., 1], S[..., 2], color="0.85", alpha=0.35, linewidth=0, shade=False
        )
    for i in range(tp.passes):
        sl = tp.pass_slice(i)
        P, V = tp.cc[sl], tp.axes[sl]
        initial = i == tp.initial_pass
        color, lw = ("black", 2.2) if initial else ("tab:blue", 0.7)
        top.plot(P[:, 0], P[:, 1], color=color, lw=lw)
        iso.plot(P[:, 0], P[:, 1], P[:, 2], color=color, lw=lw)
        if initial or i % max(1, tp.passes // 6) == 0:
            for p, v in zip(P[::needles], V[::needles], strict=True):
                q = p + needle * v
                iso.plot([p[0], q[0]], [p[1], q[1]], [p[2], q[2]], color="tab:red", lw=0.8)
    top.set_aspect("equal")
    top.set_xlabel("X (mm)")
    top.set_ylabel("Y (mm)")
    top.set_title(title or f"{tp.strategy}: {tp.passes} passes (initial in black)", fontsize=10)
    iso.set_xlabel("X")
    iso.set_ylabel("Y")
    iso.set_zlabel("Z")
    iso.set_title("3-D view, tool axes as needles", fontsize=10)
    _save(plt, fig, path)
