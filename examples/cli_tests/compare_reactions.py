"""Compare two reaction.csv files (DESIGN.md 10.3) row by row: the same steps, displacements and
node, FE and EFG counts, the reactions within a relative tolerance. Exit status 0 if they agree.
Usage: compare_reactions.py REFERENCE OTHER TOLERANCE"""
import csv
import sys


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main():
    ref, other, tol = rows(sys.argv[1]), rows(sys.argv[2]), float(sys.argv[3])
    if len(ref) != len(other):
        print(f"{len(other)} rows against {len(ref)}")
        return 1
    worst = 0.0
    for a, b in zip(ref, other):
        for key in ("step", "nodes", "fe_elements", "efg_cells"):
            if a[key] != b[key]:
                print(f"step {a['step']}: {key} {b[key]} against {a[key]}")
                return 1
        if abs(float(a["displacement"]) - float(b["displacement"])) > 1e-14:
            print(f"step {a['step']}: displacement {b['displacement']} against {a['displacement']}")
            return 1
        ra, rb = float(a["reaction"]), float(b["reaction"])
        worst = max(worst, abs(ra - rb) / max(abs(ra), 1e-300))
    print(f"{len(ref)} steps, largest relative difference of the reactions {worst:.3g}")
    return 0 if worst <= tol else 1


if __name__ == "__main__":
    sys.exit(main())
