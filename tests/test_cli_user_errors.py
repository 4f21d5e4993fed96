"""User mistakes at the ``activevital`` command line, found by a QA pass: each is one clear
``activevital: error:`` line and exit code 2 (no traceback), or, where the command is right, it works.

Real processes, as a user runs them: bad option values (``evaluate --algorithm/--window``, ``doctor
--timeout``), files of the wrong kind (a directory, an empty .npy, a CSV as .mat), a record too short
to score, a reversed replay range, an output that exists. And what must work: ``export vitals`` and
``alarms ack`` with their positionals after the options, a replay selecting nothing (a warning),
``info`` on a recording cut short (it says so), a reference given with a simulated recording (read,
then not used, and said so). The recordings are slow-time I/Q written here (no simulator run).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from activevital import cli
from activevital.common.keys import key
from activevital.common.messages import Header, SimTruth
from activevital.common.recording import RecordingWriter
from activevital.evaluation.samples import sample_messages

from .test_slowtime import blocks, chest_iq

FS_HZ = 20.0
ROBOT = "imported"
# replay and doctor never reach a router here: a dead port, so that a hang is a failure, not a wait
ENV = {"ACTIVEVITAL_CONNECT": "tcp/127.0.0.1:9", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"}


def _slowtime_recording(
    path: Path, seconds: float, truth: bool = False, chunk_bytes: int | None = None
) -> Path:
    """``seconds`` of a breathing chest's slow-time I/Q (and, with ``truth``, a ``sim/truth`` a second)."""
    kwargs = {} if chunk_bytes is None else {"chunk_bytes": chunk_bytes}
    with RecordingWriter(path, **kwargs) as writer:
        for block in blocks(chest_iq(FS_HZ, seconds), FS_HZ, 2):
            writer.write_message(key(ROBOT, "radar/slowtime"), block, block.header.stamp_ns)
        if truth:
            sample = next(m for m in sample_messages() if isinstance(m, SimTruth))
            for k in range(round(seconds)):
                message = sample.model_copy(
                    update={
                        "header": Header(stamp_ns=k * 10**9),
                        "breath_peak_times_ns": [],
                        "beat_times_ns": [],
                    }
                )
                writer.write_message(key(ROBOT, "sim/truth"), message, k * 10**9)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("cli_user_errors")
    paths = {
        "real": _slowtime_recording(tmp / "real.mcap", 24.0),
        "short": _slowtime_recording(tmp / "short.mcap", 0.1),
        "sim": _slowtime_recording(tmp / "sim.mcap", 24.0, truth=True),
        "long": _slowtime_recording(tmp / "long.mcap", 60.0, chunk_bytes=2048),
        "folder": tmp / "folder",
        "empty_npy": tmp / "empty.npy",
        "garbage_npy": tmp / "garbage.npy",
        "csv": tmp / "iq.csv",
        "reference": tmp / "br.csv",
    }
    paths["folder"].mkdir()
    paths["empty_npy"].write_bytes(b"")
    paths["garbage_npy"].write_bytes(b"hello, not an array")
    paths["csv"].write_text("I,Q\n1.0,0.0\n0.9,0.1\n0.8,0.2\n")
    paths["reference"].write_text("time_s,br\n0,15\n12,15\n24,15\n")
    data = paths["long"].read_bytes()
    paths["truncated"] = tmp / "truncated.mcap"
    paths["truncated"].write_bytes(data[: len(data) * 3 // 5])  # `head -c`: whole chunks, then a torn one
    return paths


def _cli(*args: str | Path, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "activevital.cli", *map(str, args)]
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, env=ENV)
    except subprocess.TimeoutExpired as exc:
        return subprocess.CompletedProcess(command, -1, "", f"(hung for {timeout_s} s) {exc.stderr or ''}")


# ------------------------------------------------------------------------------- one clear error line


@dataclass
class Case:
    """One command and what its one error line must say (regular expressions)."""

    args: list[str | Path]
    expect: list[str]


def _cases(f: dict[str, Path]) -> dict[str, Case]:
    windows = {"0": "0", "negative": "-5", "nan": "nan", "inf": "inf"}
    cases = {
        "evaluate_unknown_algorithm": Case(
            ["evaluate", f["real"], "--algorithm", "bogus"], [r"unknown algorithm 'bogus'", r"activevital, "]
        ),
        **{
            f"evaluate_window_{name}": Case(
                ["evaluate", f["real"], "--window", value], [r"evaluate: window", r"positive, finite"]
            )
            for name, value in windows.items()
        },
        "evaluate_window_below_the_hop": Case(["evaluate", f["real"], "--window", "1"], [r"at least 2 s"]),
        "evaluate_record_too_short": Case(
            ["evaluate", f["short"]], [re.escape(str(f["short"])), r"too short", r"at least 10 s"]
        ),
        "evaluate_sim_missing_reference": Case(
            ["evaluate", f["sim"], "--reference", f["folder"] / "missing.csv"],
            [r"missing\.csv", r"not found"],
        ),
        **{
            f"doctor_timeout_{name}": Case(
                ["doctor", "--timeout", value], [r"--timeout", r"positive, finite"]
            )
            for name, value in {"0": "0", "negative": "-3", "nan": "nan", "inf": "inf"}.items()
        },
        "export_foxglove_to_a_directory": Case(
            ["export", "--foxglove", f["real"], f["folder"], "--force"],
            [re.escape(str(f["folder"])), r"is a directory"],
        ),
        "import_empty_npy": Case(
            ["import", "iq", f["empty_npy"], "--fs", "20", "--format", "npy", "-o", f["folder"] / "x.mcap"],
            [re.escape(str(f["empty_npy"])), r"npy", r"empty"],
        ),
        "import_garbage_npy": Case(
            ["import", "iq", f["garbage_npy"], "--fs", "20", "--format", "npy", "-o", f["folder"] / "x.mcap"],
            [re.escape(str(f["garbage_npy"])), r"not a NumPy \.npy file"],
        ),
        "import_csv_as_mat": Case(
            ["import", "iq", f["csv"], "--fs", "20", "--format", "mat", "-o", f["folder"] / "x.mcap"],
            [re.escape(str(f["csv"])), r"not a readable MATLAB \.mat file"],
        ),
        "replay_reversed_range": Case(
            ["replay", f["real"], "--start", "10", "--end", "5"],
            [r"range is reversed", r"--end 5", r"--start 10"],
        ),
        "unknown_option_before_the_command": Case(["--bogus"], [r"unrecognized arguments: --bogus"]),
        "recover_an_existing_output": Case(
            ["recover", f["truncated"], "-o", f["real"]], [r"exists", r"--force"]
        ),
    }
    for command in ("info", "evaluate", "replay"):
        cases[f"{command}_a_directory"] = Case(
            [command, f["folder"]], [re.escape(str(f["folder"])), r"is a directory"]
        )
    return cases


@pytest.fixture(scope="module")
def outcomes(files) -> dict[str, tuple[Case, subprocess.CompletedProcess]]:
    cases = _cases(files)
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda case: _cli(*case.args), cases.values()))
    return {name: (case, out) for (name, case), out in zip(cases.items(), results, strict=True)}


