"""The container camera's check of the cell's placements (tapnet_policy.container_check)."""
import numpy as np

from tapnet_policy.container import Container
from tapnet_policy.container_check import SEEN_TOLERANCE_UNITS, unseen_placements


def packed(container: Container, index: int = 0):
    """The cell's records of ``container``'s placements, and the height map a perfect camera sees."""
    records = [(index, pick, p.state, p.position, p.extent) for pick, p in enumerate(container.placements)]
    return records, container.heightmap.copy()


def three_boxes() -> Container:
    """Two boxes on the floor, a third across both of them."""
    container = Container(size=(40, 30, 40), n_boxes=3)
    container.place(0, 0, (20, 30, 10), 0, 0)
    container.place(1, 0, (20, 30, 10), 20, 0)
    container.place(2, 0, (40, 30, 5), 0, 0)
    return container


def test_every_placement_is_seen_in_the_height_map_of_its_container():
    records, heightmap = packed(three_boxes())
    assert unseen_placements(records, 0, heightmap) == []
    # a box under another shows the top of the one above, which is higher than its own
    assert heightmap[0, 0] == 15 and records[0][3][2] + records[0][4][2] == 10


def test_a_box_gone_from_its_slot_is_unseen_and_only_the_given_container_is_checked():
    records, heightmap = packed(three_boxes())
    heightmap[:, :] = 0  # the whole stack knocked out
    assert unseen_placements(records, 0, heightmap) == [0, 1, 2]
    assert unseen_placements(records, 1, heightmap) == []


def test_a_top_box_that_toppled_leaves_the_boxes_under_it_seen():
    records, heightmap = packed(three_boxes())
    heightmap[:21, :] = 10  # the top box slid off: 19 of its 40 columns still show its top
    assert unseen_placements(records, 0, heightmap) == [2]
    heightmap[20, :] = 15
    assert unseen_placements(records, 0, heightmap) == []  # half its footprint shows it


def test_a_camera_a_little_low_still_sees_the_top_within_tolerance():
    records, heightmap = packed(three_boxes())
    assert unseen_placements(records, 0, heightmap - SEEN_TOLERANCE_UNITS) == []
    # lower still, the top box is unseen; the two under it show the higher top above them
    assert unseen_placements(records, 0, heightmap - SEEN_TOLERANCE_UNITS - 1) == [2]


def test_random_containers_are_seen_by_a_perfect_camera_and_a_removed_top_box_is_not():
    rng = np.random.default_rng(7)
    for _ in range(10):
        container = Container(size=(60, 60, 60), n_boxes=30)
        for box in range(30):
            extent = rng.integers(8, 25, size=3)
            x, y = rng.integers(0, 60 - extent[:2] + 1)
            try:
                container.place(box, 0, extent, int(x), int(y))
            except ValueError:
                continue
        records, heightmap = packed(container)
        assert unseen_placements(records, 0, heightmap) == []
        _, pick, _, (x, y, z), (dx, dy, dz) = records[-1]
        heightmap[x:x + dx, y:y + dy] = z  # the last box taken away again
        assert pick in unseen_placements(records, 0, heightmap)
