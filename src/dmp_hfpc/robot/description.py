"""Robot descriptions: which arm, from which URDF, with which sensor and tool.

One file per arm, config/robots/<name>.yaml, read by `load_description`.  Its fields
(m, kg, rad; frames are the URDF's link names):
- name; urdf: a package://<package>/<path> URI (urdf_packages()) or a file relative to
  the description; remove_links: links (and their joints) taken out of the URDF;
- joints: the controlled joints, in the order of every joint vector (the URDF's other
  joints are locked at 0); base_frame: the root, the frame everything is expressed in;
- flange_frame and sensor_mount {xyz, rpy}: the F/T sensor frame in the flange frame
  (z along the tool); tool: the ToolSpec's fields;
- base_height: the base above the floor; ik_seed: the inverse kinematics' seed for the
  start poses (one value per joint); spring (optional): a GravitySpring's fields;
  base_visuals (optional): boxes and cylinders the simulator draws about the base.

Every error names the file and the field.
"""
from __future__ import annotations

import functools
import importlib.metadata
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

STEEL_DENSITY = 7850.0     # kg/m^3
PLASTIC_DENSITY = 1050.0   # kg/m^3, ABS
# The repository's config/robots (the package is installed editable by scripts/setup.sh).
ROBOTS_DIR = Path(__file__).resolve().parents[3] / "config" / "robots"


@dataclass(frozen=True)
class ToolSpec:
    """F/T sensor, steel shaft and plastic sphere, stacked along the sensor's z axis (m, kg)."""

    sensor_mass: float = 0.35
    sensor_radius: float = 0.04
    sensor_height: float = 0.035
    shaft_radius: float = 0.005
    shaft_length: float = 0.15
    sphere_radius: float = 0.015

    @property
    def shaft_mass(self) -> float:
        return STEEL_DENSITY * np.pi * self.shaft_radius ** 2 * self.shaft_length

    @property
    def sphere_mass(self) -> float:
        return PLASTIC_DENSITY * 4.0 / 3.0 * np.pi * self.sphere_radius ** 3

    @property
    def tip_offset(self) -> float:
        """Distance (m) from the sensor frame to the sphere's centre along z."""
        return self.shaft_length + self.sphere_radius

    def bodies(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(mass, centre of mass in the sensor frame (3,), inertia about it (3, 3)) per part."""
        r, h = self.sensor_radius, self.sensor_height
        sensor_I = self.sensor_mass * np.diag([(3 * r ** 2 + h ** 2) / 12] * 2 + [r ** 2 / 2])
        rs, L = self.shaft_radius, self.shaft_length
        shaft_I = self.shaft_mass * np.diag([(3 * rs ** 2 + L ** 2) / 12] * 2 + [rs ** 2 / 2])
        sphere_I = self.sphere_mass * 0.4 * self.sphere_radius ** 2 * np.eye(3)
        return [(self.sensor_mass, np.array([0, 0, -h / 2]), sensor_I),
                (self.shaft_mass, np.array([0, 0, L / 2]), shaft_I),
                (self.sphere_mass, np.array([0, 0, self.tip_offset]), sphere_I)]

    @cached_property
    def mass_below_sensor(self) -> float:
        """What the sensor carries (kg): shaft and sphere, for gravity compensation of F/T."""
        return self.shaft_mass + self.sphere_mass

    @cached_property
    def com_below_sensor(self) -> np.ndarray:
        """Centre of mass (3,) m of shaft and sphere in the sensor frame (read every tick)."""
        return self.below_sensor()[1]

    def below_sensor(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass kg, centre of mass (3,) m, inertia about it (3, 3)) of shaft + sphere, sensor frame."""
        parts = self.bodies()[1:]
        mass = sum(m for m, _, _ in parts)
        com = sum(m * c for m, c, _ in parts) / mass
        inertia = np.zeros((3, 3))
        for m, c, I in parts:
            d = c - com
            inertia += I + m * (d @ d * np.eye(3) - np.outer(d, d))
        return mass, com, inertia


@dataclass(frozen=True)
class GravitySpring:
    """A passive torsional spring on one joint that the URDF leaves out (Baxter's
    shoulder springs): tau = -stiffness (q - reference) (N m).  The simulator builds it
    as a joint spring, the controller subtracts it."""

    joint: str
    stiffness: float        # N m / rad
    reference: float        # rad


@dataclass(frozen=True)
class BaseVisual:
    """A shape the simulator draws in the base frame (no collision, no mass)."""

    name: str
    type: str                               # "box" (size: half extents) or "cylinder" (radius, half length)
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.5, 0.5, 0.5, 1.0)


