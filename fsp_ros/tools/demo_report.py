"""What the closed-loop demo records, prints and plots (ROS-free).

Times are seconds since the demo started; poses ``[x, y, z, roll, pitch, yaw]`` (m, rad); the
pose error of an estimate is measured against the target whose stamp it carries (or, for feedback
the simulator publishes on its own when the load changes, the target in force at that time).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, quaternion_to_matrix, rpy_to_matrix

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
#: The paper's mean-over-legs figures (voltage V, force N, compensation nm) per load case.
PAPER = {"nominal": (77.1, 81.2, 38.5), "step": (108.5, 122.8, 54.3)}


@dataclass
class Recording:
    """Everything the demo saw, in arrival order."""

    compensate: bool
    targets: list[tuple[float, float, FloatArray, str]] = field(default_factory=list)  # t, stamp, pose, phase
    commands: list[tuple[float, float, FloatArray, FloatArray]] = field(default_factory=list)  # t, stamp, L, f
    voltages: list[tuple[float, FloatArray]] = field(default_factory=list)
    compensation: list[tuple[float, FloatArray]] = field(default_factory=list)
    estimates: list[tuple[float, float, FloatArray, FloatArray]] = field(default_factory=list)  # t, stamp, p, q
    wrenches: list[tuple[float, FloatArray]] = field(default_factory=list)
    monitor: list[tuple[float, int, tuple[int, ...]]] = field(default_factory=list)  # t, summary, per leg
    events: list[tuple[float, str]] = field(default_factory=list)
    settled: list[dict[str, object]] = field(default_factory=list)  # one per printed table block

    def target_for(self, stamp: float) -> tuple[FloatArray, str] | None:
        """The target with this stamp, else the last one sent before it (pose, phase)."""
        stamps = [entry[1] for entry in self.targets]
        index = bisect.bisect_right(stamps, stamp + 1e-9) - 1
        if index < 0:
            return None
        return self.targets[index][2], self.targets[index][3]

    def errors(self) -> tuple[FloatArray, FloatArray, FloatArray, list[str]]:
        """Per estimate: time (s), position error (m), orientation error (rad), phase."""
        times, positions, angles, phases = [], [], [], []
        for t, stamp, position, quaternion in self.estimates:
            found = self.target_for(stamp)
            if found is None:
                continue
            target, phase = found
            times.append(t)
            positions.append(float(np.linalg.norm(position - target[:3])))
            angles.append(rotation_angle(quaternion_to_matrix(quaternion), rpy_to_matrix(target[3:])))
            phases.append(phase)
        return np.array(times), np.array(positions), np.array(angles), phases


def rotation_angle(first: FloatArray, second: FloatArray) -> float:
    """Angle (rad) of the rotation between two rotation matrices, accurate for tiny angles."""
    relative = first.T @ second
    skew = 0.5 * np.array(
        [relative[2, 1] - relative[1, 2], relative[0, 2] - relative[2, 0], relative[1, 0] - relative[0, 1]]
    )
    return float(np.arctan2(np.linalg.norm(skew), 0.5 * (np.trace(relative) - 1.0)))


def pose_text(pose: FloatArray) -> str:
    """``x y z`` in mm and roll pitch yaw in degrees."""
    x, y, z = pose[:3] * 1e3
    roll, pitch, yaw = np.rad2deg(pose[3:])
    return f"({x:6.1f}, {y:6.1f}, {z:6.1f} mm; {roll:5.1f}, {pitch:5.1f}, {yaw:5.1f} deg)"


def format_block(
    t: float,
    phase: str,
    label: str,
    disturbance_z: float,
    target: FloatArray,
    commanded: FloatArray,
    compensation: FloatArray,
    voltages: FloatArray,
    forces: FloatArray,
    position_error: float,
    angle_error: float,
    leg_levels: tuple[int, ...] | None,
    summary_level: int | None,
) -> str:
    """One block of the live table: the settled state for one target."""
    def name(level: int | None) -> str:
        return "-" if level is None else LEVEL_NAMES.get(level, str(level))

    lines = [
        f"t = {t:5.2f} s  {phase:<8} {label:<14} load Fz {disturbance_z:+7.1f} N   target {pose_text(target)}",
        "   leg   command L (mm)    δ (nm)   voltage (V)   force (N)   monitor",
    ]
    for leg in range(6):
        lines.append(
            f"   {leg + 1:>3}   {commanded[leg] * 1e3:14.6f}  {compensation[leg] * 1e9:8.2f}"
            f"   {voltages[leg]:11.2f}   {forces[leg]:9.2f}   {name(None if leg_levels is None else leg_levels[leg])}"
        )
    lines.append(
        f"   FK estimate vs target: position error {position_error * 1e9:9.2e} nm, orientation error "
        f"{angle_error * 1e9:9.2e} nrad   monitor: {name(summary_level)}"
    )
    return "\n".join(lines)


def plot(recording: Recording, platform: Platform, path: str) -> None:
    """Five panels over time: disturbance, leg forces, compression vs compensation, voltages, FK error."""
    figure, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    if recording.wrenches:
        t = np.array([entry[0] for entry in recording.wrenches])
        axes[0].plot(t, [entry[1][2] for entry in recording.wrenches], color="tab:red")
    axes[0].set_ylabel("disturbance Fz (N)")
    axes[0].set_title(
        "fsp_ros closed loop: ik_node → load_simulator → fk_node, compensation "
        + ("on" if recording.compensate else "off")
    )
    if recording.commands:
        t = np.array([entry[0] for entry in recording.commands])
        forces = np.array([entry[3] for entry in recording.commands])
        for leg in range(6):
            axes[1].plot(t, forces[:, leg], color=colours[leg], linewidth=1, label=f"leg {leg + 1}")
            axes[2].plot(t, forces[:, leg] / platform.stiffness * 1e9, color=colours[leg], linewidth=1)
    axes[1].axhline(platform.max_force, color="black", linestyle="--", linewidth=1, label="F_max")
    axes[1].set_ylabel("axial force (N)")
    axes[1].legend(ncol=7, fontsize=8, loc="upper left")
    if recording.compensation:
        t = np.array([entry[0] for entry in recording.compensation])
        applied = np.array([entry[1] for entry in recording.compensation]) * 1e9
        for leg in range(6):
            axes[2].plot(t, applied[:, leg], color=colours[leg], linewidth=2, linestyle=":")
    axes[2].set_ylabel("δ (nm)")
    axes[2].set_title("solid: PZT compression f/k the load causes; dotted: compensation commanded", fontsize=9)
    if recording.voltages:
        t = np.array([entry[0] for entry in recording.voltages])
        volts = np.array([entry[1] for entry in recording.voltages])
        for leg in range(6):
            axes[3].plot(t, volts[:, leg], color=colours[leg], linewidth=1)
    axes[3].axhline(platform.max_voltage, color="black", linestyle="--", linewidth=1)
    axes[3].set_ylabel("drive voltage (V)")
    error_times, positions, angles, _ = recording.errors()
    if error_times.size:
        floor = 1e-6  # nm; exact zeros would vanish on the log axis
        axes[4].semilogy(error_times, np.maximum(positions * 1e9, floor), ".", markersize=3, label="position (nm)")
        axes[4].semilogy(error_times, np.maximum(angles * 1e9, floor), ".", markersize=3, label="orientation (nrad)")
        axes[4].legend(fontsize=8, loc="center left")
    axes[4].set_ylabel("FK estimate − target\n(1e-6 stands for exact)")
    axes[4].set_xlabel("time since the script started (s)")
    for moment, text in recording.events:
        for axis in axes:
            axis.axvline(moment, color="grey", linestyle=":", linewidth=1)
        axes[0].annotate(text, (moment, 0.05), xycoords=("data", "axes fraction"), fontsize=8, rotation=90,
                         va="bottom", ha="right")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
