from setuptools import find_packages, setup

package_name = "quad_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Quadsim developers",
    maintainer_email="quadsim@example.org",
    description="ROS 2 node runtime: the lockstep node base, ROS parameters, messages, start-up and stop.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [],
    },
)
