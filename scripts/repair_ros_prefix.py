#!/usr/bin/env python3
"""Repair the hard-coded build prefix inside the ROS 2 Jazzy wheels.

The `ros-jazzy-*` wheels are built under `/opt/python/cp311-cp311`, and about a
hundred exported CMake and ament-index files under `$VIRTUAL_ENV/share` (and
`$VIRTUAL_ENV/lib/cmake`) still name that prefix.  colcon then fails at generate
time with "Imported target ... includes non-existent path".  This rewrites those
strings to the paths of the venv that runs this script.

Idempotent: after one pass the build prefix no longer occurs in any file, so a
second pass finds nothing and writes nothing.  Run it after every pip install.
"""
from __future__ import annotations

import argparse
import os
import sys
import sysconfig
from pathlib import Path

BUILD_PREFIX = "/opt/python/cp311-cp311"
# Longest first: the specific include paths must be rewritten before the bare
# prefix, or they would turn into venv paths that do not exist.
BUILD_PYTHON_INCLUDE = BUILD_PREFIX + "/include/python3.11"
BUILD_NUMPY_INCLUDE = BUILD_PREFIX + "/lib/python3.11/site-packages/numpy/_core/include"

SEARCH_DIRS = ("share", "lib/cmake")


def replacements(prefix: str, python_include: str, numpy_include: str) -> list[tuple[str, str]]:
    """Ordered (old, new) string pairs for a target venv."""
    for name, value in (("prefix", prefix), ("python include", python_include),
                        ("numpy include", numpy_include)):
        if BUILD_PREFIX in value:
            raise ValueError(f"{name} {value!r} lies under the build prefix; the repair "
                             "would not be idempotent")
    return [(BUILD_NUMPY_INCLUDE, numpy_include),
            (BUILD_PYTHON_INCLUDE, python_include),
            (BUILD_PREFIX, prefix)]


def repair_tree(root: Path, pairs: list[tuple[str, str]]) -> list[Path]:
    """Rewrite every text file below root/SEARCH_DIRS; return the files changed."""
    needle = BUILD_PREFIX.encode()
    changed: list[Path] = []
    for sub in SEARCH_DIRS:
        base = root / sub
        if not base.is_dir():
            continue
        for path in sorted(base.rglob("*")):
            if not path.is_file() or path.is_symlink():
                continue
            try:
                data = path.read_bytes()
            except OSError:
                continue
            if needle not in data or b"\0" in data:
                continue
            text = data.decode("utf-8")
            for old, new in pairs:
                text = text.replace(old, new)
            path.write_text(text, encoding="utf-8")
            changed.append(path)
    return changed


def default_pairs(prefix: str) -> list[tuple[str, str]]:
    import numpy  # the venv's numpy; only needed for its include dir
    return replacements(prefix, sysconfig.get_paths()["include"], numpy.get_include())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default=os.environ.get("VIRTUAL_ENV", sys.prefix),
                        help="venv to repair (default: $VIRTUAL_ENV or this Python's prefix)")
    args = parser.parse_args(argv)
    prefix = str(Path(args.prefix).resolve())
    changed = repair_tree(Path(prefix), default_pairs(prefix))
    print(f"repair_ros_prefix: {len(changed)} file(s) rewritten under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
