"""Choice of pybullet renderer: the EGL plugin (hardware OpenGL path, works headless) or TinyRenderer.

The EGL plugin renders a 640x480 frame in about 40 ms on Mesa llvmpipe; TinyRenderer, the CPU fallback that
is always there, in 110-150 ms. The choice is made once a client and reported so that timings can be read.
"""
import importlib.util
from dataclasses import dataclass

import pybullet as p


@dataclass(frozen=True)
class Renderer:
    """The renderer a client uses."""

    name: str
    """'egl' or 'tiny'."""
    flag: int
    """The pybullet `renderer=` value for getCameraImage."""


def load_renderer(client: int, prefer_egl: bool = True) -> Renderer:
    """Load the EGL plugin into `client` where it loads headless, else fall back to TinyRenderer."""
    if prefer_egl:
        egl = importlib.util.find_spec("eglRenderer")  # pkgutil.get_loader goes in Python 3.14
        if egl is not None and p.loadPlugin(egl.origin, "_eglRendererPlugin", physicsClientId=client) >= 0:
            return Renderer("egl", p.ER_BULLET_HARDWARE_OPENGL)
    return Renderer("tiny", p.ER_TINY_RENDERER)