@dataclass(frozen=True)
class RobotDescription:
    """An arm as config/robots/<name>.yaml describes it (the module docstring)."""

    name: str
    urdf_path: Path
    joints: tuple[str, ...]
    base_frame: str
    flange_frame: str
    sensor_xyz: tuple[float, float, float]
    sensor_rpy: tuple[float, float, float]
    tool: ToolSpec
    base_height: float
    ik_seed: tuple[float, ...]
    remove_links: tuple[str, ...] = ()
    spring: GravitySpring | None = None
    base_visuals: tuple[BaseVisual, ...] = field(default=())
    source: Path | None = None              # the file it was read from

    @property
    def urdf_text(self) -> str:
        """The URDF without remove_links and their joints."""
        return _urdf_text(self.urdf_path, self.remove_links)


def urdf_packages() -> dict[str, Path]:
    """Where package:// URIs point: package name -> its folder (the example-robot-data
    wheel installs its robots under share/example-robot-data)."""
    dist = importlib.metadata.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith("package.xml") and "share/example-robot-data" in str(f):
            return {"example-robot-data": Path(dist.locate_file(f)).parent}
    raise FileNotFoundError("the example-robot-data package's share folder was not found")


@functools.cache
def _urdf_text(path: Path, remove: tuple[str, ...]) -> str:
    root = ET.fromstring(path.read_text())
    for link in list(root.findall("link")):
        if link.get("name") in remove:
            root.remove(link)
    for joint in list(root.findall("joint")):
        if joint.find("child").get("link") in remove:
            root.remove(joint)
    return ET.tostring(root, encoding="unicode")


class DescriptionError(ValueError):
    """A robot description that cannot be used; the message names the file and field."""


def resolve_package_uri(uri: str, package_dirs: dict[str, Path]) -> Path | None:
    """The file a package://<name>/<path> URI names, or None if it names no file inside
    that package's directory (unknown package, missing file, or a path leaving it)."""
    if not uri.startswith("package://"):
        return None
    name, _, rest = uri[len("package://"):].partition("/")
    root = package_dirs.get(name)
    if root is None or not rest:
        return None
    path = (root / rest).resolve()
    if not path.is_relative_to(root.resolve()) or not path.is_file():
        return None
    return path


def _resolve_urdf(uri: str, where: Path, fail) -> Path:
    if uri.startswith("package://"):
        package = uri[len("package://"):].partition("/")[0]
        packages = urdf_packages()
        if package not in packages:
            fail("urdf", f"unknown package {package!r} in {uri!r}; known: {sorted(packages)}")
        path = resolve_package_uri(uri, packages)
        if path is None:
            fail("urdf", f"{uri!r} names no file inside the package {package!r} ({packages[package]})")
        return path
    path = (where / uri) if not Path(uri).is_absolute() else Path(uri)
    if not path.is_file():
        fail("urdf", f"{uri!r} names no file ({path})")
    return path


