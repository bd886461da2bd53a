import os

from setuptools import find_packages, setup

PACKAGE = "contour_monitor"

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
    description=("Contour and tracking error of a CNC feed-drive emulator, live and from recordings."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "monitor = contour_monitor.monitor_node:main",
            "recorder = contour_monitor.recorder_node:main",
        ],
    },
)
