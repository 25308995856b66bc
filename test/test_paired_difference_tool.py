"""`tools/paired_difference.py`: per-instance differences of two benchmark runs."""
import importlib.util
import json
from pathlib import Path

import pytest

from tapnet_policy import bench

_spec = importlib.util.spec_from_file_location(
    "paired_difference", Path(__file__).resolve().parents[1] / "tools" / "paired_difference.py")
paired = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paired)


def test_paired_difference__of_two_real_runs_matches_their_instances(tmp_path, capsys):
    files = {}
    for policy in ("greedy-ems", "max-contact"):
        files[policy] = tmp_path / f"{policy}.json"
        assert bench.main(["--generate", "rand", "--count", "4", "--boxes", "10", "--seed", "2",
                           "--policy", policy, "--quiet", "--out", str(files[policy])]) == 0
    out = tmp_path / "d.json"
    assert paired.main([str(files["greedy-ems"]), str(files["max-contact"]), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    a, b = (json.loads(files[p].read_text()) for p in ("greedy-ems", "max-contact"))
    diffs = [rb["C"] - ra["C"] for ra, rb in zip(a["instances"], b["instances"])]
    assert result["instances"] == 4
    assert result["mean"] == pytest.approx(sum(diffs) / 4)
    assert result["higher"] == pytest.approx(sum(d > 0 for d in diffs) / 4)
    assert "B - A" in capsys.readouterr().out


def test_paired_difference__runs_on_other_instances_are_refused():
    a = {"instances": [{"id": "x", "C": 0.5}]}
    b = {"instances": [{"id": "y", "C": 0.6}]}
    with pytest.raises(ValueError, match="different instances"):
        paired.paired_difference(a, b)
    with pytest.raises(ValueError, match="no 'delta_N_t'"):
        paired.paired_difference({"instances": [{"id": "x", "delta_N_t": None}]},
                                 {"instances": [{"id": "x", "delta_N_t": 1.0}]}, key="delta_N_t")
