"""The deployment files: systemd units, the compose file, the Zenoh configurations, install.sh and
gen-certs.sh, each checked the way its own tool would (no systemd, container engine or network needed)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy"
SERVICES = ["radar-ingest", "camera", "vision", "controller", "arm", "vitals", "recorder"]
UNITS = ["router", *SERVICES]

# The keys of systemd.unit(5), systemd.service(5), systemd.exec(5), systemd.kill(5) and
# systemd.resource-control(5) these units use or could reasonably use; anything else is a typo.
UNIT_KEYS = {
    "Description", "Documentation", "After", "Before", "Wants", "Requires", "Requisite", "BindsTo",
    "PartOf", "Conflicts", "ConditionPathExists", "AssertPathExists", "StartLimitIntervalSec",
    "StartLimitBurst",
}  # fmt: skip
SERVICE_KEYS = {
    "Type", "User", "Group", "SupplementaryGroups", "EnvironmentFile", "Environment", "WorkingDirectory",
    "ExecStart", "ExecStartPre", "ExecStartPost", "ExecStop", "ExecReload", "Restart", "RestartSec",
    "KillSignal", "KillMode", "TimeoutStopSec", "TimeoutStartSec", "StandardOutput", "StandardError",
    "SyslogIdentifier", "NoNewPrivileges", "ProtectSystem", "ProtectHome", "PrivateTmp",
    "ReadWritePaths", "StateDirectory", "DeviceAllow", "LimitNOFILE", "Nice", "CPUSchedulingPolicy",
}  # fmt: skip
INSTALL_KEYS = {"WantedBy", "RequiredBy", "Alias", "Also"}
RESTART_VALUES = {"no", "on-success", "on-failure", "on-abnormal", "on-watchdog", "on-abort", "always"}


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """Sections of a unit file as {section: {key: [values]}}; ValueError on what systemd would refuse."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    pending = ""
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = pending + raw
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        pending = ""
        stripped = line.strip()
        if not stripped or stripped[0] in "#;":
            continue
        if stripped.startswith("["):
            if not stripped.endswith("]"):
                raise ValueError(f"{path.name}:{number}: bad section header {stripped!r}")
            current = sections.setdefault(stripped[1:-1], {})
            continue
        if current is None or "=" not in stripped:
            raise ValueError(f"{path.name}:{number}: not KEY=VALUE inside a section: {stripped!r}")
        key, value = (part.strip() for part in stripped.split("=", 1))
        current.setdefault(key, []).append(value)
    return sections


def check_unit(path: Path) -> list[str]:
    """What is wrong with a unit file by the documented keys (empty: nothing)."""
    problems = []
    sections = parse_unit(path)
    allowed = {"Unit": UNIT_KEYS, "Service": SERVICE_KEYS, "Install": INSTALL_KEYS}
    for section, keys in sections.items():
        if section not in allowed:
            problems.append(f"unknown section [{section}]")
            continue
        problems += [f"[{section}] unknown key {k}" for k in keys if k not in allowed[section]]
    service = sections.get("Service", {})
    if path.suffix == ".service":
        for key in ("ExecStart", "User", "EnvironmentFile", "Restart", "KillSignal", "TimeoutStopSec"):
            if key not in service:
                problems.append(f"[Service] {key} missing")
        if service.get("Restart", [""])[-1] not in RESTART_VALUES:
            problems.append(f"Restart={service.get('Restart')} is not a systemd value")
        for command in service.get("ExecStart", []):
            if not command.lstrip("-@:+!").startswith("/"):
                problems.append(f"ExecStart must start with an absolute path: {command}")
    return problems


