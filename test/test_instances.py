"""The tapnet.instances/v1 file format: round trip, validation messages, atomic writes."""
import copy
import json
import os

import numpy as np
import pytest

from tapnet_policy import instances
from tapnet_policy.generators import source_layout
from tapnet_policy.instances import (Instance, InstanceError, InstanceFile, load_instances, make_instances,
                                     save_instances)


@pytest.fixture(scope="module")
def valid_doc():
    """A valid decoded file: set 'rand' with four 20-box instances, ids rand-20-s0-0000..0003."""
    return instances._to_json(InstanceFile(sets={"rand": make_instances("rand", 4, 20, 0)}))


@pytest.fixture
def doc(valid_doc):
    """A copy of ``valid_doc`` for one test to break."""
    return copy.deepcopy(valid_doc)


def _load(tmp_path, doc):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return load_instances(path)


def test_make_instances__ids_and_seeding_independent_of_count():
    few, many = make_instances("ppsg", 2, 12, 3), make_instances("ppsg", 5, 12, 3)
    assert [inst.id for inst in many] == [f"ppsg-12-s3-000{k}" for k in range(5)]
    assert np.array_equal(few[1].sizes, many[1].sizes)
    assert np.array_equal(few[1].positions, many[1].positions)
    assert not np.array_equal(many[0].sizes, many[1].sizes)


def test_make_instances__positions_are_the_source_layout():
    inst = make_instances("fix", 1, 15, 0)[0]
    assert np.array_equal(inst.positions, source_layout(inst.sizes))


def test_save_instances__round_trip(tmp_path):
    original = InstanceFile(gripper_width=12, sets={"rand": make_instances("rand", 2, 20, 0),
                                                    "ppsg": make_instances("ppsg", 1, 10, 1)})
    save_instances(tmp_path / "set.json", original)
    loaded = load_instances(tmp_path / "set.json")
    header = (loaded.container_size, loaded.gripper_width, loaded.source_area)
    assert header == ((100, 100, 100), 12, (140, 140))
    assert list(loaded.sets) == ["rand", "ppsg"]
    for name, insts in original.sets.items():
        assert [i.id for i in loaded.sets[name]] == [i.id for i in insts]
        for a, b in zip(loaded.sets[name], insts):
            assert np.array_equal(a.sizes, b.sizes) and np.array_equal(a.positions, b.positions)
    assert os.listdir(tmp_path) == ["set.json"]


def test_load_instances__missing_positions_are_laid_out(tmp_path, doc):
    for inst in doc["sets"]["rand"]:
        for box in inst["boxes"]:
            del box["source_position"]
    doc["source_area"] = [120, 160]
    inst = _load(tmp_path, doc).sets["rand"][0]
    assert np.array_equal(inst.positions, source_layout(inst.sizes, (120, 160)))


def test_load_instances__unknown_keys_are_ignored(tmp_path, doc):
    doc["comment"] = "made by hand"
    doc["sets"]["rand"][1]["boxes"][0]["colour"] = "brown"
    assert len(_load(tmp_path, doc).sets["rand"]) == 4


def test_load_instances__example_message(tmp_path, doc):
    doc["sets"]["rand"][3]["boxes"][4]["size"][1] = 0
    with pytest.raises(InstanceError) as err:
        _load(tmp_path, doc)
    assert str(err.value) == "instance 'rand-20-s0-0003' box 4 field 'size': 0 is not a positive integer"


def _set(path, value):
    """A mutation of the fixture doc: set ``doc[path...] = value`` (or delete it when value is DELETE)."""
    def mutate(doc):
        *parents, last = path
        for key in parents:
            doc = doc[key]
        if value is DELETE:
            del doc[last]
        else:
            doc[last] = value
    return mutate


DELETE = object()
BOX = ("sets", "rand", 2, "boxes", 1)


