from setuptools import find_packages, setup

package_name = "qdp_ros2cli"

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
    description="qdp's `ros2` command for the pip install: a ros2cli subset on rclpy and rosbags.",
    license="Apache-2.0",
    entry_points={
        # colcon installs it into <venv>/lib/qdp_ros2cli/ and scripts/setup.sh links it into .venv/bin only.
        "console_scripts": ["ros2 = qdp_ros2cli.cli:main"],
    },
)
