"""PNG pictures of packed containers, one panel a container, one colour a box."""
from __future__ import annotations

import gc

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from .container import Placement  # noqa: E402

# The six faces of a unit cube as corner indices into _CORNERS.
_CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]


def _cuboid_faces(position, extent) -> list[np.ndarray]:
    corners = np.asarray(position, float) + _CORNERS * np.asarray(extent, float)
    return [corners[f] for f in _FACES]


def render_containers(containers: list[list[Placement]], container_size, path, title: str = "") -> None:
    """Draw each container's placements as shaded cuboids and save a PNG to ``path``.

    Colours follow the box index, so the same box has the same colour in every picture of a run.
    """
    _draw(containers, container_size, path, title)
    # A figure is a web of reference cycles that only a full collection frees, and full collections are
    # rare: a long-running node drawing one picture an episode kept dozens of dead figures (its memory
    # grew 140 -> 167 MB over 40 pictures, and stays at 140 MB with this collection).
    gc.collect()


def _draw(containers: list[list[Placement]], container_size, path, title: str) -> None:
    n = max(1, len(containers))
    fig = plt.figure(figsize=(3.2 * n, 3.6), dpi=110)
    cmap = plt.get_cmap("tab20")
    length, width, height = container_size
    for c, placements in enumerate(containers):
        ax = fig.add_subplot(1, n, c + 1, projection="3d")
        for p in placements:
            faces = _cuboid_faces(p.position, p.extent)
            ax.add_collection3d(Poly3DCollection(faces, facecolor=cmap(p.box % 20), edgecolor="k",
                                                 linewidths=0.4, alpha=0.95))
        ax.add_collection3d(Poly3DCollection(_cuboid_faces((0, 0, 0), container_size), facecolor=(0, 0, 0, 0),
                                             edgecolor=(0.3, 0.3, 0.3, 0.6), linewidths=0.6))
        ax.set_xlim(0, length)
        ax.set_ylim(0, width)
        ax.set_zlim(0, height)
        ax.set_box_aspect((length, width, height))
        packed = sum(p.volume for p in placements)
        ax.set_title(f"container {c + 1}: C = {packed / (length * width * height):.3f}", fontsize=8)
        ax.tick_params(labelsize=5)
        ax.view_init(elev=28, azim=-60)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
