from setuptools import find_packages, setup

package_name = "dmp_hfpc_learning"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # Configuration lives in the repository's top-level config/.
        ("share/" + package_name + "/config", [f"../config/{name}" for name in ['recorder.yaml', 'dmp_server.yaml']]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dmp_hfpc developers",
    maintainer_email="dmp-hfpc@users.noreply.github.com",
    description="Demonstration recorder/segmenter and DMP server of dmp_hfpc",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "recorder = dmp_hfpc_learning.recorder_node:main",
            "start_recording = dmp_hfpc_learning.clients:start_recording",
            "stop_recording = dmp_hfpc_learning.clients:stop_recording",
            "dmp_server = dmp_hfpc_learning.dmp_server_node:main",
            "segment = dmp_hfpc_learning.clients:segment",
            "learn = dmp_hfpc_learning.clients:learn",
            "execute = dmp_hfpc_learning.clients:execute",
            "list_tasks = dmp_hfpc_learning.clients:list_tasks",
            "reindex = dmp_hfpc_learning.clients:reindex",
        ],
    },
)
