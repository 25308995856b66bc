"""The orchestrator's service calls over real rclpy in a loopback-only namespace: a request asked once is
given up at ``timeout_s``, a query is asked again when its reply does not come, and a late reply is never
taken for a later request's.

pytest starts ``python test_ros_orchestrator_calls.py probe OUT`` in a fresh namespace (``ros_support``); it
runs an :class:`OrchestratorNode` beside a stand-in policy service that answers the first request of each
scene late (as a reply lost and never sent would look to the caller), and prints what the calls got.
"""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402  (this folder is no package)

LATE_S = 4.0
"""How long the stand-in policy takes over the first request of each scene."""
TIMEOUT_S = 2.0
"""The orchestrator's ``timeout_s`` in the probe."""
RESEND_S = 1.0
"""What the probe's query waits for a reply before asking again."""


def test_orchestrator_call__gives_up_asks_again_and_never_takes_a_late_reply(tmp_path_factory):
    _, seen = ros_support.run_probe(__file__, tmp_path_factory, timeout_s=90)
    once, query, later = seen["once"], seen["query"], seen["later"]
    assert once["reply"] == f"TimeoutError: no answer from get_next_pick within {TIMEOUT_S:g} s"
    assert TIMEOUT_S <= once["s"] < LATE_S  # given up at timeout_s, not at the late reply
    assert query["reply"] == "reply to request 3"  # its first request (2) was late, the one asked again answered
    assert RESEND_S <= query["s"] < TIMEOUT_S
    assert later["reply"] == "reply to request 4"  # not one of the late replies to requests 1 and 2
    assert [once["pending"], query["pending"], later["pending"]] == [0, 0, 0]  # nothing left waiting
    assert seen["requests_served"] == 4


def probe_main(out: str) -> None:
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from tapnet_interfaces.srv import GetNextPick
    from tapnet_policy.nodes.orchestrator_node import OrchestratorNode, spin_until_shutdown

    rclpy.init(args=["--ros-args", "-p", f"timeout_s:={TIMEOUT_S}"])
    served = []

    def answer(request, response):
        served.append(request.scene_sequence)
        if served.count(request.scene_sequence) == 1:
            time.sleep(LATE_S)
        response.message = f"reply to request {len(served)}"
        return response

    policy = rclpy.create_node("stand_in_policy")
    policy.create_service(GetNextPick, "get_next_pick", answer, callback_group=ReentrantCallbackGroup())
    orchestrator = OrchestratorNode()
    spinners = []
    # apart, so that the late answer holds up neither the caller's spin nor the stand-in's next answer
    for node, executor in ((policy, MultiThreadedExecutor(num_threads=4)), (orchestrator, SingleThreadedExecutor())):
        executor.add_node(node)
        spinners.append(threading.Thread(target=spin_until_shutdown, args=(executor,), daemon=True))
        spinners[-1].start()

    def call(sequence, resend_s=None):
        start = time.monotonic()
        try:
            reply = orchestrator.call(orchestrator.policy, GetNextPick.Request(scene_sequence=sequence),
                                      "get_next_pick", resend_s).message
        except TimeoutError as error:
            reply = f"TimeoutError: {error}"
        return {"reply": reply, "s": time.monotonic() - start, "pending": len(orchestrator.policy._pending_requests)}

    try:
        seen = {"once": call(1), "query": call(2, RESEND_S)}
        time.sleep(LATE_S + 0.5)  # both late replies have come by now
        seen.update(later=call(1), requests_served=len(served))
        ros_support.report_probe(seen)
    finally:  # as the orchestrator's main ends
        rclpy.try_shutdown()
        for spinner in spinners:
            spinner.join(timeout=5)
        for node in (policy, orchestrator):
            node.destroy_node()


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
