"""Learning the report's hardware cart-pole through the socket protocol, over seeds (issue 35).

    python benchmarks/bench_socket_hardware.py --seeds 0-4

Every run of the sweep talks to its own reference server: the task is
`tasks/cartpole-hardware-socket.yaml` with the TCP address replaced by a `command` that starts
`pilco serve-system tasks/cartpole-hardware.yaml --stdio` (with this Python) for each session,
so that two runs at once never share one rig. The server plays the rig of Table 3.5: the task's
sensor noise, the motor's 10 N limit and a 10 ms actuation delay. The sweep and its report are
`bench_learning.py`'s, under the name `cartpole-hardware-socket`; the report's Table 3.6
(learned after 17.5 s, 7 trials) is in `benchmarks/notes/cartpole-hardware-socket.md`.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TASK = ROOT / "tasks" / "cartpole-hardware-socket.yaml"
RIG = ROOT / "tasks" / "cartpole-hardware.yaml"
VARIANT = HERE / "scratch" / "cartpole-hardware-socket.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--delay", default="0.01", help="the rig's actuation delay (s)")
    parser.add_argument("--keep-runs", action="store_true")
    args = parser.parse_args()
    data = yaml.safe_load(TASK.read_text())
    server = [sys.executable, "-m", "pilco_cli.cli", "serve-system", str(RIG), "--stdio"]
    data["system"].pop("address")
    data["system"]["command"] = [*server, "--delay", args.delay]
    VARIANT.parent.mkdir(parents=True, exist_ok=True)
    VARIANT.write_text(yaml.safe_dump(data, sort_keys=False))
    command = [sys.executable, str(HERE / "bench_learning.py"), str(VARIANT), "--seeds", args.seeds]
    command += ["--name", "cartpole-hardware-socket"]
    command += ["--keep-runs"] if args.keep_runs else []
    sys.exit(subprocess.call(command))


if __name__ == "__main__":
    main()
