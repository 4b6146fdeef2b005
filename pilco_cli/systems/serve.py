"""The reference server: a simulated system behind the socket protocol (``pilco serve-system``).

:class:`SimulatedRig` plays a hardware rig for the protocol of :mod:`pilco_cli.systems.remote`:
the task's simulated system (its kind and parameters), measured with the task's measurement
noise (the sensors), its actions clipped to ``control.u_max`` (the motor's limit) and applied
``delay`` seconds late (the amplifier and motor): over each interval the previous action acts
for the first ``delay`` seconds, the new one for the rest. In real time it also takes dt of wall
time per interval, as a rig does. Its draws (the sensor noise, a start from p(x_0)) come from the
server's seed and, where a ``reset`` carries one, the rollout's seed, so that every rollout of a
run has noise of its own and a run is repeatable.

:func:`serve_stream` serves one session on a pair of byte streams (stdin and stdout);
:func:`serve_tcp` serves sessions on a TCP port, one connection at a time (a rig has one
operator), each from a fresh rig state, until it is stopped.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from typing import Any, BinaryIO

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.systems import system_of
from pilco_cli.systems.base import System
from pilco_cli.systems.external import ExternalSystem, Pace, finite_numbers
from pilco_cli.systems.integrate import delayed_step


class SimulatedRig:
    """The simulated ``system`` with ``params`` as a rig; see the module docstring."""

    def __init__(
        self,
        system: System,
        params: Any,
        *,
        dt: float,
        noise_std: np.ndarray,
        u_max: np.ndarray,
        start_mean: np.ndarray,
        start_cov: np.ndarray,
        delay: float = 0.0,
        realtime: bool = False,
        seed: int = 0,
    ) -> None:
        if not 0.0 <= delay < dt:
            raise ValueError(f"the delay {delay} s must lie in [0, dt = {dt} s)")
        self.system, self.params, self.dt, self.delay = system, params, dt, delay
        self.noise_std, self.u_max = np.asarray(noise_std), np.asarray(u_max)
        self.start_mean, self.start_cov = np.asarray(start_mean), np.asarray(start_cov)
        self.realtime, self.seed = realtime, seed
        self.rng = np.random.default_rng(seed)
        self.state: np.ndarray | None = None
        self.previous = np.zeros(self.u_max.shape)
        self._pace = Pace(dt)

    def answer(self, message: Any) -> dict[str, Any]:
        """The reply to one message of the protocol."""
        if not isinstance(message, dict) or message.get("op") not in ("reset", "act", "close"):
            return {"error": "expected an object with op 'reset', 'act' or 'close'"}
        if message["op"] == "close":
            self.state = None
            return {"closed": True}
        if message["op"] == "reset":
            seed = message.get("seed")
            if isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0:
                self.rng = np.random.default_rng([self.seed, seed])
            return self._reset(message.get("state"))
        return self._act(message.get("action"))

    def _reset(self, requested: Any) -> dict[str, Any]:
        dim = self.start_mean.size
        if requested is None:
            self.state = self.rng.multivariate_normal(self.start_mean, self.start_cov)
        elif finite_numbers(requested, dim):
            self.state = np.asarray(requested, dtype=np.float64)
        else:
            return {"error": f"reset's state must be null or a list of {dim} numbers"}
        self.previous = np.zeros(self.u_max.shape)
        self._pace.start()
        return {"state": self._measured(), "dt": self.dt, "realtime": self.realtime}

    def _act(self, action: Any) -> dict[str, Any]:
        if self.state is None:
            return {"error": "act before reset"}
        if not finite_numbers(action, self.u_max.size):
            return {"error": f"act's action must be a list of {self.u_max.size} numbers"}
        u = np.clip(np.asarray(action, dtype=np.float64), -self.u_max, self.u_max)
        self.state = delayed_step(
            self.system, self.params, self.state, self.previous, u, self.dt, self.delay
        )
        self.previous = u
        if self.realtime:
            self._pace.wait()
        return {"state": self._measured()}

    def _measured(self) -> list[float]:
        noise = self.noise_std * self.rng.standard_normal(self.state.shape)
        return [float(v) for v in self.state + noise]


def serve_stream(rig: SimulatedRig, reader: BinaryIO, writer: BinaryIO) -> None:
    """Answer the lines of ``reader`` on ``writer`` until ``close`` or the end of the stream."""
    for line in reader:
        try:
            message = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            message = None
        reply = rig.answer(message)
        writer.write((json.dumps(reply) + "\n").encode("utf-8"))
        writer.flush()
        if reply.get("closed"):
            return


def serve_tcp(
    new_rig: Callable[[], SimulatedRig],
    host: str,
    port: int,
    on_listening: Callable[[str, int], None],
    idle_timeout: float = 600.0,
) -> None:
    """Serve sessions on ``host:port`` (0: a free port), one connection at a time, each with
    ``new_rig()``; ``on_listening(host, port)`` once the port is open. A client silent for
    ``idle_timeout`` s is dropped, so that one that vanished does not hold the rig. Runs until
    interrupted; a port it cannot open is a :class:`PilcoUserError`."""
    try:
        server = socket.create_server((host, port))
    except OSError as error:
        raise PilcoUserError(
            f"cannot listen on {host}:{port}: {error.strerror or error}",
            fix="choose another --port or --host",
        ) from None
    with server:
        on_listening(*server.getsockname()[:2])
        while True:
            connection, _ = server.accept()
            connection.settimeout(idle_timeout)
            with connection, connection.makefile("rb") as reader:
                with connection.makefile("wb") as writer:
                    try:
                        serve_stream(new_rig(), reader, writer)
                    except OSError:
                        pass  # the client went away or fell silent: wait for the next one


def rig_factory(
    task: Any, *, delay: float | None, realtime: bool, seed: int | None
) -> Callable[[], Any]:
    """A function that makes a fresh :class:`SimulatedRig` of ``task``'s simulated system
    (its parameters, dt, measurement noise as sensor noise, ``control.u_max`` as the motor's
    limit, ``delay`` (default: the task's ``control.delay``) as its actuation delay, p(x_0) for
    a reset without a state). Its draws come from ``seed`` (default: the task's) and the seed of
    each ``reset``."""
    delay = task.control.delay if delay is None else delay
    if not 0.0 <= delay < task.dt:
        raise PilcoUserError(
            f"--delay {delay:g} s is not in [0, dt) = [0, {task.dt:g}) s", fix="use a shorter delay"
        )
    system = system_of(task.system, task.control.hold)  # the rig delays actions itself
    if isinstance(system, ExternalSystem):
        raise PilcoUserError(
            f"the task's system ({task.system.kind}) is not one the tool simulates",
            "system.kind",
            "serve a task whose system the tool simulates (a shipped kind or a plug-in)",
        )
    if system.discrete and delay > 0:
        raise PilcoUserError(
            f"the {system.kind} steps discretely, so its actions cannot act late",
            fix="use --delay 0",
        )
    params = task.system_params(system.params_type)

    def new_rig() -> SimulatedRig:
        return SimulatedRig(
            system,
            params,
            dt=task.dt,
            noise_std=np.asarray(task.measurement_noise, dtype=np.float64),
            u_max=np.asarray(task.control.u_max, dtype=np.float64),
            start_mean=np.asarray(task.initial_state.mean, dtype=np.float64),
            start_cov=task.initial_state.covariance_matrix(),
            delay=delay,
            realtime=realtime,
            seed=task.seed if seed is None else seed,
        )

    return new_rig


def serve(
    task: Any,
    *,
    host: str,
    port: int,
    stdio: bool,
    delay: float | None,
    realtime: bool,
    seed: int | None,
) -> None:
    """``pilco serve-system``: serve the rig of ``task`` on stdin and stdout (one session), or
    on ``host:port``, printing ``listening on HOST:PORT``, until Ctrl-C or SIGTERM."""
    import signal
    import sys

    new_rig = rig_factory(task, delay=delay, realtime=realtime, seed=seed)
    if stdio:
        protocol = sys.stdout.buffer
        sys.stdout = sys.stderr  # what a plug-in prints must not corrupt the protocol
        serve_stream(new_rig(), sys.stdin.buffer, protocol)
        return

    def listening(address: str, bound: int) -> None:
        print(f"listening on {address}:{bound}", flush=True)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    try:
        serve_tcp(new_rig, host, port, listening)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
