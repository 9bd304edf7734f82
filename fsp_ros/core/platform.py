"""Platform description: geometry, load and PZT stack, loaded from the parameters YAML.

All values are SI: m, kg, m/s², Pa, m², m/V, V. The description is immutable and validated on
construction; every :class:`~fsp_ros.core.errors.ConfigError` names the parameter and its bad value.
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fsp_ros.core.bounded_yaml import YamlLimits, load_bounded
from fsp_ros.core.errors import ConfigError, echo
from fsp_ros.core.rotations import FloatArray

#: Parameters file section every node reads (the ROS 2 wildcard node name).
SHARED_SECTION = "/**"

#: The platform keys, in the order of :meth:`Platform.to_parameters`, with their meaning.
PLATFORM_PARAMETERS: dict[str, str] = {
    "geometry.base_hinges": "base hinge points a_i in fsp_base, flat [x1, y1, z1, ..., z6] (m)",
    "geometry.platform_hinges": "platform hinge points b_i in fsp_platform, flat (m)",
    "geometry.home_height": "height of the fsp_platform origin above fsp_base at home (m)",
    "leg.min_length": "shortest commanded leg length the stroke allows (m)",
    "leg.max_length": "longest commanded leg length the stroke allows (m)",
    "leg.max_velocity": "fastest rate of change of a commanded leg length (m/s)",
    "load.mass": "mass of moving platform plus payload (kg)",
    "load.gravity": "gravitational acceleration, acting along -z of fsp_base (m/s^2)",
    "load.com": "centre of mass of platform plus payload in fsp_platform [x, y, z] (m)",
    "pzt.elastic_modulus": "elastic modulus E of the PZT stack (Pa)",
    "pzt.area": "cross-section A of the PZT stack (m^2)",
    "pzt.thickness": "thickness t of the PZT stack (m)",
    "pzt.d33": "piezoelectric charge constant d33 (m/V)",
    "pzt.layers": "number n of stacked PZT layers",
    "pzt.max_voltage": "highest drive voltage V_max (V)",
    "pzt.min_voltage": "lowest drive voltage V_min (V)",
}

#: Hinges closer than this (m) count as one point.
MIN_HINGE_SEPARATION = 1e-4
#: Largest condition number of the statics Jacobian accepted at the home pose.
MAX_HOME_CONDITION = 1e6
#: Sensible range of ``leg.max_velocity`` (m/s): a stack-driven leg creeps at µm/s, a fast hexapod leg does not
#: exceed 1 m/s; outside it a move's planned duration (and its check's cost) would be absurd.
LEG_VELOCITY_BOUNDS = (1e-6, 1.0)
#: Largest parameters file read (bytes). The shipped one, every parameter with its comment, is
#: under 9 kB; 64 KiB leaves room for seven times that and keeps the worst text within the other
#: limits to a fraction of a second of PyYAML's pure-Python parser.
MAX_PARAMETERS_FILE_BYTES = 1 << 16
#: Bounds of a parameters file: the shipped one has 336 YAML nodes nested 6 deep; ten times the
#: nodes, and depth for deeply nested parameter names.
PARAMETERS_FILE_LIMITS = YamlLimits(max_bytes=MAX_PARAMETERS_FILE_BYTES, max_nodes=4000, max_depth=32)


@dataclass(frozen=True, eq=False)
class Platform:
    """A validated flexible Stewart platform. Arrays are read-only float64."""

    base_hinges: FloatArray  # (6, 3) a_i in fsp_base, m
    platform_hinges: FloatArray  # (6, 3) b_i in fsp_platform, m
    home_height: float  # m
    min_length: float  # m
    max_length: float  # m
    mass: float  # kg
    gravity: float  # m/s²
    com: FloatArray  # (3,) centre of mass in fsp_platform, m
    elastic_modulus: float  # Pa
    area: float  # m²
    thickness: float  # m
    d33: float  # m/V
    layers: int
    max_voltage: float  # V
    min_voltage: float  # V
    max_leg_velocity: float = 0.01  # m/s, fastest commanded leg-length rate
    _digest: str = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("base_hinges", "platform_hinges", "com"):
            array = np.array(getattr(self, name), dtype=np.float64)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        _validate(self)
        object.__setattr__(self, "_digest", _digest(self))

    @property
    def stiffness(self) -> float:
        """Axial stiffness of one PZT stack, k = E A / t (N/m)."""
        return self.elastic_modulus * self.area / self.thickness

    @property
    def stroke_per_volt(self) -> float:
        """Free extension per volt of one stack, n d33 (m/V)."""
        return self.layers * self.d33

    @property
    def max_force(self) -> float:
        """Largest axial compression the stack can compensate, k n d33 V_max (N)."""
        return self.stiffness * self.stroke_per_volt * self.max_voltage

    @property
    def min_force(self) -> float:
        """Axial force compensated by V_min, k n d33 V_min (N); below it the voltage saturates."""
        return self.stiffness * self.stroke_per_volt * self.min_voltage

    @property
    def weight(self) -> float:
        """Weight of platform plus payload, m g (N)."""
        return self.mass * self.gravity

    @property
    def home_position(self) -> FloatArray:
        """Platform origin at home in fsp_base, (3,) m."""
        return np.array([0.0, 0.0, self.home_height])

    @property
    def home_pose(self) -> FloatArray:
        """The home pose ``[0, 0, home_height, 0, 0, 0]`` (m, rad)."""
        return np.array([0.0, 0.0, self.home_height, 0.0, 0.0, 0.0])

    @property
    def digest(self) -> str:
        """SHA-256 of the geometry and stroke (what a trained FK model depends on)."""
        return self._digest

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> Platform:
        """Build from flat dotted parameter names (``geometry.base_hinges`` ...); extra keys are ignored."""
        missing = [name for name in PLATFORM_PARAMETERS if name not in parameters]
        if missing:
            raise ConfigError(f"missing parameter(s): {', '.join(missing)}")
        values = {name: parameters[name] for name in PLATFORM_PARAMETERS}
        return cls(
            base_hinges=_hinge_array("geometry.base_hinges", values["geometry.base_hinges"]),
            platform_hinges=_hinge_array(
                "geometry.platform_hinges", values["geometry.platform_hinges"]
            ),
            home_height=_real("geometry.home_height", values["geometry.home_height"]),
            min_length=_real("leg.min_length", values["leg.min_length"]),
            max_length=_real("leg.max_length", values["leg.max_length"]),
            max_leg_velocity=_real("leg.max_velocity", values["leg.max_velocity"]),
            mass=_real("load.mass", values["load.mass"]),
            gravity=_real("load.gravity", values["load.gravity"]),
            com=_vector("load.com", values["load.com"], 3),
            elastic_modulus=_real("pzt.elastic_modulus", values["pzt.elastic_modulus"]),
            area=_real("pzt.area", values["pzt.area"]),
            thickness=_real("pzt.thickness", values["pzt.thickness"]),
            d33=_real("pzt.d33", values["pzt.d33"]),
            layers=_integer("pzt.layers", values["pzt.layers"]),
            max_voltage=_real("pzt.max_voltage", values["pzt.max_voltage"]),
            min_voltage=_real("pzt.min_voltage", values["pzt.min_voltage"]),
        )

    def to_parameters(self) -> dict[str, Any]:
        """Flat dotted parameters (plain Python types), the inverse of :meth:`from_parameters`."""
        return {
            "geometry.base_hinges": self.base_hinges.ravel().tolist(),
            "geometry.platform_hinges": self.platform_hinges.ravel().tolist(),
            "geometry.home_height": self.home_height,
            "leg.min_length": self.min_length,
            "leg.max_length": self.max_length,
            "leg.max_velocity": self.max_leg_velocity,
            "load.mass": self.mass,
            "load.gravity": self.gravity,
            "load.com": self.com.tolist(),
            "pzt.elastic_modulus": self.elastic_modulus,
            "pzt.area": self.area,
            "pzt.thickness": self.thickness,
            "pzt.d33": self.d33,
            "pzt.layers": self.layers,
            "pzt.max_voltage": self.max_voltage,
            "pzt.min_voltage": self.min_voltage,
        }

    def replace(self, **changes: Any) -> Platform:
        """A validated copy with some fields changed."""
        fields = {name: getattr(self, name) for name in _FIELD_NAMES}
        fields.update(changes)
        return Platform(**fields)


_FIELD_NAMES = (
    "base_hinges", "platform_hinges", "home_height", "min_length", "max_length", "mass",
    "gravity", "com", "elastic_modulus", "area", "thickness", "d33", "layers", "max_voltage",
    "min_voltage", "max_leg_velocity",
)


def default_config_path(prefix: Path | None = None) -> Path:
    """The shipped ``fsp_params.yaml``: in ``<prefix>/share/fsp_ros/config`` of the install at
    ``prefix``; without one, of the install this package runs from, else of the source tree."""
    if prefix is not None:
        return prefix / "share" / "fsp_ros" / "config" / "fsp_params.yaml"
    here = Path(__file__).resolve()  # <prefix>/lib/pythonX.Y/site-packages/fsp_ros/core/ when installed
    if len(here.parents) > 5 and here.parents[2].name == "site-packages":
        installed = default_config_path(here.parents[5])
        if installed.is_file():
            return installed
    return here.parents[2] / "config" / "fsp_params.yaml"


def load_parameters_file(path: str | Path, section: str = SHARED_SECTION) -> dict[str, Any]:
    """Flat dotted parameters of one node section (default ``/**``) of a ROS 2 parameters YAML."""
    file_path = Path(path)
    document = check_parameters_file(file_path)
    if section not in document:
        raise ConfigError(f"parameters file {file_path} has no '{section}' section")
    body = document[section]
    if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
        raise ConfigError(f"parameters file {file_path}: '{section}' has no 'ros__parameters'")
    return flatten_parameters(body["ros__parameters"])


def read_parameters_text(path: Path) -> str:
    """The text of a parameters file: a regular file of at most :data:`MAX_PARAMETERS_FILE_BYTES`
    in UTF-8, else :class:`ConfigError`. A FIFO or a device is refused before it is read (opening
    is non-blocking, so a FIFO without a writer does not hang)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as error:
        raise ConfigError(f"cannot read parameters file {path}: {error.strerror}") from error
    if not stat.S_ISREG(os.fstat(descriptor).st_mode):
        os.close(descriptor)
        raise ConfigError(f"parameters file {path} is not a regular file")
    with os.fdopen(descriptor, "rb") as handle:
        try:
            data = handle.read(MAX_PARAMETERS_FILE_BYTES + 1)
        except OSError as error:
            raise ConfigError(f"cannot read parameters file {path}: {error.strerror}") from error
    if len(data) > MAX_PARAMETERS_FILE_BYTES:
        raise ConfigError(f"parameters file {path} is larger than {MAX_PARAMETERS_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ConfigError(f"parameters file {path} is not UTF-8 text (byte {error.start})") from error


def check_parameters_file(path: str | Path) -> Any:
    """The document of any ROS 2 parameters file, checked as :func:`load_parameters_file` checks
    one (regular file, UTF-8, YAML within :data:`PARAMETERS_FILE_LIMITS`, without aliases, anchors
    or duplicate keys); it must be a mapping. Raises :class:`ConfigError`."""
    file_path = Path(path)
    document = load_bounded(read_parameters_text(file_path), PARAMETERS_FILE_LIMITS, f"parameters file {file_path}")
    if not isinstance(document, dict):
        raise ConfigError(f"parameters file {file_path} is not a mapping of node names to parameters")
    for section, body in document.items():
        parameters = body.get("ros__parameters") if isinstance(body, dict) else None
        if isinstance(parameters, dict):
            for name, value in flatten_parameters(parameters).items():
                kinds = {type(item) for item in value} if isinstance(value, list) else set()
                if len(kinds) > 1:  # rcl refuses these, with a backtrace of its own
                    raise ConfigError(
                        f"parameters file {file_path}: {echo(section)} {echo(name)} mixes "
                        f"{' and '.join(sorted(kind.__name__ for kind in kinds))} values in one list"
                    )
    return document


def node_parameters(path: str | Path, section: str) -> dict[str, Any]:
    """The flat parameters a node gets from a parameters file: the shared ``/**`` section's and
    those of its own ``section`` (e.g. ``/**/ik_node``)."""
    return {**load_parameters_file(path), **load_parameters_file(path, section)}


def pivot_of(value: Any) -> FloatArray:
    """``motion.pivot`` as a finite (3,) array (m); :class:`ConfigError` otherwise."""
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 3:
        raise ConfigError(f"motion.pivot must be [x, y, z] (m), got {echo(value)}")
    pivot = np.asarray([float(item) for item in value], dtype=np.float64)
    if not np.all(np.isfinite(pivot)):
        raise ConfigError(f"motion.pivot must be finite, got {pivot.tolist()}")
    return pivot


def flatten_parameters(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``, the way rclpy names nested YAML parameters."""
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def load_platform(path: str | Path | None = None) -> Platform:
    """The platform of a parameters YAML (default: the shipped configuration)."""
    return Platform.from_parameters(load_parameters_file(path or default_config_path()))


