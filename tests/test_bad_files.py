"""Every file a user gives the ``activevital`` command, broken on purpose.

Each case runs the real command as a subprocess and expects exit code 2, exactly one
``activevital: error:`` line on stderr naming the file, the field and what was expected, no traceback,
and no half-written output left behind. The cases run concurrently once per module (each command is a
fresh interpreter), then one parametrised test checks each.
"""

from __future__ import annotations

import json
import re
import resource
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from activevital.common import codec
from activevital.common.keys import key
from activevital.common.messages import Header, RadarFrame
from activevital.common.recording import MESSAGE_ENCODING, PROFILE, RecordingWriter

from .test_radar_infineon import SHAPE, synthetic_cube, write_folder
from .test_vitals_pipeline import frames_of, make_config, synth_cube

TI_CFG = "\n".join(
    [
        "dfeDataOutputMode 1",
        "channelCfg 3 1 0",
        "adcCfg 2 0",
        "adcbufCfg -1 1 0 1 1",
        "profileCfg 0 60 7 6 30 0 0 30 1 64 4000 0 0 30",
        "chirpCfg 0 0 0 0 0 0 0 1",
        "frameCfg 0 0 4 0 50 1 0",
    ]
)


@dataclass
class Case:
    """One command on one broken file: what stderr must say, and files that must not exist after."""

    args: list[str]
    expect: list[str]  # regular expressions, each must match the one error line
    absent: tuple[Path, ...] = ()
    file_size_limit: int | None = None  # [B] RLIMIT_FSIZE of the command: a disk that fills up midway


def _good_recording(path: Path, seconds: float = 12.0) -> Path:
    config = make_config()
    adc, stamps = synth_cube(config, seconds)
    with RecordingWriter(path) as writer:
        writer.write_message(key("r", "radar/config"), config, 1)
        for frame in frames_of(config, adc, stamps):
            writer.write_message(key("r", "radar/frames"), frame, frame.header.stamp_ns + 2)
    return path


