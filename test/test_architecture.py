"""The layering DEVELOPERS.md fixes: algorithms import no ROS, and imports point one way."""
import ast
import pathlib
import subprocess
import sys

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
PACKAGES = ["tapnet_perception", "tapnet_policy", "tapnet_motion", "tapnet_sim"]
# What each package may import of the others (module prefixes).
ALLOWED = {
    "tapnet_perception": set(),
    "tapnet_policy": {"tapnet_perception"},
    "tapnet_motion": set(),
    "tapnet_sim": {"tapnet_perception", "tapnet_policy.generators", "tapnet_policy.instances"},
}
# Benchmarks may drive the simulated cell to measure a library in it; nothing else may.
BENCH_ALLOWED = {"tapnet_motion.bench": {"tapnet_sim"}, "tapnet_perception.perception_bench": {"tapnet_sim"}}


def modules(package):
    root = SRC / package / package
    for path in sorted(root.rglob("*.py")):
        name = ".".join(path.relative_to(root.parent).with_suffix("").parts)
        yield name.removesuffix(".__init__"), path


def is_node(module: str) -> bool:
    return module.rsplit(".", 1)[-1].endswith("_node") or ".nodes" in module


def imported(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


@pytest.mark.parametrize("package", PACKAGES)
def test_architecture__imports_point_one_way(package):
    for module, path in modules(package):
        for name in imported(path):
            other = name.split(".")[0]
            if other in PACKAGES and other != package:
                allowed = ALLOWED[package] | BENCH_ALLOWED.get(module, set())
                assert any(name == a or name.startswith(a + ".") for a in allowed), \
                    f"{module} imports {name}"


def test_architecture__algorithms_import_without_ros():
    core = [m for p in PACKAGES for m, _ in modules(p) if not is_node(m)]
    blocker = ("import sys\n"
               "class Block:\n"
               "    def find_spec(self, name, path=None, target=None):\n"
               "        if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'tapnet_interfaces'):\n"
               "            raise ImportError('ROS is blocked in this process: ' + name)\n"
               "sys.meta_path.insert(0, Block())\n"
               f"import importlib\nfor m in {core!r}:\n    importlib.import_module(m)\n")
    result = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
