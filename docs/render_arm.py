#!/usr/bin/python3
"""Render the elbow model at one load step with VTK (Debian python3-vtk9), lateral view.

Inputs: the model directory written by `prestretch arm mesh --out DIR` (arm_model.json,
arm_bones.vtp) and the VTU series written by `prestretch arm run --vtu DIR` (arm.pvd listing
arm_NNNN.vtu: deformed coordinates, point array "displacement", cell array "region"; the .pvd
time 0 is the reference pose, time k the end of load step LS-k). The forearm bones are turned by the hinge angle
estimated from the forearm node set (rigidly carried by the hinge): for each node the signed
angle between (X - c) and (x - c) about the hinge axis, X = x - u; the median is used.

Muscle tissue is red, muscle-tendon transition zones dark grey, tendons light grey (as the
paper's Fig. 1); bones are ivory, the humerus fixed, ulna and radius on the hinge.

Usage (no display needed with xvfb):
  xvfb-run -a /usr/bin/python3 docs/render_arm.py --model MESHDIR --vtu VTUDIR --step 4 \
      --out docs/images/arm_ls4.png
"""
import argparse
import json
import math
import os
import sys

import vtk
from vtk.util.numpy_support import vtk_to_numpy
import numpy as np

from arm_series import read_vtu, step_file

STEP_NAMES = {0: "reference pose", 1: "LS-1 pre-stretch", 2: "LS-2 elbow moment", 3: "LS-3 gravity",
              4: "LS-4 extensors active", 5: "LS-5 extensors off", 6: "LS-6 flexors active"}


def hinge_angle(grid, model):
    """Hinge rotation (rad) from the reference pose, from the forearm nodes."""
    c = np.array(model["hinge_point"])
    a = np.array(model["hinge_axis"])
    a = a / np.linalg.norm(a)
    x = vtk_to_numpy(grid.GetPoints().GetData())
    disp = grid.GetPointData().GetArray("displacement")
    if disp is None:
        return 0.0
    u = vtk_to_numpy(disp)
    nodes = np.array(model["forearm_nodes"], dtype=int)
    if len(nodes) == 0 or nodes.max() >= len(x):
        sys.exit("render_arm: the forearm node indices do not fit the VTU (model and series differ?)")
    X = x[nodes] - u[nodes]
    def plane(v):
        v = v - c
        return v - np.outer(v @ a, a)
    p, q = plane(X), plane(x[nodes])
    angles = np.arctan2(np.cross(p, q) @ a, np.einsum("ij,ij->i", p, q))
    return float(np.median(angles))


def tissue_array(grid):
    """0 tendon, 1 transition zone, 2 belly from the region index (regions are muscle-major,
    five parts each: tendon_proximal, transition_proximal, belly, transition_distal, tendon_distal)."""
    region = grid.GetCellData().GetArray("region")
    part = vtk_to_numpy(region) % 5
    tissue = np.select([part == 2, (part == 1) | (part == 3)], [2, 1], 0).astype(np.int32)
    arr = vtk.vtkIntArray()
    arr.SetName("tissue")
    for t in tissue:
        arr.InsertNextValue(int(t))
    grid.GetCellData().AddArray(arr)
    grid.GetCellData().SetActiveScalars("tissue")


