"""`tools/search_gain_by_step.py`: the search's margin over argmax at each decision."""
import importlib.util
import json
from pathlib import Path

import pytest

from tapnet_policy.bench import run_benchmark
from tapnet_policy.env import EnvConfig
from tapnet_policy.instances import make_instances
from tapnet_policy.policies import make_policy
from tapnet_policy.settings import Target

_spec = importlib.util.spec_from_file_location(
    "search_gain_by_step", Path(__file__).resolve().parents[1] / "tools" / "search_gain_by_step.py")
gain = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gain)

MODEL = str(Path(__file__).resolve().parents[1] / "models" / "tapnet-pp-rand-multi-last.pt")


def test_search_gain__plays_the_search_and_counts_every_decision_by_container_placement(tmp_path):
    out = tmp_path / "gain.json"
    assert gain.main([MODEL, "--count", "2", "--boxes", "16", "--seed", "3", "--target", "multi-last",
                      "--k", "3", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    decisions = doc["decisions"]
    assert sum(r["decisions"] for r in doc["by_placement"]) == len(decisions) == 32  # every box placed
    assert all(r["margin_C"] == 0 for r in decisions if not r["left_argmax"])
    assert all(r["margin_containers"] > 0 or r["margin_C"] >= 0 for r in decisions)
    assert {r["placement"] for r in decisions if r["container"] > 0} & {0}  # a second container opened
    searched = run_benchmark(make_instances("rand", 2, 16, 3), make_policy(f"tapnet++-search:{MODEL}@3"),
                             EnvConfig(target=Target.MULTI_LAST), progress=False)
    assert doc["search_C"] == pytest.approx(searched["summary"]["C"]["mean"])