def hinges_from_radii(
    base_radius: float,
    platform_radius: float,
    base_half_angle: float,
    platform_half_angle: float,
) -> tuple[FloatArray, FloatArray]:
    """Symmetric 6-6 hinge layout: three hinge pairs per ring, rings turned 60° to each other.

    Base pair k sits at 120°·k ± ``base_half_angle``; leg 2k+1 runs from the pair's first hinge to
    the platform hinge at 120°·k - 60° + ``platform_half_angle``, leg 2k+2 from the second to
    120°·k + 60° - ``platform_half_angle``. Radii in m, angles in rad; returns (a, b), each (6, 3).
    """
    centres = np.deg2rad(120.0) * np.arange(3)
    base_angles = np.stack([centres - base_half_angle, centres + base_half_angle], axis=1).ravel()
    offset = np.deg2rad(60.0) - platform_half_angle
    platform_angles = np.stack([centres - offset, centres + offset], axis=1).ravel()

    def ring(radius: float, angles: FloatArray) -> FloatArray:
        return np.stack(
            [radius * np.cos(angles), radius * np.sin(angles), np.zeros_like(angles)], axis=1
        )

    return ring(base_radius, base_angles), ring(platform_radius, platform_angles)


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a number, got {echo(value)}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{name} must be finite, got {number!r}")
    return number


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name} must be an integer, got {echo(value)}")
    if not -(2**63) <= value < 2**63:  # what a ROS integer parameter holds
        raise ConfigError(f"{name} must fit in 64 bits, got an integer of {len(str(abs(int(value))))} digits")
    return int(value)


