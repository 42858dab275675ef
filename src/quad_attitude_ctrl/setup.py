from setuptools import find_packages, setup

package_name = "quad_attitude_ctrl"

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
    description="Robust adaptive inner-loop attitude controller and its ROS 2 node.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "attitude_ctrl_node = quad_attitude_ctrl.attitude_ctrl_node:main",
        ],
    },
)
