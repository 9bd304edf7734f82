"""Where fk_node keeps the forward-kinematics network it trains at start-up, and how it gets one.

A model trained from the configuration is cached as ``<ROS_HOME>/fsp_ros/fk_models/<name>.npz``
(``ROS_HOME`` defaults to ``~/.ros``), the name keyed by the platform digest and every training
setting, so a changed geometry, workspace or setting trains a new model and an unchanged one is
loaded in milliseconds. A cached file that fails to load (corrupt, another platform) is retrained
and replaced.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fsp_ros.core.errors import ConfigError, ModelFileError, echo
from fsp_ros.core.platform import Platform
from fsp_ros.learning.dataset import Workspace
from fsp_ros.learning.network import MAX_HIDDEN, FkNetwork, Progress, TrainingHistory

#: Inclusive range of each training setting: beyond these a run cannot be allocated (or a seed
#: is not one numpy and torch take alike).
TRAINING_BOUNDS: dict[str, tuple[int, int]] = {
    "samples": (10, 10**7),
    "hidden": (1, MAX_HIDDEN),
    "epochs": (1, 10**6),
    "seed": (0, 2**31 - 1),
}


@dataclass(frozen=True)
class TrainingSettings:
    """How a network is trained: data-set size, hidden units, epochs, seed, method ("lm"/"bp")."""

    samples: int = 2000
    hidden: int = 30
    epochs: int = 1000
    seed: int = 0
    method: str = "lm"

    def __post_init__(self) -> None:
        if self.method not in ("lm", "bp"):
            raise ConfigError(f"network training method must be lm or bp, got {self.method!r}")
        for name, (low, high) in TRAINING_BOUNDS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                shown = echo(value, 24)
                raise ConfigError(f"training.{name} must be an integer in [{low}, {high}], got {shown}")


def training_memory(settings: TrainingSettings) -> int:
    """Rough upper estimate of the memory a training run takes (bytes, float64): per-sample
    activations and their gradients, plus the LM normal equations (square in the weight count)."""
    weights = 7 * settings.hidden + 6 * (settings.hidden + 1)
    per_sample = 4 * (settings.hidden + 13)
    normal_equations = 3 * weights * weights if settings.method == "lm" else 4 * weights
    return 8 * (settings.samples * per_sample + normal_equations)


def check_fits_in_memory(settings: TrainingSettings) -> None:
    """Refuse (:class:`ConfigError`) a run whose estimate exceeds half of this machine's memory."""
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):  # not known here: nothing to compare with
        return
    needed = training_memory(settings)
    if needed > physical // 2:
        raise ConfigError(
            f"training {settings.samples} samples with {settings.hidden} hidden units ({settings.method}) needs "
            f"about {needed / 1e9:.3g} GB, more than half of this machine's {physical / 1e9:.3g} GB"
        )


@dataclass(frozen=True)
class PreparedModel:
    """A network ready for use and where it came from (one line)."""

    network: FkNetwork
    origin: str
    history: TrainingHistory | None  # None when loaded from a file


def cache_directory() -> Path:
    """``$ROS_HOME/fsp_ros/fk_models`` (``ROS_HOME`` defaults to ``~/.ros``)."""
    ros_home = os.environ.get("ROS_HOME") or str(Path.home() / ".ros")
    return Path(ros_home) / "fsp_ros" / "fk_models"


def cached_model_path(platform: Platform, workspace: Workspace, settings: TrainingSettings) -> Path:
    """The cache file of a network trained with ``settings`` in ``workspace`` for ``platform``."""
    key = repr((
        platform.digest, workspace.position.hex(), workspace.angle.hex(),
        settings.samples, settings.hidden, settings.epochs, settings.seed, settings.method,
    ))
    tag = hashlib.sha256(key.encode()).hexdigest()[:12]
    return cache_directory() / f"fk_{settings.method}_{platform.digest[:12]}_{tag}.npz"


def train(
    platform: Platform, workspace: Workspace, settings: TrainingSettings, progress: Progress | None = None
) -> tuple[FkNetwork, TrainingHistory]:
    """Train a network as ``settings`` say (deterministic in the seed); refused if it cannot fit in memory."""
    check_fits_in_memory(settings)
    from fsp_ros.learning.training import train_bp, train_lm  # torch (~2 s to import): only when training

    trainer = train_lm if settings.method == "lm" else train_bp
    return trainer(
        platform, workspace, samples=settings.samples, hidden=settings.hidden, seed=settings.seed,
        epochs=settings.epochs, progress=progress,
    )


def prepare_model(
    platform: Platform,
    workspace: Workspace,
    settings: TrainingSettings,
    model_path: str = "",
    progress: Progress | None = None,
    log: Callable[[str], None] = lambda _: None,
) -> PreparedModel:
    """The network of ``model_path``, or (empty path) the cached one, trained now if needed.

    A given ``model_path`` that cannot be loaded raises :class:`ModelFileError`; a bad cache file
    is replaced by a fresh training run.
    """
    if model_path:
        network = FkNetwork.load(model_path, platform)
        return PreparedModel(network, f"loaded from {model_path}", None)
    path = cached_model_path(platform, workspace, settings)
    if path.is_file():
        try:
            return PreparedModel(FkNetwork.load(path, platform), f"loaded from cache {path}", None)
        except ModelFileError as error:
            log(f"cached model unusable ({error}); training a new one")
    log(
        f"training the {settings.method.upper()} network ({settings.samples} samples, "
        f"{settings.hidden} hidden units, up to {settings.epochs} epochs, seed {settings.seed})"
    )
    network, history = train(platform, workspace, settings, progress)
    if not math.isfinite(history.best_validation_mse):
        raise ModelFileError("training diverged: the validation MSE is not finite")
    origin = f"trained at start-up in {history.wall_time:.1f} s ({history.stop_reason})"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        network.save(path)
        origin += f", cached as {path}"
    except (OSError, ModelFileError) as error:
        log(f"could not cache the model in {path}: {error}")
    return PreparedModel(network, origin, history)
