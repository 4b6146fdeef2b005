"""Write a cheap variant of a shipped task, for checks that a change of code leaves runs as they
were (`benchmarks/results/refactor-identity.md`): a horizon of 8-12 steps, 8 basis functions, one
random rollout of 10 steps, 2 policy searches with few iterations, 30 short test rollouts; with
``sparse``, 3 searches and a FITC model from 15 points with 12 inducing inputs.

    python benchmarks/cheap_task.py tasks/cartpole.yaml /tmp/cheap.yaml [sparse]
"""

import argparse

import yaml

from pilco_cli.spec.task_files import task_file_data

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("source", help="the task file to make cheap")
parser.add_argument("out", help="where to write the cheap task")
parser.add_argument("variant", nargs="?", choices=["sparse"], help="3 searches and a FITC model")
args = parser.parse_args()
source, out, sparse = args.source, args.out, args.variant == "sparse"
data = task_file_data(source)  # a task that extends another is read with its bases
dt = float(data["dt"])
data["name"] = data["name"] + "-cheap"
data["horizon"] = {**data["horizon"], "initial": round(8 * dt, 6), "max": round(12 * dt, 6)}
policy = data.get("policy", {})
data["policy"] = {
    "kind": "rbf",
    "basis_functions": 8,
    **{k: v for k, v in policy.items() if k not in ("kind", "basis_functions")},
}
data["random_rollouts"] = {"count": 1, "duration": round(10 * dt, 6)}
data["policy_searches"] = 3 if sparse else 2
optimizer = data.get("optimizer", {})
optimizer.update(gp_iterations=30, policy_iterations=6, policy_restarts=1)
optimizer.pop("restart_patience", None)
data["optimizer"] = optimizer
model = data.get("model", {})
model["sparse"] = (
    {"inducing_points": 12, "threshold": 15}
    if sparse
    else {"inducing_points": 300, "threshold": 400}
)
data["model"] = model
data["evaluation"] = {**data["evaluation"], "rollouts": 30, "duration": round(12 * dt, 6)}
open(out, "w").write(yaml.safe_dump(data, sort_keys=False))
