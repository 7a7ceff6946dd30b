from setuptools import find_packages, setup

package_name = "qdp_policy"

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
    description="Learned primitive and parameter selection policy (DQN) and its ROS node.",
    license="Apache-2.0",
    entry_points={
        # Executables are "<role>_node = qdp_policy.ros.<role>_node:main" (house style); colcon installs
        # them into <install>/lib/qdp_policy/ and scripts/setup.sh links them into .venv/bin.
        "console_scripts": [
            "policy_node = qdp_policy.ros.policy_node:main",
            "qdp_train = qdp_policy.tools.train:main",
            "qdp_evaluate = qdp_policy.tools.evaluate:main",
            "qdp_train_offline = qdp_policy.tools.offline:main",
            "qdp_compare = qdp_policy.tools.compare:main",
            "qdp_probe_place = qdp_policy.tools.probe:main",
            "qdp_report = qdp_policy.tools.results:main",
        ],
    },
)
