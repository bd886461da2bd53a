import os

from setuptools import find_packages, setup

PACKAGE = "cnc_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CNC feed-drive emulator maintainers",
    maintainer_email="maintainers@cnc-feed-drive-emulator.invalid",
    description="Foundation of the CNC feed-drive emulator, no rclpy: the configuration and parameter schema, tick and stamp arithmetic, the program plan, Eq. 32 friction, DAC and encoder.",
    license="Apache-2.0",
)
