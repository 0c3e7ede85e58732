from glob import glob

from setuptools import setup

package_name = "uoais_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    maintainer="uoais-rs developers",
    maintainer_email="uoais-rs@example.invalid",
    description="ROS 2 node for UOAIS-Net on the uoais Python package",
    license="MIT OR Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": ["uoais_node = uoais_ros.node:main"]},
)
