import os
from glob import glob

from setuptools import find_namespace_packages, setup

PACKAGE = "grasp_bringup"
HERE = os.path.dirname(os.path.abspath(__file__))


def share(folder, pattern):
    """(install dir, files) for share/<pkg>/<folder>, globbed so later additions are picked up."""
    files = sorted(os.path.relpath(f, HERE) for f in glob(os.path.join(HERE, folder, pattern)))
    return [(os.path.join("share", PACKAGE, folder), files)] if files else []


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_namespace_packages(include=[PACKAGE, PACKAGE + ".*"], exclude=["*.__pycache__"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        *share("config", "*.yaml"),
        *share("launch", "*.py"),
    ],
    # ROS convention: real dependencies come from package.xml / requirements.txt
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Grasp stack team",
    maintainer_email="grasp@example.com",
    description="Bringup of the grasp stack: launcher, parameter file, launch file.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "grasp_launch = grasp_bringup.launcher:main",
        ],
    },
)
