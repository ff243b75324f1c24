"""``imud run`` refuses what it cannot do in one line with the right exit code,
and CURVE keeps clients without the right keys out of a protected daemon."""

from __future__ import annotations

import logging
import os
import socket
import time

import pytest

from imud.client import Control, Subscriber
from imud.errors import ImudError
from imud.security import create_keys

from helpers import DaemonProc, run_cli
from imud.harness import free_port

DEV = [{"name": "imu0", "kind": "fake", "rate_hz": 100.0}]


def one_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.startswith("imud run:")]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return str(p)


def test_invalid_config_names_the_key_and_exits_2(tmp_path):
    r = run_cli(["run", "-c", write(tmp_path, "devices: [{name: imu0, kind: fake, rate_hz: fast}]\n")])
    assert r.returncode == 2
    assert "devices[0].rate_hz" in one_line(r.stderr)


def test_network_control_socket_without_curve_is_refused(tmp_path):
    port = free_port()
    r = run_cli(["run", "-c", write(tmp_path, f"daemon: {{ctl_endpoint: 'tcp://0.0.0.0:{port}'}}\n"
                                       "devices: [{name: imu0, kind: fake}]\n")])
    assert r.returncode == 2
    line = one_line(r.stderr)
    assert "daemon.ctl_endpoint" in line and "CURVE" in line and "imud keys" in line


def test_bad_device_name_is_a_config_error(tmp_path):
    r = run_cli(["run", "-c", write(tmp_path, "devices: [{name: 'a/b', kind: fake}]\n")])
    assert r.returncode == 2 and "devices[0].name" in one_line(r.stderr)


def test_absent_device_is_one_line_and_exit_1(tmp_path):
    r = run_cli(["run", "-c", write(tmp_path, "devices: [{name: imu0, kind: fake}]\n")],
                {"IMUD_TESTDEV": '{"imu0": {"fail_open": true}}'})
    assert r.returncode == 1
    assert "check the cable" in one_line(r.stderr)