@pytest.mark.parametrize("name", UNITS)
def test_unit_has_what_the_deployment_needs(name):
    path = DEPLOY / "systemd" / f"activevital-{name}.service"
    assert check_unit(path) == []
    unit = parse_unit(path)
    service = unit["Service"]
    assert service["User"] == ["activevital"]
    assert service["EnvironmentFile"] == ["/etc/activevital/activevital.env"]
    assert service["Restart"] == ["on-failure"]
    assert service["KillSignal"] == ["SIGTERM"]
    assert service["StandardOutput"] == ["journal"] and service["StandardError"] == ["journal"]
    # Services stop within 2 s of SIGTERM; systemd waits 10 s before SIGKILL.
    assert int(service["TimeoutStopSec"][0]) >= 5
    assert any(f"activevital {'record' if name == 'recorder' else name} " in c for c in service["ExecStart"])
    if name != "router":
        after = " ".join(unit["Unit"]["After"])
        assert "activevital-router.service" in after
        # Vision may run on the second computer, which has no router unit: Wants there, Requires elsewhere.
        tie = "Wants" if name == "vision" else "Requires"
        assert "activevital-router.service" in " ".join(unit["Unit"][tie])


def test_unit_parser_refuses_typos(tmp_path):
    bad = tmp_path / "bad.service"
    bad.write_text(
        "[Unit]\nDescription=x\n[Service]\nExecStart=/bin/true\nRestart=sometimes\nUsr=activevital\n"
    )
    problems = check_unit(bad)
    assert "[Service] unknown key Usr" in problems
    assert any("Restart=" in p for p in problems)


def test_environment_examples_do_not_collide_with_service_settings():
    # ACTIVEVITAL_<SERVICE>_<FIELD> sets a service's settings: a variable of that shape that is not a
    # field makes the service refuse to start.
    services = {"router", "radar_ingest", "camera", "vision", "controller", "arm", "vitals", "recorder"}
    for example in ("activevital.env.example", "second-computer.env.example"):
        for line in (DEPLOY / example).read_text().splitlines():
            if not line or line.startswith("#"):
                continue
            name = line.split("=", 1)[0]
            assert name.startswith("ACTIVEVITAL_"), line
            rest = name[len("ACTIVEVITAL_") :].lower()
            assert not any(rest.startswith(s + "_") for s in services), f"{example}: {name}"


def test_systemd_analyze_verify(tmp_path):
    analyzer = shutil.which("systemd-analyze")
    if analyzer is None:
        pytest.skip("systemd-analyze is not installed: the units were checked by the parser above only")
    root = tmp_path / "root"
    subprocess.run(["bash", str(DEPLOY / "install.sh"), "--destdir", str(root), "--no-venv"], check=True)
    # The units name the virtualenv's entry point, which --no-venv did not make.
    entry = root / "opt/activevital/venv/bin/activevital"
    entry.parent.mkdir(parents=True)
    entry.write_text("#!/bin/sh\n")
    entry.chmod(0o755)
    # The analyzer resolves dependencies (sysinit.target, ...) and commands (/bin/sh) inside the root.
    for system_units in ("/usr/lib/systemd/system", "/lib/systemd/system"):
        if Path(system_units).is_dir() and not (root / system_units.lstrip("/")).exists():
            shutil.copytree(system_units, root / system_units.lstrip("/"), symlinks=True)
    (root / "bin").mkdir(exist_ok=True)
    shutil.copy2("/bin/sh", root / "bin" / "sh")
    units = sorted(str(p) for p in (root / "etc/systemd/system").glob("activevital*"))
    out = subprocess.run(
        [analyzer, "verify", "--man=no", f"--root={root}", *units],
        capture_output=True,
        text=True,
        env={**os.environ, "SYSTEMD_LOG_LEVEL": "notice"},
    )
    # Without a running systemd (PID 1 here is not systemd) the analyzer still parses and checks
    # every unit; only complaints about these files count.
    complaints = [line for line in (out.stdout + out.stderr).splitlines() if "activevital" in line]
    assert complaints == [], "\n".join(complaints)


