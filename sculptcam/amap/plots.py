"""Pictures of A-maps: one point's map in the (θ, λ) plane, and the tilt map of the
whole surface.

matplotlib with the Agg backend; PNG bytes are written atomically with no
timestamp, and with the numbers a picture shows (its colour range, its counts)
as JSON in the PNG's ``sculptcam`` text chunk, so a reader (or a test) can
check them against the data. Every picture carries a legend in words. Lengths
are millimetres in the part frame, angles degrees.
"""

from __future__ import annotations

import numpy as np

from sculptcam.figures import legend as _legend
from sculptcam.figures import pyplot as _pyplot
from sculptcam.figures import save_png as _save

COLOURS = {
    "feasible": "#ffffff",
    "ML": "#7f7f7f",
    "LG": "#d62728",
    "RG": "#ff7f0e",
    "GC": "#1f77b4",
}

#: what each bound name of an A-map means, in words
CONSTRAINT_WORDS = {
    "ML": "machine limits (the tilt allowed from the normal, the reachable A tilt, "
    "and X, Y, Z, A, C travel in the job's setup)",
    "LG": "local gouging (the cutter's curvature against the surface's at the contact)",
    "RG": "rear gouging (the cutting part against the part near the contact)",
    "GC": "global collision (flank, holder and spindle against the whole part and every obstacle)",
}

#: a sample whose feasible share of (θ, λ) cells is below this is marked narrow
NARROW_SHARE = 0.10

#: colours of the bound that sets λ_min (tilt map, right panel)
BOUND_COLOURS = {
    "none": "#f2f2f2",
    "ML": COLOURS["ML"],
    "LG": COLOURS["LG"],
    "RG": COLOURS["RG"],
    "GC": COLOURS["GC"],
    "max_tilt": "#9467bd",
}


def constraint_legend() -> str:
    """The bound names of an A-map in words, one sentence."""
    return "; ".join(f"{k}: {v}" for k, v in CONSTRAINT_WORDS.items()) + "."