def test_pub_port_in_use_is_one_line_and_exit_1(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = run_cli(["run", "-c", write(tmp_path, f"daemon: {{pub_endpoint: 'tcp://127.0.0.1:{port}', "
                                        f"ctl_endpoint: 'tcp://127.0.0.1:{free_port()}'}}\n"
                                        "devices: [{name: imu0, kind: fake}]\n")], {"IMUD_TESTDEV": "{}"})
    assert r.returncode == 1
    assert "daemon.pub_endpoint" in one_line(r.stderr)


def test_keys_command(tmp_path):
    r = run_cli(["keys", str(tmp_path / "k")])
    assert r.returncode == 0 and "server.key_secret" in r.stdout
    assert (tmp_path / "k/authorized/client.key").is_file()


@pytest.fixture(scope="module")
def curve_daemon(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("curve")
    good = create_keys(tmp / "keys")
    create_keys(tmp / "other")  # a valid key pair the daemon never authorized
    d = DaemonProc(tmp, DEV, {"curve_server_key": str(good["server_secret"]),
                              "curve_authorized_dir": str(good["authorized"]),
                              "curve_data": True}, script={"imu0": {}})
    try:
        d.wait_ready(curve=tmp / "keys")
        yield d, tmp
    finally:
        d.stop()


def test_curve_client_with_the_right_keys_is_served(curve_daemon):
    d, tmp = curve_daemon
    assert Control(d.ctl, curve=tmp / "keys").call("ping")["pong"]
    with Subscriber(d.pub, curve=tmp / "keys") as sub:
        assert sub.recv(3000) is not None


def _mixed_keys(tmp, name: str, server: str, client: str):
    """A client keys directory with the server key of ``server`` and the client pair of ``client``."""
    import shutil

    d = tmp / name
    d.mkdir(exist_ok=True)
    shutil.copy(tmp / server / "server.key", d / "server.key")
    shutil.copy(tmp / client / "client.key_secret", d / "client.key_secret")
    return d


def _other_keys(tmp):
    """The right server key, but a client key pair that is not authorized."""
    return _mixed_keys(tmp, "intruder", "keys", "other")


@pytest.mark.parametrize("who", ["no keys", "unauthorized keys"])
def test_curve_client_without_the_right_keys_gets_nothing(curve_daemon, who):
    d, tmp = curve_daemon
    keys = None if who == "no keys" else _other_keys(tmp)
    with pytest.raises(ImudError, match="no answer"):
        Control(d.ctl, curve=keys, timeout_ms=1000).call("status")
    with Subscriber(d.pub, curve=keys) as sub:
        assert sub.recv(1500) is None
    assert Control(d.ctl, curve=tmp / "keys").call("ping")["pong"]  # still serving the others


def test_unwritable_record_path_at_start_is_one_line_and_exit_1(tmp_path):
    text = (f"daemon: {{record_path: /proc/no/such/dir/rec.imud, "
            f"pub_endpoint: 'tcp://127.0.0.1:{free_port()}', ctl_endpoint: 'tcp://127.0.0.1:{free_port()}'}}\n"
            "devices: [{name: imu0, kind: fake}]\n")
    r = run_cli(["run", "-c", write(tmp_path, text)], {"IMUD_TESTDEV": "{}"})
    assert r.returncode == 1, r.stderr
    assert "rec.imud" in one_line(r.stderr)


def test_ctrl_c_stops_cleanly(tmp_path):
    import signal

    d = DaemonProc(tmp_path, DEV, script={"imu0": {}})
    d.wait_ready()
    took = d.stop(signal.SIGINT)
    assert d.proc.returncode == 0 and took < 1.0, d.stderr()
    assert "Traceback" not in d.stderr()


def _cpus_of_every_thread(pid: int) -> set[frozenset]:
    return {frozenset(os.sched_getaffinity(int(t))) for t in os.listdir(f"/proc/{pid}/task")}


@pytest.mark.parametrize("cpu", ["default", None])
def test_daemon_threads_share_one_cpu_unless_told_not_to(tmp_path, cpu):
    mine = frozenset(os.sched_getaffinity(0))
    d = DaemonProc(tmp_path, DEV, {} if cpu == "default" else {"cpu": cpu}, script={"imu0": {}})
    try:
        d.wait_ready()
        # drivers, consumer, control, ZeroMQ I/O: all of them, including those started late
        expect = frozenset({max(mine)}) if cpu == "default" else mine
        assert _cpus_of_every_thread(d.proc.pid) == {expect}
    finally:
        d.stop()


def test_a_cpu_the_daemon_may_not_use_is_a_config_error(tmp_path):
    r = run_cli(["run", "-c", write(tmp_path, f"daemon: {{cpu: 4095, ctl_endpoint: "
                                    f"'tcp://127.0.0.1:{free_port()}'}}\n")])
    assert r.returncode == 2
    assert "daemon.cpu" in one_line(r.stderr)


def test_a_cpu_the_sandbox_forbids_is_a_warning_not_a_failure(monkeypatch, caplog):
    from imud.daemon.threads import pin_to_cpu

    def refused(pid, cpus):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setaffinity", refused)   # a seccomp filter without it
    with caplog.at_level(logging.WARNING, "imud.daemon"):
        assert pin_to_cpu(-1) is None
    assert "Operation not permitted" in caplog.text


def _wrong_server_keys(tmp):
    """An authorized client key pair, but the public key of another server."""
    return _mixed_keys(tmp, "wrongserver", "other", "keys")


@pytest.mark.parametrize("who,reason", [
    ("no keys", "--curve DIR"),
    ("unauthorized keys", "refused this client's CURVE key"),
    ("wrong server key", "server key is not this daemon's"),
])
def test_a_refused_client_is_told_why_and_the_daemon_logs_it(curve_daemon, who, reason):
    """Wrong or missing keys looked exactly like 'no daemon' (issue 13): the client says which,
    pipe fails at once when retrying cannot help, and the daemon logs the refused key."""
    d, tmp = curve_daemon
    keys = {"no keys": None, "unauthorized keys": _other_keys(tmp),
            "wrong server key": _wrong_server_keys(tmp)}[who]
    with pytest.raises(ImudError, match="no answer") as exc:
        Control(d.ctl, curve=keys, timeout_ms=3000).call("status")
    assert reason in str(exc.value)
    timeout = 30 if who == "unauthorized keys" else 1.5
    argv = ["pipe", d.pub, "-n", "1", "--timeout", str(timeout)] + (["--curve", str(keys)] if keys else [])
    t0 = time.monotonic()
    r = run_cli(argv)
    assert r.returncode == 1 and reason in r.stderr and r.stderr.count("\n") == 1, r.stderr
    if who == "unauthorized keys":          # refused for good: pipe need not wait for its timeout
        assert time.monotonic() - t0 < timeout
    if who == "unauthorized keys":
        deadline = time.monotonic() + 5
        while "refused a client from 127.0.0.1" not in d.stderr() and time.monotonic() < deadline:
            time.sleep(0.1)
        log = d.stderr()
        assert "refused a client from 127.0.0.1: its CURVE public key" in log
        client_key = (tmp / "other" / "client.key").read_text()
        assert any(line.split("key ")[1].split(" ")[0] in client_key
                   for line in log.splitlines() if "refused a client" in line)


def test_clients_say_there_is_no_daemon_and_pipe_does_not_hang(capsys):
    """imud pipe with no daemon hung for ever, printing nothing (issue 13)."""
    from imud.cli import main

    port = free_port()
    t0 = time.monotonic()
    assert main(["pipe", f"tcp://127.0.0.1:{port}", "-n", "1"]) == 1      # the default timeout
    assert 4.9 < time.monotonic() - t0 < 20
    err = capsys.readouterr().err
    assert f"no daemon at tcp://127.0.0.1:{port}: nothing listens there (connection refused)" in err
    assert main(["pipe", "tcp://no-such-host.invalid:5555", "-n", "1", "--timeout", "1"]) == 1
    assert "host name does not resolve" in capsys.readouterr().err
    assert main(["monitor", f"tcp://127.0.0.1:{port}", "--frames", "3", "--interval", "0.3"]) == 0
    heads = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("imud monitor")]
    assert len(heads) == 3 and "nothing listens there (connection refused)" in heads[-1]
    with pytest.raises(ImudError, match="nothing listens there"):
        Control(f"tcp://127.0.0.1:{port}", timeout_ms=500).call("ping")
