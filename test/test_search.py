"""How the rollout search ranks finished packings (``tapnet_policy.search.final_key``)."""
import numpy as np

from tapnet_perception.precedence import extract_precedence
from tapnet_policy.container import Placement
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.search import final_key
from tapnet_policy.settings import Target

SOURCE = np.array([[10, 10, 10]])


def packed(target: Target, containers: list[list[tuple[tuple[int, int, int], tuple[int, int]]]]) -> TapEnv:
    """An environment whose containers hold boxes of the given extents at the given footprint corners."""
    env = TapEnv(EnvConfig(target=target))
    placements = [[Placement(box, 0, (x, y, 0), extent) for box, (extent, (x, y)) in enumerate(boxes)]
                  for boxes in containers]
    env.restore(SOURCE, extract_precedence(SOURCE, np.zeros((1, 3))), placements)
    return env


def test_final_key__multi_ties_on_containers_and_C_go_to_the_denser_early_container():
    big, mid, small = (50, 50, 50), (40, 40, 40), (30, 30, 30)
    early_dense = packed(Target.MULTI_LAST, [[(big, (0, 0)), (mid, (50, 0))], [(small, (0, 0))]])
    spread = packed(Target.MULTI_LAST, [[(big, (0, 0))], [(mid, (0, 0)), (small, (40, 0))]])
    a, b = final_key(early_dense), final_key(spread)
    assert a[:2] == b[:2]  # as many containers and the same C: only the fill spread differs
    assert a > b
    assert final_key(packed(Target.MULTI_LAST, [[(big, (0, 0)), (mid, (50, 0)), (small, (0, 50))]])) > a


def test_final_key__with_the_same_boxes_packed_less_space_sealed_under_the_surface_wins():
    side, lid = (40, 40, 10), (90, 40, 10)
    bridged = [(side, (0, 0)), (side, (50, 0)), (lid, (0, 0))]  # the lid seals a 10-unit gap
    beside = [(side, (0, 0)), (side, (40, 0)), (lid, (0, 40))]
    for target in (Target.SINGLE, Target.MULTI_LAST):
        a, b = final_key(packed(target, [bridged])), final_key(packed(target, [beside]))
        assert a[:3] == b[:3]
        assert b > a and a[3] == -(10 * 40 * 10) / 100 ** 3