def plot_point(info: dict, detail: dict, path) -> None:
    """Draw one A-map in the (θ, λ) plane like the paper's Fig. 1b / 8b (PNG).

    Each constraint's rejected postures are shaded in its own colour
    (overlaps show the priority ML, LG, RG, GC); the feasible set is white,
    with its λ_min / λ_max drawn as lines. The point is named by its
    normalised parameters and its position in mm.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = _pyplot()
    theta = np.asarray(detail["theta_deg"])
    lam = np.asarray(detail["lambda_deg"])
    reason = np.asarray(detail["reason"])
    dt = 360.0 / theta.size
    dl = lam[1] - lam[0] if lam.size > 1 else 1.0
    t_edges = np.concatenate([theta - dt / 2, [theta[-1] + dt / 2]])
    l_edges = np.concatenate([lam - dl / 2, [lam[-1] + dl / 2]])
    cmap = ListedColormap([COLOURS[k] for k in ("feasible", "ML", "LG", "RG", "GC")])
    fig = plt.figure(figsize=(9.5, 5.6))
    fig.subplots_adjust(left=0.08, right=0.8, top=0.9, bottom=0.27)
    ax = fig.add_subplot(1, 1, 1)
    ax.pcolormesh(t_edges, l_edges, reason.T, cmap=cmap, vmin=-0.5, vmax=4.5, shading="flat")
    lmin = np.array([np.nan if x is None else x for x in info["lambda_min_deg"]], float)
    lmax = np.array([np.nan if x is None else x for x in info["lambda_max_deg"]], float)
    ax.plot(theta, lmin, "k-", lw=1.2, label="λ_min")
    ax.plot(theta, lmax, "k--", lw=1.2, label="λ_max")
    handles = [
        Patch(facecolor=COLOURS[k], edgecolor="k", label=k if k != "feasible" else "free")
        for k in COLOURS
    ]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_xlim(t_edges[0], t_edges[-1])
    ax.set_ylim(l_edges[0], l_edges[-1])
    ax.set_xlabel("θ (degrees, azimuth of the tilt from X_L about the normal)")
    ax.set_ylabel("λ (degrees, tilt from the normal)")
    x, y, z = info["point"]
    ax.set_title(
        f"A-map at u, v = {info['u']:.3f}, {info['v']:.3f} (normalised 0–1), "
        f"point X {x:.2f}, Y {y:.2f}, Z {z:.2f} mm",
        fontsize=9,
    )
    _legend(
        fig,
        "Each cell is a tool posture touching the point: tilt λ from the surface normal "
        "toward azimuth θ. White: free of every constraint. A rejected cell has the "
        "colour of the first constraint that rejects it, in the order "
        + constraint_legend()
        + "\nSolid line: λ_min, the smallest free tilt at each θ; dashed: λ_max, the top "
        "of the free run above it.",
        width=130,
    )
    _save(plt, fig, path)


def tilt_summary(lambda_min_deg, bound_min, feasible):
    """Per sample: the smallest free tilt over all θ, what bounds it, its free share.

    Parameters
    ----------
    lambda_min_deg : (m, k) float, degrees, NaN for an empty bin
    bound_min : (m, k) int, codes into the A-map's bound names
    feasible : (m, k, n) bool

    Returns
    -------
    dict of arrays: ``lambda_min`` (m,) degrees, NaN where no posture is free;
    ``bound`` (m,) int, the code of ``bound_min`` at the θ bin of that λ_min
    (its first bin of smallest λ_min; bin 0's, the constraint that rejects most
    of its cells, where none is free); ``free_share`` (m,) float, the share of the
    (θ, λ) cells that are free
    """
    lam = np.asarray(lambda_min_deg, dtype=float)
    codes = np.asarray(bound_min)
    free = np.isfinite(lam)
    any_free = free.any(axis=1)
    best = np.argmin(np.where(free, lam, np.inf), axis=1)
    rows = np.arange(lam.shape[0])
    lowest = np.where(any_free, lam[rows, np.where(any_free, best, 0)], np.nan)
    bound = codes[rows, best].astype(int)
    cells = np.asarray(feasible, dtype=bool)
    share = cells.reshape(cells.shape[0], -1).mean(axis=1)
    return {"lambda_min": lowest, "bound": bound, "free_share": share}


def obstacle_shadow(points, triangles) -> np.ndarray:
    """(m,) bool: the samples with an obstacle above them (+Z, the part frame).

    A sample is shadowed when some obstacle triangle's projection on the X–Y
    plane covers the sample's (x, y) and the triangle's height there is above
    the sample's z.

    Parameters
    ----------
    points : (m, 3) float, mm, the sample points
    triangles : (t, 3, 3) float, mm, obstacle triangles (vertices)
    """
    points = np.asarray(points, dtype=float)
    tri = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
    out = np.zeros(points.shape[0], dtype=bool)
    if tri.shape[0] == 0 or points.shape[0] == 0:
        return out
    lo, hi = points.min(axis=0), points.max(axis=0)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    keep = np.all(tlo[:, :2] <= hi[:2], axis=1) & np.all(thi[:, :2] >= lo[:2], axis=1)
    keep &= thi[:, 2] > lo[2]
    tri, tlo, thi = tri[keep], tlo[keep], thi[keep]
    # the samples binned on a regular X-Y grid, so each triangle meets few of them
    bins = max(1, int(np.sqrt(points.shape[0] / 4.0)))
    size = np.maximum((hi[:2] - lo[:2]) / bins, 1e-9)
    cell = np.minimum(((points[:, :2] - lo[:2]) / size).astype(int), bins - 1)
    flat = cell[:, 0] * bins + cell[:, 1]
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(bins * bins + 1))
    for t, a, b in zip(tri, tlo, thi, strict=True):
        i0, j0 = np.clip(((a[:2] - lo[:2]) / size).astype(int), 0, bins - 1)
        i1, j1 = np.clip(((b[:2] - lo[:2]) / size).astype(int), 0, bins - 1)
        idx = np.concatenate(
            [order[starts[i * bins + j0] : starts[i * bins + j1 + 1]] for i in range(i0, i1 + 1)]
        )
        if idx.size == 0:
            continue
        p = points[idx]
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = t
        det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
        if abs(det) < 1e-12:  # seen edge-on from above: covers no area
            continue
        w0 = ((y1 - y2) * (p[:, 0] - x2) + (x2 - x1) * (p[:, 1] - y2)) / det
        w1 = ((y2 - y0) * (p[:, 0] - x2) + (x0 - x2) * (p[:, 1] - y2)) / det
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        above = w0 * z0 + w1 * z1 + w2 * z2 > p[:, 2]
        out[idx[inside & above]] = True
    return out


def _corners(a: np.ndarray) -> np.ndarray:
    """The (nu + 1, nv + 1) cell corners of a (nu, nv) grid of cell centres: the
    centres extended by one row and column on each side (linearly), then averaged
    in 2 × 2 blocks."""
    a = np.asarray(a, dtype=float)
    if a.shape[0] > 1:
        a = np.concatenate([2 * a[:1] - a[1:2], a, 2 * a[-1:] - a[-2:-1]], axis=0)
    else:
        a = np.concatenate([a, a, a], axis=0)
    if a.shape[1] > 1:
        a = np.concatenate([2 * a[:, :1] - a[:, 1:2], a, 2 * a[:, -1:] - a[:, -2:-1]], axis=1)
    else:
        a = np.concatenate([a, a, a], axis=1)
    return 0.25 * (a[:-1, :-1] + a[1:, :-1] + a[:-1, 1:] + a[1:, 1:])


def tilt_map(
    path,
    points,
    shape,
    lambda_min_deg,
    bound_min,
    feasible,
    bound_names,
    *,
    shadow=None,
    title: str = "",
) -> dict:
    """The whole surface's tilt map (PNG, top view in the part's X–Y, mm).

    Left: the smallest free tilt λ_min over all θ at every sample (colour,
    degrees); inaccessible samples (no free posture) in magenta, narrow ones
    (less than `NARROW_SHARE` of their (θ, λ) cells free) dotted, the obstacles'
    shadow (``shadow``, `obstacle_shadow`) outlined. Right: the constraint that
    rejects the tilts just below that λ_min, at its θ.

    Parameters
    ----------
    points : (m, 3) float, mm, sample points, u-major over ``shape`` = (nu, nv)
    lambda_min_deg, bound_min : (m, k); feasible : (m, k, n) bool
    bound_names : sequence of str, the names of the bound codes
    shadow : (m,) bool or None

    Returns
    -------
    dict, the numbers the picture shows (also in its ``sculptcam`` PNG text):
    ``lambda_min_deg`` [low, high] of its colour scale (the accessible samples'
    smallest and largest λ_min), ``inaccessible``, ``narrow`` and ``shadowed``
    sample counts, ``bounds`` {name: samples}
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = _pyplot()
    nu, nv = (int(s) for s in shape)
    pts = np.asarray(points, dtype=float)
    summary = tilt_summary(lambda_min_deg, bound_min, feasible)
    lam = summary["lambda_min"]
    empty = ~np.isfinite(lam)
    narrow = ~empty & (summary["free_share"] < NARROW_SHARE)
    lo = float(np.nanmin(lam)) if (~empty).any() else 0.0
    hi = float(np.nanmax(lam)) if (~empty).any() else 0.0
    X, Y = pts[:, 0].reshape(nu, nv), pts[:, 1].reshape(nu, nv)
    fig = plt.figure(figsize=(13.0, 6.6))
    fig.subplots_adjust(left=0.05, right=0.89, top=0.88, bottom=0.25, wspace=0.22)
    left = fig.add_subplot(1, 2, 1)
    right = fig.add_subplot(1, 2, 2, sharex=left, sharey=left)
    XC, YC = _corners(X), _corners(Y)
    mesh = left.pcolormesh(
        XC, YC, lam.reshape(nu, nv), cmap="viridis", vmin=lo, vmax=max(hi, lo + 1e-9),
        shading="flat",
    )  # fmt: skip
    bar = fig.colorbar(mesh, ax=left, shrink=0.9)
    bar.set_label("λ_min: smallest free tilt from the normal (degrees)")
    if empty.any():
        left.scatter(X.ravel()[empty], Y.ravel()[empty], s=6, c="magenta", marker="s", lw=0)
    if narrow.any():
        left.scatter(X.ravel()[narrow], Y.ravel()[narrow], s=2, c="black", marker=".", lw=0)
    names = list(bound_names)
    shown = [n for n in BOUND_COLOURS if n in names]
    code_to_slot = np.full(len(names), 0)
    for slot, n in enumerate(shown):
        code_to_slot[names.index(n)] = slot
    slots = code_to_slot[summary["bound"]].astype(float)
    right.pcolormesh(
        XC, YC, slots.reshape(nu, nv), cmap=ListedColormap([BOUND_COLOURS[n] for n in shown]),
        vmin=-0.5, vmax=len(shown) - 0.5, shading="flat",
    )  # fmt: skip
    counts = {n: int(np.count_nonzero(summary["bound"] == names.index(n))) for n in shown}
    right.legend(
        handles=[
            Patch(facecolor=BOUND_COLOURS[n], edgecolor="k", label=f"{n} ({counts[n]})")
            for n in shown
        ],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="samples",
        title_fontsize=8,
    )
    n_shadow = 0
    if shadow is not None and np.any(shadow):
        n_shadow = int(np.count_nonzero(shadow))
        S = np.asarray(shadow, dtype=float).reshape(nu, nv)
        for ax in (left, right):
            ax.contour(X, Y, S, levels=[0.5], colors="white", linewidths=2.6)
            ax.contour(X, Y, S, levels=[0.5], colors="black", linewidths=1.1, linestyles="--")
    for ax in (left, right):
        ax.set_aspect("equal")
        ax.set_xlabel("X (mm, part frame)")
    left.set_ylabel("Y (mm, part frame)")
    left.set_title(
        f"smallest free tilt λ_min, {lo:.1f}° to {hi:.1f}°; "
        f"{int(empty.sum())} inaccessible, {int(narrow.sum())} narrow",
        fontsize=9,
    )
    right.set_title("what stops a smaller tilt (at the θ of λ_min)", fontsize=9)
    fig.suptitle(title or "A-map over the surface", fontsize=11)
    words = (
        "Top view of the surface, X and Y in mm (part frame). λ_min is the smallest tilt of "
        "the tool axis from the surface normal, over every azimuth θ, at which the tool "
        "touching the sample interferes with nothing; 0° means the tool may stand on the "
        "normal. Magenta squares: inaccessible samples (no free posture at all); black dots: "
        f"narrow samples (less than {100 * NARROW_SHARE:g} % of their (θ, λ) postures free). "
        "Dashed outline: the obstacles' shadow, where an obstacle stands above the surface"
        + (f" ({n_shadow} samples)" if n_shadow else " (none)" if shadow is not None else "")
        + ". Right: the constraint that rejects the tilts just below λ_min in its θ bin "
        "(none: λ_min is 0°). " + constraint_legend()
    )
    _legend(fig, words, width=190)
    facts = {
        "lambda_min_deg": [round(lo, 6), round(hi, 6)],
        "inaccessible": int(empty.sum()),
        "narrow": int(narrow.sum()),
        "shadowed": n_shadow,
        "bounds": counts,
    }
    _save(plt, fig, path, facts)
    return facts