class _Placeholders(dict):
    """Any file name as a path of that name: enough for :func:`_cases` to name its cases at collection."""

    def __missing__(self, name: str) -> Path:
        return Path(name)


@pytest.mark.parametrize("name", sorted(_cases(_Placeholders())))
def test_a_user_mistake_is_one_clear_error_line(name: str, outcomes, files) -> None:
    case, out = outcomes[name]
    lines = [line for line in out.stderr.splitlines() if line.startswith("activevital: error:")]
    assert "Traceback" not in out.stderr, out.stderr
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    for pattern in case.expect:
        assert re.search(pattern, lines[0]), (pattern, lines[0])
    assert "damaged" not in lines[0]
    assert not list(files["folder"].iterdir()), "an output was written into the folder"


# --------------------------------------------------------------------------------- what must work


def test_export_vitals_takes_the_recording_after_the_options(files, tmp_path: Path) -> None:
    for args in (
        ["export", "vitals", "--from", "0", "--to", "100", "--csv", "-o", tmp_path / "a.csv", files["real"]],
        ["export", "vitals", files["real"], "--from", "0", "--to", "100", "--csv", "-o", tmp_path / "b.csv"],
    ):
        out = _cli(*args)
        assert out.returncode == 0, out.stderr
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


@pytest.mark.parametrize(
    "argv",
    [["alarms", "ack", "--json", "A1"], ["alarms", "--json", "ack", "A1"], ["alarms", "ack", "A1", "--json"]],
)
def test_alarms_ack_takes_the_id_wherever_it_stands(argv: list[str]) -> None:
    args, unknown = cli.build_parser().parse_known_args(argv)
    assert not unknown and (args.action, args.alarm_id, args.json) == ("ack", "A1", True)


