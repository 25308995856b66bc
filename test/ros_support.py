"""Run ROS 2 processes in tests where DDS cannot leave this machine: a loopback-only network namespace.

The recipe itself (``unshare -n``, ``ip link set lo up``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
lives in :mod:`tapnet_policy.nodes.loopback`, which ``tapnet-cell`` uses too; this module adds what
tests need on top. Processes that must talk to each other have to share one namespace: start one
through :func:`run_in_loopback` and let it start the others. Needs root (CI runs as root).

Nothing here imports ROS.
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

from tapnet_policy.nodes import service_call
from tapnet_policy.nodes.loopback import GUARD, in_loopback_namespace, ros_env, unavailable, wrapped

__all__ = ["in_loopback_namespace", "ros_env", "run_in_loopback", "run_probe", "report_probe", "stop", "asking",
           "require_loopback_namespace", "require_ros_modules", "require_ros_graph"]

PROBE = "PROBE "
"""Prefix of the line a probe script reports its findings on."""


def run_in_loopback(argv: list[str], timeout_s: float, cwd: Path | None = None,
                    **extra_env: str) -> subprocess.CompletedProcess:
    """Run ``argv`` to completion in a fresh loopback-only namespace with ``ros_env``; capture text."""
    return subprocess.run(wrapped(argv), env=ros_env(**{GUARD: "1"}, **extra_env), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout_s)


def run_probe(script: str, tmp_path_factory, timeout_s: float) -> tuple[Path, dict]:
    """Run ``script probe OUT`` in a loopback-only namespace, ``OUT`` a fresh folder (logs under
    ``OUT/ros_log``); returns ``OUT`` and the JSON of the script's last ``PROBE {...}`` line, fails the
    test with the script's output tails otherwise, and skips it where no ROS graph can run."""
    require_ros_graph()
    out = tmp_path_factory.mktemp(Path(script).stem)
    done = run_in_loopback([sys.executable, script, "probe", str(out)], timeout_s=timeout_s,
                           ROS_LOG_DIR=str(out / "ros_log"))
    lines = [line for line in done.stdout.splitlines() if line.startswith(PROBE)]
    assert done.returncode == 0 and lines, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return out, json.loads(lines[-1][len(PROBE):])


def report_probe(seen: dict) -> None:
    """Print a probe script's findings for :func:`run_probe`."""
    print(PROBE + json.dumps(seen), flush=True)


def asking(node, timeout_s: float = 30.0, resend_s: float = 3.0):
    """``ask(client, request)`` for a probe that spins ``node`` itself: the reply, the request sent again every
    ``resend_s`` while none comes (:mod:`tapnet_policy.nodes.service_call`: a probe's first calls, made as soon
    as the nodes are up, are the ones whose replies get lost). Only for services that answer a question or do
    the same thing again when asked twice."""
    wait = service_call.spinning(node)

    def ask(client, request):
        return service_call.answer(client, request, wait, timeout_s, resend_s,
                                   log=lambda message: print(f"probe: {message}", file=sys.stderr, flush=True))
    return ask


def stop(processes: list[subprocess.Popen], grace_s: float = 20.0) -> None:
    """SIGTERM the node processes a probe started, and SIGKILL any still running after ``grace_s``: one
    left running keeps the probe's output pipe open, and :func:`run_probe` would wait for it until its
    timeout."""
    for process in processes:
        process.terminate()
    for process in processes:
        try:
            process.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def require_loopback_namespace() -> None:
    """For tests: skip, saying why, when no loopback-only namespace can be made on this machine."""
    import pytest

    reason = unavailable()
    if reason is not None:
        pytest.skip(reason)


def require_ros_modules() -> None:
    """For tests that import ROS (rclpy, our messages) but start no node: skip, saying why, where they are not
    installed (a Python without the ros-jazzy-* wheels, which are cp311 only: ``tools/py312_check.sh``)."""
    import pytest

    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed: the ros-jazzy-* wheels of requirements-ros.txt (part of make setup)")
    if importlib.util.find_spec("tapnet_interfaces") is None:
        pytest.skip("tapnet_interfaces is not built: run `.venv/bin/python tools/ros_setup.py` (part of make setup)")


def require_ros_graph() -> None:
    """For tests that start nodes: skip, saying why, without ROS, the built interfaces or a namespace."""
    require_ros_modules()
    require_loopback_namespace()
