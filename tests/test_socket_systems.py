"""Systems over a socket (``system.kind: socket``, docs/socket-systems.md): the protocol against
the reference server (the same rollouts as the simulation), the rig's delay, real-time pacing,
one-line errors for every way a connection fails, resuming after one, and learning through it."""

from __future__ import annotations

import json
import socket
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import load_task
from pilco_cli.store import RunDirectory
from pilco_cli.systems import RemoteSystem, get_system, simulate, step, system_of
from pilco_cli.systems.serve import SimulatedRig, rig_factory, serve_tcp

ROOT = Path(__file__).resolve().parent.parent
HARDWARE = ROOT / "tasks" / "cartpole-hardware.yaml"
SOCKET_TASK = ROOT / "tasks" / "cartpole-hardware-socket.yaml"


def write_task(path: Path, source: Path, change: Callable[[dict], None]) -> Path:
    data = yaml.safe_load(source.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data))
    return path


def quiet_rig_task(tmp_path: Path) -> Path:
    """The hardware cart-pole without sensor noise, for exact comparisons."""
    return write_task(
        tmp_path / "rig.yaml", HARDWARE, lambda d: d.update(measurement_noise=[0.0] * 4)
    )


def served(task: Path, delay: float = 0.0, port: int = 0) -> tuple[str, threading.Thread]:
    """The reference server of ``task`` on a local port (0: a free one), in a daemon thread."""
    ready: list[tuple[str, int]] = []
    new_rig = rig_factory(load_task(task), delay=delay, realtime=False, seed=0)
    thread = threading.Thread(
        target=serve_tcp,
        args=(new_rig, "127.0.0.1", port, lambda host, bound: ready.append((host, bound))),
        daemon=True,
    )
    thread.start()
    for _ in range(500):
        if ready:
            break
        time.sleep(0.01)
    host, port = ready[0]
    return f"{host}:{port}", thread


def random_rollouts(system, params, count: int = 3, steps: int = 20):
    rng = np.random.default_rng(5)
    actions = np.random.default_rng(7).uniform(-10, 10, size=(steps, 1))
    x0 = rng.multivariate_normal(np.zeros(4), 0.01 * np.eye(4), count)
    return simulate(
        system,
        params,
        x0,
        lambda observed, t: np.repeat(actions[t][None], observed.shape[0], axis=0),
        steps,
        0.1,
        "zero_order",
        0.0,
        np.random.default_rng(0),
    )


@pytest.mark.parametrize("channel", ["tcp", "stdio"])
def test_rollouts_through_the_server_are_the_simulations(tmp_path: Path, channel: str) -> None:
    rig = quiet_rig_task(tmp_path)
    task = load_task(rig)
    simulated = get_system("cartpole")
    params = task.system_params(simulated.params_type)
    if channel == "tcp":
        address, _ = served(rig)
        host, port = address.split(":")
        remote = RemoteSystem(simulated, address=(host, int(port)), timeout=5.0)
    else:
        command = (sys.executable, "-m", "pilco_cli.cli", "serve-system", str(rig), "--stdio")
        remote = RemoteSystem(simulated, command=(*command, "--delay", "0"), timeout=30.0)
    expected = random_rollouts(simulated, params)
    got = random_rollouts(remote, params)
    np.testing.assert_allclose(got.states, expected.states, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got.actions, expected.actions)


def test_the_rig_applies_each_action_late_and_clips_it() -> None:
    system = get_system("cartpole")
    params = system.default_params()
    rig = SimulatedRig(
        system,
        params,
        dt=0.1,
        noise_std=np.zeros(4),
        u_max=np.array([10.0]),
        start_mean=np.zeros(4),
        start_cov=np.eye(4),
        delay=0.02,
        seed=0,
    )
    start = [0.0, 0.1, 0.2, 0.3]
    assert rig.answer({"op": "reset", "state": start})["state"] == start
    first = rig.answer({"op": "act", "action": [4.0]})["state"]
    second = rig.answer({"op": "act", "action": [25.0]})["state"]  # clipped to 10 N
    x = step(system, params, np.array(start), np.zeros(1), 0.02)
    x = step(system, params, x, np.array([4.0]), 0.08)
    np.testing.assert_allclose(first, x, atol=1e-14)
    x = step(system, params, step(system, params, x, np.array([4.0]), 0.02), np.array([10.0]), 0.08)
    np.testing.assert_allclose(second, x, atol=1e-14)
    assert "error" in rig.answer({"op": "act", "action": [1.0, 2.0]})
    assert rig.answer({"op": "close"}) == {"closed": True}
    assert "error" in rig.answer({"op": "act", "action": [1.0]})  # act before reset


# --- A misbehaving system: one line each -------------------------------------------------------


