from setuptools import find_packages, setup

package_name = "dmp_hfpc_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dmp_hfpc developers",
    maintainer_email="dmp-hfpc@users.noreply.github.com",
    description="The 1 kHz loop of dmp_hfpc composed in one process",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "loop = dmp_hfpc_bringup.loop:main",
        ],
    },
)
