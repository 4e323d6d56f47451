#!/usr/bin/env python3
"""Derive ovexp's vocabulary and per-room object statistics from HM3DSem v0.2 reference files.

Inputs (never committed, read from ../shared/reference/hm3dsem/):
  hm3dsem_category_mappings.tsv        raw_category -> category -> mpcat40 (habitat-sim, PR #2004)
  stats/HM3D_CountsOfObjectTypes.csv   instances per raw name over 216 HM3DSem v0.2 scenes
  stats/Per_Scene_Region_Votes.csv     room-type proposal per (scene, region)
  stats/Per_Scene_Region_Neighborhoods.csv  object instances (raw name_id) per (scene, region)

Outputs (committed, aggregated figures only):
  datasets/vocab/hm3dsem-ovexp92.json  92 training categories + `other`, raw names per category,
                                       structural raw names, goal splits (objectnav6, unseen)
  datasets/vocab/room_object_stats.tsv per room type and category: regions, presence rate, mean count

Usage: python3 scripts/derive_vocab.py [REFERENCE_DIR]
"""
import collections, csv, hashlib, json, os, sys

ref = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "../../shared/reference/hm3dsem")
out_dir = os.path.join(os.path.dirname(__file__), "../datasets/vocab")

def norm(s):
    return " ".join(s.strip().lower().split())

