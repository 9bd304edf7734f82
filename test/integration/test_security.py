"""Security: model files never unpickle, parameter files are parsed safely, nodes open only DDS.

Every malicious payload here would create a marker file if it ran; each test first proves that the
payload is live (an unsafe loader does run it), then that fsp_ros refuses the file and the marker
never appears.
"""

from __future__ import annotations

import ast
import pickle
import re
import signal
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from ros_harness import (
    NODE_NAMES,
    REPOSITORY,
    NodeProcess,
    isolated_domain,
    node_processes,
    port_classes,
    socket_summary,
)

from fsp_ros.core.errors import ConfigError, ModelFileError
from fsp_ros.core.platform import Platform, load_parameters_file
from fsp_ros.learning.dataset import Workspace
from fsp_ros.learning.network import FkNetwork
from fsp_ros.tools.processes import find_install_prefix, node_environment


class TouchMarker:
    """Unpickling this runs code: it creates ``path``."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (exec, (f"import pathlib; pathlib.Path({str(self.path)!r}).touch()",))


def model_arrays(platform: Platform, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The arrays of a well-formed model file for ``platform`` (random weights, H = 4)."""
    network = small_network(platform, rng)
    return {
        "format": np.array("fsp_ros.fk_network"),
        "version": np.array(1),
        "hidden_weights": network.hidden_weights,
        "hidden_bias": network.hidden_bias,
        "output_weights": network.output_weights,
        "output_bias": network.output_bias,
        "input_min": network.input_min,
        "input_max": network.input_max,
        "output_min": network.output_min,
        "output_max": network.output_max,
        "workspace": np.array([network.workspace.position, network.workspace.angle]),
        "platform_digest": np.array(network.platform_digest),
        "method": np.array(network.method),
    }


def small_network(platform: Platform, rng: np.random.Generator) -> FkNetwork:
    home = np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])
    return FkNetwork(
        hidden_weights=rng.normal(size=(4, 6)),
        hidden_bias=rng.normal(size=4),
        output_weights=rng.normal(size=(6, 4)),
        output_bias=rng.normal(size=6),
        input_min=np.full(6, 0.27),
        input_max=np.full(6, 0.31),
        output_min=home - 0.02,
        output_max=home + 0.02,
        workspace=Workspace(0.02, 0.087),
        platform_digest=platform.digest,
        method="lm",
    )


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    return path


def test_payload_is_live(tmp_path: Path) -> None:
    # The control: an unsafe loader runs it. Without this the refusals below would prove nothing.
    marker = tmp_path / "ran"
    pickle.loads(pickle.dumps(TouchMarker(marker)))
    assert marker.exists()


def test_a_saved_model_loads_back(tmp_path: Path, platform: Platform, rng: np.random.Generator) -> None:
    network = small_network(platform, rng)
    network.save(tmp_path / "model.npz")
    loaded = FkNetwork.load(tmp_path / "model.npz", platform)
    lengths = np.full((3, 6), 0.29) + rng.uniform(-0.01, 0.01, size=(3, 6))
    np.testing.assert_array_equal(loaded.predict(lengths), network.predict(lengths))


def test_npz_with_a_pickled_object_array_is_refused(
    tmp_path: Path, platform: Platform, rng: np.random.Generator
) -> None:
    marker = tmp_path / "ran"
    for name in ("hidden_weights", "format", "method"):
        arrays = model_arrays(platform, rng)
        arrays[name] = np.array([TouchMarker(marker)], dtype=object)
        path = write_npz(tmp_path / f"object_{name}.npz", arrays)
        with np.load(path, allow_pickle=True) as archive:  # the control: unsafe loading runs it
            archive[name]
        assert marker.exists()
        marker.unlink()
        with pytest.raises(ModelFileError, match="pickle"):
            FkNetwork.load(path, platform)
        assert not marker.exists()


def test_a_plain_pickle_named_npz_is_refused(tmp_path: Path, platform: Platform) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "model.npz"
    path.write_bytes(pickle.dumps({"hidden_weights": TouchMarker(marker)}))
    with pytest.raises(ModelFileError, match="contains pickled data; refusing to load it"):
        FkNetwork.load(path, platform)
    assert not marker.exists()
    np.load(path, allow_pickle=True)  # the control
    assert marker.exists()


def test_a_torch_checkpoint_named_npz_is_refused(tmp_path: Path, platform: Platform) -> None:
    # torch.save writes a zip holding a pickle: np.load must not mistake it for a model.
    marker = tmp_path / "ran"
    path = tmp_path / "model.npz"
    torch.save({"payload": TouchMarker(marker)}, path)
    with pytest.raises(ModelFileError, match="is corrupt: missing format, version"):
        FkNetwork.load(path, platform)
    assert not marker.exists()


