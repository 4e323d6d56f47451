#!/usr/bin/env python3
"""How much a room's type tells about the rooms its doors lead to, in procedural houses.

Reads every `<id>.layout.json` under DIR (a dataset's `houses/` folder or `ovexp-data synth`
output) and, over door-connected room pairs (each door counted both ways), prints:
  - the entropy of a neighbour's type, H(B), and given the room's own type, H(B | A), and their
    difference, the mutual information I(A; B), in bits;
  - how often naming the neighbour's most common type is right (the majority rule), against the
    best rule that knows the room's own type (the most common neighbour type of that type).
The second pair is what a perfect "from the room I am in, guess the room next door" predictor
scores; compare `val_room_accuracy` / `val_room_majority` of a run with `model.room_head`.

usage: python3 scripts/room_adjacency.py DIR [DIR ...]
"""
import collections
import json
import math
import pathlib
import sys


def pairs(root):
    for path in sorted(pathlib.Path(root).rglob("*.layout.json")):
        layout = json.loads(path.read_text())
        types = {r["region"]: r["room_type"] for r in layout["rooms"]}
        for door in layout["doors"]:
            a, b = door["rooms"]
            if a in types and b in types:
                yield types[a], types[b]
                yield types[b], types[a]


def entropy(counts):
    n = sum(counts.values())
    return -sum(c / n * math.log2(c / n) for c in counts.values() if c)


def main(dirs):
    joint = collections.Counter(p for d in dirs for p in pairs(d))
    if not joint:
        sys.exit(f"no *.layout.json with doors under {' '.join(dirs)}")
    n = sum(joint.values())
    neighbour = collections.Counter()
    by_own = collections.defaultdict(collections.Counter)
    for (a, b), c in joint.items():
        neighbour[b] += c
        by_own[a][b] += c
    h_b = entropy(neighbour)
    h_b_given_a = sum(sum(cs.values()) / n * entropy(cs) for cs in by_own.values())
    majority = max(neighbour.values()) / n
    best = sum(max(cs.values()) for cs in by_own.values()) / n
    print(f"door-connected pairs (both ways): {n} over {len(neighbour)} room types")
    print(f"H(neighbour) {h_b:.3f} bits, H(neighbour | own type) {h_b_given_a:.3f} bits, I {h_b - h_b_given_a:.3f} bits")
    print(f"naming the neighbour: majority rule {majority:.3f} ({neighbour.most_common(1)[0][0]}), knowing the own type {best:.3f}")
    for a, cs in sorted(by_own.items()):
        top = ", ".join(f"{b} {c / sum(cs.values()):.2f}" for b, c in cs.most_common(3))
        print(f"  {a:12s} ({sum(cs.values()):5d}) -> {top}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
