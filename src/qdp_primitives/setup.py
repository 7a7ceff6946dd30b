from setuptools import find_packages, setup

package_name = "qdp_primitives"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="qdp maintainers",
    maintainer_email="qdp@example.com",
    description=("Pick-and-place, drag and dynamic cloth primitives under Cartesian impedance control, with their "
                 "ROS action server."),
    license="Apache-2.0",
    entry_points={
        # Executables are "<role>_node = qdp_primitives.ros.<role>_node:main" (house style); colcon installs
        # them into <install>/lib/qdp_primitives/ and scripts/setup.sh links them into .venv/bin.
        "console_scripts": [
            "primitives_node = qdp_primitives.ros.primitives_node:main",
        ],
    },
)
