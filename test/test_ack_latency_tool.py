"""`tools/ack_latency.py`: the cell's Fast DDS profile loads and gets reliable samples acknowledged in
milliseconds, where Fast DDS's default heartbeat takes seconds."""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

TOOL = Path(__file__).resolve().parents[1] / "tools" / "ack_latency.py"


def test_ack_latency__the_cell_profile_acknowledges_far_sooner_than_the_defaults(tmp_path):
    ros_support.require_ros_graph()
    out = tmp_path / "ack.json"
    done = ros_support.run_in_loopback([sys.executable, str(TOOL), "--samples", "2", "--out", str(out)],
                                       timeout_s=120, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(out.read_text())
    assert figures["cell profile"]["samples"] == figures["Fast DDS defaults"]["samples"] == 2
    # the default heartbeat is 3 s; the profile's 5 ms: even on a loaded machine an order of magnitude apart
    assert figures["cell profile"]["max_ms"] * 10 < figures["Fast DDS defaults"]["median_ms"]
