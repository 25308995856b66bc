"""ament_python package tapnet_motion; also installable with `pip install -e`."""
from setuptools import find_packages, setup

PACKAGE = "tapnet_motion"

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
        "tapnet-motion-bench = tapnet_motion.bench:main",
        "tapnet-motion-executor = tapnet_motion.nodes.executor_node:main",
    ]},
)
