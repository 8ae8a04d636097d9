"""Pictures of a verified run (PNG, matplotlib, readable without explanation).

Every function takes plain arrays and a file path, draws one figure with a
legend in words and writes it atomically (no timestamp in the PNG; the numbers
the picture shows, as JSON, in its ``sculptcam`` text chunk). Names used by
``sculptcam run``:

* ``remaining.png`` — remaining height over the surface seen from +Z: a
  diverging colour scale centred on 0 (blue below, red above) up to the
  report's max scallop (coarse and refined blades), gouges deeper than the
  tolerance in magenta, the scallop tolerance h drawn as a black contour and
  marked on the colour bar, the highest blade starred;
* ``paths.png`` — the passes over the surface (top view and 3-D) with the tool
  axis every k CC points (also ``sculptcam paths --plot``);
* ``angles.png`` — A and C along the program, with the A limits.

The A-map and S-map pictures of the whole surface are drawn by
`sculptcam.amap.plots.tilt_map` and `sculptcam.toolpath.plots.smap_field`.
"""

from __future__ import annotations

import numpy as np

from sculptcam.figures import figure as _figure
from sculptcam.figures import legend as _legend
from sculptcam.figures import save_png as _save
from sculptcam.figures import top_view


def _pooled(x, y, z, grid, limit: int = 400):
    """The grid reduced to at most ``limit`` cells a side for drawing.

    Blocks of k × k blades become one cell at their mean position whose value
    is the block's extreme (the larger of max and -min), so a narrow scallop
    ridge or gouge stays visible.
    """
    nu, nv = grid
    k = max(1, -(-max(nu, nv) // limit))
    x, y, z = (np.asarray(a, dtype=float).reshape(nu, nv) for a in (x, y, z))
    if k == 1:
        return x, y, z
    mu, mv = -(-nu // k) * k, -(-nv // k) * k

    def pad(a):
        return np.pad(a, ((0, mu - nu), (0, mv - nv)), mode="edge")

    def blocks(a):
        return pad(a).reshape(mu // k, k, mv // k, k)

    hi = blocks(z).max(axis=(1, 3))
    lo = blocks(z).min(axis=(1, 3))
    return (
        blocks(x).mean(axis=(1, 3)),
        blocks(y).mean(axis=(1, 3)),
        np.where(hi >= -lo, hi, lo),
    )


def remaining_extremes(remaining, fine_remaining=None) -> dict:
    """The report's extremes of the remaining height over the coarse and the refined
    blades: ``max_mm`` (≥ 0, the report's max scallop) and ``gouge_mm`` (≥ 0, its max
    gouge), each rounded to 6 decimals as the report rounds them."""
    coarse = np.asarray(remaining, dtype=float).ravel()
    fine = np.zeros(0) if fine_remaining is None else np.asarray(fine_remaining, float).ravel()
    every = np.concatenate([coarse, fine])
    return {
        "max_mm": round(max(0.0, float(every.max())), 6),
        "gouge_mm": round(max(0.0, float(-every.min())), 6),
    }


def remaining_map(
    path,
    points,
    remaining,
    grid,
    *,
    h: float,
    gouge_tol: float,
    fine_points=None,
    fine_remaining=None,
    title: str = "",
) -> dict:
    """Remaining height over the surface (top view, part X–Y).

    The colour scale runs from the deepest gouge (at least 4 × ``gouge_tol``
    deep) to the highest remaining height, and the title states that height:
    both over the coarse blades and the refined ones around the local extremes
    (``fine_points``, ``fine_remaining``), so they are the report's
    ``max_scallop_mm`` (`remaining_extremes`). The highest blade is starred.

    Parameters
    ----------
    points : (nu * nv, 3) float, mm, blade points (u-major grid)
    remaining : (nu * nv,) float, mm
    grid : (nu, nv)
    h : float, mm, scallop tolerance; gouge_tol : float, mm
    fine_points : (f, 3) float or None; fine_remaining : (f,) float or None

    Returns
    -------
    dict, the numbers the picture shows (also in its ``sculptcam`` PNG text):
    ``max`` (the title's max, formatted as the report formats it), ``colour_mm``
    [low, high] of the colour scale, ``max_mm``, ``gouge_mm``, ``gouge_blades``,
    ``max_at`` [x, y, z] of the highest blade
    """
    from matplotlib.colors import TwoSlopeNorm

    points = np.asarray(points, dtype=float)
    full = np.asarray(remaining, dtype=float).ravel()
    fine_p = np.zeros((0, 3)) if fine_points is None else np.asarray(fine_points, float)
    fine_h = np.zeros(0) if fine_remaining is None else np.asarray(fine_remaining, float)
    ext = remaining_extremes(full, fine_h)
    top, deep = ext["max_mm"], ext["gouge_mm"]
    if fine_h.size and fine_h.max() > full.max():  # where the report finds its max
        at = fine_p[int(np.argmax(fine_h))]
    else:
        at = points[int(np.argmax(full))]
    plt, fig = _figure(figsize=(8.6, 7.6))
    fig.subplots_adjust(left=0.1, right=0.95, top=0.9, bottom=0.2)
    ax = fig.add_subplot(1, 1, 1)
    x, y, z = _pooled(points[:, 0], points[:, 1], full, grid)
    lo = -max(4.0 * gouge_tol, deep)
    hi = top if top > 0.0 else h
    norm = TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi)
    mesh = ax.pcolormesh(x, y, z, cmap="RdBu_r", norm=norm, shading="gouraud")
    gouge = z < -gouge_tol
    if gouge.any():
        ax.scatter(x[gouge], y[gouge], s=3, c="magenta", marker="s", linewidths=0)
    if z.max() > h:
        ax.contour(x, y, z, levels=[h], colors="black", linewidths=0.6)
    ax.plot([at[0]], [at[1]], marker="*", ms=13, mfc="yellow", mec="black", ls="none")
    bar = fig.colorbar(mesh, ax=ax, extend="min", shrink=0.85)
    bar.set_label("remaining height (mm): + material left, − gouge")
    if h <= hi:
        bar.ax.axhline(h, color="black", linewidth=1.5)
        bar.ax.text(
            -0.3, h, f"h = {h:g}", transform=bar.ax.get_yaxis_transform(), va="center",
            ha="right", fontsize=8,
        )  # fmt: skip
    n_gouge = int(np.count_nonzero(full < -gouge_tol) + np.count_nonzero(fine_h < -gouge_tol))
    shown = f"{top:.4f}"
    top_view(
        ax, title, f"max {shown} mm (h = {h:g} mm) at X {at[0]:.1f}, Y {at[1]:.1f}; "
        f"max gouge {deep:.4f} mm; {n_gouge} blades gouged > {gouge_tol:g} mm",
    )  # fmt: skip
    _legend(
        fig,
        "Top view, X and Y in mm (part frame). Remaining height: how far the simulated cut "
        "surface stands above the design surface, along its normal, at each blade of the "
        "verification (mm; red: material left, the scallop; blue: cut below the surface, "
        "a gouge). The colour scale and the max in the title include the refined blades "
        "around the highest and lowest spots, as the report's max scallop does; the star "
        "marks the highest blade. Black line: remaining height h (drawn where it is "
        f"exceeded); magenta: gouges deeper than {gouge_tol:g} mm.",
        120,
    )
    facts = {
        "max": shown,
        "max_mm": top,
        "gouge_mm": deep,
        "colour_mm": [round(lo, 6), round(hi, 6)],
        "gouge_blades": n_gouge,
        "max_at": [round(float(c), 4) for c in at],
    }
    _save(plt, fig, path, facts)
    return facts


def paths_picture(
    path,
    cc,
    axes,
    offsets,
    *,
    surface=None,
    initial_pass: int = -1,
    needle: float = 6.0,
    every: int | None = None,
    title: str = "",
) -> dict:
    """The passes over the surface, top view and 3-D, with the tool axis every
    ``every`` CC points (``sculptcam run``'s and ``sculptcam paths --plot``'s).

    Parameters
    ----------
    cc, axes : (n, 3) float, CC points (mm) and unit tool axes, part frame
    offsets : (passes + 1,) int, where each pass starts
    surface : (nu, nv, 3) float or None, a grid of the surface drawn under the passes
    initial_pass : int, the initial path's index (drawn black), −1 for none
    needle : float, mm, the drawn length of a tool axis
    every : int, a tool axis every ``every`` CC points (default: about 400 in all)

    Returns
    -------
    dict: ``passes``, ``every``, ``needles`` (tool axes drawn)
    """
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    cc = np.asarray(cc, dtype=float)
    axes = np.asarray(axes, dtype=float)
    offsets = np.asarray(offsets, dtype=int)
    n = int(offsets[-1])
    every = every or max(1, n // 400)
    plt, fig = _figure(figsize=(14.0, 7.4))
    fig.subplots_adjust(left=0.05, right=0.98, top=0.9, bottom=0.17, wspace=0.12)
    top = fig.add_subplot(1, 2, 1)
    iso = fig.add_subplot(1, 2, 2, projection="3d")
    if surface is not None:
        S = np.asarray(surface, dtype=float)
        ground = top.contourf(S[..., 0], S[..., 1], S[..., 2], levels=16, cmap="Greys", alpha=0.4)
        bar = fig.colorbar(ground, ax=top, shrink=0.75, pad=0.02)
        bar.set_label("surface height Z (mm)")
        step = max(1, max(S.shape[:2]) // 40)
        T = S[::step, ::step]
        iso.plot_surface(
            T[..., 0], T[..., 1], T[..., 2], color="0.85", alpha=0.3, linewidth=0, shade=False
        )
    lines = [cc[int(offsets[k]) : int(offsets[k + 1])] for k in range(len(offsets) - 1)]
    plain = [p for k, p in enumerate(lines) if k != initial_pass]
    top.add_collection(LineCollection([p[:, :2] for p in plain], colors="tab:blue", lw=0.6))
    iso.add_collection3d(Line3DCollection(plain, colors="tab:blue", lw=0.5))
    if 0 <= initial_pass < len(lines):
        p = lines[initial_pass]
        top.plot(p[:, 0], p[:, 1], color="black", lw=2.0)
        iso.plot(p[:, 0], p[:, 1], p[:, 2], color="black", lw=1.8)
    idx = np.arange(0, n, every)
    tip = cc[idx] + needle * axes[idx]
    seg = np.stack([cc[idx], tip], axis=1)
    top.add_collection(LineCollection(seg[:, :, :2], colors="tab:red", lw=0.6))
    top.plot(cc[idx, 0], cc[idx, 1], ".", color="tab:red", ms=1.5)
    iso.add_collection3d(Line3DCollection(seg, colors="tab:red", lw=0.5))
    box = np.vstack([cc, tip] + ([] if surface is None else [S.reshape(-1, 3)]))
    lo, hi = box.min(axis=0), box.max(axis=0)
    pad = 0.03 * float((hi - lo)[:2].max() or 1.0)
    top.set_xlim(lo[0] - pad, hi[0] + pad)
    top.set_ylim(lo[1] - pad, hi[1] + pad)
    top.set_aspect("equal")
    top.set_xlabel("X (mm, part frame)")
    top.set_ylabel("Y (mm, part frame)")
    top.set_title("top view", fontsize=9)
    iso.set_xlim(lo[0], hi[0])
    iso.set_ylim(lo[1], hi[1])
    iso.set_zlim(lo[2], hi[2])
    span = hi - lo
    # true proportions, but never flatter than a quarter of the widest side
    iso.set_box_aspect(np.maximum(span, 0.25 * span.max() + 1e-9))
    iso.set_xlabel("X (mm)")
    iso.set_ylabel("Y (mm)")
    iso.set_zlabel("Z (mm)")
    iso.set_title("3-D view", fontsize=9)
    fig.suptitle(
        (title + ": " if title else "") + f"{len(lines)} passes, tool axis every {every} CC points",
        fontsize=11,
    )
    _legend(
        fig,
        "Blue: the passes (contact points, part frame, mm), each cut from its first point "
        "to its last"
        + ("; black: the initial path" if 0 <= initial_pass < len(lines) else "")
        + f". Red: the tool axis every {every} CC points, from the contact toward the "
        f"spindle, {needle:.1f} mm long; seen from above it shows which way and how far "
        "the tool leans (a dot alone: the tool stands vertical). Grey: the surface's "
        "height Z.",
        170,
    )
    facts = {"passes": len(lines), "every": int(every), "needles": int(idx.size)}
    _save(plt, fig, path, facts)
    return facts


def angles_picture(path, a_deg, c_deg, feed, *, a_limits=None, title=""):
    """A and C along the program (block index), cutting moves dark, others light.

    Parameters
    ----------
    a_deg, c_deg : (b,) float, program angles per block (NaN where unknown)
    feed : (b,) bool, feed (G1) blocks
    a_limits : (lo, hi) degrees, drawn as dashed lines
    """
    plt, fig = _figure(figsize=(9.0, 5.5))
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax1)
    i = np.arange(len(a_deg))
    feed = np.asarray(feed, dtype=bool)
    for ax, v, name in ((ax1, a_deg, "A"), (ax2, c_deg, "C")):
        ax.plot(i, v, color="0.75", linewidth=0.8, label="all blocks")
        ax.plot(
            i[feed], np.asarray(v)[feed], ".", color="tab:blue", markersize=1.5, label="cutting"
        )
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(True, linewidth=0.3)
    if a_limits is not None:
        for lim in a_limits:
            ax1.axhline(lim, color="tab:red", linestyle="--", linewidth=0.8)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.set_xlabel("program block")
    ax1.set_title(
        (title + "\n" if title else "")
        + "rotary axes along the program"
        + (" (red dashed: A limits)" if a_limits is not None else ""),
        fontsize=9,
    )
    return _save(plt, fig, path)
