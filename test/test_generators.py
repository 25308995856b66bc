"""Benchmark box generators and the source layout (paper sec. 4.1)."""
import numpy as np
import pytest

from tapnet_policy.generators import (GENERATORS, fix_sizes, generate, ppsg_sizes, rand_sizes,
                                      source_layout)


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_rand_sizes__truncated_normal_around_45():
    sizes = rand_sizes(4000, _rng())
    assert sizes.shape == (4000, 3) and sizes.dtype == np.int64
    assert sizes.min() >= 10 and sizes.max() <= 80
    assert abs(sizes.mean() - 45) < 0.5
    assert abs(sizes.std() - 11.5) < 0.5


def test_fix_sizes__at_most_five_types_per_instance():
    sizes = fix_sizes(200, _rng())
    assert len(np.unique(sizes, axis=0)) == 5
    assert len(np.unique(fix_sizes(200, _rng(), n_types=2), axis=0)) == 2


def test_fix_sizes__types_differ_between_instances():
    assert not np.array_equal(np.unique(fix_sizes(50, _rng(1)), axis=0),
                              np.unique(fix_sizes(50, _rng(2)), axis=0))


@pytest.mark.parametrize("n", [8, 9, 10, 20, 37, 50, 100])
def test_ppsg_sizes__cuts_the_container_exactly(n):
    for seed in range(10):
        sizes = ppsg_sizes(n, _rng(seed))
        assert sizes.shape == (n, 3)
        assert sizes.prod(axis=1).sum() == 1_000_000
        assert sizes.min() >= 10 and sizes.max() <= 80


def test_ppsg_sizes__extremes_are_the_regular_grids():
    assert ppsg_sizes(27, _rng(), container=(30, 30, 30), max_side=20).tolist() == [[10, 10, 10]] * 27
    assert ppsg_sizes(8, _rng(), container=(20, 20, 20), min_side=10, max_side=10).tolist() == [[10] * 3] * 8


@pytest.mark.parametrize("n", [0, 7, 1001])
def test_ppsg_sizes__impossible_count_raises(n):
    with pytest.raises(ValueError, match=f"between 8 and 1000 boxes with sides in 10..80, not n={n}"):
        ppsg_sizes(n, _rng())


def test_ppsg_sizes__container_that_cannot_be_cut_raises():
    # 25 needs pieces of at most 12, but two pieces of at least 13 do not fit.
    with pytest.raises(ValueError, match="no number of boxes"):
        ppsg_sizes(4, _rng(), container=(25, 20, 20), min_side=13, max_side=20)


def test_ppsg_sizes__order_is_shuffled():
    sizes = ppsg_sizes(30, _rng(3))
    assert not np.array_equal(sizes, sizes[np.lexsort(sizes.T)])


@pytest.mark.parametrize("kind", sorted(GENERATORS))
def test_generate__same_generator_state_same_boxes(kind):
    first, again, other = (generate(kind, 20, _rng(seed)) for seed in (5, 5, 6))
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


def test_generate__unknown_kind_raises():
    with pytest.raises(ValueError, match="unknown generator 'mixed'"):
        generate("mixed", 5, _rng())


def test_source_layout__fills_left_bottom_first():
    sizes = [[10, 10, 5], [10, 10, 3], [10, 20, 2], [20, 10, 1]]
    assert source_layout(sizes, area=(20, 20)).tolist() == [
        [0, 0, 0], [0, 10, 0], [10, 0, 0],  # the floor, smallest x first, then y
        [0, 10, 3],  # half supported at y = 0 (z 5) or y = 10 (z 3): the lower one
    ]


def test_source_layout__box_goes_to_lowest_flat_spot():
    # Floor row of heights 5 | 3 | 3 after three boxes; a 10 x 10 box fits flat on 3 at x = 10.
    sizes = [[10, 10, 5], [20, 10, 3], [10, 10, 1]]
    assert source_layout(sizes, area=(30, 10)).tolist() == [[0, 0, 0], [10, 0, 0], [10, 0, 3]]


def test_source_layout__without_a_flat_spot_maximises_support_then_height():
    # Heights 5 | 3 | 4 along x; a 20-wide box rests on half its footprint at x = 0 (z 5) or x = 10 (z 4).
    sizes = [[10, 10, 5], [10, 10, 3], [10, 10, 4], [20, 10, 1]]
    assert source_layout(sizes, area=(30, 10)).tolist() == [[0, 0, 0], [10, 0, 0], [20, 0, 0], [10, 0, 4]]


def test_source_layout__footprint_larger_than_area_raises():
    with pytest.raises(ValueError, match="box 1 footprint 150x10 exceeds the 140x140 source area"):
        source_layout([[10, 10, 10], [150, 10, 10]])


@pytest.mark.parametrize("kind", sorted(GENERATORS))
def test_source_layout__boxes_inside_area_resting_and_disjoint(kind):
    sizes = generate(kind, 30, _rng(11))
    lo = source_layout(sizes)
    hi = lo + sizes
    assert lo.min() >= 0 and (hi[:, :2] <= 140).all()
    overlap = (np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])).clip(0).prod(axis=-1)
    assert (overlap == np.diag(sizes.prod(axis=1))).all()
    # Each box rests on the floor or on a box top at its bottom height under its footprint.
    for i in np.flatnonzero(lo[:, 2] > 0):
        under = (hi[:, 2] == lo[i, 2]) & (np.minimum(hi[:, :2], hi[i, :2]) >
                                           np.maximum(lo[:, :2], lo[i, :2])).all(axis=1)
        assert under.any(), i


@pytest.mark.parametrize("kind", sorted(GENERATORS))
def test_source_layout__every_box_stands_over_its_support(kind):
    # The layout rule: at least half the footprint supported and the centre cell too.
    sizes = generate(kind, 20, _rng(2))
    heights = np.zeros((140, 140), dtype=np.int64)
    for (x, y, z), (dx, dy, dz) in zip(source_layout(sizes), sizes):
        under = heights[x:x + dx, y:y + dy]
        assert under.max() == z
        assert (under == z).mean() >= 0.5 and under[dx // 2, dy // 2] == z
        heights[x:x + dx, y:y + dy] = z + dz