def fake_server(script: Callable[[socket.socket, object], None]) -> tuple[str, int]:
    """A TCP server on a free port that runs ``script(connection, reader)`` for each client,
    until its port is closed (:func:`close_fake`)."""
    server = socket.create_server(("127.0.0.1", 0))
    FAKES[server.getsockname()[1]] = server

    def accept() -> None:
        while True:
            try:
                connection, _ = server.accept()
            except OSError:
                return
            with connection, connection.makefile("rb") as reader:
                try:
                    script(connection, reader)
                except OSError:
                    pass

    threading.Thread(target=accept, daemon=True).start()
    return server.getsockname()[:2]


FAKES: dict[int, socket.socket] = {}


def close_fake(port: int) -> None:
    server = FAKES.pop(port)
    server.shutdown(socket.SHUT_RDWR)  # wakes the thread blocked in accept (Linux)
    server.close()
    time.sleep(0.1)


def reply(connection: socket.socket, message: object) -> None:
    connection.sendall((json.dumps(message) + "\n").encode())


def answers(*replies: object, then: Callable[[socket.socket], None] | None = None):
    """A script: answer the first messages with ``replies`` (bytes are sent as they are)."""

    def script(connection: socket.socket, reader) -> None:
        for message in replies:
            if not reader.readline():
                return
            if isinstance(message, bytes):
                connection.sendall(message)
            else:
                reply(connection, message)
        if then is not None:
            reader.readline()
            then(connection)

    return script