def test_install_into_a_destdir(tmp_path):
    root = tmp_path / "robot"
    subprocess.run(["bash", str(DEPLOY / "install.sh"), "--destdir", str(root), "--no-venv"], check=True)
    units = sorted(p.name for p in (root / "etc/systemd/system").iterdir())
    assert units == sorted([f"activevital-{u}.service" for u in UNITS] + ["activevital.target"])
    assert (root / "etc/activevital/activevital.env").read_text() == (
        DEPLOY / "activevital.env.example"
    ).read_text()
    assert sorted(p.name for p in (root / "etc/activevital/zenoh").iterdir()) == [
        "robot-router.json5",
        "robot-service.json5",
    ]
    assert (root / "var/lib/activevital/recordings").is_dir()
    assert (root / "opt/activevital/docs/deploy.md").is_file()
    # An edited environment file survives a second install.
    (root / "etc/activevital/activevital.env").write_text("ACTIVEVITAL_ROBOT_ID=mine\n")
    subprocess.run(["bash", str(DEPLOY / "install.sh"), "--destdir", str(root), "--no-venv"], check=True)
    assert (root / "etc/activevital/activevital.env").read_text() == "ACTIVEVITAL_ROBOT_ID=mine\n"

    second = tmp_path / "second"
    subprocess.run(
        [
            "bash",
            str(DEPLOY / "install.sh"),
            "--destdir",
            str(second),
            "--no-venv",
            "--role",
            "second-computer",
        ],
        check=True,
    )
    assert sorted(p.name for p in (second / "etc/systemd/system").iterdir()) == [
        "activevital-second-computer.target",
        "activevital-vision.service",
    ]
    assert (second / "etc/activevital/activevital.env").read_text() == (
        DEPLOY / "second-computer.env.example"
    ).read_text()


def test_compose_file_matches_the_compose_specification():
    jsonschema = pytest.importorskip("jsonschema")
    yaml = pytest.importorskip("yaml")
    schema = json.loads((DEPLOY / "schema" / "compose-spec.json").read_text())
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    # The schema names draft 2019-09 by a URI jsonschema does not know; say so explicitly.
    validator = jsonschema.Draft201909Validator(schema)
    validator.validate(compose)
    services = compose["services"]
    assert {"router", *SERVICES, "vision-second-computer"} == set(services)
    for name, service in services.items():
        assert service["restart"] == "on-failure" and service["stop_signal"] == "SIGTERM", name
        assert service["network_mode"] == "host", name
    # The schema is live: a misspelt key is refused.
    compose["services"]["router"]["restrat"] = "always"
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(compose)


@pytest.mark.parametrize("name", ["robot-router", "robot-service", "second-computer"])
def test_zenoh_configuration_loads(name):
    zenoh = pytest.importorskip("zenoh")
    config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / f"{name}.json5"))
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    if name == "robot-router":
        acl = json.loads(config.get_json("access_control"))
        assert acl["enabled"] and acl["default_permission"] == "deny"
        puts = {}
        for rule in acl["rules"]:
            if "put" in rule["messages"] and rule["flows"] == ["ingress"]:
                puts[rule["id"]] = rule["key_exprs"]
        # Over TLS only the controller's rule admits arm/command, only the vitals rule vitals/**.
        assert [r for r, keys in puts.items() if any("arm/command" in k for k in keys)] == [
            "controller-publishes"
        ]
        assert [r for r, keys in puts.items() if any("vitals/" in k for k in keys)] == ["vitals-publishes"]
        assert json.loads(config.get_json("transport/link/tls/enable_mtls")) is True
    if name == "second-computer":
        tls = json.loads(config.get_json("transport/link/tls"))
        assert tls["enable_mtls"] and tls["connect_certificate"].endswith("vision.pem")


