"""Keep DDS on this machine: re-run a command inside a network namespace whose only interface is ``lo``.

The tests (``test/ros_support.py``) use it too. The recipe: ``unshare --net``, ``ip link set lo up``, and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. No ROS import.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO_CONFIG_DIR = Path(__file__).resolve().parents[4] / "config"
"""The repository's ``config/`` beside an editable install (the cell's parameters, the Fast DDS profile)."""
FASTDDS_PROFILES = REPO_CONFIG_DIR / "fastdds.xml"
"""Fast DDS profile of every node started here (heartbeat timing)."""
GUARD = "TAPNET_LOOPBACK_NETNS"
"""Set to "1" inside the namespace, so a process does not nest another."""
_ENTER = 'ip link set lo up && exec "$@"'


def ros_env(**extra: str) -> dict[str, str]:
    """This environment plus the venv's ament prefix, loopback discovery and Fast DDS."""
    env = dict(os.environ)
    ament = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p and p != sys.prefix]
    env.update(AMENT_PREFIX_PATH=os.pathsep.join([sys.prefix, *ament]), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION=env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    # Camera frames are megabytes: best-effort UDP fragments get lost; shared memory (and TCP) carry them.
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "LARGE_DATA")
    # Reliable deliveries acknowledged within milliseconds, not at Fast DDS's 3 s heartbeat (the file says why).
    if FASTDDS_PROFILES.is_file():  # an installed package has no repository beside it: the image sets it
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILES))
    env.update(extra)
    return env


def in_loopback_namespace() -> bool:
    """Whether this process sees no network interface but ``lo`` (read from /proc/net/dev)."""
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return [line.split(":")[0].strip() for line in lines] == ["lo"]


def wrapped(argv: list[str]) -> list[str]:
    """``argv`` to run in a fresh loopback-only namespace."""
    return ["unshare", "--net", "sh", "-c", _ENTER, "tapnet-loopback", *argv]


def unavailable() -> str | None:
    """Why no loopback-only namespace can be made here, or None."""
    missing = [tool for tool in ("unshare", "ip") if shutil.which(tool) is None]
    if missing:
        return f"{' and '.join(missing)} not found (Debian: apt-get install util-linux iproute2)"
    probe = subprocess.run(wrapped(["true"]), capture_output=True, text=True, timeout=10)
    return None if probe.returncode == 0 else f"unshare -n failed (needs root): {probe.stderr.strip()}"


def enter(argv: list[str] | None = None) -> None:
    """Replace this process by ``argv`` (default: this command line) inside a loopback-only namespace; return
    at once when already inside one. Exits with a reason when none can be made."""
    if os.environ.get(GUARD) == "1" and in_loopback_namespace():
        return
    reason = unavailable()
    if reason is not None:
        sys.exit(f"tapnet: refusing to start ROS nodes outside a loopback-only network namespace: {reason}")
    command = wrapped(list(argv if argv is not None else sys.orig_argv))
    os.execvpe(command[0], command, ros_env(**{GUARD: "1"}))
