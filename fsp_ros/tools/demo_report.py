"""What the closed-loop demo records, judges, prints and plots (ROS-free).

Times are seconds since the run's script started (node clock). The estimate's and the setpoint's
times are their stamps (the sensor sample an estimate was computed from, the tick a setpoint was
commanded at); voltages are timed on arrival. A segment is one step of the script: a target
published once (a move) or a load change. Its steady state is the estimates of its last
``window`` seconds, compared with the segment's target; it settled once the setpoint has reached
the target and the estimate, averaged over ``smoothing`` seconds, stays within the tolerances.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fsp_ros.core.rotations import FloatArray, quaternion_to_matrix, rpy_to_matrix

#: Settling tolerances: position (m) and orientation (rad) of the smoothed estimate from the target.
POSITION_TOLERANCE = 3e-9
ANGLE_TOLERANCE = 3e-8
#: Seconds of estimates averaged before the settling tolerances are applied (sensor noise).
SMOOTHING = 0.01
#: A setpoint within this of the target (m, rad) has arrived.
ARRIVAL_TOLERANCE = 1e-10


@dataclass(frozen=True)
class Segment:
    """One step of the script, as it was run: times since the script started (s)."""

    label: str
    target: FloatArray  # [x, y, z, roll, pitch, yaw] (m, rad)
    start: float  # target published or load profile switched
    end: float
    load_change: bool


@dataclass
class Recording:
    """Everything one run saw, in arrival order."""

    name: str
    title: str
    segments: list[Segment] = field(default_factory=list)
    setpoints: list[tuple[float, FloatArray, FloatArray]] = field(default_factory=list)  # stamp, p, q
    estimates: list[tuple[float, FloatArray, FloatArray]] = field(default_factory=list)  # stamp, p, q
    voltages: list[tuple[float, FloatArray]] = field(default_factory=list)  # arrival, V per leg
    wrenches: list[tuple[float, FloatArray]] = field(default_factory=list)  # stamp, [f, m] (N, N m)

    def setpoint_at(self, time: float) -> tuple[FloatArray, FloatArray] | None:
        """The setpoint in force at ``time`` (position m, rotation matrix)."""
        index = bisect.bisect_right([entry[0] for entry in self.setpoints], time) - 1
        if index < 0:
            return None
        return self.setpoints[index][1], quaternion_to_matrix(self.setpoints[index][2])

    def tracking_errors(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per estimate: time (s), position (m) and orientation (rad) error against the setpoint in force."""
        times, positions, angles = [], [], []
        for stamp, position, quaternion in self.estimates:
            setpoint = self.setpoint_at(stamp)
            if setpoint is None:
                continue
            times.append(stamp)
            positions.append(float(np.linalg.norm(position - setpoint[0])))
            angles.append(rotation_angle(quaternion_to_matrix(quaternion), setpoint[1]))
        return np.array(times), np.array(positions), np.array(angles)

    def load_step_time(self, segment: Segment) -> float | None:
        """Stamp of the first load_wrench in the segment whose force differs by > 1 N from its first one."""
        inside = [(stamp, wrench) for stamp, wrench in self.wrenches if segment.start <= stamp <= segment.end]
        if not inside:
            return None
        first = inside[0][1][:3]
        return next((stamp for stamp, wrench in inside if np.linalg.norm(wrench[:3] - first) > 1.0), None)


def rotation_angle(first: FloatArray, second: FloatArray) -> float:
    """Angle (rad) of the rotation between two rotation matrices, accurate for tiny angles."""
    relative = first.T @ second
    skew = 0.5 * np.array(
        [relative[2, 1] - relative[1, 2], relative[0, 2] - relative[2, 0], relative[1, 0] - relative[0, 1]]
    )
    return float(np.arctan2(np.linalg.norm(skew), 0.5 * (np.trace(relative) - 1.0)))


def _errors_to(target: FloatArray, positions: FloatArray, rotations: list[FloatArray]) -> tuple[FloatArray, FloatArray]:
    goal = rpy_to_matrix(target[3:])
    return (np.linalg.norm(positions - target[:3], axis=1),
            np.array([rotation_angle(rotation, goal) for rotation in rotations]))


