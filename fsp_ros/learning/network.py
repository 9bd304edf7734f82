"""The forward-kinematics network: 6-H-6 MLP from leg lengths to pose, its model files and errors.

Shape and data (the paper's method): inputs are the six leg lengths (m), outputs the pose
``[x, y, z, roll, pitch, yaw]`` (m, rad); both are mapped per feature to [-1, 1] (MATLAB
``mapminmax``, ranges taken from the training set); one ``tanh`` hidden layer of ``H`` units, a
linear output layer, Nguyen-Widrow initialisation. Every MSE in this module is the mean over samples
and the six outputs of the squared error **in normalised output units** (the [-1, 1] scale); one
normalised unit is half the training range of that output (about 20 mm or 5° for the nominal
workspace).

Training (torch) lives in :mod:`fsp_ros.learning.training`; this module needs numpy only, so a node
that loads a saved model does not import torch.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError, ModelFileError
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.learning.dataset import Workspace

#: Identifies the ``.npz`` layout written by :meth:`FkNetwork.save`.
MODEL_FORMAT = "fsp_ros.fk_network"
MODEL_VERSION = 1
#: Most hidden units of a network (trained or read from a file).
MAX_HIDDEN = 1000
#: Largest model file read (bytes); H = MAX_HIDDEN takes about 110 kB.
MAX_MODEL_FILE_BYTES = 16 << 20
#: Longest ``.npy`` header read (bytes); numpy writes 128.
MAX_NPY_HEADER = 1024
#: The members of a model file, in order: text scalars (with their longest length), the version,
#: then the float arrays.
_TEXT_MEMBERS = {"format": 64, "platform_digest": 64, "method": 8}
_FLOAT_MEMBERS = (
    "hidden_weights", "hidden_bias", "output_weights", "output_bias", "input_min", "input_max",
    "output_min", "output_max", "workspace",
)
_REQUIRED = ("format", "version", *_FLOAT_MEMBERS, "platform_digest", "method")

#: Called once per epoch with (epoch, mu or learning rate, train MSE, validation MSE).
Progress = Callable[[int, float, float, float], None]


@dataclass(frozen=True)
class FkNetwork:
    """A trained 6-H-6 network with its normalisation and provenance; arrays float64."""

    hidden_weights: FloatArray  # (H, 6) on normalised inputs
    hidden_bias: FloatArray  # (H,)
    output_weights: FloatArray  # (6, H)
    output_bias: FloatArray  # (6,)
    input_min: FloatArray  # (6,) leg-length range of the training set, m
    input_max: FloatArray  # (6,)
    output_min: FloatArray  # (6,) pose range of the training set, m / rad
    output_max: FloatArray  # (6,)
    workspace: Workspace  # the box the training poses were drawn from
    platform_digest: str  # Platform.digest of the geometry it was trained for
    method: str  # "lm" or "bp"

    @property
    def hidden(self) -> int:
        """Number of hidden units H."""
        return int(self.hidden_weights.shape[0])

    def normalise_inputs(self, lengths: FloatArray) -> FloatArray:
        """mapminmax of leg lengths (m) to [-1, 1] over the training range."""
        return 2.0 * (lengths - self.input_min) / (self.input_max - self.input_min) - 1.0

    def denormalise_outputs(self, outputs: FloatArray) -> FloatArray:
        """Inverse mapminmax of network outputs to poses (m, rad)."""
        return (outputs + 1.0) * 0.5 * (self.output_max - self.output_min) + self.output_min

    def predict(self, lengths: ArrayLike) -> FloatArray:
        """Poses ``(N, 6)`` (m, rad) for leg lengths ``(N, 6)`` or ``(6,)`` (m)."""
        array = np.asarray(lengths, dtype=np.float64).reshape(-1, 6)
        hidden = np.tanh(self.normalise_inputs(array) @ self.hidden_weights.T + self.hidden_bias)
        return self.denormalise_outputs(hidden @ self.output_weights.T + self.output_bias)

    def save(self, path: str | Path) -> None:
        """Write a pickle-free ``.npz`` (atomically: a partial file never replaces a good one)."""
        target = Path(path)
        temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        arrays = {
            "format": np.array(MODEL_FORMAT),
            "version": np.array(MODEL_VERSION),
            "hidden_weights": self.hidden_weights,
            "hidden_bias": self.hidden_bias,
            "output_weights": self.output_weights,
            "output_bias": self.output_bias,
            "input_min": self.input_min,
            "input_max": self.input_max,
            "output_min": self.output_min,
            "output_max": self.output_max,
            "workspace": np.array([self.workspace.position, self.workspace.angle]),
            "platform_digest": np.array(self.platform_digest),
            "method": np.array(self.method),
        }
        try:
            with open(temporary, "wb") as handle:
                np.savez(handle, **arrays)  # type: ignore[arg-type]  # the stub reads **kwds as allow_pickle
            os.replace(temporary, target)
        except OSError as error:
            temporary.unlink(missing_ok=True)
            raise ModelFileError(f"cannot write model file {target}: {error.strerror}") from error

    @classmethod
    def load(cls, path: str | Path, platform: Platform) -> FkNetwork:
        """Read a model written by :meth:`save` and check it was trained for ``platform``.

        Raises :class:`ModelFileError` for a missing, unreadable, corrupt or pickled file, and for
        a model of another platform configuration (different :attr:`Platform.digest`).
        """
        source = Path(path)
        if not source.is_file():
            raise ModelFileError(f"model file {source} does not exist (or is not a file)")
        try:
            size = source.stat().st_size
            if size > MAX_MODEL_FILE_BYTES:
                raise ModelFileError(f"model file {source} is {size} bytes, more than a model ({MAX_MODEL_FILE_BYTES})")
            if not zipfile.is_zipfile(source):
                with open(source, "rb") as handle:
                    pickled = handle.read(1) == b"\x80"  # the pickle protocol marker
                if pickled:
                    raise ModelFileError(f"model file {source} contains pickled data; refusing to load it")
                raise ModelFileError(f"model file {source} is corrupt or not a model (not an .npz archive)")
            arrays = _read_members(source)
        except ValueError as error:
            if isinstance(error, ModelFileError):
                raise
            raise ModelFileError(f"model file {source} is corrupt: {str(error)[:200]}") from error
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError) as error:
            # NotImplementedError: an unknown compression method; RuntimeError: an encrypted member
            raise ModelFileError(f"model file {source} is corrupt or not a model: {str(error)[:200]}") from error
        network = _network_from_arrays(source, arrays)
        if network.platform_digest != platform.digest:
            raise ModelFileError(
                f"model file {source} was trained for another platform configuration "
                f"(digest {network.platform_digest[:12]}…, this platform {platform.digest[:12]}…); "
                f"retrain it"
            )
        return network


def _read_members(source: Path) -> dict[str, np.ndarray]:
    """The model's members of an ``.npz``, each checked from its ``.npy`` header (dtype, shape, size)
    before its data is read; no other member is read at all."""
    def corrupt(detail: str) -> ModelFileError:
        return ModelFileError(f"model file {source} is corrupt: {detail}")

    arrays: dict[str, np.ndarray] = {}
    hidden = 0
    with zipfile.ZipFile(source) as archive:
        present = set(archive.namelist())
        missing = [name for name in _REQUIRED if f"{name}.npy" not in present]
        if missing:
            raise corrupt(f"missing {', '.join(missing)}")
        for name in _REQUIRED:
            info = archive.getinfo(f"{name}.npy")
            with archive.open(info) as handle:
                version = np.lib.format.read_magic(handle)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(handle, max_header_size=MAX_NPY_HEADER)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(handle, max_header_size=MAX_NPY_HEADER)
                else:
                    raise corrupt(f"{name} has .npy format version {version}")
                if dtype.hasobject:
                    raise ModelFileError(f"model file {source} contains pickled objects ({name}); refusing to load it")
                if name in _TEXT_MEMBERS:
                    if dtype.kind != "U" or shape != () or dtype.itemsize > 4 * _TEXT_MEMBERS[name]:
                        raise corrupt(f"{name} must be a text scalar of at most {_TEXT_MEMBERS[name]} characters")
                elif name == "version":
                    if dtype.kind not in "iu" or shape != () or dtype.itemsize > 8:
                        raise corrupt(f"version must be an integer scalar (expected {MODEL_VERSION})")
                else:
                    if dtype.kind != "f":
                        raise corrupt(f"{name} must be floats, got dtype {dtype.str}")
                    if name == "hidden_weights":
                        if len(shape) != 2 or shape[1] != 6 or not 1 <= shape[0] <= MAX_HIDDEN:
                            raise corrupt(f"hidden_weights has shape {shape}, expected (H, 6) with 1 <= H <= {MAX_HIDDEN}")
                        hidden = shape[0]
                    expected = _member_shapes(hidden)[name]
                    if shape != expected:
                        raise corrupt(f"{name} has shape {shape}, expected {expected}")
                count = int(np.prod(shape, dtype=np.int64))
                nbytes = count * dtype.itemsize
                if info.file_size != handle.tell() + nbytes:
                    raise corrupt(f"{name} holds {info.file_size - handle.tell()} bytes of data, its header says {nbytes}")
                data = handle.read(nbytes)
            if len(data) != nbytes:
                raise corrupt(f"{name} is truncated")
            arrays[name] = np.frombuffer(data, dtype=dtype, count=count).reshape(shape, order="F" if fortran else "C")
    return arrays


def _member_shapes(hidden: int) -> dict[str, tuple[int, ...]]:
    return {
        "hidden_weights": (hidden, 6), "hidden_bias": (hidden,), "output_weights": (6, hidden),
        "output_bias": (6,), "input_min": (6,), "input_max": (6,), "output_min": (6,),
        "output_max": (6,), "workspace": (2,),
    }


def _network_from_arrays(source: Path, arrays: dict[str, np.ndarray]) -> FkNetwork:
    def corrupt(detail: str) -> ModelFileError:
        return ModelFileError(f"model file {source} is corrupt: {detail}")

    missing = [name for name in _REQUIRED if name not in arrays]
    if missing:
        raise corrupt(f"missing {', '.join(missing)}")
    raw = [name for name in _REQUIRED if not isinstance(arrays[name], np.ndarray)]
    if raw:
        raise corrupt(f"{', '.join(raw)} not stored as arrays")
    for name in ("format", "platform_digest", "method"):
        if arrays[name].dtype.kind != "U" or arrays[name].shape != ():
            raise corrupt(f"{name} must be a text scalar")
    if str(arrays["format"]) != MODEL_FORMAT:
        raise corrupt(f"not a {MODEL_FORMAT} file")
    version = arrays["version"]
    if version.dtype.kind not in "iu" or version.shape != () or int(version) != MODEL_VERSION:
        raise corrupt(f"unsupported version {str(version)[:20]} (expected integer {MODEL_VERSION})")
    numeric = {}
    for name in _FLOAT_MEMBERS:
        value = arrays[name]
        if value.dtype.kind != "f":
            raise corrupt(f"{name} must be finite floats")
        with np.errstate(over="ignore"):
            cast = np.array(value, dtype=np.float64)  # long doubles may overflow here: checked after
        if not np.all(np.isfinite(cast)):
            raise corrupt(f"{name} must be finite floats (as float64)")
        numeric[name] = cast
    hidden = numeric["hidden_weights"].shape[0] if numeric["hidden_weights"].ndim == 2 else 0
    for name, shape in _member_shapes(hidden).items():
        if not 1 <= hidden <= MAX_HIDDEN or numeric[name].shape != shape:
            raise corrupt(f"{name} has shape {numeric[name].shape}, expected {shape}")
    if np.any(numeric["input_max"] <= numeric["input_min"]) or np.any(
        numeric["output_max"] <= numeric["output_min"]
    ):
        raise corrupt("normalisation ranges are empty")
    try:
        workspace = Workspace(*numeric["workspace"])
    except ConfigError as error:
        raise corrupt(str(error)) from error
    method = str(arrays["method"])
    if method not in ("lm", "bp"):
        raise corrupt(f"unknown training method {method[:8]!r}")
    return FkNetwork(
        hidden_weights=numeric["hidden_weights"],
        hidden_bias=numeric["hidden_bias"],
        output_weights=numeric["output_weights"],
        output_bias=numeric["output_bias"],
        input_min=numeric["input_min"],
        input_max=numeric["input_max"],
        output_min=numeric["output_min"],
        output_max=numeric["output_max"],
        workspace=workspace,
        platform_digest=str(arrays["platform_digest"]),
        method=method,
    )


@dataclass
class TrainingHistory:
    """Per-epoch record of a training run (epoch 0 = the initial weights). MSE in normalised units."""

    method: str
    train_mse: list[float] = field(default_factory=list)
    validation_mse: list[float] = field(default_factory=list)
    test_mse: list[float] = field(default_factory=list)
    mu: list[float] = field(default_factory=list)  # LM damping, or the BP learning rate
    gradient: list[float] = field(default_factory=list)  # ‖∇ SSE‖ over normalised outputs
    elapsed: list[float] = field(default_factory=list)  # s since training started
    best_epoch: int = 0
    stop_reason: str = ""
    wall_time: float = 0.0  # s, data set excluded

    @property
    def epochs(self) -> int:
        """Training epochs run (the initial evaluation not counted)."""
        return max(len(self.train_mse) - 1, 0)

    @property
    def best_validation_mse(self) -> float:
        return self.validation_mse[self.best_epoch]

    @property
    def best_test_mse(self) -> float:
        return self.test_mse[self.best_epoch]


# --- parameter layout -------------------------------------------------------------------------
# θ = [hidden block: for each hidden unit j, (W1[j, 0..5], b1[j])  -> 7 H values,
#      output blocks: for each output k, (W2[k, 0..H-1], b2[k])   -> 6 (H + 1) values].


# --- evaluation -------------------------------------------------------------------------------


def pose_errors(predicted: FloatArray, true: FloatArray) -> dict[str, FloatArray]:
    """Per-pose position error ‖Δp‖ (m) and orientation error (angle of R_trueᵀ R_pred, rad)."""
    position = np.linalg.norm(predicted[:, :3] - true[:, :3], axis=1)
    relative = np.matmul(np.swapaxes(rpy_to_matrix(true[:, 3:]), -1, -2), rpy_to_matrix(predicted[:, 3:]))
    cosine = np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    # arccos loses accuracy near 0; use the skew part there.
    skew = np.stack(
        [relative[:, 2, 1] - relative[:, 1, 2], relative[:, 0, 2] - relative[:, 2, 0],
         relative[:, 1, 0] - relative[:, 0, 1]], axis=1,
    )
    angle = np.arctan2(0.5 * np.linalg.norm(skew, axis=1), cosine)
    return {"position": position, "orientation": angle}


def relative_errors(
    predicted: FloatArray, true: FloatArray, workspace: Workspace, floor: float = 0.1
) -> FloatArray:
    """Relative error ``|pred - true| / |true|`` per pose component ``(N, 6)``.

    The denominator is the true component itself (x, y, z in m from the fsp_base origin, so z is
    the platform height; angles in rad). Components with ``|true| < floor × half-width`` of the
    workspace (default 10 %: 2 mm or 0.5° for the nominal box) are near zero, where a relative
    error means nothing; they are NaN.
    """
    denominator = np.abs(true)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(predicted - true) / denominator
    return np.where(denominator >= floor * workspace.half_widths, ratio, np.nan)
