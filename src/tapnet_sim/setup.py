"""ament_python package tapnet_sim; also installable with `pip install -e`."""
from setuptools import find_packages, setup

PACKAGE = "tapnet_sim"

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
        "tapnet-sim = tapnet_sim.cli:main",
        "tapnet-sim-bench = tapnet_sim.bench:main",
        "tapnet-sim-node = tapnet_sim.nodes.sim_node:main",
    ]},
)
