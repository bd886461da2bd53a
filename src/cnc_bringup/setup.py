import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "cnc_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
        (os.path.join("share", PACKAGE, "config"), glob("config/*.yaml") + glob("config/*.json")),
        (os.path.join("share", PACKAGE, "launch"), glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CNC feed-drive emulator maintainers",
    maintainer_email="maintainers@cnc-feed-drive-emulator.invalid",
    description=(
        "Configuration, launch files, graph runner and the cnc command line of the CNC feed-drive emulator."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "cnc = cnc_bringup.cli:main",
            "composed_graph = cnc_bringup.container:main",
        ],
    },
)
