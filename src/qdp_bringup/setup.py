from setuptools import find_packages, setup

package_name = "qdp_bringup"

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
    description="Bring-up of the qdp node graph as processes, the rosbag2 recorder (rosbags), bag repair and the "
                "run report.",
    license="Apache-2.0",
    entry_points={
        # colcon installs these into <install>/lib/qdp_bringup/ and scripts/setup.sh links them into .venv/bin.
        "console_scripts": [
            "qdp_bringup = qdp_bringup.core.launch:main",
            "recorder_node = qdp_bringup.ros.recorder_node:main",
            "arm_container = qdp_bringup.ros.arm_container:main",
            "qdp_bag_repair = qdp_bringup.core.bag:main",
            "qdp_bag_report = qdp_bringup.core.report:main",
        ],
    },
)
