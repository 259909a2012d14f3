"""Draws the default template (docs/default_template.png): front, side and left-hand views.

    python docs/make_template_figure.py   (needs matplotlib)
"""
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from romo.bodies import default_template  # noqa: E402


def draw(ax, t, axes, title, names=True, zoom=None):
    J = t.skeleton.rest_joints()
    M = t.layout.rest_positions
    a, b = axes
    for k, p in enumerate(t.skeleton.parents):
        if p >= 0:
            ax.plot(J[[p, k], a], J[[p, k], b], color="0.6", lw=1.5, zorder=1)
    ax.scatter(J[:, a], J[:, b], s=8, color="0.3", zorder=2)
    colors = np.array(["tab:blue", "tab:orange", "tab:green"])[t.layout.parts]
    ax.scatter(M[:, a], M[:, b], s=22, c=colors, edgecolor="k", lw=0.4, zorder=3)
    if names:
        for i, n in enumerate(t.layout.names):
            if zoom is None or (zoom[0] <= M[i, a] <= zoom[1] and zoom[2] <= M[i, b] <= zoom[3]):
                ax.annotate(n, (M[i, a], M[i, b]), fontsize=5, xytext=(2, 2), textcoords="offset points")
    if zoom:
        ax.set_xlim(zoom[0], zoom[1])
        ax.set_ylim(zoom[2], zoom[3])
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=6)


def main():
    t = default_template()
    fig, axs = plt.subplots(1, 3, figsize=(15, 6), gridspec_kw={"width_ratios": [2.2, 0.9, 1.2]})
    draw(axs[0], t, (0, 2), "front (x: actor's left, z: up), metres")
    draw(axs[1], t, (1, 2), "side (y: back, z: up)", names=False)
    wrist = t.skeleton.rest_joints()[t.skeleton.index("left_wrist")]
    draw(axs[2], t, (0, 1), "left hand from above (x, y)", zoom=(wrist[0] - 0.03, wrist[0] + 0.22, wrist[1] - 0.11, wrist[1] + 0.07))
    axs[2].invert_yaxis()
    fig.suptitle("romo default template: SMPL-H skeleton (52 joints), 53 body + 20 finger markers", fontsize=11)
    fig.tight_layout()
    out = pathlib.Path(__file__).with_name("default_template.png")
    fig.savefig(out, dpi=130)
    print(out)


if __name__ == "__main__":
    main()
