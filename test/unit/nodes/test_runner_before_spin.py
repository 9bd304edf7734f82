"""What the process runner settles before the nodes spin, each checked in a fresh interpreter as a
node process starts: nothing is imported while they run (numpy imports ``numpy.ma`` on the first
``np.unique``, ~30 ms with the interpreter lock held, which would stall the control tick), and the
objects that live as long as the process are exempt from the interpreter's collections."""

from __future__ import annotations

import subprocess
import sys

CHECK = """
import sys
import numpy as np
import {module}
from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.platform import default_config_path, load_platform
from fsp_ros.core.sample_window import SampleWindow

platform = load_platform(default_config_path())
controller = Controller(platform, ControllerSettings())
window = SampleWindow(10)
before = set(sys.modules)
for step in range(50):
    controller.tick(step * 1e-3)
    window.append(step * 1e-3)
home = np.array([0.0, 0.0, platform.home_height])
planned = controller.plan_target("base", home + np.array([0.001, 0.0, 0.0]), np.eye(3), 0.05, 0.005)
controller.accept(planned)
for step in range(50, 100):
    controller.tick(step * 1e-3)
window.percentiles(50.0, 99.0)
print(sorted(set(sys.modules) - before))
"""


def _imported_while_running(module: str) -> str:
    result = subprocess.run([sys.executable, "-c", CHECK.format(module=module)], capture_output=True, text=True,
                            timeout=120, check=True)
    return result.stdout.strip()


def test_a_move_planned_and_ticked_imports_nothing_once_the_runner_is_loaded() -> None:
    assert _imported_while_running("fsp_ros.nodes.runner") == "[]"


def test_the_check_sees_the_lazy_import_the_runner_prevents() -> None:
    # without the runner's early import, the same run imports numpy.ma: the check above can fail
    assert "numpy.ma" in _imported_while_running("fsp_ros.core.motion")


SETTLE = """
import gc, weakref
from fsp_ros.nodes.runner import settle_memory

class Cycle:
    def __init__(self):
        self.me = self

before = Cycle()
kept = weakref.ref(before)
settle_memory()
frozen = gc.get_freeze_count()
after = Cycle()
freed = weakref.ref(after)
del before, after
gc.collect()
print(frozen, kept() is not None, freed() is None)
"""


def test_what_exists_before_the_spin_is_exempt_from_collections_and_what_comes_after_is_not() -> None:
    result = subprocess.run([sys.executable, "-c", SETTLE], capture_output=True, text=True, timeout=120, check=True)
    frozen, kept, freed = result.stdout.split()
    # the modules, the nodes and the model are frozen (thousands of objects): a cycle made before the
    # freeze is never collected, one made after is
    assert int(frozen) > 1000, result.stdout
    assert (kept, freed) == ("True", "True"), result.stdout
