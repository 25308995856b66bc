"""Run ROS 2 processes where DDS cannot leave this machine: a loopback-only network namespace.

DDS discovery multicasts on every interface it sees. A process started through :func:`loopback_argv`
sees only ``lo`` (``unshare -n``, then ``ip link set lo up``), and :func:`ros_env` also sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so nothing is sent to any other address. Processes that
must talk to each other have to share one namespace: start one process through :func:`loopback_argv`
and let it start the others. Needs root (CI runs as root), ``unshare`` and ``ip``.

Nothing here imports ROS.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

NAMESPACE_GUARD = "TAPNET_LOOPBACK_NETNS"
"""Set to "1" in processes started inside the loopback-only namespace, so they do not nest another."""
_ENTER_SCRIPT = 'ip link set lo up && exec "$@"'


def ros_env(**extra: str) -> dict[str, str]:
    """The environment a ROS process of this venv needs: ament index, loopback discovery, Fast DDS.

    ``AMENT_PREFIX_PATH`` is the venv, where the wheels and our interfaces are installed; the wheels' own
    ``.pth`` hook adds ``<venv>/lib`` to ``LD_LIBRARY_PATH`` when Python starts.
    """
    prefix = sys.prefix
    env = dict(os.environ)
    ament = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p and p != prefix]
    env.update(AMENT_PREFIX_PATH=os.pathsep.join([prefix, *ament]),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
    env.update(extra)
    return env


def loopback_argv(argv: list[str]) -> list[str]:
    """``argv`` wrapped to run in a new network namespace whose only interface is ``lo``, brought up."""
    return ["unshare", "--net", "sh", "-c", _ENTER_SCRIPT, "tapnet-loopback", *argv]


def in_loopback_namespace() -> bool:
    """Whether this process sees no network interface but ``lo``.

    Read from ``/proc/net/dev``, which follows the reader's namespace; ``/sys/class/net`` stays the host's
    until sysfs is mounted again.
    """
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return [line.split(":")[0].strip() for line in lines] == ["lo"]


def loopback_unavailable() -> str | None:
    """Why a loopback-only namespace cannot be made here, or None when it can."""
    missing = [tool for tool in ("unshare", "ip") if shutil.which(tool) is None]
    if missing:
        return f"{' and '.join(missing)} not found (Debian: apt-get install util-linux iproute2)"
    probe = subprocess.run(loopback_argv(["true"]), capture_output=True, text=True, timeout=10)
    if probe.returncode != 0:
        return f"cannot make a loopback-only network namespace (needs root): {probe.stderr.strip()}"
    return None


def reexec_in_loopback(argv: list[str] | None = None) -> None:
    """Replace this process by ``argv`` (default: this command line) inside a loopback-only namespace.

    For an entry point that creates ROS nodes: call it first thing in ``main``. A process already inside
    one (the guard variable is set) returns at once and runs on.
    """
    if os.environ.get(NAMESPACE_GUARD) == "1":
        return
    command = loopback_argv(list(argv if argv is not None else sys.orig_argv))
    os.execvpe(command[0], command, ros_env(**{NAMESPACE_GUARD: "1"}))


def run_in_loopback(argv: list[str], timeout_s: float, cwd: Path | None = None,
                    **extra_env: str) -> subprocess.CompletedProcess:
    """Run ``argv`` to completion in a fresh loopback-only namespace with :func:`ros_env`; capture text."""
    return subprocess.run(loopback_argv(argv), env=ros_env(**{NAMESPACE_GUARD: "1"}, **extra_env), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout_s)


def require_loopback_namespace() -> None:
    """For tests: skip, saying why, when no loopback-only namespace can be made on this machine."""
    import pytest

    reason = loopback_unavailable()
    if reason is not None:
        pytest.skip(reason)