def _vector(name: str, value: Any, size: int) -> FloatArray:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ConfigError(f"{name} must be a list of {size} numbers, got {echo(value)}")
    if len(value) != size:
        raise ConfigError(f"{name} must have {size} values, got {len(value)}")
    return np.array([_real(f"{name}[{i}]", item) for i, item in enumerate(value)])


def _hinge_array(name: str, value: Any) -> FloatArray:
    return _vector(name, value, 18).reshape(6, 3)


def _validate(platform: Platform) -> None:
    for name in ("base_hinges", "platform_hinges", "com"):
        array = getattr(platform, name)
        expected = (3,) if name == "com" else (6, 3)
        if array.shape != expected or not np.all(np.isfinite(array)):
            raise ConfigError(f"{name} must be finite with shape {expected}, got shape {array.shape}")
    positive = {
        "geometry.home_height": platform.home_height,
        "leg.min_length": platform.min_length,
        "load.gravity": platform.gravity,
        "pzt.elastic_modulus": platform.elastic_modulus,
        "pzt.area": platform.area,
        "pzt.thickness": platform.thickness,
        "pzt.d33": platform.d33,
        "pzt.layers": platform.layers,
        "leg.max_velocity": platform.max_leg_velocity,
    }
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be > 0, got {value!r}")
    if not (math.isfinite(platform.mass) and platform.mass >= 0):
        raise ConfigError(f"load.mass must be >= 0, got {platform.mass!r}")
    low, high = LEG_VELOCITY_BOUNDS
    if not low <= platform.max_leg_velocity <= high:
        raise ConfigError(f"leg.max_velocity must be in [{low:g}, {high:g}] m/s, got {platform.max_leg_velocity!r}")
    if not platform.max_length > platform.min_length:
        raise ConfigError(
            f"leg.max_length must exceed leg.min_length ({platform.min_length!r}),"
            f" got {platform.max_length!r}"
        )
    if not platform.max_voltage > platform.min_voltage:
        raise ConfigError(
            f"pzt.max_voltage must exceed pzt.min_voltage ({platform.min_voltage!r}),"
            f" got {platform.max_voltage!r}"
        )
    for name, hinges in (
        ("geometry.base_hinges", platform.base_hinges),
        ("geometry.platform_hinges", platform.platform_hinges),
    ):
        gaps = np.linalg.norm(hinges[:, None, :] - hinges[None, :, :], axis=-1)
        gaps[np.diag_indices(6)] = np.inf
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, j] < MIN_HINGE_SEPARATION:
            raise ConfigError(
                f"{name}: hinges {i + 1} and {j + 1} coincide ({gaps[i, j]:.3g} m apart, "
                f"minimum {MIN_HINGE_SEPARATION} m)"
            )
    lengths = np.linalg.norm(platform.home_position + platform.platform_hinges - platform.base_hinges, axis=1)
    for leg, length in enumerate(lengths):
        if not platform.min_length <= length <= platform.max_length:
            raise ConfigError(
                f"leg {leg + 1} is {length:.6g} m long at home, outside the stroke "
                f"[{platform.min_length!r}, {platform.max_length!r}] (leg.min_length, leg.max_length)"
            )
    condition = home_condition_number(platform)
    if not condition < MAX_HOME_CONDITION:
        raise ConfigError(
            f"geometry: the statics Jacobian is degenerate at home (condition number "
            f"{condition:.3g}, limit {MAX_HOME_CONDITION:.0e}); check the hinge coordinates"
        )
    _check_derived(platform, _home_jacobian(platform), lengths)