def bones_actor(path, model, theta, which):
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(path)
    reader.Update()
    thr = vtk.vtkThreshold()
    thr.SetInputConnection(reader.GetOutputPort())
    thr.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_CELLS, "bone")
    thr.SetLowerThreshold(which - 0.5)
    thr.SetUpperThreshold(which + 0.5)
    thr.SetThresholdFunction(vtk.vtkThreshold.THRESHOLD_BETWEEN)
    surf = vtk.vtkDataSetSurfaceFilter()
    surf.SetInputConnection(thr.GetOutputPort())
    out = surf
    if which == 1:
        c = model["hinge_point"]
        a = model["hinge_axis"]
        t = vtk.vtkTransform()
        t.PostMultiply()
        t.Translate(-c[0], -c[1], -c[2])
        t.RotateWXYZ(math.degrees(theta), a[0], a[1], a[2])
        t.Translate(c[0], c[1], c[2])
        tf = vtk.vtkTransformPolyDataFilter()
        tf.SetTransform(t)
        tf.SetInputConnection(surf.GetOutputPort())
        out = tf
    normals = vtk.vtkPolyDataNormals()
    normals.SetInputConnection(out.GetOutputPort())
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputConnection(normals.GetOutputPort())
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetColor(0.93, 0.90, 0.80)
    actor.GetProperty().SetSpecular(0.2)
    return actor


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="directory of `prestretch arm mesh --out`")
    ap.add_argument("--vtu", required=True, help="directory of `prestretch arm run --vtu`")
    ap.add_argument("--step", type=int, required=True, help="series time: 0 reference, k = end of LS-k")
    ap.add_argument("--out", required=True, help="PNG file")
    ap.add_argument("--size", default="1200x1000")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()

    with open(os.path.join(args.model, "arm_model.json")) as f:
        model = json.load(f)
    grid = read_vtu(step_file(args.vtu, args.step, "render_arm"), "render_arm")
    theta = hinge_angle(grid, model)
    elbow = model["theta_ini_deg"] + math.degrees(theta)
    tissue_array(grid)

    lut = vtk.vtkLookupTable()
    lut.SetNumberOfTableValues(3)
    lut.SetTableValue(0, 0.82, 0.82, 0.82, 1.0)   # tendon: light grey
    lut.SetTableValue(1, 0.38, 0.38, 0.40, 1.0)   # transition zone: dark grey
    lut.SetTableValue(2, 0.75, 0.12, 0.12, 1.0)   # muscle tissue: red
    lut.SetTableRange(0, 2)
    lut.Build()
    surface = vtk.vtkDataSetSurfaceFilter()
    surface.SetInputData(grid)
    mapper = vtk.vtkDataSetMapper()
    mapper.SetInputConnection(surface.GetOutputPort())
    mapper.SetLookupTable(lut)
    mapper.SetScalarModeToUseCellData()
    mapper.SetScalarRange(0, 2)
    muscles = vtk.vtkActor()
    muscles.SetMapper(mapper)
    muscles.GetProperty().EdgeVisibilityOn()
    muscles.GetProperty().SetEdgeColor(0.25, 0.05, 0.05)
    muscles.GetProperty().SetLineWidth(0.6)

    renderer = vtk.vtkRenderer()
    renderer.SetBackground(1.0, 1.0, 1.0)
    renderer.AddActor(muscles)
    bones = os.path.join(args.model, "arm_bones.vtp")
    renderer.AddActor(bones_actor(bones, model, 0.0, 0))
    renderer.AddActor(bones_actor(bones, model, theta, 1))

    title = args.title or f"{STEP_NAMES.get(args.step, f'step {args.step}')}: elbow angle {elbow:.1f} deg"
    text = vtk.vtkTextActor()
    text.SetInput(title + f"\n{grid.GetNumberOfCells()} tets, lateral view (x anterior, y proximal)")
    text.GetTextProperty().SetFontSize(22)
    text.GetTextProperty().SetColor(0.1, 0.1, 0.1)
    text.SetPosition(20, 20)
    renderer.AddActor2D(text)

    # Lateral view: camera on +z looking at the elbow, y up.
    renderer.ResetCamera()
    cam = renderer.GetActiveCamera()
    fp = np.array(cam.GetFocalPoint())
    dist = cam.GetDistance()
    cam.SetPosition(fp[0], fp[1], fp[2] + dist)
    cam.SetViewUp(0, 1, 0)
    renderer.ResetCamera()
    cam.Zoom(0.95)

    w, h = (int(v) for v in args.size.split("x"))
    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(w, h)
    window.AddRenderer(renderer)
    window.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.Update()
    writer = vtk.vtkPNGWriter()
    tmp = args.out + ".tmp.png"
    writer.SetFileName(tmp)
    writer.SetInputConnection(grab.GetOutputPort())
    writer.Write()
    os.replace(tmp, args.out)
    print(f"{args.out}: step {args.step}, hinge {math.degrees(theta):+.2f} deg, elbow {elbow:.2f} deg")


if __name__ == "__main__":
    main()