def judge_segment(recording: Recording, segment: Segment, window: float) -> dict[str, object]:
    """Steady-state error (RMS, max), setpoint arrival and settling time of one segment."""
    inside = [entry for entry in recording.estimates if segment.start <= entry[0] <= segment.end]
    arrival: float | None = segment.start
    if segment.load_change:
        reference = recording.load_step_time(segment)
    else:
        goal = rpy_to_matrix(segment.target[3:])
        arrival = next((stamp for stamp, p, q in recording.setpoints
                        if segment.start <= stamp <= segment.end
                        and np.linalg.norm(p - segment.target[:3]) < ARRIVAL_TOLERANCE
                        and rotation_angle(quaternion_to_matrix(q), goal) < ARRIVAL_TOLERANCE), None)
        reference = arrival
    result: dict[str, object] = {
        "label": segment.label, "load_change": segment.load_change, "start_s": segment.start, "end_s": segment.end,
        "move_time_s": None if segment.load_change or arrival is None else arrival - segment.start,
        "load_step_s": reference if segment.load_change else None, "estimates": len(inside),
    }
    steady = [entry for entry in inside if entry[0] >= segment.end - window]
    if not steady or arrival is None or arrival > segment.end - window:
        result.update(steady_estimates=len(steady), rms_position_m=None, max_position_m=None,
                      rms_angle_rad=None, max_angle_rad=None, settling_time_s=None)
        return result
    positions, angles = _errors_to(segment.target, np.array([entry[1] for entry in steady]),
                                   [quaternion_to_matrix(entry[2]) for entry in steady])
    result.update(
        steady_estimates=len(steady),
        rms_position_m=float(np.sqrt(np.mean(positions**2))), max_position_m=float(positions.max()),
        rms_angle_rad=float(np.sqrt(np.mean(angles**2))), max_angle_rad=float(angles.max()),
        settling_time_s=None if reference is None else _settling_time(inside, segment.target, reference),
    )
    return result


def _settling_time(estimates: list[tuple[float, FloatArray, FloatArray]], target: FloatArray,
                   reference: float) -> float | None:
    """Seconds from ``reference`` to the first estimate after which the smoothed estimate stays within
    the tolerances to the end of the segment: 0 if it never left them, None if the last one is outside."""
    after = [entry for entry in estimates if entry[0] >= reference]
    if not after:
        return None
    stamps = np.array([entry[0] for entry in after])
    positions = np.array([entry[1] for entry in after])
    quaternions = np.array([entry[2] for entry in after])
    inside = np.zeros(len(after), dtype=bool)
    goal = rpy_to_matrix(target[3:])
    for index, stamp in enumerate(stamps):
        chosen = (stamps > stamp - SMOOTHING) & (stamps <= stamp)
        mean_quaternion = quaternions[chosen].mean(axis=0)  # neighbours, same hemisphere: a fine average
        position_error = np.linalg.norm(positions[chosen].mean(axis=0) - target[:3])
        angle_error = rotation_angle(quaternion_to_matrix(mean_quaternion / np.linalg.norm(mean_quaternion)), goal)
        inside[index] = position_error <= POSITION_TOLERANCE and angle_error <= ANGLE_TOLERANCE
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    if outside.size == 0:  # never left the tolerance
        return 0.0
    return float(stamps[int(outside[-1]) + 1] - reference)


