"""Exporting a trained actor: TorchScript file with its metadata, and the models folder's manifest.

The ``.pt`` file carries the extra file :data:`META_FILE`: JSON with ``layout_version`` (the
:mod:`tapnet_policy.features` layout the model reads) and what the trainer knew (setting, command,
seed, minutes). ``manifest.json`` beside it lists every shipped model::

    {"format": "tapnet.models/v1",
     "models": {"<file>.pt": {"layout_version", "setting": {"source", "target", "boxes"}, "command",
                              "seed", "training_minutes", ..., "benchmark": {...}}}}

``python -m tapnet_policy.export MODEL.pt`` runs the benchmark (``make_instances(source, 200, boxes,
seed=0)``, argmax) and records the result in the manifest; ``--serves KIND-TARGET ...`` records the
other settings plain ``tapnet++`` / ``tapnet`` should use the model for (see
:func:`tapnet_policy.policies.shipped_model`).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

import torch

from .features import LAYOUT_VERSION
from .files import write_json
from .network import Actor, TapNetPP

META_FILE = "tapnet.json"
"""Name of the metadata entry among the TorchScript file's extra files."""
MANIFEST_FORMAT = "tapnet.models/v1"
"""Value of the manifest's ``format`` key."""


def manifest_path(model_path: str) -> str:
    """The manifest of the folder ``model_path`` lies in."""
    return os.path.join(os.path.dirname(os.path.abspath(model_path)), "manifest.json")


def read_manifest(path: str) -> dict:
    """The manifest at ``path``, or an empty one if there is none yet."""
    if not os.path.exists(path):
        return {"format": MANIFEST_FORMAT, "models": {}}
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    if doc.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path}: format {doc.get('format')!r} is not {MANIFEST_FORMAT!r}")
    return doc


def update_manifest(model_path: str, entry: dict) -> None:
    """Merge ``entry`` into the manifest record of ``model_path`` (keyed by its file name)."""
    path = manifest_path(model_path)
    doc = read_manifest(path)
    name = os.path.basename(model_path)
    doc["models"][name] = {**doc["models"].get(name, {}), **entry}
    write_json(path, doc)


def export_actor(net: TapNetPP, path: str, meta: dict) -> None:
    """Script ``net``'s actor to ``path`` with ``meta`` (plus the layout version) and list it."""
    meta = {"layout_version": LAYOUT_VERSION, **meta}
    with warnings.catch_warnings():  # TorchScript is deprecated; policy_io hides it from callers
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.script(Actor(net.eval()))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    scripted.save(path, _extra_files={META_FILE: json.dumps(meta)})
    update_manifest(path, meta)


def main(argv=None) -> int:
    from .bench import run_benchmark
    from .env import EnvConfig
    from .instances import make_instances
    from .policies import make_policy
    from .settings import Target

    p = argparse.ArgumentParser(prog="python -m tapnet_policy.export",
                                description="benchmark an exported model and record it in the manifest")
    p.add_argument("model")
    p.add_argument("--count", type=int, default=200)
    p.add_argument("--serves", nargs="*", default=None, metavar="KIND-TARGET",
                   help="settings besides its own that the shipped model is used for")
    args = p.parse_args(argv)
    entry = read_manifest(manifest_path(args.model))["models"][os.path.basename(args.model)]
    setting = entry["setting"]
    if args.serves is not None:
        for name in args.serves:
            kind, _, target = name.partition("-")
            if kind not in ("fix", "rand", "ppsg") or target not in [t.value for t in Target]:
                p.error(f"--serves {name!r} is not KIND-TARGET (e.g. fix-single, ppsg-multi-all)")
        update_manifest(args.model, {"serves": sorted(args.serves)})
    instances = make_instances(setting["source"], args.count, setting["boxes"], seed=0)
    policy = ("tapnet:" if entry.get("action", "pair") == "state" else "tapnet++:") + args.model
    doc = run_benchmark(instances, make_policy(policy), EnvConfig(target=Target(setting["target"])))
    summary = {key: {k: round(v, 4) if v is not None else None for k, v in stat.items()}
               for key, stat in doc["summary"].items()}
    update_manifest(args.model, {"benchmark": {
        "instances": f"make_instances({setting['source']!r}, {args.count}, {setting['boxes']}, seed=0)",
        "decoding": "argmax", "summary": summary}})
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
