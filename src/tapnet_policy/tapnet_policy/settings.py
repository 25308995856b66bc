"""The benchmark's target settings (paper sec. 4.1).

- ``single``: one container; fill it as fully as possible. The episode ends when no source box can
  be packed into it any more (or the source is empty).
- ``multi-all``: a new empty container is added once no source box fits stably in any open
  container; every container stays open for later boxes. The episode ends when the source is empty.
- ``multi-last``: as multi-all, but only the last added container takes boxes: a new one is added once
  no source box fits stably in it.

The paper also closes a container when its last box falls off; our boxes are never placed unstably,
so that case cannot arise. In the multi settings an episode also ends, with boxes left over, when not
even a fresh empty container takes any accessible box (possible only for hand-written instances).
"""
from __future__ import annotations

from enum import Enum


class Target(str, Enum):
    """Target container setting; the value is the name used on command lines and in files."""

    SINGLE = "single"
    MULTI_ALL = "multi-all"
    MULTI_LAST = "multi-last"

    @property
    def multi(self) -> bool:
        return self is not Target.SINGLE
