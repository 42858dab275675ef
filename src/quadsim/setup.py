from glob import glob

from setuptools import find_packages, setup

package_name = "quadsim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: ["scenarios/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/scenarios", glob("quadsim/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Quadsim developers",
    maintainer_email="quadsim@example.org",
    description="The quadsim command: direct loop, launcher, bag recorder and reader, analysis.",
    license="Apache-2.0",
    # `quadsim sweep --address` submits to a Dask distributed cluster (optional); the live view
    # (`--foxglove`, `quadsim view`) needs the Foxglove SDK.
    extras_require={
        "test": ["pytest", "websockets", "protobuf"],
        "distributed": ["distributed"],
        "live": ["foxglove-sdk"],
    },
    entry_points={
        "console_scripts": [
            "quadsim = quadsim.cli:main",
            "recorder = quadsim.graph.recorder:main",
            "player = quadsim.graph.player:main",
        ],
    },
)
