"""How far a re-recorded golden file moved: every metric stored in both files
(as the bits of a double) compared, relative difference per value.

    git show HEAD:tests/golden/values.json > /tmp/old.json
    python benches/golden_drift.py /tmp/old.json tests/golden/values.json [--old-key K --new-key K]

``--old-key`` / ``--new-key`` pick a sub-tree of either file (the golden file
keeps one forms' values at its top level and another's under a key), so
values computed in different forms can be compared. Prints the count, the
median and the largest relative difference, and the five largest with their
paths. Traces and tune histories are stored as hashes, so only whether they
changed is counted.
"""

import argparse
import json
import statistics
import struct


def leaves(node, path=""):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, f"{path}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from leaves(v, f"{path}[{i}]")
    else:
        yield path, node


def as_float(v):
    if isinstance(v, str) and len(v) == 16:
        try:
            return struct.unpack("<d", int(v, 16).to_bytes(8, "little"))[0]
        except ValueError:
            return None
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--old-key", default=None)
    ap.add_argument("--new-key", default=None)
    a = ap.parse_args()
    old = json.load(open(a.old))
    new = json.load(open(a.new))
    if a.old_key:
        old = old[a.old_key]
    if a.new_key:
        new = new[a.new_key]
    skip = {"defaults", "modal"}
    old = {k: v for k, v in old.items() if k not in skip}
    new = {k: v for k, v in new.items() if k not in skip}
    new_leaves = dict(leaves(new))
    rel, hashes_changed, hashes = [], 0, 0
    worst = []
    for path, v in leaves(old):
        if path not in new_leaves:
            continue
        w = new_leaves[path]
        x, y = as_float(v), as_float(w)
        is_metric = "/metrics" in path or path.endswith("fitness") or "fitness" in path
        if x is not None and y is not None and is_metric and "/tunes/" not in path:
            if x == y or (x != x and y != y):
                rel.append(0.0)
            else:
                rel.append(abs(x - y) / max(abs(x), 1e-300))
            if rel[-1] > 0:
                worst.append((rel[-1], path))
        else:
            hashes += 1
            hashes_changed += v != w
    worst.sort(reverse=True)
    print(f"{len(rel)} metric values: median {statistics.median(rel):.2e}, largest {max(rel):.2e}")
    print(f"{sum(r == 0 for r in rel)} unchanged to the bit")
    print(f"{hashes_changed} of {hashes} other values (hashes, tunes, counts) changed")
    for r, p in worst[:5]:
        print(f"  {r:.2e}  {p}")


if __name__ == "__main__":
    main()
