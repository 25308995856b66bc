"""Container height map from an analytic depth frame, conservative holes, EMS."""
import numpy as np

from tapnet_perception.container_perception import ContainerGrid, container_ems, container_heightmap
from tapnet_perception.rgbd import RgbdFrame
from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

FLOOR_Z = 0.76
WORLD_T_CONTAINER = np.eye(4)
WORLD_T_CONTAINER[:3, 3] = [-0.2, 0.25, FLOOR_Z]
GRID = ContainerGrid(WORLD_T_CONTAINER, (100, 100, 100), 0.004)


def box_in_container(corner_units, size_units) -> SyntheticBox:
    size = np.asarray(size_units) * 0.004
    world_T_box = WORLD_T_CONTAINER.copy()
    world_T_box[:3, 3] += (np.asarray(corner_units) * 0.004 + size / 2)
    return SyntheticBox(tuple(size), world_T_box)


def frame(*boxes):
    K, world_T_camera = top_down_camera((0.0, 0.45), FLOOR_Z + 1.0)
    return render(list(boxes), K, world_T_camera, FLOOR_Z)


def test_container_heightmap__boxes_give_their_heights_on_the_grid():
    view = container_heightmap(frame(box_in_container((10, 20, 0), (30, 40, 25)),
                                     box_in_container((10, 20, 25), (10, 10, 15))), GRID)
    expected = np.zeros((100, 100), np.int32)
    expected[10:40, 20:60] = 25
    expected[10:20, 20:30] = 40
    seen = view.observed
    assert seen.mean() > 0.9  # the rest is hidden in the stack's perspective shadow
    assert np.mean(np.abs(view.heightmap - expected)[seen] <= 1) > 0.99
    assert np.all(view.heightmap[~seen] >= expected[~seen])


def test_container_heightmap__cells_without_returns_are_filled_conservatively():
    seen = frame(box_in_container((40, 40, 0), (20, 20, 30)))
    depth = seen.depth.copy()
    depth[200:280, 280:360] = np.nan  # a hole over the box and the floor around it
    view = container_heightmap(RgbdFrame(seen.color, depth, seen.K, seen.world_T_camera, FLOOR_Z), GRID)
    assert view.status == "partly_unobserved"
    expected = np.zeros((100, 100), np.int32)
    expected[40:60, 40:60] = 30
    hidden = ~view.observed
    assert hidden[40:60, 40:60].any() and hidden[:40].any()
    assert np.all(view.heightmap[hidden] >= expected[hidden])  # never lower than what may be there
    assert view.heightmap[90, 90] == 0


def test_container_ems__empty_container_is_one_space():
    view, ems = container_ems(frame(), GRID)
    assert view.status == "ok"
    assert ems.tolist() == [[0, 0, 0, 100, 100, 100]]


def test_container_heightmap__bad_input_is_a_status():
    seen = frame()
    view = container_heightmap(RgbdFrame(seen.color, np.zeros_like(seen.depth), seen.K, seen.world_T_camera,
                                         FLOOR_Z), GRID)
    assert view.status.startswith("bad_input:") and view.heightmap is None
