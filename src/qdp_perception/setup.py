from setuptools import find_packages, setup

package_name = "qdp_perception"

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
    description="Cloth perception (masks, coverage, pixel/world conversion) and its ROS node.",
    license="Apache-2.0",
    entry_points={
        # Executables are "<role>_node = qdp_perception.ros.<role>_node:main" (house style); colcon installs
        # them into <install>/lib/qdp_perception/ and scripts/setup.sh links them into .venv/bin.
        "console_scripts": [
            "camera_node = qdp_perception.ros.camera_node:main",
            "coverage_node = qdp_perception.ros.coverage_node:main",
        ],
    },
)
