import os

from setuptools import find_packages, setup

PACKAGE = "axis_servo"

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
        "Axis servo design and runtime after Erkorkmaz & Altintas (2001): Kalman estimator, pole placement, disturbance cancellation, ZPETC, friction feedforward."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["servo = axis_servo.servo_node:main"],
    },
)
