"""Benchmark instance files: sets of source-box instances stored as JSON.

Format ``tapnet.instances/v1`` (integers are grid units; unknown keys are ignored)::

    {"format": "tapnet.instances/v1",
     "container_size": [100, 100, 100], "gripper_width": 10, "source_area": [140, 140],
     "sets": {"<name>": [{"id": "rand-20-s0-0003",
                          "boxes": [{"size": [sx, sy, sz], "source_position": [x, y, z]}, ...]},
                         ...]}}

``size`` is the box's extent along world x, y, z as it lies in the source area, which also fixes its
local axes; ``source_position`` is its min corner there. ``source_position`` is given for every box of an
instance or for none; without it the boxes are stacked by ``generators.source_layout``.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from tapnet_perception.boxes import oriented_sizes
from tapnet_perception.precedence import GRIPPER_WIDTH
from tapnet_policy.files import atomic_write_text
from tapnet_policy.generators import CONTAINER_SIZE, SOURCE_AREA, generate, source_layout

FORMAT = "tapnet.instances/v1"
"""Value of the ``format`` key this module reads and writes."""

_INT_LIST = re.compile(r"\[\s*-?\d+(?:,\s*-?\d+)*\s*\]")  # a list of ints that json.dumps spread over lines


class InstanceError(ValueError):
    """An instance file that does not follow the format; the message names the instance and field."""


@dataclass(frozen=True, eq=False)
class Instance:
    """One packing problem: ``n`` source boxes as they lie in the source area.

    Compared by identity (the fields are arrays); compare ``sizes`` and ``positions`` explicitly.
    """

    id: str
    """Name unique within its set, e.g. ``rand-20-s0-0003``."""
    sizes: np.ndarray
    """``(n, 3)`` int64 extents along world x, y, z as placed (grid units)."""
    positions: np.ndarray
    """``(n, 3)`` int64 min corners in the source area (grid units)."""

    def __post_init__(self):
        for name in ("sizes", "positions"):
            array = np.array(getattr(self, name), dtype=np.int64)
            if array.ndim != 2 or array.shape[1] != 3:
                raise InstanceError(f"instance {self.id!r} field {name!r}: shape {array.shape} is not (n, 3)")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if self.sizes.shape != self.positions.shape:
            raise InstanceError(f"instance {self.id!r} field 'positions': {len(self.positions)} rows "
                                f"for {len(self.sizes)} boxes")


@dataclass(frozen=True)
class InstanceFile:
    """The contents of one instance file."""

    container_size: tuple[int, int, int] = CONTAINER_SIZE
    """Target container extent (x, y, z), grid units."""
    gripper_width: int = GRIPPER_WIDTH
    """Clearance the gripper needs in front of a face, grid units (see ``precedence``)."""
    source_area: tuple[int, int] = SOURCE_AREA
    """Footprint (x, y) of the source area, grid units."""
    sets: dict[str, list[Instance]] = field(default_factory=dict)
    """Set name -> its instances, in file order."""


def make_instances(kind: str, count: int, n_boxes: int, seed: int) -> list[Instance]:
    """``count`` instances of generator ``kind`` with ``n_boxes`` boxes each, stacked by ``source_layout``.

    Instance k draws from ``np.random.default_rng([seed, k])``, so it is the same whatever ``count`` is;
    its id is ``f"{kind}-{n_boxes}-s{seed}-{k:04d}"``.
    """
    out = []
    for k in range(count):
        sizes = generate(kind, n_boxes, np.random.default_rng([seed, k]))
        out.append(Instance(f"{kind}-{n_boxes}-s{seed}-{k:04d}", sizes, source_layout(sizes)))
    return out


def load_instances(path) -> InstanceFile:
    """Read and validate an instance file; raises ``InstanceError`` naming what is wrong where."""
    with open(path, encoding="utf-8") as f:
        try:
            doc = json.load(f)
        except json.JSONDecodeError as e:
            raise InstanceError(f"{path}: not JSON: {e}") from e
    return _parse(doc)


def save_instances(path, inst_file: InstanceFile) -> None:
    """Write ``inst_file`` to ``path`` atomically (``files.atomic_write_text``), after checking that it
    would load back: an invalid instance raises ``InstanceError`` and writes nothing."""
    doc = _to_json(inst_file)
    _parse(doc)
    atomic_write_text(path, _INT_LIST.sub(_one_line, json.dumps(doc, indent=1)) + "\n")


def _one_line(match: re.Match) -> str:
    """A matched list of ints written as ``[1, 2, 3]``, so a box takes three lines, not nine."""
    return "[" + ", ".join(re.findall(r"-?\d+", match[0])) + "]"


def _to_json(inst_file: InstanceFile) -> dict:
    """The JSON document of ``inst_file`` (plain lists and ints)."""
    return {
        "format": FORMAT,
        "container_size": [int(v) for v in inst_file.container_size],
        "gripper_width": int(inst_file.gripper_width),
        "source_area": [int(v) for v in inst_file.source_area],
        "sets": {name: [{"id": inst.id,
                         "boxes": [{"size": s, "source_position": p}
                                   for s, p in zip(inst.sizes.tolist(), inst.positions.tolist())]}
                        for inst in instances]
                 for name, instances in inst_file.sets.items()},
    }


def _parse(doc) -> InstanceFile:
    """Validate a decoded JSON document and build the ``InstanceFile``."""
    if not isinstance(doc, dict):
        raise InstanceError(f"file: top level is {type(doc).__name__}, not an object")
    fmt = _field(doc, "format", "file")
    if fmt != FORMAT:
        raise InstanceError(f"file field 'format': {fmt!r} is not {FORMAT!r}")
    container = _int_list(_field(doc, "container_size", "file"), 3, "file field 'container_size'")
    gripper = _int_list([_field(doc, "gripper_width", "file")], 1, "file field 'gripper_width'")[0]
    area = _int_list(_field(doc, "source_area", "file"), 2, "file field 'source_area'")
    sets = _field(doc, "sets", "file")
    if not isinstance(sets, dict):
        raise InstanceError("file field 'sets': not an object of set name -> list of instances")
    parsed = {}
    for name, entries in sets.items():
        if not isinstance(entries, list):
            raise InstanceError(f"set {name!r}: not a list of instances")
        parsed[name] = [_parse_instance(entry, f"set {name!r} instance {k}", container, area)
                        for k, entry in enumerate(entries)]
    return InstanceFile(tuple(container), gripper, tuple(area), parsed)


def _parse_instance(entry, where: str, container: list[int], area: list[int]) -> Instance:
    """One instance; ``where`` names it (set and index) until its id is known."""
    if not isinstance(entry, dict):
        raise InstanceError(f"{where}: not an object")
    inst_id = _field(entry, "id", where)
    if not isinstance(inst_id, str) or not inst_id:
        raise InstanceError(f"{where} field 'id': {inst_id!r} is not a non-empty string")
    where = f"instance {inst_id!r}"
    boxes = _field(entry, "boxes", where)
    if not isinstance(boxes, list) or not boxes:
        raise InstanceError(f"{where} field 'boxes': not a non-empty list of boxes")
    if not all(isinstance(box, dict) for box in boxes):
        raise InstanceError(f"{where} field 'boxes': every box must be an object")
    sizes = np.array([_int_list(_field(box, "size", f"{where} box {b}"), 3, f"{where} box {b} field 'size'")
                      for b, box in enumerate(boxes)], dtype=np.int64)
    fits = (oriented_sizes(sizes).reshape(len(sizes), -1, 3) <= container).all(axis=-1).any(axis=-1)
    if not fits.all():
        b = int(np.argmin(fits))
        raise InstanceError(f"{where} box {b} field 'size': {sizes[b].tolist()} fits the "
                            f"{_shape(container)} container in none of its six packing states")
    too_wide = (sizes[:, :2] > area).any(axis=1)
    if too_wide.any():
        b = int(np.argmax(too_wide))
        raise InstanceError(f"{where} box {b} field 'size': footprint {_shape(sizes[b, :2])} exceeds "
                            f"the {_shape(area)} source area")
    given = ["source_position" in box for box in boxes]
    if not any(given):
        return Instance(inst_id, sizes, source_layout(sizes, tuple(area)))
    if not all(given):
        raise InstanceError(f"{where} field 'source_position': given for {sum(given)} of {len(boxes)} "
                            "boxes; give it for all or none")
    positions = []
    for b, box in enumerate(boxes):
        label = f"{where} box {b} field 'source_position'"
        position = _int_list(box["source_position"], 3, label, minimum=0)
        if any(p + s > a for p, s, a in zip(position, sizes[b], area)):
            raise InstanceError(f"{label}: {position} puts the box outside the {_shape(area)} source area")
        positions.append(position)
    return Instance(inst_id, sizes, positions)


def _field(obj: dict, key: str, where: str):
    """``obj[key]``, or an ``InstanceError`` saying which field is missing where."""
    if key not in obj:
        raise InstanceError(f"{where} field {key!r}: missing")
    return obj[key]


def _int_list(value, length: int, label: str, minimum: int = 1) -> list[int]:
    """``value`` checked to be a list of ``length`` integers >= ``minimum`` (bools and floats refused)."""
    if not isinstance(value, list) or len(value) != length:
        raise InstanceError(f"{label}: {value!r} is not a list of {length} integers")
    kind = "positive" if minimum == 1 else "non-negative"
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            shown = "NaN" if isinstance(v, float) and math.isnan(v) else repr(v)
            raise InstanceError(f"{label}: {shown} is not a {kind} integer")
    return value


def _shape(extent) -> str:
    """``[100, 100, 100]`` -> ``"100x100x100"``."""
    return "x".join(str(int(v)) for v in extent)