def load_description(name_or_path: str | Path, robots_dir: Path = ROBOTS_DIR) -> RobotDescription:
    """The description of an arm: a name in robots_dir (config/robots/<name>.yaml) or a
    file.  DescriptionError names the field of a missing or bad entry."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = robots_dir / f"{name_or_path}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in robots_dir.glob("*.yaml"))
            raise DescriptionError(f"no robot description {name_or_path!r} in {robots_dir}; known: {known}")
    return _load(path.resolve())


@functools.cache
def _load(path: Path) -> RobotDescription:
    def fail(key: str, why: str):
        raise DescriptionError(f"{path}: {key}: {why}")

    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DescriptionError(f"{path}: cannot be read as YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: must be a mapping of fields, got {type(data).__name__}")
    required = ("name", "urdf", "joints", "base_frame", "flange_frame", "tool", "base_height", "ik_seed")
    for key in required:
        if key not in data:
            fail(key, "missing")
    known = set(required) | {"remove_links", "sensor_mount", "spring", "base_visuals"}
    for key in data:
        if key not in known:
            fail(key, f"unknown field; the fields are {sorted(known)}")

    urdf_path = _resolve_urdf(str(data["urdf"]), path.parent, fail)
    remove = tuple(str(v) for v in data.get("remove_links") or ())
    try:
        root = ET.fromstring(_urdf_text(urdf_path, remove))
    except ET.ParseError as exc:
        fail("urdf", f"{urdf_path} is not valid XML: {exc}")
    links = {link.get("name") for link in root.findall("link")}
    movable = {j.get("name") for j in root.findall("joint") if j.get("type") in ("revolute", "continuous")}
    original_links = {link.get("name") for link in ET.fromstring(urdf_path.read_text()).findall("link")}
    for link in remove:
        if link not in original_links:
            fail("remove_links", f"{link!r} is not a link of the URDF")

    joints = data["joints"]
    if not isinstance(joints, list) or not joints or len(set(joints)) != len(joints):
        fail("joints", f"must be a list of distinct joint names, got {joints!r}")
    for name in joints:
        if name not in movable:
            fail("joints", f"{name!r} is not a revolute joint of the URDF; its revolute joints: {sorted(movable)}")
    for key in ("base_frame", "flange_frame"):
        if data[key] not in links:
            fail(key, f"{data[key]!r} is not a link of the URDF")
    roots = links - {j.find("child").get("link") for j in root.findall("joint")}
    if data["base_frame"] not in roots:
        fail("base_frame", f"{data['base_frame']!r} is not the URDF's root link {sorted(roots)}: everything is "
                           "expressed in the root's frame")

    def numbers(key: str, value, n: int | None = None, positive: bool = False) -> tuple[float, ...]:
        values = value if isinstance(value, (list, tuple)) else [value]
        try:
            out = tuple(float(v) for v in values)
        except (TypeError, ValueError):
            fail(key, f"must be numbers, got {value!r}")
        if n is not None and len(out) != n:
            fail(key, f"must have {n} values, got {len(out)}")
        if not all(math.isfinite(v) for v in out):
            fail(key, f"must be finite, got {value!r}")
        if positive and not all(v > 0 for v in out):
            fail(key, f"must be positive, got {value!r}")
        return out

    tool_data = data["tool"]
    if not isinstance(tool_data, dict):
        fail("tool", f"must be a mapping of {[f.name for f in fields(ToolSpec)]}")
    tool_fields = {f.name for f in fields(ToolSpec)}
    for key in tool_data:
        if key not in tool_fields:
            fail(f"tool.{key}", f"unknown; the tool's fields are {sorted(tool_fields)}")
    tool = ToolSpec(**{key: numbers(f"tool.{key}", value, 1, positive=True)[0] for key, value in tool_data.items()})

    mount = data.get("sensor_mount") or {}
    if not isinstance(mount, dict) or set(mount) - {"xyz", "rpy"}:
        fail("sensor_mount", f"must be a mapping with xyz and rpy, got {mount!r}")
    sensor_xyz = numbers("sensor_mount.xyz", mount.get("xyz", [0.0, 0.0, 0.0]), 3)
    sensor_rpy = numbers("sensor_mount.rpy", mount.get("rpy", [0.0, 0.0, 0.0]), 3)
    base_height = numbers("base_height", data["base_height"], 1, positive=True)[0]
    ik_seed = numbers("ik_seed", data["ik_seed"], len(joints))

    spring = None
    if data.get("spring") is not None:
        s = data["spring"]
        if not isinstance(s, dict) or set(s) != {"joint", "stiffness", "reference"}:
            fail("spring", f"must be a mapping of joint, stiffness and reference, got {s!r}")
        if s["joint"] not in joints:
            fail("spring.joint", f"{s['joint']!r} is not one of the joints {joints}")
        spring = GravitySpring(str(s["joint"]), numbers("spring.stiffness", s["stiffness"], 1, positive=True)[0],
                               numbers("spring.reference", s["reference"], 1)[0])

    visuals = []
    for k, v in enumerate(data.get("base_visuals") or ()):
        key = f"base_visuals[{k}]"
        if not isinstance(v, dict) or v.get("type") not in ("box", "cylinder") or "name" not in v:
            fail(key, f"must have a name and a type box or cylinder, got {v!r}")
        size = numbers(f"{key}.size", v.get("size"), 3 if v["type"] == "box" else 2, positive=True)
        visuals.append(BaseVisual(str(v["name"]), v["type"], size, numbers(f"{key}.pos", v.get("pos"), 3),
                                  numbers(f"{key}.rgba", v.get("rgba", [0.5, 0.5, 0.5, 1.0]), 4)))

    return RobotDescription(name=str(data["name"]), urdf_path=urdf_path, joints=tuple(joints),
                            base_frame=data["base_frame"], flange_frame=data["flange_frame"],
                            sensor_xyz=sensor_xyz, sensor_rpy=sensor_rpy, tool=tool, base_height=base_height,
                            ik_seed=ik_seed, remove_links=remove, spring=spring, base_visuals=tuple(visuals),
                            source=path)
