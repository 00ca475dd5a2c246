from glob import glob

from setuptools import find_packages, setup

package_name = "cp_sim"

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
    description="Vehicle-bridge interaction simulator and the bridge_pass node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bridge_pass = cp_sim.bridge_pass.node:main",
            "modes = cp_sim.modes_cli:main",
            "study = cp_sim.study.run:main",
            "year = cp_sim.study.year:main",
            "pass_listener = cp_sim.bridge_pass.listener:main",
        ],
    },
)
