import os
from glob import glob

from setuptools import find_namespace_packages, setup

PACKAGE = "grasp_learning"
HERE = os.path.dirname(os.path.abspath(__file__))


def share(folder, pattern):
    """(install dir, files) for share/<pkg>/<folder>, globbed so later additions are picked up."""
    files = sorted(os.path.relpath(f, HERE) for f in glob(os.path.join(HERE, folder, pattern)))
    return [(os.path.join("share", PACKAGE, folder), files)] if files else []


setup(
    name=PACKAGE,
    version="0.1.0",
    # namespace finder: also takes the module folder before it has an __init__.py
    packages=find_namespace_packages(
        include=[PACKAGE, PACKAGE + ".*"],
        exclude=["*.__pycache__", PACKAGE + ".data", PACKAGE + ".data.*"],
    ),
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
    description="Offline training, evaluation and plotting of grasp policies on the simulator.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "grasp_train = grasp_learning.train:main",
            "grasp_eval = grasp_learning.evaluate:main",
            "grasp_table = grasp_learning.table:main",
            "grasp_report = grasp_learning.report:main",
            "grasp_plot = grasp_learning.plot:main",
            "baseline_search = grasp_learning.baseline_search:main",
            "grasp_study = grasp_learning.study:main",
            "grasp_gate = grasp_learning.gate:main",
            "grasp_training_report = grasp_learning.training_report:main",
        ],
    },
)
