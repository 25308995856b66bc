"""`tools/density_needed.py`: the ΔN_t and C a cap on container density allows."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from tapnet_policy import bench

_spec = importlib.util.spec_from_file_location(
    "density_needed", Path(__file__).resolve().parents[1] / "tools" / "density_needed.py")
density = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(density)


def test_at_density__counts_the_containers_a_cap_forces():
    volumes = np.array([1.5, 1.9, 2.2])  # bounds 2, 2, 3 containers
    row = density.at_density(volumes, 0.8)  # needs 2, 3, 3
    assert row["delta_N_t"] == pytest.approx(1 / 3)
    assert row["C"] == pytest.approx((1.5 / 2 + 1.9 / 3 + 2.2 / 3) / 3)
    assert density.at_density(volumes, 1.0)["delta_N_t"] == 0
    with pytest.raises(ValueError, match="not in"):
        density.at_density(volumes, 1.2)


def test_main__reads_a_real_multi_last_run_and_refuses_a_single_one(tmp_path, capsys):
    multi, single = tmp_path / "m.json", tmp_path / "s.json"
    for path, target in ((multi, "multi-last"), (single, "single")):
        assert bench.main(["--generate", "rand", "--count", "3", "--boxes", "10", "--seed", "2", "--target", target,
                           "--policy", "greedy-ems", "--quiet", "--out", str(path)]) == 0
    out = tmp_path / "d.json"
    assert density.main([str(multi), "--densities", "0.5", "1.0", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    run = json.loads(multi.read_text())["instances"]
    assert result["instances"] == 3
    # at density 1 a container takes a whole container's volume: the bound itself, ΔN_t 0
    assert result["rows"][1]["delta_N_t"] == 0
    volumes = [r["C"] * r["N_t"] for r in run]
    assert result["rows"][0]["C"] == pytest.approx(np.mean([v / np.ceil(v / 0.5 - 1e-9) for v in volumes]))
    assert "no container fuller than 0.50" in capsys.readouterr().out
    assert density.main([str(single)]) == 2
    assert "single-container" in capsys.readouterr().err
