"""How long a reliable publisher waits for its reader's acknowledgement (``wait_for_all_acked``), with the
cell's Fast DDS profile (``config/fastdds.xml``) and with Fast DDS's defaults.

    .venv/bin/python tools/ack_latency.py [--samples N] [--out F.json]

One publisher at the cell's event QoS (``EVENTS``, as the policy's chosen-pick markers) and one reader
in another process; each sample publishes one small message and times the wait. Prints and writes the
milliseconds of both runs (median, max). Runs itself inside a loopback-only network namespace.

It lives in ``tools/`` because it measures the middleware's settings, not the packing cell.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from tapnet_policy.files import write_json
from tapnet_policy.nodes.loopback import FASTDDS_PROFILES, enter, ros_env

PROFILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"


def read_forever() -> None:
    """The reader: subscribe and spin until killed."""
    import rclpy
    from std_msgs.msg import String
    from tapnet_perception.nodes.convert import EVENTS

    rclpy.init()
    node = rclpy.create_node("ack_reader")
    node.create_subscription(String, "ack_latency", lambda _: None, EVENTS)
    rclpy.spin(node)


def measure(samples: int) -> list[float]:
    """Milliseconds of each sample's wait for the acknowledgement, this process's Fast DDS settings."""
    import rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import String
    from tapnet_perception.nodes.convert import EVENTS

    reader = subprocess.Popen([sys.executable, __file__, "--reader"], env=os.environ.copy())
    rclpy.init()
    node = rclpy.create_node("ack_writer")
    try:
        publisher = node.create_publisher(String, "ack_latency", EVENTS)
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the reader did not match within 30 s")
            time.sleep(0.05)
        time.sleep(1.0)  # discovery settles
        waits = []
        for k in range(samples):
            publisher.publish(String(data=f"sample {k}"))
            start = time.perf_counter()
            if not publisher.wait_for_all_acked(Duration(seconds=10)):
                raise RuntimeError(f"sample {k} was not acknowledged within 10 s")
            waits.append((time.perf_counter() - start) * 1e3)
            time.sleep(0.1)
        return waits
    finally:
        reader.kill()
        node.destroy_node()
        rclpy.shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=10)
    parser.add_argument("--out", help="JSON file of the figures")
    parser.add_argument("--reader", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--run", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.reader:
        read_forever()
        return 0
    enter()
    if args.run:
        print(json.dumps(measure(args.samples)))
        return 0
    figures = {}
    for name, profile in (("cell profile", str(FASTDDS_PROFILES)), ("Fast DDS defaults", None)):
        env = ros_env()
        env.pop(PROFILE_VAR, None)
        if profile:
            env[PROFILE_VAR] = profile
        done = subprocess.run([sys.executable, __file__, "--run", "--samples", str(args.samples)], env=env,
                              capture_output=True, text=True, timeout=120 + 15 * args.samples)
        if done.returncode != 0:
            sys.exit(f"ack_latency: the {name} run failed: {done.stderr[-2000:]}")
        waits = json.loads(done.stdout.strip().splitlines()[-1])
        figures[name] = {"median_ms": round(statistics.median(waits), 2), "max_ms": round(max(waits), 2),
                         "samples": len(waits)}
        print(f"{name}: wait_for_all_acked median {figures[name]['median_ms']} ms, max {figures[name]['max_ms']} ms "
              f"over {len(waits)} samples")
    if args.out:
        write_json(args.out, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