def summarise(recording: Recording, window: float) -> dict[str, object]:
    """A run's row: per segment judgements, the worst steady-state errors and settling times, peak voltage."""
    segments = [judge_segment(recording, segment, window) for segment in recording.segments]

    def worst(key: str, chosen: list[dict[str, object]]) -> float | None:
        values = [entry[key] for entry in chosen]
        if not values or any(value is None for value in values):
            return None
        return max(float(value) for value in values)  # type: ignore[arg-type]

    moves = [entry for entry in segments if not entry["load_change"]]
    loads = [entry for entry in segments if entry["load_change"]]
    steady = [entry for entry in segments if entry["rms_position_m"] is not None]
    rms = {key: (float(np.sqrt(np.mean([entry[key] ** 2 for entry in steady]))) if len(steady) == len(segments)  # type: ignore[operator]
                 else None) for key in ("rms_position_m", "rms_angle_rad")}
    voltages = np.array([entry[1] for entry in recording.voltages])
    return {
        "run": recording.name, "title": recording.title, "segments": segments,
        "rms_position_m": rms["rms_position_m"], "max_position_m": worst("max_position_m", segments),
        "rms_angle_rad": rms["rms_angle_rad"], "max_angle_rad": worst("max_angle_rad", segments),
        "settling_after_move_s": worst("settling_time_s", moves), "settling_after_load_s": worst("settling_time_s", loads),
        "peak_voltage_V": float(np.abs(voltages).max()) if voltages.size else None,
        "estimates": len(recording.estimates),
    }


def _number(value: object, scale: float, digits: str) -> str:
    return "not settled" if value is None else format(float(value) * scale, digits)  # type: ignore[arg-type]


TABLE_HEADER = ("run", "RMS pos (nm)", "max pos (nm)", "RMS rot (nrad)", "max rot (nrad)",
                "settle after move (s)", "settle after load (s)", "peak V")


def table_rows(summaries: list[dict[str, object]]) -> list[tuple[str, ...]]:
    """One row of text cells per run: steady-state errors over every segment, worst settling times, peak voltage."""
    rows: list[tuple[str, ...]] = []
    for entry in summaries:
        rows.append((
            str(entry["title"]),
            _number(entry["rms_position_m"], 1e9, ".3g"), _number(entry["max_position_m"], 1e9, ".3g"),
            _number(entry["rms_angle_rad"], 1e9, ".3g"), _number(entry["max_angle_rad"], 1e9, ".3g"),
            _number(entry["settling_after_move_s"], 1.0, ".3f"), _number(entry["settling_after_load_s"], 1.0, ".3f"),
            _number(entry["peak_voltage_V"], 1.0, ".1f"),
        ))
    return rows


