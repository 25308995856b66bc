"""EMS generation: original maximal spaces and the paper's constrained EMS (Fig. 4)."""
import numpy as np
import pytest

from tapnet_perception.ems import compute_ems
from tapnet_perception.heightmap import compress, validate_heightmap


def as_set(ems):
    return {tuple(int(v) for v in row) for row in ems}


def test_compute_ems__empty_container_is_one_space():
    assert as_set(compute_ems(np.zeros((100, 100), np.int32), 100)) == {(0, 0, 0, 100, 100, 100)}


def test_compute_ems__box_in_corner_leaves_two_floor_spaces_and_its_top():
    h = np.zeros((10, 10), np.int32)
    h[:4, :4] = 5
    assert as_set(compute_ems(h, 10)) == {(4, 0, 0, 6, 10, 10), (0, 4, 0, 10, 6, 10), (0, 0, 5, 10, 10, 5)}


def test_compute_ems__constrained_space_starts_at_the_object_corner():
    h = np.zeros((10, 10), np.int32)
    h[4:8, 4:8] = 3
    floor = {(0, 0, 0, 4, 10, 10), (0, 0, 0, 10, 4, 10), (8, 0, 0, 2, 10, 10), (0, 8, 0, 10, 2, 10)}
    original = floor | {(0, 0, 3, 10, 10, 7)}
    assert as_set(compute_ems(h, 10, constrained=False)) == original
    assert as_set(compute_ems(h, 10)) == original | {(4, 4, 3, 6, 6, 7)}


def test_compute_ems__full_columns_give_no_space():
    h = np.full((10, 10), 10, np.int32)
    h[:, 5:] = 4
    assert as_set(compute_ems(h, 10)) == {(0, 5, 4, 10, 5, 6)}


def test_compute_ems__labels_split_level_touching_objects():
    h = np.zeros((10, 10), np.int32)
    h[:, :6] = 2
    labels = np.full((10, 10), -1)
    labels[:5, :6], labels[5:, :6] = 0, 1
    plain, split = as_set(compute_ems(h, 10)), as_set(compute_ems(h, 10, labels=labels))
    assert (5, 0, 2, 5, 10, 8) in split - plain


@pytest.mark.parametrize("seed", range(5))
def test_compute_ems__every_space_is_empty_and_maximal(seed):
    rng = np.random.default_rng(seed)
    h = np.zeros((40, 40), np.int32)
    for _ in range(8):
        x, y = rng.integers(0, 30, 2)
        sx, sy = rng.integers(4, 15, 2)
        h[x:x + sx, y:y + sy] = min(40, h[x:x + sx, y:y + sy].max() + rng.integers(3, 12))
    original = compute_ems(h, 40, constrained=False)
    for cx, cy, cz, dx, dy, dz in compute_ems(h, 40):
        assert cz + dz == 40 and dz > 0
        assert h[cx:cx + dx, cy:cy + dy].max() == cz  # empty above cz and resting on cz
    for cx, cy, cz, dx, dy, dz in original:
        region = h[cx:cx + dx, cy:cy + dy]
        for grown in (h[max(cx - 1, 0):cx + dx, cy:cy + dy] if cx else None,
                      h[cx:cx + dx + 1, cy:cy + dy] if cx + dx < 40 else None,
                      h[cx:cx + dx, max(cy - 1, 0):cy + dy] if cy else None,
                      h[cx:cx + dx, cy:cy + dy + 1] if cy + dy < 40 else None):
            assert grown is None or grown.max() > cz, "an original EMS could grow"
        assert region.max() == cz


def test_compress__is_lossless():
    rng = np.random.default_rng(3)
    h = np.repeat(np.repeat(rng.integers(0, 5, (6, 7)), 3, axis=0), 2, axis=1).astype(np.int32)
    c = compress(h)
    assert c.h.shape == (6, 7) or c.h.size <= 42
    rebuilt = np.repeat(np.repeat(c.h, np.diff(c.xs), axis=0), np.diff(c.ys), axis=1)
    np.testing.assert_array_equal(rebuilt, h)
    assert c.x_cell[len(h)] == len(c.xs) - 1


@pytest.mark.parametrize("bad, message", [
    (np.full((4, 4), np.nan), "NaN"), (np.full((4, 4), -1), r"\[0, 10\]"), (np.zeros((0, 4)), "non-empty")])
def test_validate_heightmap__names_the_problem(bad, message):
    with pytest.raises(ValueError, match=message):
        validate_heightmap(bad, 10)
