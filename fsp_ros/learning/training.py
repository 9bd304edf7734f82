"""Training of the forward-kinematics network (:class:`fsp_ros.learning.network.FkNetwork`) in torch.

Every MSE is in normalised output units (see :mod:`fsp_ros.learning.network`).

- :func:`train_lm` follows MATLAB ``trainlm``: mu 1e-3, ×0.1 after a successful step, ×10 and retry
  within the epoch after a failed one until the loss drops or mu > 1e10; stops at 1000 epochs,
  the training MSE at or below an optional performance goal (MATLAB ``goal``, off by default),
  gradient below 1e-7, 6 epochs with the validation MSE above its best, or mu above 1e10; returns
  the weights of the best validation epoch. ``JᵀJ`` is never formed from the dense ``(6N) × P``
  Jacobian: its blocks are built directly (hidden-hidden block as a Hadamard product with
  ``W2ᵀW2``, one output block shared by all six outputs) and the step is solved by eliminating the
  output parameters first (see :class:`NormalEquations`).
- :func:`train_bp` is the "traditional BP" baseline: full-batch gradient descent with momentum and
  an adaptive learning rate (MATLAB ``traingdx`` rules), same network, data and stopping rules.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray
from fsp_ros.learning.dataset import Dataset, PoseSet, Workspace, make_dataset
from fsp_ros.learning.network import FkNetwork, Progress, TrainingHistory, pose_errors

#: MATLAB ``trainlm`` defaults.
LM_MU = 1e-3
LM_MU_DECREASE = 0.1
LM_MU_INCREASE = 10.0
LM_MU_MAX = 1e10
MIN_GRADIENT = 1e-7
MAX_FAIL = 6
EPOCHS = 1000

#: MATLAB ``traingdx`` defaults (learning rate, momentum, adaptation of the learning rate).
BP_LEARNING_RATE = 0.01
BP_MOMENTUM = 0.9
BP_RATE_INCREASE = 1.05
BP_RATE_DECREASE = 0.7
BP_MAX_PERFORMANCE_INCREASE = 1.04


def _pack(w1: torch.Tensor, b1: torch.Tensor, w2: torch.Tensor, b2: torch.Tensor) -> torch.Tensor:
    return torch.cat([torch.cat([w1, b1[:, None]], 1).reshape(-1), torch.cat([w2, b2[:, None]], 1).reshape(-1)])


def _unpack(theta: torch.Tensor, hidden: int) -> tuple[torch.Tensor, ...]:
    first = theta[: 7 * hidden].reshape(hidden, 7)
    second = theta[7 * hidden :].reshape(6, hidden + 1)
    return first[:, :6], first[:, 6], second[:, :hidden], second[:, hidden]


def nguyen_widrow(hidden: int, rng: np.random.Generator) -> tuple[FloatArray, ...]:
    """Initial (W1, b1, W2, b2) for inputs in [-1, 1]: Nguyen-Widrow hidden layer, uniform output.

    Hidden rows get random directions scaled to ``0.7 H^(1/6)`` and biases spread evenly over
    ``[-β, β]`` so the active regions of the ``tanh`` units tile the input box; the linear output
    layer starts uniform in [-1, 1].
    """
    magnitude = 0.7 * hidden ** (1.0 / 6.0)
    directions = rng.uniform(-1.0, 1.0, size=(hidden, 6))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    w1 = magnitude * directions
    spread = np.linspace(-1.0, 1.0, hidden) if hidden > 1 else np.zeros(1)
    b1 = magnitude * spread * np.sign(w1[:, 0])
    w2 = rng.uniform(-1.0, 1.0, size=(6, hidden))
    b2 = rng.uniform(-1.0, 1.0, size=6)
    return w1, b1, w2, b2


@dataclass(frozen=True)
class _Scaling:
    input_min: FloatArray
    input_max: FloatArray
    output_min: FloatArray
    output_max: FloatArray

    @classmethod
    def of(cls, train: PoseSet) -> _Scaling:
        return cls(train.lengths.min(0), train.lengths.max(0), train.poses.min(0), train.poses.max(0))

    def inputs(self, lengths: FloatArray) -> torch.Tensor:
        return torch.from_numpy(2.0 * (lengths - self.input_min) / (self.input_max - self.input_min) - 1.0)

    def outputs(self, poses: FloatArray) -> torch.Tensor:
        return torch.from_numpy(2.0 * (poses - self.output_min) / (self.output_max - self.output_min) - 1.0)


def _forward(theta: torch.Tensor, hidden: int, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    w1, b1, w2, b2 = _unpack(theta, hidden)
    activation = torch.tanh(torch.addmm(b1, inputs, w1.T))
    return activation, torch.addmm(b2, activation, w2.T)


def _mse(theta: torch.Tensor, hidden: int, inputs: torch.Tensor, targets: torch.Tensor) -> float:
    return float(torch.mean((_forward(theta, hidden, inputs)[1] - targets) ** 2))


@dataclass(frozen=True)
class NormalEquations:
    """The blocks of ``JᵀJ`` and ``Jᵀe`` for the 6-H-6 network, e = output - target (normalised).

    J is the Jacobian of the ``N × 6`` errors with respect to θ. With ``x̃ = [x, 1]``,
    ``h̃ = [h, 1]``, ``d = 1 - h²`` and ``s_k = W2[k, j]`` repeated over the 7 inputs of unit j:

    - hidden-hidden: ``(Σ_n (d ⊗ x̃)(d ⊗ x̃)ᵀ) ∘ (W2ᵀW2 ⊗ 1₇ₓ₇)``;
    - output k - output k: ``Σ_n h̃ h̃ᵀ``, the same for every k, zero between different outputs;
    - hidden - output k: ``diag(s_k) Σ_n (d ⊗ x̃) h̃ᵀ``.

    Building them costs O(N (7H)²) instead of O(6N (13H + 6)²) for the dense Jacobian.
    """

    hidden_gram: torch.Tensor  # (7H, 7H) Σ_n (d ⊗ x̃)(d ⊗ x̃)ᵀ
    coupling: torch.Tensor  # (7H, 7H) W2ᵀW2 expanded to the 7 parameters of each hidden unit
    output_gram: torch.Tensor  # (H + 1, H + 1) Σ_n h̃ h̃ᵀ
    cross: torch.Tensor  # (7H, H + 1) Σ_n (d ⊗ x̃) h̃ᵀ
    scale: torch.Tensor  # (6, 7H) s_k
    hidden_gradient: torch.Tensor  # (7H,) hidden part of Jᵀe
    output_gradient: torch.Tensor  # (6, H + 1) output part of Jᵀe, one row per output
    mse: float

    @property
    def gradient_norm(self) -> float:
        """‖∇ SSE‖ = 2 ‖Jᵀe‖."""
        squared = torch.sum(self.hidden_gradient**2) + torch.sum(self.output_gradient**2)
        return 2.0 * math.sqrt(float(squared))

    def solve(self, mu: float) -> torch.Tensor | None:
        """The step δ with ``(JᵀJ + μ I) δ = Jᵀe`` (θ ← θ - δ); None if not positive definite.

        Eliminates the output parameters first: their block is ``I₆ ⊗ (Σ h̃ h̃ᵀ + μI)``, one
        ``(H+1)²`` factorisation, and the Schur complement on the hidden parameters is
        ``(hidden_gram - cross C⁻¹ crossᵀ) ∘ coupling + μ I`` because every output's coupling
        block is a row scaling of ``cross``. Two Cholesky factorisations of size H + 1 and 7H
        replace one of size 13H + 6.
        """
        size = self.output_gram.shape[0]
        output_factor, info = torch.linalg.cholesky_ex(
            self.output_gram + mu * torch.eye(size, dtype=self.output_gram.dtype)
        )
        if int(info) != 0:
            return None
        solved_cross = torch.cholesky_solve(self.cross.T, output_factor)  # C⁻¹ crossᵀ
        schur = (self.hidden_gram - self.cross @ solved_cross) * self.coupling
        schur.diagonal().add_(mu)
        hidden_factor, info = torch.linalg.cholesky_ex(schur)
        if int(info) != 0:
            return None
        solved_output = torch.cholesky_solve(self.output_gradient.T, output_factor)  # (H+1, 6)
        rhs = self.hidden_gradient - torch.sum((self.cross @ solved_output) * self.scale.T, dim=1)
        hidden_step = torch.cholesky_solve(rhs[:, None], hidden_factor)[:, 0]
        back = self.cross.T @ (self.scale.T * hidden_step[:, None])  # (H+1, 6)
        output_step = torch.cholesky_solve(self.output_gradient.T - back, output_factor).T
        return torch.cat([hidden_step, output_step.reshape(-1)])


def normal_equations(
    theta: torch.Tensor, hidden: int, inputs: torch.Tensor, targets: torch.Tensor
) -> NormalEquations:
    """The blocks of ``JᵀJ`` and ``Jᵀe`` at θ on a data set (see :class:`NormalEquations`)."""
    count = inputs.shape[0]
    _, _, w2, _ = _unpack(theta, hidden)
    activation, outputs = _forward(theta, hidden, inputs)
    errors = outputs - targets
    ones = torch.ones(count, 1, dtype=inputs.dtype)
    extended_inputs = torch.cat([inputs, ones], 1)  # (N, 7)
    extended_hidden = torch.cat([activation, ones], 1)  # (N, H + 1)
    slope = 1.0 - activation**2  # (N, H)
    blocks = (slope[:, :, None] * extended_inputs[:, None, :]).reshape(count, 7 * hidden)
    coupling = torch.repeat_interleave(torch.repeat_interleave(w2.T @ w2, 7, 0), 7, 1)
    back = (errors @ w2) * slope  # (N, H)
    return NormalEquations(
        hidden_gram=blocks.T @ blocks,
        coupling=coupling,
        output_gram=extended_hidden.T @ extended_hidden,
        cross=blocks.T @ extended_hidden,
        scale=torch.repeat_interleave(w2, 7, 1),
        hidden_gradient=(back.T @ extended_inputs).reshape(-1),
        output_gradient=errors.T @ extended_hidden,
        mse=float(torch.mean(errors**2)),
    )


class _SingleThread:
    """Run torch on one thread for the duration (training timings are per core)."""

    def __enter__(self) -> None:
        self.previous = torch.get_num_threads()
        torch.set_num_threads(1)

    def __exit__(self, *_: object) -> None:
        torch.set_num_threads(self.previous)


@dataclass
class _Problem:
    hidden: int
    scaling: _Scaling
    sets: dict[str, tuple[torch.Tensor, torch.Tensor]]

    @classmethod
    def of(cls, data: Dataset, hidden: int) -> _Problem:
        scaling = _Scaling.of(data.train)
        sets = {
            name: (scaling.inputs(part.lengths), scaling.outputs(part.poses))
            for name, part in (("train", data.train), ("validation", data.validation), ("test", data.test))
        }
        return cls(hidden, scaling, sets)

    def mse(self, theta: torch.Tensor, name: str) -> float:
        return _mse(theta, self.hidden, *self.sets[name])

    def network(self, theta: torch.Tensor, data: Dataset, platform: Platform, method: str) -> FkNetwork:
        w1, b1, w2, b2 = (t.detach().numpy().copy() for t in _unpack(theta, self.hidden))
        return FkNetwork(
            hidden_weights=w1, hidden_bias=b1, output_weights=w2, output_bias=b2,
            input_min=self.scaling.input_min, input_max=self.scaling.input_max,
            output_min=self.scaling.output_min, output_max=self.scaling.output_max,
            workspace=data.workspace, platform_digest=platform.digest, method=method,
        )


def _check_training_arguments(hidden: int, epochs: int, goal: float | None) -> None:
    if goal is not None and not (math.isfinite(goal) and goal >= 0.0):
        raise ConfigError(f"the MSE goal must be finite and >= 0, got {goal!r}")
    if hidden < 1:
        raise ConfigError(f"hidden units must be >= 1, got {hidden}")
    if epochs < 1:
        raise ConfigError(f"epochs must be >= 1, got {epochs}")


class _Recorder:
    """Appends one epoch to the history, tracks the best validation epoch and failures."""

    def __init__(self, problem: _Problem, history: TrainingHistory, progress: Progress | None) -> None:
        self.problem, self.history, self.progress = problem, history, progress
        self.best_theta: torch.Tensor | None = None
        self.failures = 0
        self.start = time.perf_counter()

    def record(self, epoch: int, theta: torch.Tensor, train: float, step: float, gradient: float) -> None:
        validation = self.problem.mse(theta, "validation")
        history = self.history
        history.train_mse.append(train)
        history.validation_mse.append(validation)
        history.test_mse.append(self.problem.mse(theta, "test"))
        history.mu.append(step)
        history.gradient.append(gradient)
        history.elapsed.append(time.perf_counter() - self.start)
        if self.best_theta is None or validation < history.validation_mse[history.best_epoch]:
            history.best_epoch, self.best_theta, self.failures = epoch, theta.clone(), 0
        elif validation > history.validation_mse[history.best_epoch]:
            self.failures += 1
        if self.progress is not None:
            self.progress(epoch, step, train, validation)

    def finish(self, reason: str) -> torch.Tensor:
        self.history.stop_reason = reason
        self.history.wall_time = time.perf_counter() - self.start
        assert self.best_theta is not None
        return self.best_theta


def train_lm(
    platform: Platform,
    workspace: Workspace,
    samples: int = 2000,
    hidden: int = 30,
    seed: int = 0,
    epochs: int = EPOCHS,
    progress: Progress | None = None,
    time_limit: float | None = None,
    dataset: Dataset | None = None,
    max_fail: int | None = MAX_FAIL,
    goal: float | None = None,
) -> tuple[FkNetwork, TrainingHistory]:
    """Train the 6-H-6 network with Levenberg-Marquardt (MATLAB ``trainlm`` rules), on one thread.

    ``samples`` poses of ``workspace`` (split 7:1:2, or ``dataset`` if given); deterministic in
    ``seed``. ``time_limit`` (s) adds a wall-clock stop, for equal-time comparisons;
    ``max_fail=None`` disables the validation stop (the best validation epoch is still returned);
    ``goal`` (normalised MSE) stops once the training MSE is at or below it (None: no goal).
    """
    _check_training_arguments(hidden, epochs, goal)
    data = dataset if dataset is not None else make_dataset(platform, workspace, samples, seed)
    history = TrainingHistory(method="lm")
    with _SingleThread():
        problem = _Problem.of(data, hidden)
        inputs, targets = problem.sets["train"]
        theta = _pack(*(torch.from_numpy(a) for a in nguyen_widrow(hidden, np.random.default_rng(seed))))
        recorder = _Recorder(problem, history, progress)
        mu = LM_MU
        equations = normal_equations(theta, hidden, inputs, targets)
        epoch = 0
        while True:
            gradient = equations.gradient_norm
            recorder.record(epoch, theta, equations.mse, mu, gradient)
            reason = _stop_reason(epoch, epochs, mu, gradient, recorder, time_limit, max_fail, goal)
            if reason:
                break
            while mu <= LM_MU_MAX:
                step = equations.solve(mu)
                if step is not None:
                    trial = theta - step
                    if _mse(trial, hidden, inputs, targets) < equations.mse:
                        theta = trial
                        mu = max(mu * LM_MU_DECREASE, 1e-20)
                        break
                mu *= LM_MU_INCREASE
            epoch += 1
            equations = normal_equations(theta, hidden, inputs, targets)
        best = recorder.finish(reason)
    return problem.network(best, data, platform, "lm"), history


def _stop_reason(
    epoch: int,
    epochs: int,
    mu: float,
    gradient: float,
    recorder: _Recorder,
    time_limit: float | None,
    max_fail: int | None,
    goal: float | None,
) -> str:
    if epoch >= epochs:
        return f"maximum epochs ({epochs}) reached"
    if goal is not None and recorder.history.train_mse[-1] <= goal:
        return f"performance goal (training MSE {goal:g}) met"
    if mu > LM_MU_MAX:
        return f"mu above {LM_MU_MAX:.0e}"
    if gradient < MIN_GRADIENT:
        return f"gradient below {MIN_GRADIENT:.0e}"
    if max_fail is not None and recorder.failures >= max_fail:
        return f"validation MSE above its best for {max_fail} epochs"
    if time_limit is not None and time.perf_counter() - recorder.start >= time_limit:
        return f"time limit ({time_limit:g} s) reached"
    return ""


def _gradient(theta: torch.Tensor, hidden: int, inputs: torch.Tensor, targets: torch.Tensor) -> tuple[torch.Tensor, float]:
    """Gradient of the MSE with respect to θ (back-propagation) and the MSE."""
    _w1, _b1, w2, _b2 = _unpack(theta, hidden)
    activation, outputs = _forward(theta, hidden, inputs)
    errors = outputs - targets
    scale = 2.0 / errors.numel()
    back = (errors @ w2) * (1.0 - activation**2)
    grad_w1 = scale * back.T @ inputs
    grad_b1 = scale * back.sum(0)
    grad_w2 = scale * errors.T @ activation
    grad_b2 = scale * errors.sum(0)
    return _pack(grad_w1, grad_b1, grad_w2, grad_b2), float(torch.mean(errors**2))


def train_bp(
    platform: Platform,
    workspace: Workspace,
    samples: int = 2000,
    hidden: int = 30,
    seed: int = 0,
    epochs: int = EPOCHS,
    progress: Progress | None = None,
    time_limit: float | None = None,
    dataset: Dataset | None = None,
    max_fail: int | None = MAX_FAIL,
    goal: float | None = None,
) -> tuple[FkNetwork, TrainingHistory]:
    """Train the same network by full-batch gradient descent with momentum (``traingdx`` rules).

    Learning rate 0.01 × 1.05 after an epoch that lowers the MSE, × 0.7 (and the step undone, the
    momentum cleared) after one that raises it by more than 4 %; momentum 0.9; the same
    validation stop and best-epoch weights as :func:`train_lm`. ``mu`` in the history is the
    learning rate. ``time_limit``, ``dataset``, ``max_fail`` and ``goal`` as for :func:`train_lm`.
    """
    _check_training_arguments(hidden, epochs, goal)
    data = dataset if dataset is not None else make_dataset(platform, workspace, samples, seed)
    history = TrainingHistory(method="bp")
    with _SingleThread():
        problem = _Problem.of(data, hidden)
        inputs, targets = problem.sets["train"]
        theta = _pack(*(torch.from_numpy(a) for a in nguyen_widrow(hidden, np.random.default_rng(seed))))
        recorder = _Recorder(problem, history, progress)
        rate = BP_LEARNING_RATE
        velocity = torch.zeros_like(theta)
        grad, train = _gradient(theta, hidden, inputs, targets)
        epoch = 0
        while True:
            norm = float(torch.linalg.vector_norm(grad)) * 6.0 * inputs.shape[0]  # ‖∇SSE‖
            recorder.record(epoch, theta, train, rate, norm)
            reason = _stop_reason(epoch, epochs, 0.0, norm, recorder, time_limit, max_fail, goal)
            if reason:
                break
            velocity = BP_MOMENTUM * velocity - (1.0 - BP_MOMENTUM) * rate * grad
            trial = theta + velocity
            trial_grad, trial_mse = _gradient(trial, hidden, inputs, targets)
            if trial_mse > train * BP_MAX_PERFORMANCE_INCREASE:
                rate *= BP_RATE_DECREASE
                velocity = torch.zeros_like(theta)
            else:
                if trial_mse < train:
                    rate *= BP_RATE_INCREASE
                theta, grad, train = trial, trial_grad, trial_mse
            epoch += 1
        best = recorder.finish(reason)
    return problem.network(best, data, platform, "bp"), history


# --- studies ----------------------------------------------------------------------------------


def _study_row(network: FkNetwork, history: TrainingHistory, data: Dataset) -> dict[str, float]:
    errors = pose_errors(network.predict(data.test.lengths), data.test.poses)
    return {
        "validation_mse": history.best_validation_mse,
        "test_mse": history.best_test_mse,
        "best_epoch": float(history.best_epoch),
        "epochs": float(history.epochs),
        "wall_time_s": history.wall_time,
        "test_mean_position_error_m": float(np.mean(errors["position"])),
        "test_max_position_error_m": float(np.max(errors["position"])),
        "test_mean_orientation_error_rad": float(np.mean(errors["orientation"])),
    }


def grid_search_hidden(
    platform: Platform,
    workspace: Workspace,
    sizes: Sequence[int] = (10, 20, 30, 40, 50),
    samples: int = 2000,
    seed: int = 0,
    epochs: int = EPOCHS,
    goal: float | None = None,
) -> list[dict[str, float]]:
    """LM training for each hidden size on one shared data set; MSE in normalised units."""
    data = make_dataset(platform, workspace, samples, seed)
    rows = []
    for hidden in sizes:
        network, history = train_lm(platform, workspace, hidden=hidden, seed=seed, epochs=epochs, dataset=data,
                                    goal=goal)
        rows.append({"hidden": float(hidden), **_study_row(network, history, data)})
    return rows


def sample_size_ablation(
    platform: Platform,
    workspace: Workspace,
    sizes: Sequence[int] = (200, 500, 1000, 1500, 2000),
    hidden: int = 30,
    seed: int = 0,
    epochs: int = EPOCHS,
    goal: float | None = None,
) -> list[dict[str, float]]:
    """LM training on data sets of each size (7:1:2 each); test MSE in normalised units."""
    rows = []
    for samples in sizes:
        data = make_dataset(platform, workspace, samples, seed)
        network, history = train_lm(platform, workspace, hidden=hidden, seed=seed, epochs=epochs, dataset=data,
                                    goal=goal)
        rows.append({"samples": float(samples), **_study_row(network, history, data)})
    return rows
