"""Choice parameters take what YAML makes of the words users type; force, mass and rate parameters
have bounds."""

from __future__ import annotations

import importlib
import math

import pytest
import yaml

from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.nodes.node import COMMON_SPECS
from fsp_ros.nodes.parameters import YAML_BOOLEAN_WORDS, ParameterSpec, coerced_value


def every_spec() -> dict[str, ParameterSpec]:
    specs: dict[str, ParameterSpec] = {}
    for name in NODE_EXECUTABLES:
        for spec in (*importlib.import_module(f"fsp_ros.nodes.{name}").SPECS, *COMMON_SPECS):
            specs.setdefault(f"{name}:{spec.name}", spec)
    return specs


CHOICE_SPECS = {key: spec for key, spec in every_spec().items() if spec.choices is not None}


def test_there_are_choice_parameters_and_off_is_one_of_their_words() -> None:
    words = {choice for spec in CHOICE_SPECS.values() for choice in spec.choices or ()}
    assert len(CHOICE_SPECS) >= 7 and "off" in words


@pytest.mark.parametrize("key", sorted(CHOICE_SPECS))
def test_every_choice_typed_unquoted_or_quoted_is_accepted_as_the_choice(key: str) -> None:
    """PyYAML reads each word (a parameters file, ``ros2 param set``, ``ros2 param load``): the value
    that arrives, as it is or coerced, is the word and passes the spec; a word YAML reads as a
    boolean also in the cases YAML accepts (Off, OFF)."""
    spec = CHOICE_SPECS[key]
    booleans = YAML_BOOLEAN_WORDS[False] + YAML_BOOLEAN_WORDS[True]
    for choice in spec.choices or ():
        typed = [choice, f"'{choice}'", *((choice.capitalize(), choice.upper()) if choice in booleans else ())]
        for text in typed:
            arrived = yaml.safe_load(f"value: {text}")["value"]
            value = coerced_value(spec, arrived)
            kept = arrived if value is None else value
            assert kept == choice and spec.check(kept) is None, (key, text, arrived)


def test_off_arrives_as_false_and_is_kept_as_off() -> None:
    spec = CHOICE_SPECS["ik_node:feedback_correction"]
    assert yaml.safe_load("a: off")["a"] is False
    assert coerced_value(spec, False) == "off"
    assert spec.check("off") is None


def test_a_boolean_that_is_no_choice_is_refused_with_the_yaml_note() -> None:
    spec = CHOICE_SPECS["ik_node:feedback_correction"]
    assert coerced_value(spec, True) is None  # "on" is no choice of feedback_correction
    problem = spec.check(True)
    assert problem is not None and "must be one of integral, off" in problem and "quote the word" in problem
    for key, other in CHOICE_SPECS.items():
        if not any(choice in YAML_BOOLEAN_WORDS[False] + YAML_BOOLEAN_WORDS[True] for choice in other.choices or ()):
            assert coerced_value(other, True) is None and coerced_value(other, False) is None, key


def test_a_boolean_is_never_made_into_text_for_a_parameter_without_choices() -> None:
    for key, spec in every_spec().items():
        if spec.choices is None:
            assert coerced_value(spec, False) is None, key


#: Every force, mass and rate parameter of the nodes, by its unit or its name.
FORCE_MASS_RATE = [
    key for key, spec in every_spec().items()
    if any(unit in spec.description for unit in ("(N)", "(kg)", "(Hz)", "kg,", "(N,"))
    or key.endswith(("_rate", "_frequency", "_force", "mass_change", "mass_offset", "sine_amplitude"))
]


def test_force_mass_and_rate_parameters_are_found() -> None:
    names = {key.split(":", 1)[1] for key in FORCE_MASS_RATE}
    assert {"profile.step_force", "profile.shock_force", "profile.sine_amplitude", "profile.mass_change",
            "profile.sine_frequency", "plant.mass_offset", "publish_rate", "hold_rate", "control_rate",
            "load.mass"} <= names


@pytest.mark.parametrize("key", sorted(FORCE_MASS_RATE))
def test_every_force_mass_and_rate_parameter_has_finite_physical_bounds(key: str) -> None:
    spec = every_spec()[key]
    assert spec.bounds is not None, key
    low, high = spec.bounds
    assert math.isfinite(low) and math.isfinite(high) and low < high, key
    assert high <= 1e5, key  # no force over 100 kN, no mass over 100 t, no rate over 100 kHz
    assert spec.check(high * 1.01 + 1.0) is not None and spec.check(spec.default) is None, key
