"""Play a recorded bag with ``tapnet-bag-play`` into a fresh recorder and count what comes back.

    .venv/bin/python tools/bag_round_trip.py BAG OUT [--rate R]

Checks a real recording end to end (``test/test_bag_play.py`` does it on a small bag): the recorder
subscribes to every topic of BAG with its recorded kind (``tapnet_policy.nodes.bag.kind_of``; a
best-effort camera topic reliably, as the cell's perception reads it), the player publishes BAG at
``R`` times the recorded pace, and the message counts per topic of BAG and of the new bag OUT are
printed side by side. Runs itself inside a loopback-only network namespace.

It lives in ``tools/`` because it is a check of recordings, not part of the packing cell.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time

from rosbags.rosbag2 import Reader

from tapnet_policy.nodes.bag import kind_of
from tapnet_policy.nodes.loopback import enter, ros_env


def counts(path: str) -> dict[str, int]:
    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("bag")
    p.add_argument("out", help="folder of the bag recorded again (must not exist)")
    p.add_argument("--rate", type=float, default=20.0, help="playback speed factor (default 20)")
    args = p.parse_args(argv)
    enter()
    with Reader(args.bag) as reader:
        # The player offers every topic reliable; the recorder reads a best-effort recording reliably too.
        kinds = {c.topic: kind_of(c.ext.offered_qos_profiles[0]) for c in reader.connections}
        topics = [f"{c.topic}|{c.msgtype}|{'reliable' if kinds[c.topic] == 'sensor' else kinds[c.topic]}"
                  for c in reader.connections]
    env = ros_env()
    recorder = subprocess.Popen([sys.executable, "-m", "tapnet_policy.nodes.recorder_node", "--ros-args",
                                 "-p", f"path:={args.out}", "-p", f"topics:=[{','.join(topics)}]"], env=env)
    start = time.time()
    try:
        player = subprocess.run([sys.executable, "-m", "tapnet_policy.nodes.bag_player_node", args.bag,
                                 "--rate", str(args.rate), "--wait-for-subscribers", "60", "--linger", "3"], env=env)
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=30)
    before, after = counts(args.bag), counts(args.out)
    print(json.dumps({"player_exit": player.returncode, "seconds": round(time.time() - start, 1),
                      "recorded": before, "recorded_again": after}, indent=1))
    return 0 if player.returncode == 0 and before == after else 1


if __name__ == "__main__":
    sys.exit(main())