RESET = {"state": [0.0, 0.0, 0.0, 0.0], "dt": 0.1}
FAILURES = [
    ("silent", answers(RESET, then=lambda c: time.sleep(3)), "did not answer 'act' within 0.5 s"),
    ("drops", answers(RESET, then=lambda c: c.shutdown(socket.SHUT_RDWR)),
     "dropped the connection during 'act'"),
    ("not-json", answers(b"hello\n"),
     "sent a malformed reply to 'reset': 'hello' (expected one JSON object)"),
    ("short-state", answers({"state": [0.0, 0.0]}), "expected 'state' a list of 4 finite numbers"),
    ("nan-state", answers(b'{"state": [0, 0, 0, NaN]}\n'), "a list of 4 finite numbers"),
    ("refuses", answers({"error": "emergency stop pressed"}),
     "refused 'reset': emergency stop pressed"),
    ("other-dt", answers({"state": [0.0] * 4, "dt": 0.02}), "runs at dt = 0.02 s, the task at"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("script", "message"), [f[1:] for f in FAILURES], ids=[f[0] for f in FAILURES]
)
def test_a_failing_system_is_one_clear_error(script, message: str) -> None:
    host, port = fake_server(script)
    remote = RemoteSystem(get_system("cartpole"), address=(host, port), timeout=0.5)
    params = remote.params_type()
    with pytest.raises(PilcoUserError) as raised:
        random_rollouts(remote, params, count=1, steps=3)
    assert message in raised.value.one_line()
    assert raised.value.one_line().startswith(f"system: the system at {host}:{port} ")


def test_no_server_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]  # free once closed
    path = write_task(
        tmp_path / "task.yaml",
        SOCKET_TASK,
        lambda d: d["system"].update(address=f"127.0.0.1:{port}"),
    )
    assert main(["train", str(path), "--run-dir", str(tmp_path / "run")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"cannot connect to the system at 127.0.0.1:{port}" in err[0]


def test_realtime_paces_each_interval() -> None:
    def script(connection: socket.socket, reader) -> None:
        reader.readline()
        reply(connection, {"state": [0.0] * 4, "dt": 0.05, "realtime": True})
        while reader.readline():
            reply(connection, {"state": [0.0] * 4})

    host, port = fake_server(script)
    session = RemoteSystem(get_system("cartpole"), address=(host, port)).open(None, 0.05)
    started = time.monotonic()
    session.reset(np.zeros(4), 0)
    for _ in range(6):
        session.act(np.zeros(1))
    elapsed = time.monotonic() - started
    session.close()
    assert elapsed >= 6 * 0.05 - 1e-3


# --- Learning through the socket ----------------------------------------------------------------


def cheap_socket_task(tmp_path: Path, address: str) -> Path:
    """Balancing the hardware cart-pole from upright through the server: learnable in a few
    trials with a linear policy from three random rollouts (with the task's seeds 0-5, five of
    six runs balance every test rollout; from one random rollout, none of four did)."""

    def change(d: dict) -> None:
        d["system"]["address"] = address
        d["initial_state"] = {
            "mean": [0.0, 0.0, 0.0, 3.141592653589793],
            "covariance": {"diagonal": [1e-4, 1e-4, 1e-4, 1e-4]},
        }
        d["horizon"] = {"initial": 1.5, "max": 1.5}
        d["random_rollouts"] = {"count": 3, "duration": 1.5}
        d["policy"] = {"kind": "linear"}
        d["policy_searches"] = 3
        d["optimizer"] = {"policy_iterations": 30, "gp_iterations": 50}
        d["evaluation"].update(rollouts=30, duration=1.5)

    return write_task(tmp_path / "balance.yaml", SOCKET_TASK, change)


def test_learns_through_the_socket_and_resumes_after_a_dropped_connection(
    tmp_path: Path, capsys
) -> None:
    host, port = fake_server(answers(RESET, *[{"state": [0.0] * 4}] * 5))  # then it hangs up
    task = cheap_socket_task(tmp_path, f"{host}:{port}")
    data = yaml.safe_load(task.read_text())
    data["system"]["timeout"] = 0.5
    task.write_text(yaml.safe_dump(data))
    run_dir = tmp_path / "run"
    assert main(["train", str(task), "--run-dir", str(run_dir)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "dropped the connection during 'act'" in err[0], err
    assert RunDirectory.open(run_dir).rollouts() == []  # nothing of the unfinished rollout

    # The rig is back on its port: resume.
    close_fake(port)
    served(HARDWARE, delay=0.01, port=port)
    code = main(["train", "--resume", str(run_dir)])
    assert code == 0, capsys.readouterr().err
    assert main(["evaluate", str(run_dir)]) == 0
    capsys.readouterr()
    run = RunDirectory.open(run_dir)
    assert len(run.rollouts()) == 6  # 3 random + 3 trials
    evaluation = run.evaluation()
    assert evaluation.states.shape == (30, 16, 4)
    context_task = load_task(task)
    assert isinstance(system_of(context_task.system), RemoteSystem)
    final_distance = np.hypot(
        evaluation.states[:, -1, 0] + 0.125 * np.sin(evaluation.states[:, -1, 3]),
        0.125 + 0.125 * np.cos(evaluation.states[:, -1, 3]),
    )
    assert np.mean(final_distance < 0.02) >= 0.8  # balanced at the end


def test_the_rig_seeds_its_noise_from_each_reset() -> None:
    def noisy_rig() -> SimulatedRig:
        system = get_system("cartpole")
        return SimulatedRig(
            system,
            system.default_params(),
            dt=0.1,
            noise_std=np.full(4, 0.1),
            u_max=np.array([10.0]),
            start_mean=np.zeros(4),
            start_cov=np.eye(4),
            seed=3,
        )

    def measured(rig: SimulatedRig, seed: int) -> list[float]:
        return rig.answer({"op": "reset", "state": [0.0] * 4, "seed": seed})["state"]

    rig = noisy_rig()
    first, second = measured(rig, 1), measured(rig, 2)
    assert first != second  # every rollout has noise of its own
    assert measured(noisy_rig(), 2) == second  # and the same rollout the same noise


def test_a_late_step_is_not_made_up_for() -> None:
    from pilco_cli.systems.external import Pace

    pace = Pace(0.05)
    pace.start()
    time.sleep(0.12)  # the first step comes more than two intervals late
    pace.wait()
    started = time.monotonic()
    pace.wait()  # the next one still waits a full interval
    assert time.monotonic() - started >= 0.05 - 1e-3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["system"].update(address="127.0.0.1:70000"), "has no port 1 to 65535"),
        (lambda d: d["system"].update(timeout=1e300), "system.timeout"),
        (lambda d: d["control"].update(hold="first_order"), "holds each action itself"),
    ],
    ids=["port", "timeout", "hold"],
)
def test_bad_socket_tasks_are_one_line(tmp_path: Path, capsys, change, message: str) -> None:
    path = write_task(tmp_path / "task.yaml", SOCKET_TASK, change)
    assert main(["validate", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and message in err[0], err


def test_serve_system_refuses_what_it_cannot_simulate(capsys) -> None:
    for task in (SOCKET_TASK, ROOT / "tasks" / "gym-pendulum.yaml"):
        assert main(["serve-system", str(task), "--stdio"]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and "is not one the tool simulates" in err[0], err


def test_a_sweep_refuses_one_rig_for_several_runs(tmp_path: Path, capsys) -> None:
    out = tmp_path / "sweep"
    assert main(["sweep", str(SOCKET_TASK), "--seeds", "0-1", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "serves one connection at a time" in err[0], err
    assert not out.exists()


def test_serve_system_listens_answers_and_stops_on_sigterm() -> None:
    import signal
    import subprocess

    command = [sys.executable, "-m", "pilco_cli.cli", "serve-system", str(HARDWARE), "--port", "0"]
    server = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = server.stdout.readline()
        assert line.startswith("listening on 127.0.0.1:"), line
        port = int(line.rsplit(":", 1)[1])
        remote = RemoteSystem(get_system("cartpole"), address=("127.0.0.1", port), timeout=10.0)
        rollouts = random_rollouts(remote, load_task(HARDWARE).system_params(remote.params_type))
        assert rollouts.length.tolist() == [20, 20, 20]
    finally:
        server.send_signal(signal.SIGTERM)
        code = server.wait(timeout=20)
    assert code == 0 and "stopped" in server.stderr.read()


def test_the_served_rig_delays_by_the_tasks_control_delay_unless_told() -> None:
    task = load_task(HARDWARE)
    assert task.control.delay == 0.01
    assert rig_factory(task, delay=None, realtime=False, seed=0)().delay == 0.01
    assert rig_factory(task, delay=0.0, realtime=False, seed=0)().delay == 0.0