def format_table(summaries: list[dict[str, object]]) -> str:
    """The comparison table as aligned text (one line per run)."""
    rows = [TABLE_HEADER, *table_rows(summaries)]
    widths = [max(len(row[column]) for row in rows) for column in range(len(TABLE_HEADER))]
    lines = ["  ".join(cell.ljust(widths[0]) if column == 0 else cell.rjust(widths[column])
                       for column, cell in enumerate(row)) for row in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def format_segments(summary: dict[str, object]) -> str:
    """Per segment of one run: move time, steady-state errors and settling time."""
    lines = [f"{summary['title']}:"]
    for entry in summary["segments"]:  # type: ignore[attr-defined]
        timing = (f"load step at {entry['load_step_s']:.2f} s" if entry["load_change"] and entry["load_step_s"] is not None
                  else f"move {_number(entry['move_time_s'], 1.0, '.3f')} s")
        position = f"{_number(entry['rms_position_m'], 1e9, '.3g')} / {_number(entry['max_position_m'], 1e9, '.3g')} nm"
        rotation = f"{_number(entry['rms_angle_rad'], 1e9, '.3g')} / {_number(entry['max_angle_rad'], 1e9, '.3g')} nrad"
        settled = _number(entry["settling_time_s"], 1.0, ".3f")
        lines.append(f"  {entry['label']:<10} {timing:<22} steady state ({entry['steady_estimates']} estimates) RMS / max: "
                     f"position {position}, rotation {rotation}; settled after {settled} s")
    return "\n".join(lines)


def _reference(recording: Recording, segment: Segment, window: float) -> float:
    """The time a segment's plot column counts from: the move's end or the load step (else its start)."""
    judged = judge_segment(recording, segment, window)
    if segment.load_change:
        return segment.start if judged["load_step_s"] is None else float(judged["load_step_s"])  # type: ignore[arg-type]
    return segment.start + (0.0 if judged["move_time_s"] is None else float(judged["move_time_s"]))  # type: ignore[arg-type]


def plot_comparison(recordings: list[Recording], window: float, path: str) -> None:
    """One column per segment, one colour per run, over the time since the move's end or the load
    step: the setpoint's distance to the target (or the load), the estimate's position and
    orientation error against the setpoint in force (log scale) and the largest leg voltage."""
    columns = len(recordings[0].segments)
    figure, axes = plt.subplots(4, columns, figsize=(4.2 * columns, 10), sharex="col", squeeze=False)
    for row in range(1, 4):  # the top row mixes distances and forces; the others share their scale
        for column in range(1, columns):
            axes[row, column].sharey(axes[row, 0])
    floor = 1e-8  # nm or nrad; exact zeros would vanish on the log axis
    for recording in recordings:
        times, positions, angles = recording.tracking_errors()
        setpoint_times = np.array([entry[0] for entry in recording.setpoints])
        voltage_times = np.array([entry[0] for entry in recording.voltages])
        peaks = np.array([float(np.abs(entry[1]).max()) for entry in recording.voltages])
        for column, segment in enumerate(recording.segments):
            reference = _reference(recording, segment, window)
            top, position_axis, angle_axis, voltage_axis = axes[:, column]
            chosen = (times >= segment.start) & (times <= segment.end)
            position_axis.semilogy(times[chosen] - reference, np.maximum(positions[chosen] * 1e9, floor), ".",
                                   markersize=2, label=recording.title)
            angle_axis.semilogy(times[chosen] - reference, np.maximum(angles[chosen] * 1e9, floor), ".", markersize=2)
            chosen = (voltage_times >= segment.start) & (voltage_times <= segment.end)
            voltage_axis.plot(voltage_times[chosen] - reference, peaks[chosen], linewidth=1)
            if segment.load_change:
                inside = [(stamp, wrench[2]) for stamp, wrench in recording.wrenches
                          if segment.start <= stamp <= segment.end]
                top.plot([stamp - reference for stamp, _ in inside], [force for _, force in inside], linewidth=1)
            else:
                chosen = (setpoint_times >= segment.start) & (setpoint_times <= segment.end)
                distances = [float(np.linalg.norm(entry[1] - segment.target[:3])) * 1e3
                             for entry, keep in zip(recording.setpoints, chosen, strict=True) if keep]
                top.plot(setpoint_times[chosen] - reference, distances, linewidth=1.5)
    first = recordings[0]
    for column, segment in enumerate(first.segments):
        reference = _reference(first, segment, window)
        top, position_axis, angle_axis, voltage_axis = axes[:, column]
        top.set_title(f"{segment.label}: " + ("time since the load step" if segment.load_change
                                               else "published once, time since the move's end"), fontsize=9)
        position_axis.axhline(POSITION_TOLERANCE * 1e9, color="black", linestyle="--", linewidth=1)
        angle_axis.axhline(ANGLE_TOLERANCE * 1e9, color="black", linestyle="--", linewidth=1)
        voltage_axis.set_xlabel("time (s)")
        for axis in axes[:, column]:
            axis.axvline(0.0, color="grey", linestyle=":", linewidth=1)
            axis.axvspan(segment.end - window - reference, segment.end - reference, color="grey", alpha=0.12)
            axis.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("setpoint to target (mm)")
    axes[0, -1].set_ylabel("load Fz (N)")
    axes[1, 0].set_ylabel("|estimate − setpoint|\nposition (nm)")
    axes[2, 0].set_ylabel("orientation (nrad)")
    axes[3, 0].set_ylabel("largest |leg voltage| (V)")
    axes[1, 0].legend(fontsize=7, loc="upper right", markerscale=4)
    figure.suptitle("fsp_ros closed loop, node processes: the exact plant and a mismatched one, correction off and on\n"
                    "(dashed: settling tolerance; shaded: the steady-state window of the table)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