def test_a_single_npy_array_named_npz_is_refused(tmp_path: Path, platform: Platform) -> None:
    # np.load returns a bare array (not an archive) for .npy content, whatever the name says.
    path = tmp_path / "model.npz"
    with open(path, "wb") as handle:
        np.save(handle, np.zeros((6, 6)))
    with pytest.raises(ModelFileError, match=re.escape("is corrupt or not a model (not an .npz archive)")):
        FkNetwork.load(path, platform)


def test_a_zip_with_raw_members_is_refused(tmp_path: Path, platform: Platform, rng: np.random.Generator) -> None:
    # Members without the .npy header come back from np.load as bytes, not arrays.
    path = tmp_path / "model.npz"
    arrays = model_arrays(platform, rng)
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in arrays.items():
            if name == "format":
                archive.writestr(name, b"fsp_ros.fk_network")
            else:
                with archive.open(f"{name}.npy", "w") as member:
                    np.save(member, value)
    with pytest.raises(ModelFileError, match="is corrupt: missing format$"):
        FkNetwork.load(path, platform)


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("version", np.array("one"), "corrupt: version must be an integer scalar"),
        ("version", np.array(1.5), "corrupt: version must be an integer scalar"),
        ("hidden_weights", np.zeros((4, 6), dtype=np.complex128), "corrupt: hidden_weights must be floats"),
        ("hidden_weights", np.full((4, 6), np.nan), "corrupt: hidden_weights must be finite floats"),
        ("output_weights", np.zeros((6, 5)), re.escape("corrupt: output_weights has shape (6, 5), expected (6, 4)")),
        ("input_max", np.full(6, 0.1), "corrupt: normalisation ranges are empty"),
        ("platform_digest", np.array("0" * 64), "was trained for another platform configuration"),
        ("method", np.array("sgd"), "corrupt: unknown training method 'sgd'"),
        ("workspace", np.array([-1.0, 0.1]), "corrupt: workspace position half-width must be finite and > 0"),
    ],
)
def test_malformed_model_fields_are_refused(
    tmp_path: Path, platform: Platform, rng: np.random.Generator, name: str, value: np.ndarray, reason: str
) -> None:
    arrays = model_arrays(platform, rng)
    arrays[name] = value
    path = write_npz(tmp_path / "model.npz", arrays)
    with pytest.raises(ModelFileError, match=reason):
        FkNetwork.load(path, platform)