def sha(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()

# 1. raw -> (category, mpcat40)
mapping = {}
with open(os.path.join(ref, "hm3dsem_category_mappings.tsv")) as f:
    next(f)
    for line in f:
        parts = line.rstrip("\n").split("\t")
        if len(parts) != 3:
            continue
        mapping[norm(parts[0])] = (norm(parts[1]), parts[2].strip())

# 2. raw-name instance counts
raw_counts = collections.Counter()
with open(os.path.join(ref, "stats/HM3D_CountsOfObjectTypes.csv")) as f:
    next(f)
    for line in f:
        line = line.rstrip("\n")
        if ";" not in line:
            continue
        name, n = line.rsplit(";", 1)
        raw_counts[norm(name)] += int(n)

STRUCTURAL_MPCAT = {"wall", "floor", "ceiling", "door", "window", "stairs", "beam", "column", "railing", "unlabeled", "void"}
# The six ObjectNav goals group raw names by mpcat40 (HM3D ObjectNav convention), minus look-alikes
# that ObjectNav never uses as goals.
GOALS = {
    "chair": ("chair", {"stack of chairs", "stacked chair", "chair /w clutter", "beanbag", "highchair"}),
    "sofa": ("sofa", set()),
    "bed": ("bed", {"cat bed", "dog bed", "cradle", "hammock", "massage bed", "bed sheet", "headboard", "bedpost", "bed base"}),
    "toilet": ("toilet", {"cat litter box", "cat toilet", "chamber pot", "bidet"}),
    "plant": ("plant", {"grass"}),
    "tv_monitor": ("tv_monitor", {"bulletin board", "whiteboard"}),
}

def is_surface(cat):
    """room surfaces (shower wall, bathroom floor...) are geometry even when mpcat40 files them elsewhere."""
    return cat.split(" ")[-1] in ("wall", "floor", "ceiling", "glass") and cat != "glass"


def group_of(raw):
    """vocabulary group name for a raw name, or None if structural/unknown."""
    if raw not in mapping:
        return None
    cat, mp = mapping[raw]
    if mp in STRUCTURAL_MPCAT or cat in ("unknown", "") or is_surface(cat):
        return None
    for goal, (mpc, excluded) in GOALS.items():
        if mp == mpc and cat not in excluded:
            return goal
    return cat

structural = sorted(r for r, (c, mp) in mapping.items() if mp in STRUCTURAL_MPCAT or c == "unknown" or is_surface(c))
group_mpcat = collections.defaultdict(collections.Counter)

group_raw = collections.defaultdict(collections.Counter)
for raw in mapping:
    g = group_of(raw)
    if g is not None:
        group_raw[g][raw] += raw_counts.get(raw, 0)
        group_mpcat[g][mapping[raw][1]] += raw_counts.get(raw, 0) + 1
group_total = {g: sum(c.values()) for g, c in group_raw.items()}
ranked = sorted(group_total, key=lambda g: (-group_total[g], g))
others = [g for g in ranked if g not in GOALS]
N_TRAIN = 92
train = list(GOALS) + others[: N_TRAIN - len(GOALS)]
# `unseen`: the next most frequent groups, never in the training vocabulary (they are `other` in maps).
unseen = [g for g in others[N_TRAIN - len(GOALS):] if group_total[g] >= 20][:40]

def entry(g):
    raws = sorted(((r, n) for r, n in group_raw[g].items()), key=lambda x: (-x[1], x[0]))
    mp = g if g in GOALS else group_mpcat[g].most_common(1)[0][0]
    return {"name": g, "mpcat40": mp, "instances": group_total[g], "raw_names": [[r, n] for r, n in raws]}

vocab = {
    "name": "hm3dsem-ovexp92",
    "description": "92 HM3DSem object categories (the paper's vocabulary size, Sec. 3.1) plus `other`; "
                   "raw names grouped by habitat-sim's hm3dsem_category_mappings.tsv; ObjectNav goals grouped by mpcat40.",
    "provenance": {
        "generator": "scripts/derive_vocab.py",
        "inputs": {
            "hm3dsem_category_mappings.tsv": sha(os.path.join(ref, "hm3dsem_category_mappings.tsv")),
            "HM3D_CountsOfObjectTypes.csv": sha(os.path.join(ref, "stats/HM3D_CountsOfObjectTypes.csv")),
        },
        "rule": "training = 6 ObjectNav goals + the 86 most frequent non-structural categories by instance count; "
                "unseen = the following categories with >= 20 instances (at most 40)",
    },
    "other": "other",
    "categories": [entry(g) for g in train],
    "unseen_categories": [entry(g) for g in unseen],
    "structural_raw_names": structural,
    "splits": {"objectnav6": list(GOALS), "unseen": unseen},
}
with open(os.path.join(out_dir, "hm3dsem-ovexp92.json"), "w") as f:
    json.dump(vocab, f, indent=1, sort_keys=False)
    f.write("\n")

# 3. per-room-type statistics
votes = {}
with open(os.path.join(ref, "stats/Per_Scene_Region_Votes.csv")) as f:
    for row in csv.DictReader(f):
        votes[(row["Scene Name"], row["Region #"])] = row["Room Proposal"].strip().lower()
ROOM = {"bathroom": "bathroom", "bedroom": "bedroom", "dining room": "dining_room", "garage": "garage",
        "hall/stairwell": "hallway", "kitchen": "kitchen", "laundry room": "laundry", "living room": "living_room",
        "office": "office", "rec room": "rec_room"}
known = set(train) | set(unseen)
regions = collections.Counter()
present = collections.defaultdict(collections.Counter)
counts = collections.defaultdict(collections.Counter)
with open(os.path.join(ref, "stats/Per_Scene_Region_Neighborhoods.csv")) as f:
    for row in csv.DictReader(f):
        room = ROOM.get(votes.get((row["Scene Name"], row["Region #"]), ""))
        if room is None:
            continue
        regions[room] += 1
        here = collections.Counter()
        for inst in row["Object Instances in Region"].split(":"):
            if "_" not in inst:
                continue
            g = group_of(norm(inst.rsplit("_", 1)[0]))
            if g in known:
                here[g] += 1
        for g, n in here.items():
            present[room][g] += 1
            counts[room][g] += n
with open(os.path.join(out_dir, "room_object_stats.tsv"), "w") as f:
    f.write("# Per room type: fraction of HM3DSem v0.2 regions containing the category and mean instances when present.\n")
    f.write("# Derived by scripts/derive_vocab.py from Per_Scene_Region_Votes.csv (room proposal) and\n")
    f.write("# Per_Scene_Region_Neighborhoods.csv (instances per region); Unknown-room regions skipped; p >= 0.02 kept.\n")
    f.write("room_type\tcategory\tregions\tregions_with\tp_present\tmean_count\n")
    for room in sorted(regions):
        for g, k in sorted(present[room].items(), key=lambda x: (-x[1], x[0])):
            p = k / regions[room]
            if p < 0.02:
                continue
            f.write(f"{room}\t{g}\t{regions[room]}\t{k}\t{p:.4f}\t{counts[room][g] / k:.3f}\n")
print("train", len(train), "unseen", len(unseen), "rooms", dict(regions))
