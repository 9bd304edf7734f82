"""Parameter declarations of the nodes and whole-set validation of run-time changes (ROS-free).

Each node declares a list of :class:`ParameterSpec`: the shared platform model (the ``/**`` section
of the parameters file, defaults from the shipped file), and its own settings. A change at run time
is judged by its specs (:func:`change_problem`), then on the complete new set by the node's
configuration (e.g. one that calls :meth:`Platform.from_parameters`), so a new geometry must still
pass the platform's checks. A rejected change leaves every value as it was.

A double parameter also takes its value as numeric text (``"4e-05"``), kept as the double. That is
what ``ros2 param load`` sends for every double whose ``str()`` has an exponent and no point: rclpy's
``parameter_dict_from_yaml_file`` re-reads each value through ``str()`` and PyYAML, which reads
``4e-05`` as a string (YAML 1.1; ros2/rclpy issue 1672, open upstream).

A double array that takes infinities (``infinite``, the soft limits) also takes them as the text
``ros2 param load`` makes of them: rclpy re-reads ``[-inf, 0.01]`` (``str()`` of the list YAML's
``[-.inf, 0.01]`` gives) through PyYAML as the strings ``'-inf'`` and ``'0.01'``. A parameters
file, ``-p name:=[-.inf, 0.01]`` and ``ros2 param set`` deliver YAML's ``.inf`` and ``-.inf`` as doubles.

A choice parameter takes the boolean that YAML makes of a word among its choices: ``off`` typed
unquoted (``-p feedback_correction:=off``, a parameters file, ``ros2 param set``, ``ros2 param
load``) arrives as ``false`` and is kept as the text ``off``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fsp_ros.core.errors import echo
from fsp_ros.core.platform import PLATFORM_PARAMETERS, default_config_path, load_parameters_file

ParameterValue = bool | int | float | str | list[float] | list[int] | list[str]

#: A decimal number as text: digits, an optional point and fraction, an optional exponent.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
#: Infinity as text: YAML's ``.inf`` and Python's ``inf`` (what ``str()`` of a float infinity gives), signed.
_INFINITY = re.compile(r"[+-]?\.?inf(?:inity)?", re.IGNORECASE)
#: Longest numeric text converted (characters; a double needs at most about 25).
_MAX_NUMBER_TEXT = 64
#: What the descriptor of a double parameter says about numeric text.
NUMERIC_TEXT_NOTE = (
    "numeric text such as '4e-05' is accepted and kept as the double (what `ros2 param load` sends "
    "for a double written with an exponent, ros2/rclpy issue 1672)"
)

#: What the descriptor of a double array that takes infinities says about them.
INFINITY_NOTE = "infinities are accepted (YAML .inf and -.inf; the text inf that ros2 param load sends)"

#: The words YAML reads as booleans (YAML 1.1 as PyYAML and rcl's parser read them; rcl adds y and n).
YAML_BOOLEAN_WORDS: dict[bool, tuple[str, ...]] = {
    False: ("false", "no", "off", "n"),
    True: ("true", "yes", "on", "y"),
}
#: Descriptions (with units) of the workspace boxes the forward-kinematics network is trained in.
WORKSPACE_PARAMETERS: dict[str, str] = {
    f"workspace.{name}.{field}": (
        f"{name.replace('_', '-')} workspace half-width about home on "
        + ("x, y and z (m)" if field == "position" else "roll, pitch and yaw (rad)")
    )
    for name in ("nominal", "near_boundary", "out_of_range")
    for field in ("position", "angle")
}


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: default, meaning with unit, optional range or choices."""

    name: str
    default: ParameterValue
    description: str
    read_only: bool = False
    bounds: tuple[float, float] | None = None  # inclusive numeric range
    choices: tuple[str, ...] | None = None  # accepted strings
    infinite: bool = False  # a double (array) whose values may be ±inf: numeric text "inf" is taken too

    def check(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable for this parameter, or None."""
        if self.choices is not None and value not in self.choices:
            note = (" (YAML reads true/false, yes/no, on/off unquoted as a boolean; quote the word)"
                    if isinstance(value, bool) else "")
            return f"{self.name} must be one of {', '.join(self.choices)}, got {echo(value)}{note}"
        if self.bounds is not None:
            low, high = self.bounds
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number, got {echo(value)}"
            if not (math.isfinite(value) and low <= value <= high):
                return f"{self.name} must be in [{low:g}, {high:g}], got {echo(value)}"
        return None


def accepts_numeric_text(spec: ParameterSpec) -> bool:
    """Whether ``spec`` is a double or a double array (the parameters that take numeric text)."""
    default = spec.default
    if isinstance(default, list):
        return bool(default) and all(isinstance(item, float) for item in default)
    return isinstance(default, float)


def _number(text: str, infinite: bool = False) -> float | None:
    text = text.strip().strip("'\"")
    if infinite and _INFINITY.fullmatch(text):
        return -math.inf if text.startswith("-") else math.inf
    if len(text) > _MAX_NUMBER_TEXT or not _NUMBER.fullmatch(text):
        return None
    number = float(text)
    return number if math.isfinite(number) else None


def numeric_text_value(spec: ParameterSpec, value: Any) -> float | list[float] | None:
    """The double (or double list) that numeric text for ``spec`` stands for; None when ``value`` is
    not such text (it is then judged as it is, and a string for a double is refused by its type).

    Text comes as rclpy's loader leaves it: ``"4e-05"``; a list as one string ``"[4e-05, 0.1]"``
    (items mixed) or a list of strings (items all text).
    """
    if not accepts_numeric_text(spec) or isinstance(value, bool):
        return None
    if isinstance(spec.default, float):
        return _number(value, spec.infinite) if isinstance(value, str) else None
    if isinstance(value, str):
        inner = value.strip()
        if len(inner) > _MAX_NUMBER_TEXT * 1000 or not (inner.startswith("[") and inner.endswith("]")):
            return None
        items: list[Any] = inner[1:-1].split(",") if inner[1:-1].strip() else []
    elif isinstance(value, (list, tuple)) and any(isinstance(item, str) for item in value):
        items = list(value)
    else:
        return None
    numbers = [_number(item, spec.infinite) if isinstance(item, str) else _plain_number(item, spec.infinite)
               for item in items]
    return None if not numbers or any(number is None for number in numbers) else [n for n in numbers if n is not None]


def choice_of_boolean(spec: ParameterSpec, value: Any) -> str | None:
    """The choice of ``spec`` that YAML reads as the boolean ``value`` (``off`` for false when off is
    a choice); None when ``value`` is no boolean or no choice is such a word."""
    if spec.choices is None or not isinstance(value, bool):
        return None
    words = [choice for choice in spec.choices if choice.lower() in YAML_BOOLEAN_WORDS[value]]
    return words[0] if len(words) == 1 else None


def coerced_value(spec: ParameterSpec, value: Any) -> str | float | list[float] | None:
    """What a value as YAML delivers it stands for: the choice of a boolean
    (:func:`choice_of_boolean`) or the double of numeric text (:func:`numeric_text_value`); None
    when it is to be judged as it is."""
    choice = choice_of_boolean(spec, value)
    return choice if choice is not None else numeric_text_value(spec, value)


def _plain_number(value: Any, infinite: bool = False) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        return None
    return float(value) if infinite or math.isfinite(value) else None


def shared_defaults() -> dict[str, Any]:
    """The ``/**`` values of the shipped parameters file (flat dotted names)."""
    return load_parameters_file(default_config_path())


#: Heaviest moving platform plus payload a node accepts (kg): twenty times the shipped 50 kg; its
#: weight, 9.8 kN, is ten times what the six shipped stacks hold at full voltage (6 x 170 N
#: blocking force, E A d33 V / t^2 of config/fsp_params.yaml).
MAX_LOAD_MASS = 1.0e3
#: Ranges of platform parameters beyond the platform's own checks (which only ask for > 0).
PLATFORM_BOUNDS: dict[str, tuple[float, float]] = {"load.mass": (0.0, MAX_LOAD_MASS)}


def platform_specs(read_only: bool = False) -> list[ParameterSpec]:
    """Specs of the platform model, defaults from the shipped file."""
    defaults = shared_defaults()
    return [
        ParameterSpec(name, defaults[name], description, read_only=read_only, bounds=PLATFORM_BOUNDS.get(name))
        for name, description in PLATFORM_PARAMETERS.items()
    ]


#: The frame whose poses targets, setpoints and estimates give, shared by ik_node, fk_node and the visualizer.
TOOL_SPEC = ParameterSpec(
    "frames.tool", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "the tool frame in fsp_platform [x, y, z, roll, pitch, yaw] (m, rad; R = Rz(yaw) Ry(pitch) Rx(roll)): target "
    "poses, setpoints and FK estimates are its poses and rotations turn about its origin (one value for every "
    "node, in the shared /** section)",
    read_only=True,
)
#: The former name of the tool frame's origin, kept as an alias (see :func:`~fsp_ros.core.frames.resolve_tool`).
PIVOT_SPEC = ParameterSpec(
    "motion.pivot", [0.0, 0.0, 0.0],
    "former name of frames.tool[0:3], kept as an alias: [x, y, z] in fsp_platform (m), the tool's origin when "
    "frames.tool[0:3] is zero; both non-zero is refused (one value for every node, in the shared /** section)",
    read_only=True,
)


def workspace_specs(read_only: bool = False) -> list[ParameterSpec]:
    """Specs of the three workspace boxes, defaults from the shipped file."""
    defaults = shared_defaults()
    return [
        ParameterSpec(name, defaults[name], description, read_only=read_only, bounds=(0.0, math.inf))
        for name, description in WORKSPACE_PARAMETERS.items()
    ]


def change_problem(specs: Mapping[str, ParameterSpec], changes: Mapping[str, Any]) -> str | None:
    """Why a run-time change of some parameters is refused by their specs (read-only, type, range,
    choices), or None; the whole new set is then judged by the node's configuration."""
    for name, value in changes.items():
        spec = specs.get(name)
        if spec is None:
            continue
        if spec.read_only:
            return f"{name} is read-only (restart the node to change it)"
        problem = spec.check(value)
        if problem:
            return problem
    return None


def first_problem(specs: Sequence[ParameterSpec], values: Mapping[str, Any]) -> str | None:
    """The first value of ``values`` that its spec rejects (start-up check), or None."""
    for spec in specs:
        problem = spec.check(values.get(spec.name))
        if problem:
            return problem
    return None