def test_truncated_and_empty_model_files_are_refused(
    tmp_path: Path, platform: Platform, rng: np.random.Generator
) -> None:
    good = tmp_path / "good.npz"
    small_network(platform, rng).save(good)
    content = good.read_bytes()
    for size in (0, 10, len(content) // 2, len(content) - 1):
        broken = tmp_path / f"cut_{size}.npz"
        broken.write_bytes(content[:size])
        with pytest.raises(ModelFileError, match=re.escape(f"model file {broken} is corrupt")):
            FkNetwork.load(broken, platform)


# --- model files that lie -------------------------------------------------------------------------


def write_members(path: Path, members: dict[str, tuple[dict, bytes]], arrays: dict[str, np.ndarray]) -> Path:
    """An .npz of ``arrays`` plus raw members: (npy header dict, data bytes) each, deflated."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            if name not in members:
                with archive.open(f"{name}.npy", "w") as member:
                    np.save(member, value)
        for name, (header, data) in members.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array_header_1_0(member, header)
                member.write(data)
    return path


def test_only_the_model_members_are_read(tmp_path: Path, platform: Platform, rng: np.random.Generator) -> None:
    """A small file with an extra, highly compressed member of 256 MB: loading it reads only the
    model's members (the extra one is never opened) and allocates far less than the member."""
    import tracemalloc

    arrays = model_arrays(platform, rng)
    path = tmp_path / "padded.npz"
    size = 256 << 20
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                np.save(member, value)
        with archive.open("padding.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False, "shape": (size // 8,)})
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                member.write(chunk)
    assert path.stat().st_size < 2 << 20  # the control: a small file that holds 256 MB
    opened: list[str] = []
    original = zipfile.ZipFile.open

    def recording_open(self: zipfile.ZipFile, name: object, *args: object, **kwargs: object) -> object:
        opened.append(name if isinstance(name, str) else name.filename)  # type: ignore[attr-defined]
        return original(self, name, *args, **kwargs)  # type: ignore[arg-type]

    tracemalloc.start()
    try:
        zipfile.ZipFile.open = recording_open  # type: ignore[method-assign]
        try:
            network = FkNetwork.load(path, platform)
        finally:
            zipfile.ZipFile.open = original  # type: ignore[method-assign]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert network.hidden == 4
    assert "padding.npy" not in opened and set(opened) == {f"{name}.npy" for name in arrays}
    assert peak < 32 << 20, f"loading allocated {peak / 1e6:.0f} MB"


@pytest.mark.parametrize(
    ("name", "shape"), [("hidden_weights", (10**12, 6)), ("output_weights", (6, 10**12)), ("input_min", (10**15,))]
)
def test_a_header_claiming_a_huge_shape_is_refused_before_allocating(
    tmp_path: Path, platform: Platform, rng: np.random.Generator, name: str, shape: tuple[int, ...]
) -> None:
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    path = write_members(tmp_path / "huge.npz", {name: (header, bytes(48))}, model_arrays(platform, rng))
    with pytest.raises(ModelFileError, match="shape"):
        FkNetwork.load(path, platform)


def test_a_member_whose_data_disagrees_with_its_header_is_refused(
    tmp_path: Path, platform: Platform, rng: np.random.Generator
) -> None:
    header = {"descr": "<f8", "fortran_order": False, "shape": (4, 6)}
    path = write_members(tmp_path / "short.npz", {"hidden_weights": (header, bytes(8 * 23))}, model_arrays(platform, rng))
    with pytest.raises(ModelFileError, match="corrupt"):
        FkNetwork.load(path, platform)


def test_the_hidden_size_is_capped(tmp_path: Path, platform: Platform, rng: np.random.Generator) -> None:
    from fsp_ros.learning.network import MAX_HIDDEN

    hidden = MAX_HIDDEN + 1
    arrays = model_arrays(platform, rng)
    arrays.update(
        hidden_weights=np.zeros((hidden, 6)), hidden_bias=np.zeros(hidden), output_weights=np.zeros((6, hidden))
    )
    with pytest.raises(ModelFileError, match=str(MAX_HIDDEN)):
        FkNetwork.load(write_npz(tmp_path / "wide.npz", arrays), platform)


def test_long_double_weights_that_overflow_float64_are_refused(
    tmp_path: Path, platform: Platform, rng: np.random.Generator
) -> None:
    arrays = model_arrays(platform, rng)
    weights = arrays["hidden_weights"].astype(np.longdouble)
    weights[0, 0] = np.longdouble("1e4000")
    assert np.isfinite(weights).all() and not np.isfinite(weights.astype(np.float64)).all()  # the control
    arrays["hidden_weights"] = weights
    with pytest.raises(ModelFileError, match="finite"):
        FkNetwork.load(write_npz(tmp_path / "long.npz", arrays), platform)


def test_fk_cli_refuses_a_lying_model_file_in_one_line(tmp_path: Path, platform: Platform, rng: np.random.Generator) -> None:
    import subprocess
    import sys

    header = {"descr": "<f8", "fortran_order": False, "shape": (10**12, 6)}
    path = write_members(tmp_path / "huge.npz", {"hidden_weights": (header, bytes(48))}, model_arrays(platform, rng))
    lengths = [f"{value:.12f}" for value in np.full(6, 0.2872)]
    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", "fk", "--legs", *lengths, "--model", str(path)],
        capture_output=True, text=True, cwd=REPOSITORY, timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert str(path) in result.stderr and "shape" in result.stderr


YAML_PAYLOADS = (
    "frame_id: !!python/object/apply:exec [\"import pathlib; pathlib.Path({marker!r}).touch()\"]",
    "frame_id: !!python/object/new:exec [\"import pathlib; pathlib.Path({marker!r}).touch()\"]",
    "frame_id: !!python/name:os.system",
)


@pytest.mark.parametrize("payload", YAML_PAYLOADS)
def test_parameter_files_with_python_tags_are_refused(tmp_path: Path, payload: str) -> None:
    marker = tmp_path / "ran"
    line = payload.format(marker=str(marker))
    path = tmp_path / "params.yaml"
    path.write_text(f"/**:\n  ros__parameters:\n    {line}\n")
    refusal = "is not valid YAML: could not determine a constructor for the tag 'tag:yaml.org,2002:python/"
    with pytest.raises(ConfigError, match=re.escape(refusal)):
        load_parameters_file(path)
    assert not marker.exists()
    if "apply" in payload:
        yaml.unsafe_load(path.read_text())  # the control
        assert marker.exists()


#: Calls that deserialise code or objects, by module: the names that must not be called.
UNSAFE_CALLS = {
    "yaml": {"load", "load_all", "unsafe_load", "unsafe_load_all", "full_load", "full_load_all"},
    "torch": {"load"},
    "pickle": {"load", "loads", "Unpickler"},
}
UNSAFE_MODULES = {"pickle", "cPickle", "marshal", "shelve", "dill", "cloudpickle", "joblib", "jsonpickle"}


def test_sources_use_no_unsafe_deserialiser() -> None:
    problems = []
    for path in sorted((REPOSITORY / "fsp_ros").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        where = path.relative_to(REPOSITORY)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name.split(".")[0] for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [(node.module or "").split(".")[0]]
            else:
                names = []
            problems += [f"{where}:{node.lineno} imports {name}" for name in names if name in UNSAFE_MODULES]
            if not isinstance(node, ast.Call):
                continue
            function = node.func
            if isinstance(function, ast.Name) and function.id in {"eval", "exec", "__import__"}:
                problems.append(f"{where}:{node.lineno} calls {function.id}")
            if isinstance(function, ast.Attribute) and isinstance(function.value, ast.Name):
                module, name = function.value.id, function.attr
                if name in UNSAFE_CALLS.get(module, ()):
                    problems.append(f"{where}:{node.lineno} calls {module}.{name}")
                if module in {"np", "numpy"} and name == "load":
                    pickled = [k for k in node.keywords if k.arg == "allow_pickle"]
                    if not pickled or not (isinstance(pickled[0].value, ast.Constant) and pickled[0].value.value is False):
                        problems.append(f"{where}:{node.lineno} calls np.load without allow_pickle=False")
    assert not problems, "\n".join(problems)


# --- node processes -------------------------------------------------------------------------------


def test_a_node_given_a_tagged_parameters_file_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    frame_id: !!python/object/apply:exec [\"import pathlib; pathlib.Path({str(marker)!r}).touch()\"]\n"
    )
    with isolated_domain() as domain:
        node = NodeProcess("ik_node", domain, tmp_path, ["--params-file", str(params)])
        with node_processes(node):
            deadline = time.monotonic() + 30.0
            while node.running() and time.monotonic() < deadline:
                time.sleep(0.1)
            code = node.stop(signal.SIGINT)
    assert not marker.exists()
    # the file is refused before rcl reads it (no tag is constructed): one line, exit 2
    assert code == 2, node.output()
    assert "Traceback" not in node.output()
    assert "could not determine a constructor for the tag" in node.output()


def wait_for_nodes(names: tuple[str, ...], domain: int, timeout: float) -> set[str]:
    """Names of the nodes seen on ``domain`` within ``timeout`` s (an rclpy graph query)."""
    import rclpy

    from fsp_ros.tools.ros_context import probe_context

    with probe_context(domain) as context:
        observer = rclpy.create_node("security_observer", context=context)
        try:
            deadline = time.monotonic() + timeout
            seen: set[str] = set()
            while time.monotonic() < deadline and not set(names) <= seen:
                seen = set(observer.get_node_names())
                time.sleep(0.1)
            return seen
        finally:
            observer.destroy_node()


BARE_NODE = (
    "import rclpy\n"
    "rclpy.init()\n"
    "node = rclpy.create_node('bare_reference')\n"
    "try:\n    rclpy.spin(node)\nexcept BaseException:\n    pass\n"
)


def test_nodes_open_only_dds_sockets(tmp_path: Path, fk_model_file: Path) -> None:
    import subprocess
    import sys

    with isolated_domain() as domain:
        reference = subprocess.Popen(
            [sys.executable, "-c", BARE_NODE], env=node_environment(find_install_prefix(), domain, tmp_path / "reference"),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        nodes = [
            NodeProcess(
                name, domain, tmp_path,
                ["-p", f"model_path:={fk_model_file}"] if name == "fk_node" else [],
            )
            for name in NODE_NAMES
        ]
        try:
            with node_processes(*nodes):
                seen = wait_for_nodes((*NODE_NAMES, "bare_reference"), domain, timeout=60.0)
                assert set(NODE_NAMES) <= seen, (seen, [node.output() for node in nodes])
                time.sleep(1.0)  # discovery has settled: every transport is open
                allowed = port_classes(socket_summary(reference.pid), domain)
                for node in nodes:
                    sockets = socket_summary(node.pid)
                    assert sockets, f"{node.name} has no sockets at all: is it the node's process?"
                    tcp = [entry for entry in sockets if entry.table.startswith("tcp")]
                    assert not tcp, f"{node.name} holds TCP sockets {tcp}"
                    listening = [entry for entry in sockets if entry.listening or entry.path]
                    assert not listening, f"{node.name} listens on {listening}"
                    raw = [entry for entry in sockets if entry.table.startswith(("raw", "packet", "icmp"))]
                    assert not raw, f"{node.name} holds raw sockets {raw}"
                    kinds = port_classes(sockets, domain)
                    assert kinds <= allowed, (
                        f"{node.name} opens sockets a bare rclpy node does not: {kinds - allowed}"
                    )
                for node in nodes:
                    assert node.stop(signal.SIGINT) == 0, node.output()
        finally:
            reference.send_signal(signal.SIGINT)
            reference.wait(timeout=10.0)
