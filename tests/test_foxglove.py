"""Foxglove: the live view of a running demo read by a real Foxglove WebSocket client, the export read by
the official MCAP readers and decoded with Foxglove's published schemas, and the shipped layout.

What this verifies is the protocol and the formats: the official ``@foxglove/ws-protocol`` client
(Node) subscribes to every channel the live view advertises and decodes messages with the advertised
schemas; every message of the export decodes with the published Foxglove schemas of
``@foxglove/schemas`` (protobuf channels, official TypeScript MCAP reader) or validates against its
JSON Schema (JSON channels, official Python MCAP reader). The Foxglove app itself is not run here.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader

from activevital.services.viewer import mapping as t
from activevital.services.viewer.layout import layout_json

from .conftest import REPO, free_port

NODE = shutil.which("node")
CLIENT = REPO / "tests" / "js" / "foxglove_ws_client.mjs"
LAYOUT = REPO / "deploy" / "foxglove" / "activevital-layout.json"
# every topic a demo produces (no raw colour: the camera sends JPEG; no alarm: the demo runs no alarm service)
DEMO_TOPICS = sorted(set(t.TOPICS) - {t.RAW_COLOR_TOPIC, t.ALARM})


@pytest.fixture(scope="module")
def live_demo(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 40 s demo with the live view, and the Foxglove client's summary of what it decoded (the vitals
    topics wait for the first 20 s window, and a slow start must leave room for it)."""
    if NODE is None or not (REPO / "tests" / "js" / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        if __import__("os").environ.get("CI"):
            pytest.fail("node and tests/js/node_modules are set up by scripts/setup.sh dev in CI")
        pytest.skip("node or tests/js/node_modules missing (scripts/setup.sh dev installs them)")
    work = tmp_path_factory.mktemp("fxdemo")
    record = work / "demo.mcap"
    port = free_port()
    demo = subprocess.Popen(
        [
            sys.executable, "-m", "activevital.cli", "demo", "--duration", "40", "--record", str(record),
            "--listen", f"tcp/127.0.0.1:{free_port()}", "--robot-id", "fxdemo", "--view", str(port), "--json",
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
    )  # fmt: skip
    try:
        client = subprocess.run(
            [NODE, str(CLIENT), f"ws://127.0.0.1:{port}", "150", *DEMO_TOPICS],
            capture_output=True, text=True, timeout=200, cwd=REPO / "tests" / "js",
        )  # fmt: skip
        out, err = demo.communicate(timeout=240)
    finally:
        if demo.poll() is None:
            demo.terminate()
            demo.communicate(timeout=30)
    assert demo.returncode == 0, err[-3000:]
    assert client.stdout.strip(), client.stderr[-2000:]
    return {
        "client": json.loads(client.stdout.strip().splitlines()[-1]),
        "client_rc": client.returncode,
        "summary": json.loads(out.strip().splitlines()[-1]),
        "demo_log": err,
        "record": record,
        "work": work,
    }


@pytest.mark.slow
def test_a_foxglove_client_decodes_every_channel_of_the_live_demo(live_demo: dict[str, Any]) -> None:
    topics = live_demo["client"]["topics"]
    undecoded = {
        k: {"messages": v.get("messages"), "error": v.get("error")}
        for k, v in topics.items()
        if k in DEMO_TOPICS and (not v.get("decoded") or v.get("error"))
    }
    missing = sorted(set(DEMO_TOPICS) - set(topics))
    assert live_demo["client_rc"] == 0, (
        f"not decoded: {undecoded}; never advertised: {missing}; connects {live_demo['client']['connects']}; "
        f"demo windows {live_demo['summary'].get('windows')}; demo log tail: {live_demo['demo_log'][-1500:]}"
    )
    assert live_demo["client"]["server"]["name"] == "ActiveVital fxdemo"
    # every channel of the view is advertised (from the start, before any data), and every one the demo
    # feeds decoded
    assert sorted(topics) == sorted(t.TOPICS)
    for topic in DEMO_TOPICS:
        entry = topics[topic]
        assert entry["decoded"] and "error" not in entry, (topic, entry)
        expected = t.TOPICS[topic]
        if expected == "json":
            assert entry["encoding"] == "json"
        else:
            assert (entry["encoding"], entry["schema"]) == ("protobuf", f"foxglove.{expected}")
    color, depth = topics[t.COLOR]["first"], topics[t.DEPTH]["first"]
    assert color["format"] == "jpeg" and color["data"]["length"] > 1000
    assert (depth["encoding"], depth["width"], depth["height"], depth["step"]) == ("16UC1", 640, 480, 1280)
    assert depth["data"]["length"] == 640 * 480 * 2
    calibration = topics[t.CALIBRATION]["first"]
    assert calibration["K"][0] > 0 and calibration["width"] == 640
    assert {"arm_mount", "radar", "camera_optical", "chest"} <= set(topics[t.TF]["ids"])
    assert {"radar_beam", "chest", "standoff"} <= set(topics[t.SCENE]["ids"])
    assert topics[t.RANGE_PROFILE]["first"]["range_m"]["length"] > 10
    assert topics[t.CONTROLLER]["first"]["state"] in (
        "idle",
        "acquire",
        "approach",
        "align",
        "hold",
        "realign",
        "lost",
    )
    assert topics[t.WAVEFORM]["first"]["breath_mm"]["length"] > 100


@pytest.mark.slow
def test_the_export_decodes_with_foxglove_published_schemas(live_demo: dict[str, Any]) -> None:
    out = live_demo["work"] / "demo.foxglove.mcap"
    run = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "export", "--foxglove", str(live_demo["record"]), str(out), "--json"],
        capture_output=True, text=True, cwd=REPO,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    # protobuf channels: the official TypeScript MCAP reader, every message decoded with the published
    # Foxglove schemas (@foxglove/schemas), the file's schemas compared field by field with them
    read = subprocess.run(
        [NODE, str(REPO / "tests" / "js" / "read_foxglove_mcap.mjs"), str(out)],
        capture_output=True, text=True, cwd=REPO / "tests" / "js",
    )  # fmt: skip
    assert read.returncode == 0, read.stderr[-2000:]
    published = json.loads(read.stdout.strip().splitlines()[-1])["topics"]
    for topic, entry in published.items():
        if t.TOPICS[topic] != "json":
            assert entry["schema"] == f"foxglove.{t.TOPICS[topic]}" and entry["schema_encoding"] == "protobuf"
            assert entry["decoded"] == entry["messages"] > 0, (topic, entry)
            assert entry["fields_missing"] == entry["fields_extra"] == [], (topic, entry)
    # JSON channels: the official Python MCAP reader, every message valid against its JSON Schema
    counts: dict[str, int] = {}
    with open(out, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert schema is not None
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema"
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
            else:
                assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf")
    assert sorted(counts) == DEMO_TOPICS
    assert counts == result["topics"]
    summary = live_demo["summary"]
    assert counts[t.VITALS] == summary["windows"]  # every vitals window of the demo is in the export

    # the shipped layout refers only to channels that exist in it
    assert set(_layout_topics(json.loads(LAYOUT.read_text()))) <= set(counts) | {t.ALARM}


def _layout_topics(node: Any, key: str = "") -> list[str]:
    """Every topic the layout names: topic fields, dict keys of topic settings, message paths' topics."""
    found: list[str] = []
    if isinstance(node, dict):
        for k, v in node.items():
            if k in ("topics", "annotations") and isinstance(v, dict):
                found += list(v)
            found += _layout_topics(v, k)
    elif isinstance(node, list):
        for v in node:
            found += _layout_topics(v, key)
    elif isinstance(node, str) and node.startswith("/") and key in (
        "imageTopic", "calibrationTopic", "topicPath", "value", "cameraInfoTopic"
    ):  # fmt: skip
        found.append(node.split(".", 1)[0].split("[", 1)[0])
    return found


def test_the_shipped_layout_is_the_generated_one_and_names_only_our_topics() -> None:
    assert LAYOUT.read_text() == layout_json(), (
        "deploy/foxglove/activevital-layout.json is stale: "
        "python -m activevital.services.viewer.layout > deploy/foxglove/activevital-layout.json"
    )
    named = _layout_topics(json.loads(LAYOUT.read_text()))
    assert set(named) <= set(t.TOPICS), set(named) - set(t.TOPICS)
    assert {t.COLOR, t.DEPTH, t.SCENE, t.VITALS, t.WAVEFORM, t.CONTROLLER, t.RANGE_PROFILE} <= set(named)


def test_export_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"junk")
    out = tmp_path / "out.mcap"
    run = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "export", "--foxglove", str(bad), str(out)],
        capture_output=True, text=True, cwd=REPO,
    )  # fmt: skip
    assert run.returncode == 2
    assert run.stderr.strip().startswith("activevital: error:") and str(bad) in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == [bad]


