"""Contact areas of candidate placements and the Max-contact heuristic (beyond the paper)."""
import numpy as np

from tapnet_policy.baselines import MaxContact
from tapnet_policy.contact import contact_areas, gap_volumes, pair_contacts, placements
from tapnet_policy.env import TapEnv
from tapnet_policy.instances import make_instances


def areas(heightmap, x, y, z, extent):
    bottom, side = contact_areas(np.asarray(heightmap, np.int64)[None], np.array([0]), np.array([x]),
                                 np.array([y]), np.array([z]), np.array([extent], np.int64))
    return int(bottom[0]), int(side[0])


def test_contact__box_in_the_corner_of_an_empty_container_touches_floor_and_two_walls():
    hm = np.zeros((10, 10), int)
    assert areas(hm, 0, 0, 0, (4, 3, 2)) == (12, 3 * 2 + 4 * 2)
    assert areas(hm, 3, 3, 0, (4, 3, 2)) == (12, 0)  # in the middle: the floor only
    assert areas(hm, 6, 7, 0, (4, 3, 2)) == (12, 3 * 2 + 4 * 2)  # the far corner


def test_contact__neighbours_touch_up_to_the_lower_of_their_top_and_the_box_top():
    hm = np.zeros((10, 10), int)
    hm[0:2, :] = 5  # a 5-high neighbour along the -x side
    hm[6, 3:6] = 1  # a 1-high neighbour along part of the +x side
    # box 4 x 3 x 3 at (2, 3) on the floor: -x side 3 columns x 3 (capped at the box top),
    # +x side 3 columns x 1, no walls
    assert areas(hm, 2, 3, 0, (4, 3, 3)) == (12, 9 + 3)


def test_contact__bottom_counts_only_the_cells_the_box_rests_on():
    hm = np.zeros((10, 10), int)
    hm[2:4, 2:6] = 4  # half the footprint raised: the box rests at 4 on those 8 cells
    bottom, side = areas(hm, 2, 2, 4, (4, 4, 2))
    assert bottom == 8 and side == 0


def test_gap__counts_the_depth_of_every_unsupported_footprint_cell():
    hm = np.zeros((10, 10), int)
    hm[2:4, 2:6] = 4  # the box rests at 4; the other 8 cells of its footprint are 4 deep
    hm[4, 2] = 1  # one of them only 3 deep
    gap = gap_volumes(hm[None].astype(np.int64), np.array([0]), np.array([2]), np.array([2]),
                      np.array([4]), np.array([(4, 4, 2)], np.int64))
    assert int(gap[0]) == 7 * 4 + 3


def max_contact_states(seed: int, steps: int):
    """The environment and its valid pairs ``j, k`` at each of the first ``steps`` states of a
    Max-contact episode on a 12-box RAND instance."""
    env = TapEnv()
    env.reset(make_instances("rand", 1, 12, seed)[0])
    for _ in range(steps):
        yield env, *np.nonzero(env.observation.valid)
        env.step(*MaxContact().select(env))


def test_gap__is_zero_exactly_where_the_whole_footprint_is_supported():
    for env, j, k in max_contact_states(5, 5):
        bottom, _ = pair_contacts(env, j, k)
        footprint = env.observation.state_sizes[j, :2].prod(axis=1)
        gap = gap_volumes(*placements(env, j, k))
        assert (gap >= 0).all()
        np.testing.assert_array_equal(gap == 0, bottom == footprint)


def test_max_contact__picks_the_pair_with_the_largest_contact_among_the_valid_ones():
    for env, j, k in max_contact_states(3, 4):
        bottom, side = pair_contacts(env, j, k)
        pick = MaxContact().select(env)
        assert env.observation.valid[pick]
        chosen = np.flatnonzero((j == pick[0]) & (k == pick[1]))[0]
        assert bottom[chosen] + side[chosen] == (bottom + side).max()
