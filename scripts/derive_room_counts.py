"""Derives datasets/vocab/hm3dsem_room_counts.tsv: how many rooms of each type an HM3DSem scene
has. The source is ../shared/reference/hm3dsem/stats/Per_Scene_Region_Votes.csv (HM3DSem v0.2 region
votes, one row per region). That file is not committed; this script and its small aggregated output
are. Each region counts for its "Room Proposal". A tie of k types counts 1/k for each of them.
"Unknown room" regions are left out, because procedural houses have none. Per scene, each type's
count is rounded to an integer, and the output gives per type the mean count per scene and the
fraction of scenes with 0, 1, 2, 3 and 4+ such rooms.

With `--mixes` it writes instead datasets/vocab/hm3dsem_room_mixes.tsv, the joint distribution the
house generator draws a house's rooms from: every distinct per-scene vector of rounded counts (one
column per type) with the number of scenes that have it. No scene names or geometry are kept.

    python3 scripts/derive_room_counts.py [CSV] > datasets/vocab/hm3dsem_room_counts.tsv
    python3 scripts/derive_room_counts.py --mixes [CSV] > datasets/vocab/hm3dsem_room_mixes.tsv
"""
import collections
import csv
import sys

# HM3DSem region type -> the synth room type (src/synth ROOM_TYPES)
TYPES = {
    "Bathroom": "bathroom",
    "Bedroom": "bedroom",
    "Dining room": "dining_room",
    "Garage": "garage",
    "Hall/stairwell": "hallway",
    "Kitchen": "kitchen",
    "Laundry room": "laundry",
    "Living room": "living_room",
    "Office": "office",
    "Rec room": "rec_room",
}


def main():
    args = [a for a in sys.argv[1:] if a != "--mixes"]
    mixes = "--mixes" in sys.argv[1:]
    path = args[0] if args else "../shared/reference/hm3dsem/stats/Per_Scene_Region_Votes.csv"
    rows = list(csv.reader(open(path, newline="")))
    counts = collections.defaultdict(lambda: collections.defaultdict(float))
    for r in rows[1:]:
        scene, proposal = r[0], r[-1].strip()
        names = proposal[len("Tie: "):].split(" & ") if proposal.startswith("Tie: ") else [proposal]
        names = [n for n in names if n in TYPES]
        counts[scene]  # every scene counts, even one with only unknown rooms
        for n in names:
            counts[scene][TYPES[n]] += 1.0 / len(names)
    scenes = sorted(counts)
    if mixes:
        vectors = collections.Counter(tuple(round(counts[s][t]) for t in TYPES.values()) for s in scenes)
        print(f"# Room mixes of HM3DSem scenes, from {path.split('/')[-1]} ({len(scenes)} scenes; ties split,")
        print("# 'Unknown room' left out, per-scene counts rounded). Regenerate: python3 scripts/derive_room_counts.py --mixes")
        print("\t".join(list(TYPES.values()) + ["scenes"]))
        for v, n in sorted(vectors.items()):
            print("\t".join(str(c) for c in v) + f"\t{n}")
        return
    print(f"# Rooms per HM3DSem scene by type, from {path.split('/')[-1]} ({len(scenes)} scenes; ties split,")
    print("# 'Unknown room' left out, per-scene counts rounded). Regenerate: python3 scripts/derive_room_counts.py")
    print("room_type\tmean_per_scene\tp0\tp1\tp2\tp3\tp4plus")
    for t in TYPES.values():
        per_scene = [round(counts[s][t]) for s in scenes]
        hist = [sum(1 for c in per_scene if (c == k if k < 4 else c >= 4)) / len(scenes) for k in range(5)]
        mean = sum(counts[s][t] for s in scenes) / len(scenes)
        print(t + "\t" + f"{mean:.3f}" + "".join(f"\t{p:.3f}" for p in hist))


if __name__ == "__main__":
    main()
