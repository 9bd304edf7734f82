"""The platform description: YAML text with the model's digest, read back and validated."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fsp_ros.core.description import Description, model_digest
from fsp_ros.core.errors import ConfigError


def test_the_text_carries_the_whole_model_back(platform) -> None:
    changed = platform.replace(mass=61.5, com=np.array([0.001, -0.002, 0.01]), layers=3, max_voltage=120.0)
    for model in (platform, changed):
        description = Description.of(model)
        back = Description.parse(description.text)
        assert back.platform.to_parameters() == model.to_parameters()
        assert back.digest == description.digest == model_digest(model)
        assert back.platform.digest == model.digest  # the geometry digest a trained network depends on


def test_the_text_is_the_parameters_file_layout(platform) -> None:
    document = yaml.safe_load(Description.of(platform).text)
    assert set(document) == {"digest", "platform"}
    assert set(document["platform"]) == {"geometry", "leg", "load", "pzt"}
    assert document["platform"]["load"]["mass"] == platform.mass
    assert document["platform"]["geometry"]["base_hinges"] == platform.base_hinges.ravel().tolist()


@pytest.mark.parametrize(
    "change",
    [{"mass": 50.5}, {"gravity": 9.81}, {"com": np.array([0.0, 0.0, 0.001])}, {"d33": 4.9e-10},
     {"layers": 2}, {"min_voltage": 1.0}, {"home_height": 0.271}],
)
def test_every_value_of_the_model_changes_the_digest(platform, change) -> None:
    changed = platform.replace(**change)
    assert model_digest(changed) != model_digest(platform)
    # and only the value: the same model built again has the same digest
    assert model_digest(changed.replace(**{name: getattr(platform, name) for name in change})) == model_digest(platform)


def test_the_mass_is_not_part_of_the_geometry_digest_but_of_the_model_digest(platform) -> None:
    heavier = platform.replace(mass=60.0)
    assert heavier.digest == platform.digest
    assert model_digest(heavier) != model_digest(platform)


def _edited(platform, edit) -> str:
    document = yaml.safe_load(Description.of(platform).text)
    edit(document)
    return yaml.safe_dump(document)


def test_a_value_edited_without_its_digest_is_refused(platform) -> None:
    text = _edited(platform, lambda d: d["platform"]["load"].update(mass=60.0))
    with pytest.raises(ConfigError, match="does not match its model"):
        Description.parse(text)


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda d: d.pop("digest"), "exactly the keys"),
        (lambda d: d.update(extra=1), "exactly the keys"),
        (lambda d: d.update(platform=[1, 2]), "must be a mapping"),
        (lambda d: d["platform"]["load"].pop("mass"), "missing parameter"),
        (lambda d: d["platform"]["load"].update(volume=1.0), "unknown parameter"),
        (lambda d: d["platform"]["load"].update(mass=-1.0), "load.mass must be >= 0"),
        (lambda d: d["platform"]["leg"].update(max_length=0.25), "outside the stroke"),
    ],
)
def test_incomplete_or_invalid_descriptions_are_refused(platform, edit, reason) -> None:
    with pytest.raises(ConfigError, match=reason):
        Description.parse(_edited(platform, edit))


@pytest.mark.parametrize("text", ["", "[1, 2]", "digest: [", "just text"])
def test_text_that_is_no_description_is_refused(text) -> None:
    with pytest.raises(ConfigError, match="platform description"):
        Description.parse(text)
