from setuptools import find_namespace_packages, setup

PACKAGE = "grasp_msgs_py"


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
    ],
    # ROS convention: real dependencies come from package.xml / requirements.txt
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Grasp stack team",
    maintainer_email="grasp@example.com",
    description="Shared definitions of the grasp stack.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "grasp_topic = grasp_msgs_py.topic_tool:main",
        ],
    },
)