def test_alarms_and_export_keep_their_other_forms() -> None:
    parser = cli.build_parser()
    args, unknown = parser.parse_known_args(["alarms", "--time", "[now(-1h)..]"])
    assert not unknown and (args.action, args.alarm_id) == ("list", None)
    args, unknown = parser.parse_known_args(["export", "--foxglove", "in.mcap", "out.mcap", "--force"])
    assert not unknown and args.foxglove == ["in.mcap", "out.mcap"] and args.what is None
    args, unknown = parser.parse_known_args(
        ["export", "vitals", "--from", "0", "--to", "1", "--edf", "-o", "x"]
    )
    assert not unknown and args.what == "vitals" and args.source is None
    _, unknown = parser.parse_known_args(["export", "vitals", "a.mcap", "b.mcap"])
    assert unknown == ["b.mcap"]


def test_a_simulated_recording_reads_its_references_and_says_it_does_not_use_them(files) -> None:
    out = _cli("evaluate", files["sim"], "--reference", files["reference"], "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.splitlines()[-1])
    assert report["references_ignored"] == "the recording holds sim/truth, which scores it"
    assert "activevital: warning: evaluate: --reference not used: the recording holds sim/truth" in out.stderr
    plain = _cli("evaluate", files["sim"], "--json")
    assert plain.returncode == 0 and "references_ignored" not in json.loads(plain.stdout.splitlines()[-1])
    assert "sim/truth" in _cli("evaluate", "--help").stdout


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (
            ["--keys", "radar/frames"],
            r"--keys radar/frames matches none of the keys .*imported/radar/slowtime",
        ),
        (["--start", "100"], r"--start 100 s is past the end of .*, which spans 23\.9\d* s"),
    ],
)
def test_a_replay_selecting_nothing_says_so_and_ends(files, extra: list[str], said: str) -> None:
    out = _cli("replay", files["real"], *extra, timeout_s=30)
    assert out.returncode == 0, out.stderr
    assert re.search(r"activevital: warning: replay: nothing to publish: " + said, out.stderr), out.stderr


def test_info_on_a_recording_cut_short_says_so_and_prints_what_it_holds(files) -> None:
    out = _cli("info", files["truncated"])
    assert out.returncode == 0, out.stderr
    assert re.search(r"damaged: +cut short", out.stdout) and "activevital recover" in out.stdout, out.stdout
    messages = int(re.search(r"messages: +(\d+)", out.stdout).group(1))  # type: ignore[union-attr]
    assert 0 < messages < 600
    listed = _cli("info", files["truncated"], "--json")
    assert "cut short" in json.loads(listed.stdout)["damaged"]
    assert "activevital: warning: info:" in listed.stderr and "activevital recover" in listed.stderr


def test_recover_refuses_an_existing_output_unless_forced(files, tmp_path: Path) -> None:
    target = tmp_path / "out.mcap"
    target.write_bytes(b"keep me")
    refused = _cli("recover", files["truncated"], "-o", target)
    assert refused.returncode == 2 and target.read_bytes() == b"keep me", refused.stderr
    forced = _cli("recover", files["truncated"], "-o", target, "--force")
    assert forced.returncode == 0, forced.stderr
    assert json.loads(forced.stdout)["messages_kept"] > 0 and target.read_bytes() != b"keep me"


def test_a_demo_with_an_unknown_algorithm_is_refused_before_it_starts_anything(tmp_path: Path) -> None:
    record = tmp_path / "demo.mcap"
    out = _cli("demo", "--algorithm", "bogus", "--duration", "5", "--record", record)
    assert out.returncode == 2, out
    assert out.stderr.strip().splitlines() == [
        "activevital: error: --algorithm 'bogus': unknown; choose one of "
        "activevital, activevital-paper, second-order-de, bandpass, scattering-model, ti"
    ]
    assert out.stdout == "" and not record.exists()  # no banner, no recording, no process


def test_progress_bars_stay_off_a_log(files: dict[str, Path], tmp_path: Path) -> None:
    """stderr that is not a terminal (a log, CI, systemd) gets no progress bar: only what went wrong."""
    info = _cli("info", files["long"])
    exported = _cli("export", "--foxglove", files["long"], tmp_path / "out.mcap")
    assert info.returncode == exported.returncode == 0, (info, exported)
    assert info.stderr == "" and exported.stderr == "", (info.stderr, exported.stderr)
