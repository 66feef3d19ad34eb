"""The repair of the ROS wheels' hard-coded build prefix (scripts/repair_ros_prefix.py)."""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("repair_ros_prefix", ROOT / "scripts" / "repair_ros_prefix.py")
repair = importlib.util.module_from_spec(spec)
spec.loader.exec_module(repair)

BUILD = "/opt/python/cp311-cp311"


def _fake_venv(root: Path) -> dict[Path, str]:
    files = {
        root / "share/geometry_msgs/cmake/export.cmake":
            f'INTERFACE_INCLUDE_DIRECTORIES "{BUILD}/include/python3.11;'
            f'{BUILD}/lib/python3.11/site-packages/numpy/_core/include"\n',
        root / "share/ament_index/resource_index/parent_prefix_path/rclpy": f"{BUILD}\n",
        root / "lib/cmake/foo/fooConfig.cmake": f'set(_prefix "{BUILD}")\n',
        root / "share/untouched.txt": "nothing to see\n",
    }
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return files


def test_repair_rewrites_specific_paths_before_the_prefix(tmp_path):
    _fake_venv(tmp_path)
    pairs = repair.replacements(str(tmp_path), "/py/include", "/np/include")
    changed = repair.repair_tree(tmp_path, pairs)
    assert len(changed) == 3
    text = (tmp_path / "share/geometry_msgs/cmake/export.cmake").read_text()
    assert text == 'INTERFACE_INCLUDE_DIRECTORIES "/py/include;/np/include"\n'
    assert (tmp_path / "share/ament_index/resource_index/parent_prefix_path/rclpy").read_text() == f"{tmp_path}\n"
    assert (tmp_path / "lib/cmake/foo/fooConfig.cmake").read_text() == f'set(_prefix "{tmp_path}")\n'


def test_repair_is_idempotent(tmp_path):
    _fake_venv(tmp_path)
    pairs = repair.replacements(str(tmp_path), "/py/include", "/np/include")
    repair.repair_tree(tmp_path, pairs)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    mtimes = {p: p.stat().st_mtime_ns for p in before}
    assert repair.repair_tree(tmp_path, pairs) == []
    assert {p: p.read_bytes() for p in before} == before
    assert {p: p.stat().st_mtime_ns for p in before} == mtimes


def test_target_under_build_prefix_is_refused(tmp_path):
    with pytest.raises(ValueError, match="build prefix"):
        repair.replacements(BUILD + "/venv", "/py", "/np")


def test_installed_venv_holds_no_build_prefix():
    venv = Path(os.environ["VIRTUAL_ENV"])
    assert repair.repair_tree(venv, repair.default_pairs(str(venv))) == []
