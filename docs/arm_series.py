"""The VTU series of `prestretch arm run --vtu DIR`, as the scripts in docs/ read it (Debian
python3-vtk9): DIR/arm.pvd lists arm_NNNN.vtu by time, 0 the reference pose and k the end of load
step LS-k. Errors end the script with a message that names the tool and the file.
"""
import os
import sys
import xml.etree.ElementTree as ET

import vtk


def read_vtu(path, tool):
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(path)
    reader.Update()
    grid = reader.GetOutput()
    if grid.GetNumberOfCells() == 0:
        sys.exit(f"{tool}: {path}: no cells")
    return grid


def step_file(vtu_dir, step, tool):
    """Path of the series file at time `step` (0: reference pose, k: end of LS-k)."""
    pvd = os.path.join(vtu_dir, "arm.pvd")
    if not os.path.exists(pvd):
        sys.exit(f"{tool}: {pvd} does not exist")
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError as error:
        sys.exit(f"{tool}: {pvd}: {error}")
    files = {float(d.get("timestep")): d.get("file") for d in root.iter("DataSet")}
    if float(step) not in files:
        sys.exit(f"{tool}: {pvd} has no time {step} (has {sorted(files)})")
    return os.path.join(vtu_dir, files[float(step)])
