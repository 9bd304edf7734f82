"""``--help`` of the node executables and of the CLI: plain text, no Sphinx markup."""

from __future__ import annotations

import importlib
import re

import pytest

from fsp_ros.nodes import EXECUTABLES
from fsp_ros.nodes.runner import plain_text, usage
from fsp_ros.tools.cli import COMMANDS, build_parser

#: Sphinx markup: a role (:mod:`x`, :class:`~a.B`), an inline literal (``x``), an escaped space.
MARKUP = re.compile(r":[a-z]+:`|``|\\ ")


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_a_node_s_help_has_no_sphinx_markup(name: str) -> None:
    module = importlib.import_module(EXECUTABLES[name].split(":")[0])
    text = usage(module.main)
    assert len(text.splitlines()) > 10
    assert not [line for line in text.splitlines() if MARKUP.search(line)]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_cli_command_s_help_has_no_sphinx_markup(command: str) -> None:
    parser = build_parser(command)
    subparsers = next(action for action in parser._actions if action.dest == "command")
    texts = [parser.format_help(), subparsers.choices[command].format_help()]
    assert not [line for text in texts for line in text.splitlines() if MARKUP.search(line)]


@pytest.mark.parametrize(
    ("text", "plain"),
    [
        (r"the :func:`spin`\ s of :class:`~fsp_ros.core.platform.Platform`", "the spins of Platform"),
        ("see :mod:`fsp_ros.nodes.description` and ``ros2 param get``", "see fsp_ros.nodes.description and ros2 param get"),
        (":py:meth:`Node.create_timer` and :ref:`the docs <docs>`", "Node.create_timer and the docs"),
        ("ratios `a` and 1:2 stay", "ratios `a` and 1:2 stay"),
    ],
)
def test_plain_text_keeps_the_words_of_the_markup(text: str, plain: str) -> None:
    assert plain_text(text) == plain
