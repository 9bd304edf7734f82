"""The executables' entry points: one per executable, each the node module's ``main`` started late."""

from __future__ import annotations

import importlib
import signal

import pytest

from fsp_ros.nodes import EXECUTABLES, start


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_every_executable_has_an_entry_point_that_runs_its_main(monkeypatch, name: str) -> None:
    module_name, _, function = EXECUTABLES[name].partition(":")
    module = importlib.import_module(module_name)
    monkeypatch.setattr(module, function, lambda: 7)
    assert getattr(start, name)() == 7


def test_a_ctrl_c_while_importing_is_noted_then_exit_code_130_and_one_line(monkeypatch, capsys) -> None:
    module_name, _, function = EXECUTABLES["ik_node"].partition(":")
    monkeypatch.setattr(importlib.import_module(module_name), function, lambda: 0)
    real_import = start.importlib.import_module

    def interrupted_import(name: str):
        signal.raise_signal(signal.SIGINT)  # delivered while the module imports: only noted
        return real_import(name)

    monkeypatch.setattr(start.importlib, "import_module", interrupted_import)
    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN where the parent ignored SIGINT
    assert start.ik_node() == start.INTERRUPTED == 130
    assert capsys.readouterr().err.strip() == "ik_node: interrupted while starting"
    assert signal.getsignal(signal.SIGINT) is before  # the handler put back
