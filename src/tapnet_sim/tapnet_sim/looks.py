"""What a box looks like to a camera: one distinct colour per box, or uniform cardboard with dark edges.

pybullet's own box visual does not spread a texture over each face, so a box is drawn as a mesh of six
quads, each with the full [0, 1] UV square: a texture with a darker border then draws darker edges on every
face of every box, whatever its size. That is what lets a segmenter see where two touching cardboard boxes of
the same colour meet.
"""
import colorsys
import os
import tempfile
from functools import partial

import cv2
import numpy as np
import pybullet as p

from tapnet_sim.config import LookConfig

CARDBOARD_RGB = (196, 150, 100)
"""Face colour of the cardboard texture (8-bit RGB)."""
CARDBOARD_EDGE_RGB = (120, 84, 50)
"""Colour of the texture's border band, the box edges (8-bit RGB)."""
TEXTURE_PX = 128
"""Side of the square cardboard texture (px)."""
EDGE_FRACTION = 0.05
"""Width of the darker border band as a fraction of the face side."""
GOLDEN_RATIO_CONJUGATE = 0.618033988749895
"""Hue step between consecutive boxes: successive hues stay far apart for any box count."""


def box_rgba(box_id: int, look: LookConfig) -> tuple[float, float, float, float]:
    """Base colour of box `box_id` (RGBA in [0, 1]); white for cardboard so the texture shows unaltered."""
    if look.style == "cardboard":
        return (1.0, 1.0, 1.0, 1.0)
    hue = (0.11 + box_id * GOLDEN_RATIO_CONJUGATE) % 1.0
    return (*colorsys.hsv_to_rgb(hue, 0.65, 0.9), 1.0)


def box_visual(client: int, half_extents_m: np.ndarray, rgba) -> int:
    """pybullet visual shape id of a cuboid with (3,) half extents (m), centred on its frame, one UV square
    a face. It is an OBJ file a size: the EGL plugin cannot draw meshes given as vertex lists, and the
    renderers reuse a mesh file's first scale for every later shape loaded from it."""
    half = np.round(np.asarray(half_extents_m, float), 6)
    name = "box_{:.6f}_{:.6f}_{:.6f}.obj".format(*half)
    return p.createVisualShape(p.GEOM_MESH, fileName=_temporary_file(name, partial(_box_obj, half)),
                               rgbaColor=rgba, physicsClientId=client)


def cardboard_texture(client: int) -> int:
    """pybullet texture id of the cardboard texture in `client`, written to the temp dir once a process."""
    return p.loadTexture(_temporary_file("cardboard.png", _write_cardboard_png), physicsClientId=client)


def _temporary_file(name: str, write) -> str:
    """Path of this process's copy of a generated asset, written by `write(path)` on first use."""
    path = os.path.join(tempfile.gettempdir(), f"tapnet_sim_{os.getpid()}_{name}")
    if not os.path.exists(path):
        write(path)
    return path


def _box_obj(half: np.ndarray, path: str) -> None:
    """Write a Wavefront OBJ of the cuboid [-half, half]: six quads (as triangles), each with UVs [0, 1]^2."""
    lines = ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    faces = []
    for quad, (axis, sign) in enumerate((axis, sign) for axis in range(3) for sign in (1, -1)):
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3
        normal = [0, 0, 0]
        normal[axis] = sign
        lines.append("vn {} {} {}".format(*normal))
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            corner = [0.0, 0.0, 0.0]
            corner[axis], corner[u_axis], corner[v_axis] = sign, du * sign, dv
            lines.append("v {:.6f} {:.6f} {:.6f}".format(*(np.asarray(corner) * half)))
        first, n = 4 * quad + 1, quad + 1
        faces.append(f"f {first}/1/{n} {first + 1}/2/{n} {first + 2}/3/{n}")
        faces.append(f"f {first}/1/{n} {first + 2}/3/{n} {first + 3}/4/{n}")
    with open(path, "w") as f:
        f.write("\n".join(lines + faces) + "\n")


def _write_cardboard_png(path: str) -> None:
    cv2.imwrite(path, cv2.cvtColor(_cardboard_image(), cv2.COLOR_RGB2BGR))


def _cardboard_image() -> np.ndarray:
    """(TEXTURE_PX, TEXTURE_PX, 3) uint8 RGB: faint fibre noise on brown, a darker band along the border."""
    rng = np.random.default_rng(0)
    image = np.empty((TEXTURE_PX, TEXTURE_PX, 3), np.float64)
    image[:] = CARDBOARD_RGB
    image += rng.normal(0.0, 4.0, (TEXTURE_PX, TEXTURE_PX, 1))
    band = max(1, round(EDGE_FRACTION * TEXTURE_PX))
    border = np.zeros((TEXTURE_PX, TEXTURE_PX), bool)
    border[:band, :] = border[-band:, :] = border[:, :band] = border[:, -band:] = True
    image[border] = CARDBOARD_EDGE_RGB
    return np.clip(image, 0, 255).astype(np.uint8)
