"""The configuration failures of the issue-18 campaign: every one a single ConfigError
line naming the file, within a second; no built-in devices (tools/fuzz_config.py fuzzes
the same surface at large)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from conftest import REPO, imud

from imud.config import assignments, load_config
from imud.daemon import Daemon
from imud.errors import ConfigError

DEV = "devices: [{kind: fake}]\n"
LAUGHS = ("a: &a [x, x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
          "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
          "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]\n")


@pytest.mark.parametrize("body, says", [
    (b"devices: [{kind: fake, name: \xe9}]\n", "not UTF-8 text"),
    ("devices: [{kind: fake}]\n".encode("utf-16"), "not UTF-8 text"),
    (bytes(range(256)) * 4, "not UTF-8 text"),
    (b"devices: [{kind: fake}]\n\x00", "NUL"),
    (b"preset: [default]\n" + DEV.encode(), "preset: unknown preset ['default']"),
    (b"devices: [{kind: {a: 1}}]\n", "devices[0].kind: unknown device kind {'a': 1}"),
    (b"core: [1, 2]\n" + DEV.encode(), "core: expected a mapping"),
    (b"core: text\n" + DEV.encode(), "core: expected a mapping"),
    (b"core: 3\n" + DEV.encode(), "core: expected a mapping"),
    (b"devices: " + b"[" * 5000 + b"]" * 5000 + b"\n", "not valid YAML"),
    (b"devices: " + b"[" * 40 + b"]" * 40 + b"\n", "nested deeper than 32"),
    (b"devices: [{kind: fake, seed: 1" + b"0" * 400 + b"}]\n", "devices[0].seed: expected a number of magnitude"),
    (b"core: {n: 1" + b"0" * 400 + b"}\n" + DEV.encode(), "core.n: expected a number of magnitude"),
    (b"core: {n: 1" + b"0" * 5000 + b"}\n" + DEV.encode(), "not a usable YAML value"),
    (b"daemon: {sndhwm: 2147483648}\n" + DEV.encode(), "daemon.sndhwm: expected a number <= 1000000"),
    (b"devices: [{kind: fake, ring_capacity: 1000000000000}]\n", "devices[0].ring_capacity"),
    (b"daemon: {ctl_endpoint: 'tcp://[127.0.0.1]:5556'}\n" + DEV.encode(), "is not an IPv6 address"),
    (b"daemon: {pub_endpoint: 'tcp://*:99999'}\n" + DEV.encode(), "port '99999'"),
    ((LAUGHS + "devices: [{kind: fake, rate_hz: *f}]\n").encode(), "anchors and aliases are not allowed"),
    ((LAUGHS + "devices: *f\n").encode(), "anchors and aliases are not allowed"),
    ((LAUGHS + "devices: [{kind: fake, name: *f}]\n").encode(), "anchors and aliases are not allowed"),
    ((LAUGHS + "devices: [{kind: fake, acc_bias: *f}]\n").encode(), "anchors and aliases are not allowed"),
    ((LAUGHS + "daemon: {pub_endpoint: *f}\n" + DEV).encode(), "anchors and aliases are not allowed"),
    (b"devices: [{kind: fake, base: {<<: {rate_hz: 100}}}]\n", "merge keys"),
    (b"", "empty: no configuration"),
    (b"# only a comment\n", "empty: no configuration"),
    (b"---\n", "empty: no configuration"),
    (b"devices: [{kind: phidgets}]\ndevices: [{kind: fake}]\n", "duplicate key 'devices' (first on line 1)"),
    (b"devices: [{kind: fake, name: \"imu0\\n\"}]\n", "devices[0].name: expected a string without control"),
    (b"devices: [{kind: fake, name: a/b}]\n", "devices[0].name: 'a/b' must be"),
    (b"devices: [{kind: fake, name: " + b"a" * 40 + b"}]\n", "devices[0].name"),
    (b"devices: [{name: imu0}]\n", "devices[0].kind: no kind"),
    (b"daemon: {log_level: debug}\n", "devices: none configured"),
    (b"devices: [{kind: fake, name: " + b"x" * 5000 + b"}]\n", "devices[0].name"),
    (b"# " + b"x" * (2 << 20) + b"\n", "larger than 1048576 bytes"),
])
def test_bad_file_is_one_line_naming_the_file(tmp_path, body, says):
    p = tmp_path / "bad.yaml"
    p.write_bytes(body)
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as exc:
        Daemon(load_config(p)).check_config()
    msg = str(exc.value)
    assert says in msg and msg.startswith(str(p))
    assert "\n" not in msg and len(msg) < 400
    assert time.monotonic() - t0 < 2.0


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "/dev/null", "directory"])
def test_special_files_are_refused_at_once(tmp_path, kind):
    path = {"fifo": tmp_path / "fifo.yaml", "/dev/zero": Path("/dev/zero"),
            "/dev/null": Path("/dev/null"), "directory": tmp_path}[kind]
    if kind == "fifo":
        os.mkfifo(path)          # opening one for reading used to block for ever
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(path)
    assert time.monotonic() - t0 < 1.0


def test_run_without_a_configuration_names_the_fake_one():
    r = imud("run", timeout=120)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "-c CONFIG" in r.stderr and "config/imud.yaml" in r.stderr


def test_the_shipped_default_names_its_fake_device():
    cfg = load_config(REPO / "config" / "imud.yaml")
    assert [(d.name, d.kind) for d in cfg.devices] == [("imu0", "fake")]


def test_command_line_assignments_are_yaml_values_and_bad_ones_are_named():
    """``--set KEY=VALUE`` of the tools (soak, rest_agreement, loto's KEY:VALUE): the values
    by the configuration file's strict YAML rules, the keys checked by load_config."""
    assert assignments(["rest_gyr=0.3", "filter= 6d", "rest_velocity=true"], "--set") == \
        {"rest_gyr": 0.3, "filter": "6d", "rest_velocity": True}
    assert assignments(["beta:0.05"], "CHANGE", sep=":") == {"beta": 0.05}
    for item, says in (("beta", "expected KEY=VALUE"), ("=1", "expected KEY=VALUE"),
                       ("beta=[1", "beta: not a value"), ("beta=&a 1", "anchors and aliases")):
        with pytest.raises(ConfigError, match=says):
            assignments([item], "--set")
    with pytest.raises(ConfigError, match="no_such"):
        load_config(None, {"core": assignments(["no_such=1"], "--set")})
