"""YAML read with bounds: size, node count and depth capped, no aliases or anchors, no duplicate keys.

Every YAML the package reads from outside (a parameters file, a ``platform_description`` message)
goes through :func:`load_bounded`. The checks run while the document is composed, node by node,
before anything is constructed, so a nested alias bomb or a long list is refused after at most
``max_nodes`` nodes, in milliseconds, whatever it would have expanded to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from fsp_ros.core.errors import ConfigError, echo


@dataclass(frozen=True)
class YamlLimits:
    """The largest YAML text accepted: bytes of UTF-8, nodes (scalars, lists, mappings; a mapping's
    keys count), and depth of nesting (the top-level node is depth 1)."""

    max_bytes: int
    max_nodes: int
    max_depth: int


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses aliases, anchors, more than ``limits.max_nodes`` nodes,
    nesting deeper than ``limits.max_depth`` and a key given twice in one mapping."""

    def __init__(self, text: str, limits: YamlLimits) -> None:
        super().__init__(text)
        self.limits = limits
        self.nodes = 0
        self.depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        event: yaml.Event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            raise _refused("aliases (*name) are not accepted", event)
        if getattr(event, "anchor", None) is not None:
            raise _refused("anchors (&name) are not accepted", event)
        self.nodes += 1
        if self.nodes > self.limits.max_nodes:
            raise _refused(f"more than {self.limits.max_nodes} nodes", event)
        self.depth += 1
        try:
            if self.depth > self.limits.max_depth:
                raise _refused(f"nested deeper than {self.limits.max_depth} levels", event)
            node: yaml.Node | None = super().compose_node(parent, index)
        finally:
            self.depth -= 1
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: SafeLoader's own error below says so
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {echo(key)}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _refused(problem: str, event: yaml.Event) -> yaml.composer.ComposerError:
    mark: yaml.error.Mark | None = event.start_mark  # type: ignore[assignment]
    return yaml.composer.ComposerError(None, None, problem, mark)


def load_bounded(text: str, limits: YamlLimits, what: str) -> Any:
    """The document in ``text`` if it is within ``limits``; else :class:`ConfigError` that names
    ``what`` (e.g. ``"parameters file x.yaml"``) and the reason, on one line."""
    size = len(text.encode("utf-8", errors="surrogatepass"))
    if size > limits.max_bytes:
        raise ConfigError(f"{what} is larger than {limits.max_bytes} bytes ({size})")
    loader = _BoundedLoader(text, limits)
    try:
        return loader.get_single_data()
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        reason = " ".join(str(error.problem or error.context or "").split())
        raise ConfigError(f"{what} is not valid YAML: {reason[:300]}{where}") from error
    except yaml.YAMLError as error:
        raise ConfigError(f"{what} is not valid YAML: {' '.join(str(error).split())[:300]}") from error
    finally:
        loader.dispose()