@pytest.mark.parametrize("mutate, message", [
    (_set(("format",), DELETE), "file field 'format': missing"),
    (_set(("format",), "tapnet.instances/v0"), "file field 'format': 'tapnet.instances/v0' is not"),
    (_set(("sets",), DELETE), "file field 'sets': missing"),
    (_set(("gripper_width",), True), "file field 'gripper_width': True is not a positive integer"),
    (_set(("container_size",), [100, 100]), "file field 'container_size': [100, 100] is not a list of 3"),
    (_set(("sets", "rand", 2, "id"), DELETE), "set 'rand' instance 2 field 'id': missing"),
    (_set(("sets", "rand", 2, "boxes"), []), "instance 'rand-20-s0-0002' field 'boxes': not a non-empty"),
    (_set(BOX + ("size",), DELETE), "instance 'rand-20-s0-0002' box 1 field 'size': missing"),
    (_set(BOX + ("size",), [30, 30]),
     "instance 'rand-20-s0-0002' box 1 field 'size': [30, 30] is not a list of 3 integers"),
    (_set(BOX + ("size",), [30, 2.5, 30]), "box 1 field 'size': 2.5 is not a positive integer"),
    (_set(BOX + ("size",), [30, 30.0, 30]), "box 1 field 'size': 30.0 is not a positive integer"),
    (_set(BOX + ("size",), [30, float("nan"), 30]), "box 1 field 'size': NaN is not a positive integer"),
    (_set(BOX + ("size",), [True, 30, 30]), "box 1 field 'size': True is not a positive integer"),
    (_set(BOX + ("size",), [30, -4, 30]), "box 1 field 'size': -4 is not a positive integer"),
    (_set(BOX + ("size",), ["30", 30, 30]), "box 1 field 'size': '30' is not a positive integer"),
    (_set(BOX + ("size",), [101, 30, 30]),
     "instance 'rand-20-s0-0002' box 1 field 'size': [101, 30, 30] fits the 100x100x100 container in none"),
    (_set(BOX + ("source_position",), DELETE),
     "instance 'rand-20-s0-0002' field 'source_position': given for 19 of 20 boxes"),
    (_set(BOX + ("source_position",), [0, -1, 0]),
     "instance 'rand-20-s0-0002' box 1 field 'source_position': -1 is not a non-negative integer"),
    (_set(BOX + ("source_position",), [139, 0, 0]),
     "instance 'rand-20-s0-0002' box 1 field 'source_position': [139, 0, 0] puts the box outside"),
    (_set(BOX + ("source_position",), [0, 0]), "box 1 field 'source_position': [0, 0] is not a list of 3"),
])
def test_load_instances__bad_input_names_instance_and_field(tmp_path, doc, mutate, message):
    mutate(doc)
    with pytest.raises(InstanceError) as err:
        _load(tmp_path, doc)
    assert message in str(err.value)


def test_load_instances__box_that_fits_only_lying_down_is_accepted(tmp_path, doc):
    doc["sets"]["rand"][0]["boxes"] = [{"size": [100, 100, 30]}]  # fine in states 0..3, too tall in 4, 5
    assert _load(tmp_path, doc).sets["rand"][0].sizes.tolist() == [[100, 100, 30]]


def test_load_instances__footprint_wider_than_source_area(tmp_path, doc):
    doc["source_area"] = [50, 50]
    doc["sets"]["rand"][0]["boxes"] = [{"size": [60, 20, 20]}]
    with pytest.raises(InstanceError, match="box 0 field 'size': footprint 60x20 exceeds the 50x50 source"):
        _load(tmp_path, doc)


def test_load_instances__not_json(tmp_path):
    (tmp_path / "x.json").write_text("{format: v1")
    with pytest.raises(InstanceError, match="not JSON"):
        load_instances(tmp_path / "x.json")


def test_instance__rejects_mismatched_rows():
    with pytest.raises(InstanceError, match="instance 'a' field 'positions': 1 rows for 2 boxes"):
        Instance("a", [[10, 10, 10], [10, 10, 10]], [[0, 0, 0]])


def test_save_instances__invalid_file_writes_nothing(tmp_path):
    bad = InstanceFile(sets={"x": [Instance("huge", [[200, 10, 10]], [[0, 0, 0]])]})
    with pytest.raises(InstanceError, match="instance 'huge' box 0 field 'size'"):
        save_instances(tmp_path / "set.json", bad)
    assert os.listdir(tmp_path) == []


def test_save_instances__failed_write_keeps_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "set.json"
    path.write_text("old contents")

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)  # the last step: the temporary file is complete by then
    with pytest.raises(OSError, match="disk full"):
        save_instances(path, InstanceFile(sets={"rand": make_instances("rand", 1, 5, 0)}))
    assert os.listdir(tmp_path) == ["set.json"]
    assert path.read_text() == "old contents"
