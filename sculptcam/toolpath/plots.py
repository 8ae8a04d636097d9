"""Pictures of S-maps: one point's polar S-map (Fig. 2 / 8c) and the field of best
cutting directions over the whole surface.

matplotlib with the Agg backend; PNG bytes are written atomically. Figures
carry no timestamps (``metadata={"Software": None}``), so reruns give the same
file for the same data; the numbers a picture shows (its colour range, its
counts) are in the PNG's ``sculptcam`` text chunk as JSON. Every picture
carries a legend in words. Lengths are millimetres in the part frame, PCR
1/mm, β degrees from +X of the part.
"""

from __future__ import annotations

import numpy as np

from sculptcam.figures import figure as _figure
from sculptcam.figures import legend as _legend
from sculptcam.figures import save_png as _save
from sculptcam.figures import top_view

#: the posture change rate in words (both S-map pictures)
PCR_WORDS = (
    "PCR, the posture change rate (the paper's Eq. 1): how much the unit tool axis "
    "changes (|ΔV|, about its turn in radians) per mm of path when the tool moves from "
    "the point along the feed "
    "direction β with the A-map's posture rule (the smallest free tilt at the θ nearest "
    "the direction). β is the angle of the direction seen from +Z, from the part's +X."
)


def plot_smap(path, smap, title: str = "") -> None:
    """Polar S-map: radius PCR (1/mm) against β (from +X), the best and worst marked."""
    plt, fig = _figure(figsize=(6.0, 7.2))
    fig.subplots_adjust(left=0.1, right=0.9, top=0.88, bottom=0.3)
    ax = fig.add_subplot(projection="polar")
    beta = np.radians(np.arange(0.0, 360.5, 0.5))
    ax.plot(beta, smap.along(beta), color="tab:blue", lw=1.5)
    ax.plot(smap.beta, smap.pcr, ".", color="tab:gray", ms=2)
    (bb, bp), (wb, wp) = smap.best(), smap.worst()
    ax.plot([bb], [bp], "o", color="tab:green", label=f"min {bp:.4f} at {np.degrees(bb):.1f}°")
    ax.plot([wb], [wp], "s", color="tab:red", label=f"max {wp:.4f} at {np.degrees(wb):.1f}°")
    ax.set_title(title or "S-map: PCR (1/mm) along β", fontsize=10)
    ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.16))
    _legend(
        fig,
        "Radius: " + PCR_WORDS + " Grey dots: the neighbouring samples' PCRs the curve "
        "interpolates; green: the smoothest direction (least PCR), red: the roughest.",
        95,
    )
    _save(plt, fig, path)


def field_samples(shape, strokes: int) -> np.ndarray:
    """The samples of a thinned grid: at most ``strokes`` evenly spaced rows in u and
    in v of the (nu, nv) sample grid (u-major indices, ends included)."""
    nu, nv = (int(s) for s in shape)
    iu = np.unique(np.linspace(0, nu - 1, min(strokes, nu)).round().astype(int))
    iv = np.unique(np.linspace(0, nv - 1, min(strokes, nv)).round().astype(int))
    return (iu[:, None] * nv + iv[None, :]).ravel()


def best_directions(field, cutter_radius: float, index) -> tuple[np.ndarray, np.ndarray]:
    """The S-map's smallest PCR at samples ``index``: (β radians, PCR 1/mm), each
    ``SMap.best()`` of `smap.smaps_at` at the sample point."""
    from sculptcam.toolpath.smap import smaps_at

    samples = field.samples
    maps = smaps_at(field, samples.points[index], samples.normals[index], cutter_radius)
    best = np.array([m.best() for m in maps], dtype=float).reshape(-1, 2)
    return best[:, 0], best[:, 1]


def smap_field(
    path, field, cutter_radius: float, *, strokes: int = 25, shadow=None, title: str = ""
) -> dict:
    """The S-map's best cutting direction over the surface (PNG, top view, X–Y mm).

    At the samples of a thinned grid (`field_samples`) a short stroke lies along
    the direction of least PCR, coloured by that PCR, over the surface's height in grey;
    the obstacles' shadow (``shadow``, (m,) bool over the samples) is outlined.

    Parameters
    ----------
    field : PostureField of the samples and their A-map
    cutter_radius : float, R, mm (the S-map's neighbourhood)
    strokes : int, strokes along u and along v at most

    Returns
    -------
    dict, the numbers the picture shows (also in its ``sculptcam`` PNG text):
    ``strokes`` (strokes drawn), ``pcr_per_mm`` [low, high] of the colour scale (the
    smallest and largest least PCR over the strokes)
    """
    plt, fig = _figure(figsize=(9.0, 9.0))
    fig.subplots_adjust(left=0.08, right=0.95, top=0.93, bottom=0.14)
    ax = fig.add_subplot(1, 1, 1)
    samples = field.samples
    nu, nv = (int(s) for s in samples.shape)
    pts = np.asarray(samples.points, dtype=float)
    X, Y, Z = (pts[:, c].reshape(nu, nv) for c in range(3))
    ground = ax.contourf(X, Y, Z, levels=16, cmap="Greys", alpha=0.45)
    idx = field_samples(samples.shape, strokes)
    beta, pcr = best_directions(field, cutter_radius, idx)
    lo, hi = float(pcr.min()), float(pcr.max())
    span = float(np.ptp(pts[:, :2], axis=0).max()) or 1.0
    length = 0.7 * span / max(2, min(strokes, max(nu, nv)))
    lines = ax.quiver(
        pts[idx, 0], pts[idx, 1], np.cos(beta), np.sin(beta), pcr,
        cmap="plasma", clim=(lo, max(hi, lo + 1e-12)), angles="xy", scale_units="xy",
        scale=1.0 / length, pivot="middle", width=0.004, headwidth=1.0, headlength=0.0,
        headaxislength=0.0,
    )  # fmt: skip
    bar = fig.colorbar(lines, ax=ax, shrink=0.8, pad=0.02)
    bar.set_label("least PCR at the sample (1/mm)")
    height = fig.colorbar(ground, ax=ax, shrink=0.6, pad=0.08, location="bottom")
    height.set_label("surface height Z (mm)")
    if shadow is not None and np.any(shadow):
        S = np.asarray(shadow, dtype=float).reshape(nu, nv)
        ax.contour(X, Y, S, levels=[0.5], colors="black", linewidths=1.1, linestyles="--")
    top_view(
        ax, title, f"smoothest cutting direction at {idx.size} samples; least PCR "
        f"{lo:.4f} to {hi:.4f} 1/mm",
    )  # fmt: skip
    _legend(
        fig,
        "Top view, X and Y in mm (part frame), the surface's height in grey. Each stroke "
        "is centred on a sample and lies along the feed direction β of least PCR in its "
        "S-map (the direction the initial path follows there); its colour is that least "
        "PCR. "
        + PCR_WORDS
        + " Dashed outline: the obstacles' shadow, where an obstacle stands above the "
        "surface.",
        140,
    )
    facts = {"strokes": int(idx.size), "pcr_per_mm": [round(lo, 9), round(hi, 9)]}
    _save(plt, fig, path, facts)
    return facts
