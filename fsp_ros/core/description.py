"""The platform description: the whole platform model as YAML text with its digest, and back.

This is what ``ik_node`` publishes on ``platform_description`` and the other nodes follow (as
``robot_description`` is for a robot). The text is a YAML mapping::

    digest: <SHA-256 of the model, hex>
    platform:            # the ``/**`` platform parameters, nested as in the parameters file
      geometry: {base_hinges: [...], platform_hinges: [...], home_height: 0.27}
      leg: ...
      load: ...
      pzt: ...

Unlike :attr:`Platform.digest` (geometry and stroke only: what a trained network depends on),
:func:`model_digest` covers every value of the model, so a change of ``load.mass`` changes it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import yaml

from fsp_ros.core.bounded_yaml import YamlLimits, load_bounded
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import PLATFORM_PARAMETERS, Platform, flatten_parameters

#: Top-level keys of a description.
DESCRIPTION_KEYS = ("digest", "platform")
#: Bounds of a description's text. The shipped model's is 0.8 kB of 84 YAML nodes nested 5 deep,
#: and every model has the same parameters (only the digits of its numbers differ, at most 24
#: characters each: about 2 kB); 16 KiB, 512 nodes and 8 levels are far above any real one and
#: keep the parse of the worst accepted text to milliseconds.
DESCRIPTION_LIMITS = YamlLimits(max_bytes=1 << 14, max_nodes=512, max_depth=8)


def model_digest(platform: Platform) -> str:
    """SHA-256 (hex) of every parameter of the model, from its canonical JSON form."""
    canonical = json.dumps(platform.to_parameters(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


@dataclass(frozen=True, eq=False)
class Description:
    """A platform model with its digest and the YAML text that carries both."""

    platform: Platform
    digest: str
    text: str

    @classmethod
    def of(cls, platform: Platform) -> Description:
        """The description of ``platform``."""
        digest = model_digest(platform)
        nested: dict[str, Any] = {}
        for name, value in platform.to_parameters().items():
            section, key = name.split(".", 1)
            nested.setdefault(section, {})[key] = value
        text = yaml.safe_dump({"digest": digest, "platform": nested}, sort_keys=False, default_flow_style=None)
        return cls(platform, digest, text)

    @classmethod
    def parse(cls, text: str) -> Description:
        """The description in ``text``, validated: YAML within :data:`DESCRIPTION_LIMITS` (no aliases
        or anchors), a complete platform that passes its checks and whose digest matches the one
        given; raises :class:`ConfigError` with the reason."""
        document = load_bounded(text, DESCRIPTION_LIMITS, "platform description")
        if not isinstance(document, dict) or set(document) != set(DESCRIPTION_KEYS):
            keys = sorted(document) if isinstance(document, dict) else type(document).__name__
            raise ConfigError(f"platform description must have exactly the keys {', '.join(DESCRIPTION_KEYS)}, got {keys}")
        body = document["platform"]
        if not isinstance(body, dict):
            raise ConfigError("platform description: 'platform' must be a mapping")
        parameters = flatten_parameters(body)
        unknown = sorted(set(parameters) - set(PLATFORM_PARAMETERS))
        if unknown:
            raise ConfigError(f"platform description: unknown parameter(s) {', '.join(unknown)}")
        platform = Platform.from_parameters(parameters)
        digest = model_digest(platform)
        if document["digest"] != digest:
            raise ConfigError(f"platform description: digest {document['digest']!r} does not match its model ({digest})")
        return cls(platform, digest, text)
