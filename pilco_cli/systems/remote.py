"""A system over a socket or a pipe: the client side of the line-delimited JSON protocol.

The protocol (``docs/socket-systems.md``): every message is one JSON object on one line, UTF-8,
ended by ``\\n``. The tool sends, the system answers each message with one line:

- ``{"op": "reset", "state": [x0...], "seed": 123}``: start a rollout. The state is the start the
  tool drew from p(x_0), which the system sets if it can; the seed (from the run's) may seed the
  system's own randomness for the rollout (a simulator's noise). The reply is
  ``{"state": [...], "dt": 0.1, "realtime": false}``: the measured start state, and optionally the
  system's control interval (it must be the task's ``dt``) and whether the tool must pace the
  interaction in real time.
- ``{"op": "act", "action": [u...]}``: hold the action for one interval. The reply
  ``{"state": [...]}`` is the state measured dt later; ``"done": true`` in it ends the rollout
  there (a safety stop), which then counts as aborted.
- ``{"op": "close"}``: end the session. The reply is ``{"closed": true}``.

A reply ``{"error": "..."}`` says that the system refused a message. A timeout, a closed
connection, a reply that is not such an object and a state of the wrong length are each a
:class:`PilcoUserError` of one line. The learning loop stores nothing of an unfinished rollout,
so the run stays resumable from its last complete trial.

In real time, the tool sends each ``act`` one interval dt after the previous one (after the
``reset`` for the first): the policy's own computing time is part of the interval, as on a rig.
A step that comes late is not made up for by the next (:class:`pilco_cli.systems.external.Pace`).
"""

from __future__ import annotations

import json
import math
import os
import selectors
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.systems.base import System
from pilco_cli.systems.external import DescribedExternalSystem, Pace, finite_numbers

MAX_LINE_BYTES = 1 << 20
CONNECT_FIX = "start the system's server (pilco serve-system TASK.yaml --port PORT) or check "
CONNECT_FIX += "system.address"


class RemoteSystem(DescribedExternalSystem):
    """The system at a TCP ``address`` (``(host, port)``) or behind a ``command``'s stdin and
    stdout (started in ``directory``); its facts are those of ``described``."""

    def __init__(
        self,
        described: System,
        *,
        address: tuple[str, int] | None = None,
        command: tuple[str, ...] | None = None,
        directory: Path | None = None,
        timeout: float = 10.0,
    ) -> None:
        super().__init__(described)
        if (address is None) == (command is None):
            raise ValueError("give exactly one of address and command")
        self.address, self.command, self.directory = address, command, directory
        self.timeout = float(timeout)

    @property
    def name(self) -> str:
        """How messages name the system: its address or its command's program."""
        if self.address is not None:
            return f"the system at {self.address[0]}:{self.address[1]}"
        return f"the system program {self.command[0]!r}"

    def open(self, params: Any, dt: float) -> RemoteSession:
        channel = _Channel.connect(self) if self.address else _Channel.start(self)
        dim, width = self.layout.state_dim, len(self.action_names(params))
        return RemoteSession(channel, self.name, dim, width, dt, self.timeout)


