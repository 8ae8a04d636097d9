"""Pictures of A-maps."""

from __future__ import annotations

import numpy as np

COLOURS = {
    "feasible": "#ffffff",
    "ML": "#7f7f7f",
    "LG": "#d62728",
    "RG": "#ff7f0e",
    "GC": "#1f77b4",
}


def plot_point(info: dict, detail: dict, path) -> None:
    """Draw one A-map in the (θ, λ) plane like the paper's Fig. 1b / 8b (PNG).

    Each constraint's rejected postures are shaded in its own colour
    (overlaps show the priority ML, LG, RG, GC); the feasible set is white,
    with its λ_min / λ_max drawn as lines.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from sculptcam.fileio import write_bytes

    theta = np.asarray(detail["theta_deg"])
    lam = np.asarray(detail["lambda_deg"])
    reason = np.asarray(detail["reason"])
    dt = 360.0 / theta.size
    dl = lam[1] - lam[0] if lam.size > 1 else 1.0
    t_edges = np.concatenate([theta - dt / 2, [theta[-1] + dt / 2]])
    l_edges = np.concatenate([lam - dl / 2, [lam[-1] + dl / 2]])
    cmap = ListedColormap([COLOURS[k] for k in ("feasible", "ML", "LG", "RG", "GC")])
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=120, layout="constrained")
    ax.pcolormesh(t_edges, l_edges, reason.T, cmap=cmap, vmin=-0.5, vmax=4.5, shading="flat")
    lmin = np.array([np.nan if x is None else x for x in info["lambda_min_deg"]], float)
    lmax = np.array([np.nan if x is None else x for x in info["lambda_max_deg"]], float)
    ax.plot(theta, lmin, "k-", lw=1.2, label="λ_min")
    ax.plot(theta, lmax, "k--", lw=1.2, label="λ_max")
    handles = [Patch(facecolor=COLOURS[k], edgecolor="k", label=k) for k in COLOURS]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_xlim(t_edges[0], t_edges[-1])
    ax.set_ylim(l_edges[0], l_edges[-1])
    ax.set_xlabel("θ (degrees, from X_L about Z_L)")
    ax.set_ylabel("λ (degrees, tilt from the normal)")
    ax.set_title(f"A-map at u = {info['u']:.3f}, v = {info['v']:.3f}")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    write_bytes(path, buffer.getvalue())
