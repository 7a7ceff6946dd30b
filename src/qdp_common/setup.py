from glob import glob

from setuptools import find_packages, setup

package_name = "qdp_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        # The project's config files (config/ is a symlink to the repository's config/), for installs
        # that run without a checkout: qdp_common.paths.config_dir() falls back to this copy.
        (f"share/{package_name}/config", sorted(glob("config/*.xml") + glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="qdp maintainers",
    maintainer_email="qdp@example.com",
    description="Shared helpers of qdp: config, paths, localhost DDS, the camera model and coverage, node plumbing.",
    license="Apache-2.0",
    entry_points={
        # Executables are "<role>_node = qdp_common.ros.<role>_node:main" (house style); colcon installs
        # them into <install>/lib/qdp_common/ and scripts/setup.sh links them into .venv/bin.
        "console_scripts": [
            "qdp_dds_env = qdp_common.dds:main",
        ],
    },
)
