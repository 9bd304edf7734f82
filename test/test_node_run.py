"""The nodes' ``run()`` helper: what it hides of Ctrl-C's aftermath, and what it does not."""

from __future__ import annotations

import gc
import sys

import pytest
from rclpy.task import Task

from fsp_ros.nodes.base import _quiet_half_built_task


class _Fails:
    def __del__(self) -> None:
        raise AttributeError("a real bug")


def test_half_built_task_is_quiet_other_errors_are_not(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "unraisablehook", _quiet_half_built_task)
    half_built = Task.__new__(Task)  # as left by a KeyboardInterrupt inside Task.__init__
    del half_built
    gc.collect()
    assert "Future.__del__" not in capsys.readouterr().err
    failing = _Fails()
    del failing
    gc.collect()
    assert "a real bug" in capsys.readouterr().err
