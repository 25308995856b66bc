"""Call a ROS 2 service and ask again when its reply is lost.

Fast DDS drops a reply to a client whose reply reader the server has not discovered yet: the server waits
about 100 ms for that match, then sends to nobody (rmw_fastrtps pull request 390), and ``wait_for_service``
only says that the client's request writer has met the server. On a loaded machine discovery takes longer
than that, and a first call goes unanswered (the cell probe's calls did in CI). A service that only answers
a question can be asked again safely; forgetting the unanswered request first keeps a late reply to it from
being taken for the next request's.

Callers wait for a future in two ways (spinning the node themselves, or sleeping while an executor thread
spins it), so they pass in how: :func:`spinning` or :func:`sleeping`. No ROS import here.
"""
from __future__ import annotations

import time
from typing import Callable

Wait = Callable[[object, float], None]
"""``wait(future, seconds)``: return once ``future`` is done or ``seconds`` have passed."""


def spinning(node) -> Wait:
    """Wait by spinning ``node`` on the caller's thread (a client whose node nothing else spins)."""
    import rclpy

    return lambda future, seconds: rclpy.spin_until_future_complete(node, future, timeout_sec=seconds)


def sleeping(future, seconds: float) -> None:
    """Wait by polling, for a client whose node an executor spins on another thread."""
    end = time.monotonic() + seconds
    while not future.done() and time.monotonic() < end:
        time.sleep(0.005)


def answer(client, request, wait: Wait, timeout_s: float, resend_s: float | None = None,
           what: str | None = None, log: Callable[[str], None] | None = None):
    """The reply to ``request``, asked again every ``resend_s`` while none comes (``None``: asked once);
    TimeoutError once ``timeout_s`` has passed without one. Each unanswered request is removed from the
    client's pending ones before the next is sent, so only the newest can be answered; ``log`` is told of
    every resend."""
    what = what or client.srv_name
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        future = client.call_async(request)
        wait(future, max(0.0, left if resend_s is None else min(resend_s, left)))
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no answer from {what} within {timeout_s:.3g} s")
        if log is not None:
            log(f"no answer from {what} within {resend_s:g} s, asking again")
