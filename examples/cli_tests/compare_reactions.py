"""Compare two reaction.csv files (DESIGN.md 10.3) row by row: the same steps, displacements and
node, FE and EFG counts, the reactions and the estimated errors within a relative tolerance (an
error left empty, not estimated, in one file must be empty in the other). Exit status 0 if they
agree.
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
    worst = worst_eta = 0.0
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
        ea, eb = a["error_percent"], b["error_percent"]
        if (ea == "") != (eb == ""):
            print(f"step {a['step']}: error_percent '{eb}' against '{ea}'")
            return 1
        if ea != "":
            worst_eta = max(worst_eta, abs(float(ea) - float(eb)) / max(abs(float(ea)), 1e-300))
    print(f"{len(ref)} steps, largest relative difference of the reactions {worst:.3g}, "
          f"of the estimated errors {worst_eta:.3g}")
    return 0 if worst <= tol and worst_eta <= tol else 1


if __name__ == "__main__":
    sys.exit(main())