def _openssl(*args: str) -> str:
    return subprocess.run(["openssl", *args], check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_gen_certs_makes_certificates_the_ca_verifies(tmp_path):
    out = tmp_path / "certs"
    subprocess.run(
        ["bash", str(REPO / "scripts" / "gen-certs.sh"), "-o", str(out), "-a", "10.213.0.1", "-a", "robot.local",
         "vision", "viewer"],
        check=True, capture_output=True,
    )  # fmt: skip
    ca = str(out / "ca.pem")
    for name, purpose, usage in (
        ("router", "sslserver", "TLS Web Server Authentication"),
        ("vision", "sslclient", "TLS Web Client Authentication"),
        ("viewer", "sslclient", "TLS Web Client Authentication"),
    ):
        cert = str(out / f"{name}.pem")
        assert _openssl("verify", "-CAfile", ca, "-purpose", purpose, cert).strip().endswith(": OK")
        text = _openssl("x509", "-in", cert, "-noout", "-text")
        assert "Version: 3 (0x2)" in text
        assert usage in text
        assert f"CN = {name}" in _openssl("x509", "-in", cert, "-noout", "-subject")
        assert oct((out / f"{name}-key.pem").stat().st_mode & 0o777) == "0o600"
    router = _openssl("x509", "-in", str(out / "router.pem"), "-noout", "-ext", "subjectAltName")
    assert (
        "IP Address:10.213.0.1" in router and "DNS:robot.local" in router and "IP Address:127.0.0.1" in router
    )
    assert "DNS:vision" in _openssl(
        "x509", "-in", str(out / "vision.pem"), "-noout", "-ext", "subjectAltName"
    )
    # A second run keeps the CA, so identities can be added later.
    before = (out / "ca.pem").read_bytes()
    subprocess.run(["bash", str(REPO / "scripts" / "gen-certs.sh"), "-o", str(out), "controller"], check=True,
                   capture_output=True)  # fmt: skip
    assert (out / "ca.pem").read_bytes() == before
    assert _openssl("verify", "-CAfile", ca, str(out / "controller.pem")).strip().endswith(": OK")
    # A certificate from another CA does not verify.
    other = tmp_path / "other"
    subprocess.run(["bash", str(REPO / "scripts" / "gen-certs.sh"), "-o", str(other), "vision"], check=True,
                   capture_output=True)  # fmt: skip
    refused = subprocess.run(
        ["openssl", "verify", "-CAfile", ca, str(other / "vision.pem")], capture_output=True
    )
    assert refused.returncode != 0


@pytest.mark.parametrize("example", ["activevital.env.example", "second-computer.env.example"])
def test_environment_examples_load_in_a_shell_and_their_arguments_parse(example: str) -> None:
    """deploy.md loads the file into a shell (`set -a; . FILE; set +a`) for the one-shot commands, and
    each unit expands its ACTIVEVITAL_ARGS_<SERVICE> into words: both must work as written."""
    import sys

    path = DEPLOY / example
    shell = subprocess.run(
        ["sh", "-c", f'set -a; . "{path}"; set +a; env'], capture_output=True, text=True, check=True
    )
    assert shell.stderr == "", shell.stderr  # an unquoted value with spaces runs its second word
    loaded = dict(line.split("=", 1) for line in shell.stdout.splitlines() if line.startswith("ACTIVEVITAL_"))
    commands = {"RECORDER": "record", "RADAR_INGEST": "radar-ingest"}
    args = {k[len("ACTIVEVITAL_ARGS_") :]: v for k, v in loaded.items() if k.startswith("ACTIVEVITAL_ARGS_")}
    assert args, "no ACTIVEVITAL_ARGS_ in the example"
    for service, value in args.items():
        command = commands.get(service, service.lower())
        extra = ["-o", "/tmp/x.mcap"] if command == "record" else []
        # the words as systemd and sh split an unquoted $VAR; --help after them ends the parse there
        out = subprocess.run(
            [sys.executable, "-m", "activevital.cli", command, *extra, *value.split(), "--help"],
            capture_output=True,
            text=True,
            env={k: v for k, v in os.environ.items() if not k.startswith("ACTIVEVITAL_")},
        )
        assert out.returncode == 0, f"{example}: ACTIVEVITAL_ARGS_{service}={value!r}: {out.stderr}"
