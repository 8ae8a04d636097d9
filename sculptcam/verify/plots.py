"""Pictures of a verified run (PNG, matplotlib, readable without explanation).

Every function takes plain arrays and a file path, draws one figure and writes
it atomically (no timestamp in the PNG). Names used by ``sculptcam run``:

* ``remaining.png`` — remaining height over the surface seen from +Z: a
  diverging colour scale centred on 0 (blue below, red above), gouges deeper
  than the tolerance in magenta, the scallop tolerance h drawn as a black
  contour and marked on the colour bar;
* ``paths.png`` — the passes (CC points) with tool-axis needles;
* ``amap.png`` / ``smap.png`` — the A-map (feasible postures over θ, λ) and the
  S-map (PCR over the feed direction β) at a representative point;
* ``angles.png`` — A and C along the program, with the A limits.
"""

from __future__ import annotations

import io

import numpy as np

from sculptcam.fileio import write_bytes


def _figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.figure(*args, **kwargs)


def _save(plt, fig, path):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return write_bytes(path, buf.getvalue())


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


def remaining_map(path, points, remaining, grid, *, h: float, gouge_tol: float, title: str = ""):
    """Remaining height over the surface (top view, part X–Y).

    Parameters
    ----------
    points : (nu * nv, 3) float, mm, blade points (u-major grid)
    remaining : (nu * nv,) float, mm
    grid : (nu, nv)
    h : float, mm, scallop tolerance; gouge_tol : float, mm
    """
    from matplotlib.colors import TwoSlopeNorm

    plt, fig = _figure(figsize=(8.0, 6.4))
    ax = fig.add_subplot(1, 1, 1)
    x, y, z = _pooled(points[:, 0], points[:, 1], remaining, grid)
    lo = -max(4.0 * gouge_tol, float(-z.min()) if z.min() < 0 else 0.0)
    hi = max(1.5 * h, min(float(z.max()), 3.0 * h))
    norm = TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi)
    mesh = ax.pcolormesh(x, y, z, cmap="RdBu_r", norm=norm, shading="gouraud")
    gouge = z < -gouge_tol
    if gouge.any():
        ax.scatter(x[gouge], y[gouge], s=3, c="magenta", marker="s", linewidths=0)
    if z.max() > h:
        ax.contour(x, y, z, levels=[h], colors="black", linewidths=0.6)
    bar = fig.colorbar(mesh, ax=ax, extend="both", shrink=0.85)
    bar.set_label("remaining height (mm): + material left, − gouge")
    bar.ax.axhline(h, color="black", linewidth=1.5)
    bar.ax.text(
        -0.3,
        h,
        f"h = {h:g}",
        transform=bar.ax.get_yaxis_transform(),
        va="center",
        ha="right",
        fontsize=8,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    full = np.asarray(remaining, dtype=float)
    n_gouge = int(np.count_nonzero(full < -gouge_tol))
    ax.set_title(
        (title + "\n" if title else "")
        + f"max {full.max():.3f} mm, min {full.min():.4f} mm; black line: h; "
        + f"magenta: gouge > {gouge_tol:g} mm ({n_gouge} blades)",
        fontsize=9,
    )
    return _save(plt, fig, path)


def paths_picture(
    path, cc, axes, offsets, *, needle: float = 6.0, every: int | None = None, title=""
):
    """Passes (CC points, part frame) in 3D with tool-axis needles.

    Parameters
    ----------
    cc, axes : (n, 3) float; offsets : (passes + 1,) int
    needle : float, mm, needle length; every : int, a needle every ``every`` points
    """
    plt, fig = _figure(figsize=(8.5, 6.5))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    n = int(offsets[-1])
    every = every or max(1, n // 400)
    for k in range(len(offsets) - 1):
        a, b = int(offsets[k]), int(offsets[k + 1])
        ax.plot(cc[a:b, 0], cc[a:b, 1], cc[a:b, 2], color="tab:blue", linewidth=0.6)
    idx = np.arange(0, n, every)
    tip = cc[idx] + needle * axes[idx]
    for p, q in zip(cc[idx], tip, strict=True):
        ax.plot([p[0], q[0]], [p[1], q[1]], [p[2], q[2]], color="tab:red", linewidth=0.5)
    span = np.ptp(np.vstack([cc, tip]), axis=0)
    # true proportions, but never flatter than a quarter of the widest side
    ax.set_box_aspect(np.maximum(span, 0.25 * span.max() + 1e-9))
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_zlabel("Z (mm)")
    ax.set_title(
        (title + "\n" if title else "")
        + f"{len(offsets) - 1} passes (blue), tool axis every {every} CC points (red)",
        fontsize=9,
    )
    return _save(plt, fig, path)


def amap_picture(path, theta_deg, lambda_deg, feasible, *, where: str = ""):
    """One point's A-map: feasible (θ, λ) cells on a polar plot (θ angle, λ radius).

    Parameters
    ----------
    theta_deg : (k,) float; lambda_deg : (n,) float; feasible : (k, n) bool
    """
    from matplotlib.colors import ListedColormap

    plt, fig = _figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="polar")
    th = np.radians(np.asarray(theta_deg, dtype=float))
    k = th.size
    dth = 2 * np.pi / k
    edges_t = np.append(th - dth / 2, th[-1] + dth / 2)
    lam = np.asarray(lambda_deg, dtype=float)
    dl = lam[1] - lam[0] if lam.size > 1 else 1.0
    edges_l = np.append(lam - dl / 2, lam[-1] + dl / 2).clip(min=0)
    T, L = np.meshgrid(edges_t, edges_l, indexing="ij")
    cmap = ListedColormap(["#d9d9d9", "#2ca02c"])
    ax.pcolormesh(T, L, np.asarray(feasible, dtype=float), cmap=cmap, vmin=0, vmax=1)
    ax.set_rlabel_position(135)
    ax.set_title(
        f"A-map {where}\ngreen: feasible posture (θ around the normal, λ tilt in degrees)",
        fontsize=9,
    )
    return _save(plt, fig, path)


def smap_picture(path, beta, pcr, *, where: str = "", best: float | None = None):
    """One point's S-map: PCR (1/mm) over the feed direction β (polar, radius PCR)."""
    plt, fig = _figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="polar")
    b = np.append(beta, beta[:1] + 2 * np.pi)
    p = np.append(pcr, pcr[:1])
    ax.plot(b, p, color="tab:purple")
    ax.fill(b, p, color="tab:purple", alpha=0.2)
    top = max(1.1 * float(np.max(pcr)), 1e-6)
    ax.set_rlim(0.0, top)
    if best is not None:
        ax.plot([best, best], [0, top], color="black", linewidth=1.2)
    ax.set_title(
        f"S-map {where}\nposture change rate (1/mm) along feed direction β"
        + ("; black: smoothest β" if best is not None else ""),
        fontsize=9,
    )
    return _save(plt, fig, path)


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
