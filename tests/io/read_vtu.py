"""Read a ParaView collection (.pvd) and its .vtu files with VTK and print what VTK sees.

Used by tests/io/test_vtu.cpp as a reader independent of meld: the .pvd is parsed with the
standard library's XML parser, each dataset with VTK's vtkXMLUnstructuredGridReader. One record a
line, fields separated by spaces, numbers in repr() so that they read back exactly:

    dataset <timestep> <file>
    size <number of points> <number of cells>
    point <x> <y> <z>                      (one line per point)
    cell <vtk type> <point id> ...         (one line per cell)
    pointdata <name> <components> <values, tuple after tuple>
    celldata <name> <components> <values, tuple after tuple>

Exit status 0 on success, 3 when this interpreter has no VTK (the test then skips this reader),
1 when a file does not parse or VTK reports an error.
"""

import os
import sys
import xml.etree.ElementTree as ElementTree

NO_VTK = 3

try:
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader
except ImportError:
    try:
        from vtk import vtkXMLUnstructuredGridReader
    except ImportError:
        sys.exit(NO_VTK)


def print_arrays(tag, data):
    for a in range(data.GetNumberOfArrays()):
        array = data.GetArray(a)
        comps = array.GetNumberOfComponents()
        values = [array.GetComponent(t, c) for t in range(array.GetNumberOfTuples()) for c in range(comps)]
        print(tag, array.GetName(), comps, *map(repr, values))


def read_dataset(path):
    errors = []
    reader = vtkXMLUnstructuredGridReader()
    # VTK reports a bad file through error events, not exceptions: collect them (an observed error is
    # not printed, so stderr stays quiet too).
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(path)
    reader.Update()
    if errors or reader.GetErrorCode() != 0:
        sys.exit(f"VTK could not read {path}")
    grid = reader.GetOutput()
    print("size", grid.GetNumberOfPoints(), grid.GetNumberOfCells())
    for i in range(grid.GetNumberOfPoints()):
        print("point", *map(repr, grid.GetPoint(i)))
    for e in range(grid.GetNumberOfCells()):
        ids = grid.GetCell(e).GetPointIds()
        print("cell", grid.GetCellType(e), *[ids.GetId(k) for k in range(ids.GetNumberOfIds())])
    print_arrays("pointdata", grid.GetPointData())
    print_arrays("celldata", grid.GetCellData())


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: read_vtu.py <file.pvd>")
    pvd = sys.argv[1]
    root = ElementTree.parse(pvd).getroot()
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        sys.exit(f"{pvd}: not a VTK collection")
    for dataset in root.iter("DataSet"):
        print("dataset", repr(float(dataset.get("timestep"))), dataset.get("file"))
        read_dataset(os.path.join(os.path.dirname(pvd), dataset.get("file")))


if __name__ == "__main__":
    main()
