import os

from setuptools import find_packages, setup

PACKAGE = "cnc_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CNC feed-drive emulator maintainers",
    maintainer_email="maintainers@cnc-feed-drive-emulator.invalid",
    description="ROS 2 plumbing of the CNC feed-drive emulator: the topic and QoS contract, the CDR wire codec, the lockstep wait set, polled spin, parameter descriptors from the schema, the node process harness.",
    license="Apache-2.0",
)
