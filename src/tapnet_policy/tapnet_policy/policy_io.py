"""Loading an exported TAP-Net++ actor without knowing how it was serialised.

``load_policy(path)`` returns a :class:`LoadedActor`, a scorer in the sense of
:mod:`tapnet_policy.learned`. TorchScript (deprecated upstream in favour of ``torch.export``) stays
behind this one function, so moving the files to another format changes nothing for the callers.
"""
from __future__ import annotations

import json
import os
import warnings

import torch

from .export import META_FILE
from .features import EMS_FEATURES, EMS_FEATURES_OF_LAYOUT, LAYOUT_VERSION, PAIR_FEATURES_OF_LAYOUT


class ModelFileError(ValueError):
    """A model file that is missing, unreadable, or made for another feature layout."""


class LoadedActor:
    """An exported actor: ``actor(**collate(batch)) -> (B, Ns * M)`` logits; ``meta`` its metadata.

    A model of an earlier layout that this code still serves reads only its own EMS and pair features.
    """

    def __init__(self, module, meta: dict):
        self._module = module
        self.meta = meta
        self._ems_features = EMS_FEATURES_OF_LAYOUT[meta["layout_version"]]
        self._pair_features = PAIR_FEATURES_OF_LAYOUT[meta["layout_version"]]

    def __call__(self, **batch) -> torch.Tensor:
        batch["ems"] = batch["ems"][..., :self._ems_features]
        batch["pairs"] = batch["pairs"][..., :self._pair_features]
        return self._module(**batch)


def load_policy(path: str) -> LoadedActor:
    """Load the actor at ``path``; ``ModelFileError`` says what is wrong with a bad file."""
    if not os.path.isfile(path):
        raise ModelFileError(f"{path}: no such model file")
    extra = {META_FILE: ""}
    try:
        with warnings.catch_warnings():  # the deprecation is what this module exists to contain
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(path, map_location="cpu", _extra_files=extra)
    except (RuntimeError, ValueError) as e:
        raise ModelFileError(f"{path}: not a readable TAP-Net++ model file ({str(e).splitlines()[0]})") from e
    try:
        meta = json.loads(extra[META_FILE])
    except json.JSONDecodeError:
        raise ModelFileError(f"{path}: has no {META_FILE} metadata; not exported by tapnet_policy.export")
    version = meta.get("layout_version")
    if version not in PAIR_FEATURES_OF_LAYOUT:
        raise ModelFileError(f"{path}: made for observation layout {version}, this code reads layouts "
                             f"{sorted(PAIR_FEATURES_OF_LAYOUT)} (current {LAYOUT_VERSION}); retrain "
                             f"or use a matching tapnet_policy")
    module.eval()
    return LoadedActor(module, meta)


def exported_weights(path: str, pair_inputs: int) -> dict:
    """The full network's state dict (actor and critic) inside the exported model at ``path``,
    for fine-tuning a network whose pair MLP reads ``pair_inputs`` values; ``ModelFileError`` as
    :func:`load_policy`.

    A model of an earlier layout gets zero weights for the EMS and pair features it never read, and
    one without the joint pair inputs zero weights for ``S_j`` and ``T_k``, so the fine-tuning starts
    from exactly the old model's choices. All come after the old inputs, so zero columns appended
    cover each.
    """
    loaded = load_policy(path)
    weights = {name.removeprefix("net."): value for name, value in loaded._module.state_dict().items()}
    first = weights["rest.0.weight"]
    old = PAIR_FEATURES_OF_LAYOUT[loaded.meta["layout_version"]]
    if first.shape[1] > pair_inputs or (first.shape[1] > old and pair_inputs != first.shape[1]):
        raise ModelFileError(f"{path}: its pair MLP reads {first.shape[1]} values, the network to "
                             f"fine-tune {pair_inputs}; only a model without joint pair inputs can "
                             f"be widened")
    weights["rest.0.weight"] = _widened(first, pair_inputs)
    weights["space_encoder.0.weight"] = _widened(weights["space_encoder.0.weight"], EMS_FEATURES)
    return weights


def _widened(weight: torch.Tensor, inputs: int) -> torch.Tensor:
    """``weight`` with zero columns appended up to ``inputs``."""
    return torch.cat([weight, weight.new_zeros(weight.shape[0], inputs - weight.shape[1])], dim=1)