def _is_normal(value: float) -> bool:
    """Finite, non-zero and not subnormal."""
    return math.isfinite(value) and abs(value) >= sys.float_info.min


def _check_derived(platform: Platform, jacobian: FloatArray, lengths: FloatArray) -> None:
    """The quantities the model computes from the parameters: each valid input can still make them
    zero, subnormal or infinite (E A overflowing, n d33 underflowing, m g ...)."""
    derived = {
        "PZT stiffness k = E A / t (pzt.elastic_modulus, pzt.area, pzt.thickness)": platform.stiffness,
        "PZT stroke per volt n d33 (pzt.layers, pzt.d33)": platform.stroke_per_volt,
        "PZT force per volt k n d33": platform.stiffness * platform.stroke_per_volt,
    }
    if platform.mass > 0.0:
        derived["weight m g (load.mass, load.gravity)"] = platform.weight
    for name, value in derived.items():
        if not _is_normal(value):
            raise ConfigError(f"the {name} is {value:.3g}: it must be finite, non-zero and not subnormal")
    for name, value in (("F_max = k n d33 V_max", platform.max_force), ("k n d33 V_min", platform.min_force)):
        if not math.isfinite(value):
            raise ConfigError(f"the PZT force limit {name} is {value:.3g}: it must be finite")
    weight = platform.weight
    gravity = np.array([0.0, 0.0, -weight, -weight * platform.com[1], weight * platform.com[0], 0.0])
    with np.errstate(all="ignore"):
        forces = np.linalg.solve(jacobian.T, -gravity)
        compression = forces / platform.stiffness
        voltages = compression / platform.stroke_per_volt
        commanded = lengths + compression
    if not all(np.all(np.isfinite(values)) for values in (forces, compression, voltages, commanded)):
        raise ConfigError(
            "the load at home gives non-finite leg forces, compression or voltages "
            f"(weight {weight:.3g} N, stiffness {platform.stiffness:.3g} N/m, "
            f"stroke per volt {platform.stroke_per_volt:.3g} m/V)"
        )


