import os

from setuptools import find_packages, setup

PACKAGE = "cnc_interpolator"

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
    description=(
        "Jerk-limited toolpath interpolation (lines, arcs, G-code) for the CNC feed-drive emulator."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["interpolator = cnc_interpolator.interpolator_node:main"],
    },
)
