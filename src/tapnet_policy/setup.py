"""ament_python package tapnet_policy; also installable with `pip install -e`."""
from setuptools import find_packages, setup

PACKAGE = "tapnet_policy"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tapnet maintainers",
    maintainer_email="maintainers@tapnet.dev",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "tapnet-bench = tapnet_policy.bench:main",
        "tapnet-speed-bench = tapnet_policy.speed_bench:main",
        "tapnet-physics-check = tapnet_policy.physics_check:main",
        "tapnet-bench-table = tapnet_policy.bench_table:main",
        "tapnet-train = tapnet_policy.ppo:main",
        "tapnet-cell = tapnet_policy.nodes.launch_cell:main",
        "tapnet-cell-bench = tapnet_policy.nodes.cell_bench:main",
        "tapnet-policy-node = tapnet_policy.nodes.policy_node:main",
        "tapnet-cell-orchestrator = tapnet_policy.nodes.orchestrator_node:main",
        "tapnet-recorder = tapnet_policy.nodes.recorder_node:main",
        "tapnet-bag-play = tapnet_policy.nodes.bag_player_node:main",
        "tapnet-pick-bench = tapnet_policy.nodes.pick_bench:main",
    ]},
)
