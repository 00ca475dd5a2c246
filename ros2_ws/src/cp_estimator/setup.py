from glob import glob

from setuptools import setup

package_name = "cp_estimator"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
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
            "estimator = cp_estimator.estimator_node:main",
            "recorder = cp_estimator.recorder_node:main",
            "replay = cp_estimator.replay:main",
            "bag_repair = cp_estimator.bag_repair:main",
            "fleet = cp_estimator.fleet:main",
        ],
    },
)
