"""`tapnet-pick-bench` end to end: the real policy node and a real client in a loopback-only namespace, a few
calls over 4-box scenes (so one episode ends and the next begins). Checks the JSON, not the timings."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

BOXES, REQUESTS = 4, 6


@pytest.fixture(scope="module", params=["tapnet++", "tapnet++-search@2"])
def figures(request, tmp_path_factory):
    """The bench's JSON with argmax decoding and with the rollout search (its rollouts restore and step copies
    of the node's environment)."""
    ros_support.require_ros_graph()
    out = tmp_path_factory.mktemp("pick_bench")
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.pick_bench", "--requests", str(REQUESTS), "--warmup", "1",
         "--boxes", str(BOXES), "--seed", "2", "--policy", request.param, "--out", str(out / "bench.json")],
        timeout_s=150, ROS_LOG_DIR=str(out / "ros_log"))
    assert done.returncode == 0, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return {**json.loads((out / "bench.json").read_text()), "asked_for": request.param}


def test_pick_bench__every_timed_call_is_answered_with_a_valid_plan(figures):
    assert figures["requests"] == REQUESTS and figures["invalid_plans"] == []
    assert sum(figures["statuses"].values()) == REQUESTS and figures["statuses"]["OK"] >= REQUESTS - 1
    # 1 warm-up + 6 timed calls over 4-box sources: the first source is emptied and a second one started
    assert figures["episodes_started"] == 2
    assert figures["policy"] == figures["asked_for"] and figures["boxes"] == BOXES


def test_pick_bench__figures_are_ordered_and_the_decision_lies_inside_the_round_trip(figures):
    for key in ("round_trip_ms", "decision_ms", "transport_ms"):
        stats = figures[key]
        assert stats["count"] == REQUESTS and 0.0 < stats["p50"] <= stats["p95"] <= stats["max"]
    assert figures["decision_ms"]["max"] < figures["round_trip_ms"]["max"]
    assert len(figures["warmup_round_trip_ms"]) == 1 and figures["p95_met"] in (True, False)
