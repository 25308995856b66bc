"""The stability rule: centre of mass with loads inside the shrunk contact hull, or on the floor."""
import numpy as np
import pytest

from tapnet_policy.container import Container
from tapnet_policy.stability import check_placement, convex_hull, in_convex, placement_mask


def valid(container, extent, x, y):
    """Whether the container's rule accepts ``extent`` with footprint corner ``(x, y)``.

    Evaluated through a one-EMS query at exactly that corner, so only fit and stability decide.
    """
    c = container._compressed
    ems = np.array([[x, y, 0, 100 - x, 100 - y, 100]], dtype=np.int64)
    ok, z = placement_mask(np.array([extent], np.int64), np.array([True]), ems, np.zeros(1, np.int64),
                           100, c.xs, c.ys, c.h, c.labels, c.x_cell, c.y_cell, container.shrink, *container.records.arrays())
    return bool(ok[0, 0]), int(z[0, 0])


def test_stability__floor_is_always_stable():
    assert valid(Container(n_boxes=4), (30, 30, 30), 70, 70) == (True, 0)


@pytest.mark.parametrize("x, expected", [(0, True), (15, True), (25, False), (35, False)])
def test_stability__overhang_is_judged_by_the_shrunk_hull(x, expected):
    # Support 0..40 in x; a 40-long box at x has its centre at x + 20. With SHRINK 0.8 about the contact
    # centroid the centre must stay within 0.8 of the half contact length from the contact middle.
    c = Container(n_boxes=4)
    c.place(0, 0, (40, 40, 20), 0, 0)
    ok, z = valid(c, (40, 40, 10), x, 0)
    assert (ok, z) == (expected, 20)


def test_stability__bridge_over_two_supports_is_stable():
    c = Container(n_boxes=4)
    c.place(0, 0, (20, 40, 20), 0, 0)
    c.place(1, 0, (20, 40, 20), 40, 0)
    assert valid(c, (60, 40, 10), 0, 0) == (True, 20)


def test_stability__box_resting_on_lower_of_two_tops_only_counts_the_higher():
    c = Container(n_boxes=4)
    c.place(0, 0, (20, 40, 10), 0, 0)
    c.place(1, 0, (20, 40, 20), 20, 0)
    # Footprint 0..40 rests at z 20 on box 1 only (x 20..40); centre x 20 is at its edge: unstable.
    assert valid(c, (40, 40, 10), 0, 0) == (False, 20)


def test_stability__load_on_a_cantilever_tips_the_box_below():
    c = Container(n_boxes=4)
    c.place(0, 0, (40, 40, 20), 0, 0)
    c.place(1, 0, (50, 40, 10), 0, 0)  # overhangs support by 10: its centre 25 is well inside
    assert valid(c, (10, 40, 10), 0, 0)[0]  # a light box over the supported end is fine
    # A heavy box on the free end shifts box 1's combined centre past the shrunk edge (0.8 * 20 + 20 = 36).
    assert valid(c, (10, 40, 70), 40, 0) == (False, 30)  # centre (20000*25 + 28000*45) / 48000 = 36.7
    assert valid(c, (10, 40, 2), 40, 0)[0]


def test_stability__records_carry_loads_down():
    c = Container(n_boxes=4)
    c.place(0, 0, (40, 40, 20), 0, 0)
    c.place(1, 0, (40, 40, 10), 0, 0)
    c.place(2, 0, (20, 20, 10), 0, 0)
    assert c.records.load[0] == pytest.approx(40 * 40 * 10 + 20 * 20 * 10)
    assert c.records.load[1] == pytest.approx(20 * 20 * 10)
    assert c.records.load_moment[0] / c.records.load[0] == pytest.approx(
        np.array([(16000 * 20 + 4000 * 10) / 20000] * 2))  # box 2 acts through box 1 where it stands


def test_container_place__refuses_an_unstable_box():
    c = Container(n_boxes=4)
    c.place(0, 0, (20, 20, 20), 0, 0)
    with pytest.raises(ValueError, match="not be stable"):
        c.place(1, 0, (40, 40, 10), 0, 0)


def test_convex_hull__square_with_inner_points():
    pts = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1], [1, 0]], float)
    hull = convex_hull(pts)
    assert {tuple(v) for v in hull} == {(0, 0), (2, 0), (2, 2), (0, 2)}
    assert in_convex(hull, len(hull), 1.0, 1.0) and not in_convex(hull, len(hull), 2.1, 1.0)


@pytest.mark.parametrize("corners", [1, 4])
def test_stability__every_pair_the_mask_accepts_is_accepted_by_a_fresh_check_and_placed(corners):
    """The batched mask and ``Container.place`` judge with the same kernel on the same records; a
    stale compiled copy of the kernel once made them disagree (see ``placement_mask``). With four
    packing corners the footprint each is checked at is the observation's own."""
    from tapnet_policy.env import EnvConfig, TapEnv
    from tapnet_policy.instances import make_instances
    from tapnet_policy.settings import Target
    rng, checked = np.random.default_rng(0), 0
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST, packing_corners=corners))
    for inst in make_instances("rand", 4, 20, 11):
        env.reset(inst)
        while not env.done:
            obs, cont = env.observation, env.containers[-1]
            c, n = cont._compressed, len(cont.records.mass)
            for j, k in zip(*np.nonzero(obs.valid)):
                sx, sy, sz = (int(e) for e in env.extents[j])
                x, y = (int(v) for v in obs.footprint(j, k))
                ok, z = check_placement(c.xs, c.ys, c.h, c.labels, c.x_cell, c.y_cell, x, y, sx, sy, sz, cont.shrink, *cont.records.arrays(),
                                        np.empty((c.h.size, 4)), np.empty(c.h.size, np.int64), np.zeros(n),
                                        np.zeros((n, 2)))
                assert ok and z == obs.z_rest[j, k]
                checked += 1
            j, k = np.nonzero(obs.valid)
            pick = rng.integers(len(j))
            env.step(j[pick], k[pick])
    assert checked > 1000
