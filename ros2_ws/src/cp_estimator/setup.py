from glob import glob

from setuptools import find_packages, setup

package_name = "cp_estimator"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CP drive-by monitor developers",
    maintainer_email="cp-monitor@example.com",
    description="Contact-point estimation, the estimator node, recorder and replay.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "estimator = cp_estimator.nodes.estimator:main",
            "recorder = cp_estimator.nodes.recorder:main",
            "replay = cp_estimator.commands.replay:main",
            "bag_repair = cp_estimator.bags.repair:main",
            "fleet = cp_estimator.commands.fleet:main",
        ],
    },
)
