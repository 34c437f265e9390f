"""Packaging of the ament_python package (colcon on a native install, pip in the project venv)."""

from setuptools import find_packages, setup

PACKAGE = "prefmpc_plant"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    include_package_data=True,
    package_data={PACKAGE: ["py.typed", "models/*.yaml", "models/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="prefmpc maintainers",
    maintainer_email="maintainers@prefmpc.dev",
    description="Plants (linear, MuJoCo, a user's own), the plant registry and the plant node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["plant = prefmpc_plant.plant_node:main"]},
)
