"""`ros2 run` finds every package's executables (real ros2cli or the fallback)."""
from __future__ import annotations

import shutil

import pytest

from .conftest import ros2

pytestmark = pytest.mark.graph

EXECUTABLES = {
    "dmp_hfpc_sim": ["reset_scene"],
    "dmp_hfpc_control": ["set_mode"],
    "dmp_hfpc_learning": ["recorder", "start_recording", "stop_recording"],
}


def test_ros2_is_on_path():
    assert shutil.which("ros2"), "scripts/env.sh must put a ros2 on PATH"


@pytest.mark.parametrize("package", sorted(EXECUTABLES))
def test_pkg_executables_lists_each_package(package):
    out = ros2("pkg", "executables", package)
    assert out.returncode == 0, out.stderr
    listed = {line.split()[1] for line in out.stdout.splitlines()}
    assert set(EXECUTABLES[package]) <= listed


@pytest.mark.parametrize("package,exe", [(p, e) for p, es in sorted(EXECUTABLES.items())
                                         for e in es if e != "recorder"])
def test_ros2_run_starts_each_client(package, exe):
    out = ros2("run", package, exe, "--help")
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout


def test_client_without_server_fails_clearly():
    out = ros2("run", "dmp_hfpc_control", "set_mode", "hold", "--wait", "0.5",
               "--ros-args", "-r", "__ns:=/nobody_here")
    assert out.returncode == 2
    assert "did not answer" in out.stderr


def test_unknown_package_and_executable():
    out = ros2("run", "no_such_package", "x")
    assert out.returncode != 0 and "Package 'no_such_package' not found" in out.stderr
    out = ros2("run", "dmp_hfpc_sim", "no_such_exe")
    assert out.returncode != 0 and "No executable found" in out.stderr
