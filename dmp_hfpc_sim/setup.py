from setuptools import find_packages, setup

package_name = "dmp_hfpc_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # Configuration lives in the repository's top-level config/.
        ("share/" + package_name + "/config", [f"../config/{name}" for name in ['sim.yaml']]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dmp_hfpc developers",
    maintainer_email="dmp-hfpc@users.noreply.github.com",
    description="MuJoCo Baxter simulator bridge of dmp_hfpc",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "sim_bridge = dmp_hfpc_sim.sim_bridge_node:main",
            "reset_scene = dmp_hfpc_sim.clients:reset_scene",
            "run_demonstration = dmp_hfpc_sim.clients:run_demonstration",
            "tare = dmp_hfpc_sim.clients:tare",
        ],
    },
)
