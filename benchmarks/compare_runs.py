"""Compare every stored number of two run directories, to show that a change of code left a run
bit for bit as it was: ``python benchmarks/compare_runs.py BASE_RUN NEW_RUN``.

Every HDF5 dataset and attribute is compared by path, exactly (NaN equal to NaN), except what
differs between any two runs or any two layouts: wall times (names containing ``seconds``), the
creation time, the software versions, the layout version and the integrity attributes of layout 2
(``checksum``, ``task_fingerprint``). The evaluation's ``summary_json`` is compared without its
timings. Prints each difference and a count; exit code 1 if there is any.
"""

import json
import sys

import h5py
import numpy as np

SKIP = (
    "seconds",
    "created",
    "software",
    "pilco_version",
    "layout_version",
    "checksum",
    "fingerprint",
)


def flatten(handle):
    items = {}

    def visit(name, obj):
        if any(s in name for s in SKIP):
            return
        for key, value in obj.attrs.items():
            if not any(s in key for s in SKIP):
                items[f"{name}@{key}"] = value
        if isinstance(obj, h5py.Dataset):
            value = obj[()]
            if name.endswith("summary_json"):
                value = json.loads(value)
                value = {k: v for k, v in value.items() if "seconds" not in k}
            items[name] = value

    handle.visititems(visit)
    for key, value in handle.attrs.items():
        if not any(s in key for s in SKIP):
            items[f"@{key}"] = value
    return items


def same(a, b):
    if isinstance(a, dict) or isinstance(b, dict):
        return a == b
    if isinstance(a, (bytes, str)) or isinstance(b, (bytes, str)):
        a = a.decode() if isinstance(a, bytes) else a
        b = b.decode() if isinstance(b, bytes) else b
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


base, new = (flatten(h5py.File(f"{p}/run.h5", "r")) for p in sys.argv[1:3])
problems = 0
for key in sorted(set(base) | set(new)):
    if key not in new:
        print(f"only in base: {key}")
        problems += 1
    elif key not in base:
        print(f"only in new: {key}")
        problems += 1
    elif not same(base[key], new[key]):
        a, b = np.asarray(base[key]), np.asarray(new[key])
        detail = ""
        if a.dtype.kind == "f" and a.shape == b.shape:
            detail = f" max abs diff {np.nanmax(np.abs(a - b)):.3g}"
        print(f"differs: {key}{detail}")
        problems += 1
compared = len(set(base) & set(new))
print(f"{compared} entries compared, {problems} differences")
sys.exit(1 if problems else 0)
