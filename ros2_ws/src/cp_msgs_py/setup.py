from setuptools import setup

package_name = "cp_msgs_py"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CP drive-by monitor developers",
    maintainer_email="cp-monitor@example.com",
    description="Interface contract of the CP drive-by monitor.",
    license="Apache-2.0",
)
