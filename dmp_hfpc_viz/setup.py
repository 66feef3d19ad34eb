from setuptools import find_packages, setup

package_name = "dmp_hfpc_viz"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # Configuration lives in the repository's top-level config/.
        ("share/" + package_name + "/config", [f"../config/{name}" for name in ["viz.yaml", "foxglove_layout.json"]]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dmp_hfpc developers",
    maintainer_email="dmp-hfpc@users.noreply.github.com",
    description="Live view of dmp_hfpc in Foxglove",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "foxglove = dmp_hfpc_viz.foxglove_node:main",
        ],
    },
)
