"""The orchestrator's service calls over real rclpy in a loopback-only namespace: a reply that does not come
within ``answer_s`` is given up, and the late reply is not taken for the next call's.

pytest starts ``python test_ros_orchestrator_calls.py probe OUT`` in a fresh namespace (``ros_support``); it
runs an :class:`OrchestratorNode` beside a stand-in policy service whose first answer comes late (as a
reply lost and never sent would look to the caller), and prints what the calls got.
"""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402  (this folder is no package)

LATE_S = 3.0
"""How long the stand-in policy takes over its first request."""
ANSWER_S = 1.0
"""What the probe's first call waits for a reply."""


def test_orchestrator_call__gives_up_a_late_reply_and_the_next_call_gets_its_own(tmp_path_factory):
    _, seen = ros_support.run_probe(__file__, tmp_path_factory, timeout_s=90)
    assert seen["first"] == "TimeoutError: no answer from get_next_pick"
    assert ANSWER_S <= seen["first_s"] < LATE_S  # given up at answer_s, not at the late reply
    assert seen["pending_after_first"] == 0  # the given-up request is forgotten
    assert seen["second"] == "request 2"  # not the late reply to request 1, which came while it waited
    assert seen["requests_served"] == 2


def probe_main(out: str) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from tapnet_interfaces.srv import GetNextPick
    from tapnet_policy.nodes.orchestrator_node import OrchestratorNode, spin_until_shutdown

    rclpy.init()
    served = []

    def answer(request, response):
        served.append(request.scene_sequence)
        if len(served) == 1:
            time.sleep(LATE_S)
        response.message = f"request {request.scene_sequence}"
        return response

    policy = rclpy.create_node("stand_in_policy")
    policy.create_service(GetNextPick, "get_next_pick", answer)
    orchestrator = OrchestratorNode()
    spinners = []
    for node in (policy, orchestrator):  # apart, so that the late answer does not hold up the caller's spin
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinners.append(threading.Thread(target=spin_until_shutdown, args=(executor,), daemon=True))
        spinners[-1].start()
    try:
        seen = {}
        start = time.monotonic()
        try:
            orchestrator.call(orchestrator.policy, GetNextPick.Request(scene_sequence=1), "get_next_pick", ANSWER_S)
            seen["first"] = "answered"
        except TimeoutError as error:
            seen["first"] = f"TimeoutError: {error}"
        seen["first_s"] = time.monotonic() - start
        seen["pending_after_first"] = len(orchestrator.policy._pending_requests)
        reply = orchestrator.call(orchestrator.policy, GetNextPick.Request(scene_sequence=2), "get_next_pick")
        seen["second"], seen["requests_served"] = reply.message, len(served)
        ros_support.report_probe(seen)
    finally:  # as the orchestrator's main ends
        rclpy.try_shutdown()
        for spinner in spinners:
            spinner.join(timeout=5)
        for node in (policy, orchestrator):
            node.destroy_node()


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