def test_the_viewer_zenoh_config_is_a_tls_client_with_the_viewer_certificate() -> None:
    import zenoh

    path = REPO / "deploy" / "zenoh" / "viewer.json5"
    config = zenoh.Config.from_file(str(path))
    assert json.loads(config.get_json("mode")) == "client"
    tls = json.loads(config.get_json("transport/link/tls"))
    assert tls["connect_certificate"].endswith("/viewer.pem") and tls["connect_private_key"].endswith(
        "/viewer-key.pem"
    )
    assert tls["enable_mtls"] is True
    assert all(e.startswith("tls/") for e in json.loads(config.get_json("connect/endpoints")))


@pytest.mark.slow
def test_the_view_serves_wss_with_a_deployment_certificate(router_endpoint: str, tmp_path: Path) -> None:
    """``view --tls-cert --tls-key`` with the router certificate of scripts/gen-certs.sh: the Foxglove
    client connects over wss:// trusting only the deployment CA, and decodes the calibration."""
    if NODE is None or not (REPO / "tests" / "js" / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.skip("node or tests/js/node_modules missing (scripts/setup.sh dev installs them)")
    import os

    from activevital.common import codec
    from activevital.common.bus import BusSettings, get, session
    from activevital.common.keys import key, status_key
    from activevital.common.messages import CameraInfo, Header, Status

    from .conftest import cli_env, start_cli, stop_process, wait_for

    certs = tmp_path / "certs"
    subprocess.run(
        ["bash", str(REPO / "scripts" / "gen-certs.sh"), "-o", str(certs)], check=True, capture_output=True
    )
    port = free_port()
    view = start_cli(
        [
            "view",
            "--port",
            str(port),
            "--tls-cert",
            str(certs / "router.pem"),
            "--tls-key",
            str(certs / "router-key.pem"),
        ],
        cli_env(router_endpoint, "tls"),
        tmp_path / "view.log",
    )
    info = CameraInfo(
        header=Header(stamp_ns=1, frame_id="camera_optical"),
        width=640,
        height=480,
        fx=500.0,
        fy=500.0,
        cx=319.5,
        cy=239.5,
    )
    try:
        with session(BusSettings(robot_id="tls", connect=[router_endpoint])) as s:

            def ready() -> bool:
                replies = get(s, status_key("tls", "viewer"), Status, timeout_s=1.0)
                return bool(replies) and replies[0].detail.get("ready") == "true"

            wait_for(ready, 60.0, "the view to subscribe")
            assert (
                get(s, status_key("tls", "viewer"), Status, timeout_s=1.0)[0].detail["url"]
                == f"wss://127.0.0.1:{port}"
            )
            client = subprocess.Popen(
                [NODE, str(CLIENT), f"wss://localhost:{port}", "60", t.CALIBRATION],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO / "tests" / "js",
                env={**os.environ, "NODE_EXTRA_CA_CERTS": str(certs / "ca.pem")},
            )  # fmt: skip
            pub = s.declare_publisher(key("tls", "camera/info"))
            wait_for(
                lambda: (pub.put(codec.encode(info)), client.poll() is not None)[1],
                70.0,
                "the client to finish",
                0.5,
            )
            out, err = client.communicate()
    finally:
        stop_process(view)
    assert client.returncode == 0, (out, err, (tmp_path / "view.log").read_text()[-2000:])
    topics = json.loads(out.strip().splitlines()[-1])["topics"]
    calibration = topics[t.CALIBRATION]
    assert calibration["decoded"] and calibration["first"]["K"][0] == 500.0
    # Only the calibration was published, yet every channel was advertised: the view opens them all
    # before it listens, as a channel created while a client connects may never reach that client.
    assert sorted(topics) == sorted(t.TOPICS)
    assert all(entry["messages"] == 0 for topic, entry in topics.items() if topic != t.CALIBRATION)