def _raw_recording(path: Path, schema: str, version: int, payloads: list[bytes]) -> Path:
    """An ActiveVital-profile MCAP whose one channel claims ``schema`` v``version``."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile=PROFILE, library="test")
        schema_id = writer.register_schema(schema, "jsonschema", b"{}")
        channel = writer.register_channel(
            key("r", "radar/frames"), MESSAGE_ENCODING, schema_id, {"schema": schema, "version": str(version)}
        )
        for i, payload in enumerate(payloads):
            writer.add_message(channel, log_time=i * 50_000_000, data=payload, publish_time=i)
        writer.finish()
    return path


def _with_version(payload: bytes, version: int) -> bytes:
    out = bytearray(payload)
    out[5 + out[4] : 7 + out[4]] = version.to_bytes(2, "little")
    return bytes(out)


def _renamed(payload: bytes, name: bytes) -> bytes:
    old = payload[5 : 5 + payload[4]]
    return payload[:4] + bytes([len(name)]) + name + payload[5 + len(old) :]


def build_cases(tmp: Path) -> dict[str, Case]:
    """The broken files and the command that is given each."""
    cases: dict[str, Case] = {}
    # ---- scenario files (demo refuses before it starts anything)
    scen = {
        "unknown_key": ({"name": "x", "subjekt": {}}, [r"subjekt", r"(extra|not permitted|unknown)"]),
        "wrong_type": ({"name": "x", "duration_s": "long"}, [r"duration_s", r"(number|float)"]),
    }
    for name, (data, expect) in scen.items():
        path = tmp / f"scenario_{name}.json"
        path.write_text(json.dumps(data))
        cases[f"scenario_{name}"] = Case(["demo", "--scenario", str(path)], [re.escape(str(path)), *expect])
    (tmp / "scenario_not_json.json").write_text("{name: 'x',")
    cases["scenario_not_json"] = Case(
        ["demo", "--scenario", str(tmp / "scenario_not_json.json")],
        [re.escape(str(tmp / "scenario_not_json.json")), r"not valid JSON", r"line 1"],
    )
    cases["scenario_missing"] = Case(
        ["demo", "--scenario", str(tmp / "nowhere.json")],
        [re.escape(str(tmp / "nowhere.json")), r"no such scenario file"],
    )
    # ---- settings files (--config)
    settings = {
        "unknown_key": ('{"pipeline": {"windw_s": 20}}', [r"pipeline\.windw_s", r"[Ee]xtra"]),
        "wrong_type": ('{"pipeline": {"window_s": "long"}}', [r"pipeline\.window_s", r"number"]),
        "not_json": ('{"pipeline": ', [r"cannot parse"]),
        "not_object": ("[1, 2]", [r"expected an object"]),
    }
    for name, (text, expect) in settings.items():
        path = tmp / f"settings_{name}.json"
        path.write_text(text)
        cases[f"settings_{name}"] = Case(["vitals", "--config", str(path)], [re.escape(str(path)), *expect])
    (tmp / "settings_bad.toml").write_text("[pipeline\nwindow_s = 3")
    cases["settings_not_toml"] = Case(
        ["vitals", "--config", str(tmp / "settings_bad.toml")],
        [re.escape(str(tmp / "settings_bad.toml")), r"cannot parse"],
    )
    cases["settings_missing"] = Case(
        ["vitals", "--config", str(tmp / "none.json")], [re.escape(str(tmp / "none.json")), r"not found"]
    )
    # ---- TI .cfg: a bad line, given to the DCA1000 import
    cfg_dir = tmp / "ti"
    cfg_dir.mkdir()
    (cfg_dir / "adc_data.bin").write_bytes(bytes(4096))
    (cfg_dir / "radar.cfg").write_text(
        TI_CFG.replace("frameCfg 0 0 4 0 50 1 0", "frameCfg 0 0 four 0 50 1 0")
    )
    out_ti = tmp / "ti.mcap"
    cases["ti_cfg_bad_line"] = Case(
        [
            "import",
            "dca1000",
            str(cfg_dir / "adc_data.bin"),
            "--cfg",
            str(cfg_dir / "radar.cfg"),
            "--device",
            "xwr68xx",
            "-o",
            str(out_ti),
        ],
        [re.escape(str(cfg_dir / "radar.cfg")) + ":7:", r"frameCfg", r"expected an integer", r"four"],
        absent=(out_ti, out_ti.with_name(out_ti.name + ".partial")),
    )
    # ---- recordings given to evaluate and replay
    good = _good_recording(tmp / "good.mcap")
    data = good.read_bytes()
    (tmp / "truncated.mcap").write_bytes(data[: len(data) // 2])
    (tmp / "not_mcap.mcap").write_text("time,hr\n0,60\n")
    (tmp / "empty.mcap").write_bytes(b"")
    frame = codec.encode(
        RadarFrame(header=Header(stamp_ns=1), config_id="x", frame_index=0, adc=np.zeros((1, 1, 8), np.int16))
    )
    _raw_recording(
        tmp / "unknown_schema.mcap", "activevital.Teleport", 1, [_renamed(frame, b"activevital.Teleport")]
    )
    _raw_recording(tmp / "old_version.mcap", "activevital.RadarFrame", 0, [_with_version(frame, 0)] * 3)
    recordings = {
        "truncated": [r"truncated\.mcap", r"(damaged|recover|no summary)"],
        "not_mcap": [r"not_mcap\.mcap", r"not a readable MCAP"],
        "empty": [r"empty\.mcap", r"not a readable MCAP"],
        "unknown_schema": [r"unknown_schema\.mcap", r"activevital\.Teleport", r"(unknown|expected)"],
        "old_version": [r"old_version\.mcap", r"RadarFrame", r"v0", r"v1"],
    }
    for name, expect in recordings.items():
        path = str(tmp / f"{name}.mcap")
        cases[f"evaluate_{name}"] = Case(["evaluate", path], expect)
        # replay refuses before it opens a session (no router runs here: a hang would time out)
        cases[f"replay_{name}"] = Case(["replay", path], expect)
    # ---- Infineon folders with missing or inconsistent files
    folders = {
        "no_config": (lambda d: (d / "config.json").unlink(), [r"config\.json"]),
        "no_data": (lambda d: (d / "radar.npy").unlink(), [r"radar\.npy"]),
        "wrong_shape": (
            lambda d: np.save(d / "radar.npy", synthetic_cube()[:, :2]),
            [r"radar\.npy", r"(rx|receivers|shape)"],
        ),
        "bad_field": (
            lambda d: (d / "config.json").write_text(
                json.dumps(
                    {"device_config": {"fmcw_single_shape": SHAPE | {"num_samples_per_chirp": "many"}}}
                )
            ),
            [r"config\.json", r"num_samples_per_chirp"],
        ),
    }
    for name, (mutate, expect) in folders.items():
        folder = write_folder(tmp / f"ifx_{name}", synthetic_cube())
        mutate(folder)
        out = tmp / f"ifx_{name}.mcap"
        cases[f"infineon_{name}"] = Case(
            ["import", "infineon", str(folder), "-o", str(out)],
            expect,
            absent=(out, out.with_name(out.name + ".partial")),
        )
    # ---- an import whose output fails midway (the disk fills up): no partial file
    big = write_folder(tmp / "ifx_big", synthetic_cube(frames=400))
    out_big = tmp / "big.mcap"
    cases["import_fails_midway"] = Case(
        ["import", "infineon", str(big), "-o", str(out_big)],
        [re.escape(str(out_big)), r"(File too large|No space|cannot write)"],
        absent=(out_big, out_big.with_name(out_big.name + ".partial")),
        file_size_limit=64 * 1024,
    )
    # ---- recover: not an MCAP, and a missing file
    out_rec = tmp / "rec_out.mcap"
    cases["recover_not_mcap"] = Case(
        ["recover", str(tmp / "not_mcap.mcap"), "-o", str(out_rec)],
        [r"not_mcap\.mcap", r"not an MCAP"],
        absent=(out_rec,),
    )
    out_missing = tmp / "rec_missing_out.mcap"
    cases["recover_missing"] = Case(
        ["recover", str(tmp / "nowhere.mcap"), "-o", str(out_missing)],
        [r"nowhere\.mcap", r"not found"],
        absent=(out_missing,),
    )
    return cases


def _run(case: Case) -> subprocess.CompletedProcess:
    def limit() -> None:
        if case.file_size_limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (case.file_size_limit, case.file_size_limit))

    env = {"ACTIVEVITAL_CONNECT": "tcp/127.0.0.1:9", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "activevital.cli", *case.args]
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=30, env=env, preexec_fn=limit)
    except subprocess.TimeoutExpired as exc:
        return subprocess.CompletedProcess(command, -1, "", f"(hung for 30 s) {exc.stderr or ''}")


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict[str, tuple[Case, subprocess.CompletedProcess]]:
    tmp = tmp_path_factory.mktemp("bad_files")
    cases = build_cases(tmp)
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = dict(zip(cases, pool.map(_run, cases.values()), strict=True))
    return {name: (cases[name], results[name]) for name in cases}


def test_every_bad_file_gets_one_clear_error_no_traceback_and_leaves_nothing(outcomes) -> None:
    failures = []
    for name, (case, out) in outcomes.items():
        lines = [line for line in out.stderr.splitlines() if line.startswith("activevital: error:")]
        problems = []
        if "Traceback" in out.stderr:
            problems.append("a traceback")
        if len(lines) != 1:
            problems.append(f"{len(lines)} error lines")
        if out.returncode != 2:
            problems.append(f"exit code {out.returncode}")
        problems += [f"no {p!r}" for p in case.expect if not lines or not re.search(p, lines[0])]
        problems += [f"{p} left behind" for p in case.absent if p.exists()]
        if problems:
            failures.append(f"{name}: {', '.join(problems)}\n    stderr: {out.stderr.strip()[-600:]}")
    assert not failures, f"{len(failures)} of {len(outcomes)} cases failed:\n" + "\n".join(failures)