def _home_jacobian(platform: Platform) -> FloatArray:
    legs = platform.home_position + platform.platform_hinges - platform.base_hinges
    units = legs / np.linalg.norm(legs, axis=1)[:, None]
    return np.asarray(np.hstack([units, np.cross(platform.platform_hinges, units)]), dtype=np.float64)


def home_condition_number(platform: Platform) -> float:
    """Condition number of the statics Jacobian at the home pose (inf where singular)."""
    singular_values = np.linalg.svd(_home_jacobian(platform), compute_uv=False)
    return float(singular_values[0] / singular_values[-1]) if singular_values[-1] > 0 else math.inf


def check_home_condition(platform: Platform, limit: float, parameter: str = "max_condition_number") -> None:
    """Refuse a geometry whose home pose is already beyond a node's condition-number limit.

    Such a platform validates, but a node judging targets against ``limit`` would refuse every
    pose near home. Raises :class:`ConfigError` naming ``parameter``.
    """
    condition = home_condition_number(platform)
    if not condition <= limit:
        raise ConfigError(
            f"geometry: the statics Jacobian's condition number at home is {condition:.4g}, above "
            f"{parameter} {limit:g}; every target near home would be refused"
        )


def _digest(platform: Platform) -> str:
    hasher = hashlib.sha256()
    for array in (platform.base_hinges, platform.platform_hinges):
        hasher.update(np.ascontiguousarray(array, dtype="<f8").tobytes())
    hasher.update(
        np.array(
            [platform.home_height, platform.min_length, platform.max_length], dtype="<f8"
        ).tobytes()
    )
    return hasher.hexdigest()
