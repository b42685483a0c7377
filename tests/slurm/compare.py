"""Compares two batch summary.json files field by field (exactly: the merge of shards
must give the unsharded summary bit for bit); prints every difference, exits 1 on any."""

import json
import sys


def walk(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'second' if k in b else 'first'}")
            else:
                walk(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} items against {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out)
    elif a != b:
        out.append(f"{path}: {a!r} against {b!r}")
    return out


def count(v):
    if isinstance(v, dict):
        return sum(count(x) for x in v.values())
    if isinstance(v, list):
        return sum(count(x) for x in v)
    return 1


merged, whole = (json.load(open(p)) for p in sys.argv[1:3])
diffs = walk(merged, whole, "summary", [])
for d in diffs:
    print(d)
runs = sum(g["runs"] for g in whole["groups"])
print(f"{count(whole)} fields over {len(whole['groups'])} groups and {runs} runs: "
      f"{'identical' if not diffs else f'{len(diffs)} differ'}")
sys.exit(1 if diffs else 0)
