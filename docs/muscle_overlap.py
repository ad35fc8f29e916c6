#!/usr/bin/python3
"""Count nodes of one muscle that lie inside another muscle's tets (Debian python3-vtk9).

Each muscle of the arm is a connected component of the tet mesh. For every VTU file given (the
model's arm_muscles.vtu from `prestretch arm mesh`, or the load-step states arm_NNNN.vtu from
`prestretch arm run --vtu`), every node is tested against the cells of every other component with
a vtkCellLocator. Prints, per file, the number of components and a map
(body of the node, body it lies in) -> count; an empty map means no muscle has passed into
another.

Usage:
  /usr/bin/python3 docs/muscle_overlap.py arm_model/arm_muscles.vtu arm_vtu/arm_0004.vtu
"""
import sys
from collections import Counter

import vtk
from vtk.util.numpy_support import vtk_to_numpy


def overlaps(path):
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(path)
    reader.Update()
    if reader.GetOutput().GetNumberOfCells() == 0:
        sys.exit(f"muscle_overlap: {path}: no cells")
    bodies = vtk.vtkConnectivityFilter()
    bodies.SetInputData(reader.GetOutput())
    bodies.SetExtractionModeToAllRegions()
    bodies.ColorRegionsOn()
    bodies.Update()
    grid = bodies.GetOutput()
    body_of_cell = vtk_to_numpy(grid.GetCellData().GetArray("RegionId"))
    body_of_point = vtk_to_numpy(grid.GetPointData().GetArray("RegionId"))
    points = vtk_to_numpy(grid.GetPoints().GetData())
    count = Counter()
    n = int(body_of_cell.max()) + 1
    for body in range(n):
        one = vtk.vtkThreshold()
        one.SetInputData(grid)
        one.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_CELLS, "RegionId")
        one.SetLowerThreshold(body - 0.5)
        one.SetUpperThreshold(body + 0.5)
        one.Update()
        locator = vtk.vtkCellLocator()
        locator.SetDataSet(one.GetOutput())
        locator.BuildLocator()
        for a, p in enumerate(points):
            if body_of_point[a] != body and locator.FindCell(p) >= 0:
                count[(int(body_of_point[a]), body)] += 1
    return n, dict(count)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for path in sys.argv[1:]:
        n, count = overlaps(path)
        print(f"{path}: {n} bodies; nodes of body i inside body j: {count}")
