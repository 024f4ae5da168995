"""Read a run's last VTU file (one process) and a run's last PVTU index (several processes, one
piece each) with VTK's own readers and check that they hold the same solution: the same cells (as
a set of centroids), and at each cell the same cell data and the same point data at its corners, to
a tolerance relative to each field's largest value. Exit status 0 if they agree.
Usage: compare_vtu.py SERIAL.vtu PARALLEL.pvtu TOLERANCE"""
import sys

import vtk


def read(path):
    reader = vtk.vtkXMLPUnstructuredGridReader() if path.endswith(".pvtu") else vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(path)
    reader.Update()
    return reader.GetOutput()


def by_cell(grid):
    """Per cell: its centroid (the key), its cell data, and the point data at its corners sorted by
    corner position (so that the corner order and the node numbering do not matter)."""
    cells = {}
    for c in range(grid.GetNumberOfCells()):
        cell = grid.GetCell(c)
        ids = [cell.GetPointId(k) for k in range(cell.GetNumberOfPoints())]
        ids.sort(key=lambda i: grid.GetPoint(i))
        corners = [grid.GetPoint(i) for i in ids]
        key = tuple(round(sum(x[k] for x in corners) / len(corners), 9) for k in range(3))
        data = {}
        for i in range(grid.GetCellData().GetNumberOfArrays()):
            a = grid.GetCellData().GetArray(i)
            data["cell " + a.GetName()] = list(a.GetTuple(c))
        for i in range(grid.GetPointData().GetNumberOfArrays()):
            a = grid.GetPointData().GetArray(i)
            data["point " + a.GetName()] = [v for p in ids for v in a.GetTuple(p)]
        cells[key] = data
    return cells


def main():
    one, many, tol = by_cell(read(sys.argv[1])), by_cell(read(sys.argv[2])), float(sys.argv[3])
    if set(one) != set(many) or len(one) == 0:
        print(f"{len(many)} cells against {len(one)}, {len(set(one) ^ set(many))} not in both")
        return 1
    names = next(iter(one.values())).keys()
    worst = 0.0
    for name in names:
        scale = max(max(abs(v) for d in one.values() for v in d[name]), 1e-300)
        diff = max(abs(a - b) for k in one for a, b in zip(one[k][name], many[k][name]))
        worst = max(worst, diff / scale)
        if diff > tol * scale:
            print(f"{name}: largest difference {diff:.3g} of {scale:.3g}")
            return 1
    print(f"{len(one)} cells, {len(names)} fields, largest difference relative to the field's largest value {worst:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