class RemoteSession:
    """One session of the protocol: reset, act, close (see the module docstring)."""

    def __init__(
        self, channel: _Channel, name: str, dim: int, width: int, dt: float, timeout: float
    ) -> None:
        self._channel, self._name = channel, name
        self._dim, self._width, self._dt, self._timeout = dim, width, dt, timeout
        self._realtime = False
        self._pace = Pace(dt)

    def reset(self, start: np.ndarray, seed: int = 0) -> np.ndarray:
        message = {"op": "reset", "state": [float(v) for v in start], "seed": int(seed)}
        reply = self._ask(message, "reset")
        dt = reply.get("dt", self._dt)
        if not isinstance(dt, int | float) or not math.isclose(dt, self._dt, rel_tol=1e-9):
            raise self._error(
                f"runs at dt = {dt!r} s, the task at dt = {self._dt:g} s",
                "set the task's dt to the system's",
            )
        realtime = reply.get("realtime", False)
        if not isinstance(realtime, bool):
            raise self._malformed("reset", reply, "'realtime' true or false")
        self._realtime = realtime
        self._pace.start()
        return self._state(reply, "reset")

    def act(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        if self._realtime:
            self._pace.wait()
        reply = self._ask({"op": "act", "action": [float(v) for v in action]}, "act")
        done = reply.get("done", False)
        if not isinstance(done, bool):
            raise self._malformed("act", reply, "'done' true or false")
        return self._state(reply, "act"), done

    def close(self) -> None:
        try:
            if self._channel.open:
                self._channel.send({"op": "close"})
                self._channel.receive(min(self._timeout, 2.0))
        except (OSError, EOFError, PilcoUserError, ValueError):
            pass  # closing after an error: the session is over either way
        finally:
            self._channel.close()

    def _ask(self, message: dict[str, Any], op: str) -> dict[str, Any]:
        try:
            self._channel.send(message)
            line = self._channel.receive(self._timeout)
        except TimeoutError:
            raise self._error(
                f"did not answer '{op}' within {self._timeout:g} s",
                "check that the system runs, or raise system.timeout",
            ) from None
        except (ConnectionError, BrokenPipeError, EOFError, OSError) as error:
            detail = "closed the connection" if isinstance(error, EOFError) else str(error)
            raise self._error(
                f"dropped the connection during '{op}' ({detail})",
                "restart the system, then pilco train --resume RUN_DIR",
            ) from None
        try:
            reply = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise self._malformed(op, line, "one JSON object") from None
        if not isinstance(reply, dict):
            raise self._malformed(op, line, "one JSON object")
        if "error" in reply:
            raise self._error(f"refused '{op}': {str(reply['error'])[:200]}")
        return reply

    def _state(self, reply: dict[str, Any], op: str) -> np.ndarray:
        state = reply.get("state")
        if not finite_numbers(state, self._dim):
            raise self._malformed(op, reply, f"'state' a list of {self._dim} finite numbers")
        return np.asarray(state, dtype=np.float64)

    def _malformed(self, op: str, reply: Any, expected: str) -> PilcoUserError:
        text = reply if isinstance(reply, str | bytes) else json.dumps(reply)
        text = text.decode("utf-8", "replace") if isinstance(text, bytes) else text
        text = text if len(text) <= 80 else text[:77] + "..."
        return self._error(f"sent a malformed reply to '{op}': {text!r} (expected {expected})")

    def _error(self, what: str, fix: str | None = None) -> PilcoUserError:
        return PilcoUserError(f"{self._name} {what}", "system", fix)


class _Channel:
    """Lines in and out of a TCP connection or a child process's pipes, with timeouts."""

    def __init__(self, read_fd: int, write: Any, closer: Any, child: Any = None) -> None:
        self._read_fd, self._write, self._closer, self._child = read_fd, write, closer, child
        self._buffer = b""
        self.open = True

    @classmethod
    def connect(cls, system: RemoteSystem) -> _Channel:
        host, port = system.address
        try:
            connection = socket.create_connection((host, port), timeout=system.timeout)
        except OSError as error:
            reason = error.strerror or str(error)
            raise PilcoUserError(
                f"cannot connect to {system.name}: {reason}", "system", CONNECT_FIX
            ) from None
        connection.setblocking(True)
        return cls(connection.fileno(), connection.sendall, connection.close)

    @classmethod
    def start(cls, system: RemoteSystem) -> _Channel:
        try:
            child = subprocess.Popen(
                list(system.command),
                cwd=system.directory,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
            )
        except OSError as error:
            raise PilcoUserError(
                f"cannot start {system.name}: {error.strerror or error}",
                "system.command",
                "give a program that exists, with its path",
            ) from None

        def write(data: bytes) -> None:
            child.stdin.write(data)
            child.stdin.flush()

        def close() -> None:
            for stream in (child.stdin, child.stdout):
                try:
                    stream.close()
                except OSError:
                    pass
            try:
                child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()

        return cls(child.stdout.fileno(), write, close, child)

    def send(self, message: dict[str, Any]) -> None:
        self._write((json.dumps(message) + "\n").encode("utf-8"))

    def receive(self, timeout: float) -> bytes:
        """The next line (without its end); TimeoutError after ``timeout`` s, EOFError at the
        end of the stream."""
        deadline = time.monotonic() + timeout
        with selectors.DefaultSelector() as selector:
            selector.register(self._read_fd, selectors.EVENT_READ)
            while b"\n" not in self._buffer:
                if len(self._buffer) > MAX_LINE_BYTES:
                    return self._buffer[:200]  # no line end in sight: malformed
                left = deadline - time.monotonic()
                if left <= 0 or not selector.select(left):
                    raise TimeoutError
                chunk = os.read(self._read_fd, 65536)
                if not chunk:
                    raise EOFError
                self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line

    def close(self) -> None:
        if self.open:
            self.open = False
            self._closer()
