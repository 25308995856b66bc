"""PNG renders of packed containers."""
import gc

from matplotlib.figure import Figure

from tapnet_policy.container import Placement
from tapnet_policy.render import render_containers


def live_figures() -> int:
    return sum(type(o) is Figure for o in gc.get_objects())  # type(): isinstance would wake lazy proxies


def test_render__writes_a_png_and_leaves_no_dead_figure_behind(tmp_path):
    """A node draws a picture an episode for hours: no figure may outlive its picture, even when the
    garbage collector would not have run on its own (it is off here)."""
    boxes = [[Placement(box=b, state=4, position=(20 * b, 0, 0), extent=(20, 30, 40)) for b in range(3)], []]
    gc.collect()
    before = live_figures()
    gc.disable()
    try:
        for k in range(3):
            render_containers(boxes, (100, 100, 100), tmp_path / f"p{k}.png", f"episode {k}")
        after = live_figures()
    finally:
        gc.enable()
    assert after == before
    assert (tmp_path / "p2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
