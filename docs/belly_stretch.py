#!/usr/bin/python3
"""Fibre stretch along each muscle belly of the elbow model at one load step (Debian python3-vtk9).

Input: the VTU series written by `prestretch arm run --vtu DIR` (docs/arm_series.py: time 0 the
reference pose, time k the end of load step LS-k; cell arrays region, lambda_C, lambda_s).
Regions are muscle-major, five parts per muscle (tendon, transition, belly, transition, tendon,
proximal to distal), muscles in the model's order.

For each muscle's belly: percentiles of λ_C over its tets (volume-weighted), then a profile from
proximal to distal in 8 slices of equal tet count along the belly's principal axis in the
reference pose (the median λ_C and λ_s per slice), and the share of belly volume whose λ_s lies
past the plateau of the active force–length curve (λ_s > λ_opt (1 + ΔW_dsc) = 1.508, where the
active factor is below e^-1 and the fibre carries its force passively).

Usage:
  /usr/bin/python3 docs/belly_stretch.py --vtu VTUDIR --step 6
"""
import argparse
import sys

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy

from arm_series import read_vtu, step_file

TOOL = "belly_stretch"
MUSCLES = ["anconeus", "biceps", "brachialis", "brachioradialis", "triceps"]
BELLY = 2                      # part index of the belly
PAST_PLATEAU = 1.3 * 1.16      # λ_opt (1 + ΔW_dsc), DESIGN.md / paper Table 2


def cell_array(grid, name, path):
    array = grid.GetCellData().GetArray(name)
    if array is None:
        sys.exit(f"{TOOL}: {path}: no cell array '{name}'")
    return vtk_to_numpy(array)


def weighted_percentiles(values, weights, qs):
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    cumulative /= cumulative[-1]
    return [float(values[order][np.searchsorted(cumulative, q / 100.0)]) for q in qs]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vtu", required=True, help="directory of a `prestretch arm run --vtu` series")
    parser.add_argument("--step", type=int, default=6, help="load step k of LS-k (default 6)")
    args = parser.parse_args()
    reference_path = step_file(args.vtu, 0, TOOL)
    state_path = step_file(args.vtu, args.step, TOOL)
    reference = read_vtu(reference_path, TOOL)
    state = read_vtu(state_path, TOOL)
    if state.GetNumberOfCells() != reference.GetNumberOfCells():
        sys.exit(f"{TOOL}: {state_path} and {reference_path} have different cells")

    centres = vtk.vtkCellCenters()
    centres.SetInputData(reference)
    centres.Update()
    centre = vtk_to_numpy(centres.GetOutput().GetPoints().GetData())
    sizes = vtk.vtkCellSizeFilter()
    sizes.SetInputData(reference)
    sizes.Update()
    volume = vtk_to_numpy(sizes.GetOutput().GetCellData().GetArray("Volume"))

    region = cell_array(state, "region", state_path).astype(int)
    lambda_C = cell_array(state, "lambda_C", state_path)
    lambda_s = cell_array(state, "lambda_s", state_path)
    print(f"{state_path}: belly fibre stretch, LS-{args.step}")
    for m, name in enumerate(MUSCLES):
        tets = np.flatnonzero(region == 5 * m + BELLY)
        if len(tets) == 0:
            sys.exit(f"{TOOL}: {state_path}: no tets in the {name} belly (region {5 * m + BELLY})")
        w = volume[tets]
        p5, p50, p95 = weighted_percentiles(lambda_C[tets], w, (5, 50, 95))
        past = float(w[lambda_s[tets] > PAST_PLATEAU].sum() / w.sum())
        # Principal axis of the belly in the reference pose, pointing from the origin end (the
        # proximal tendon's side) to the insertion end.
        c = centre[tets]
        axis = np.linalg.svd(c - c.mean(axis=0), full_matrices=False)[2][0]
        proximal = centre[region == 5 * m].mean(axis=0)
        if (proximal - c.mean(axis=0)) @ axis > 0:
            axis = -axis
        slices = np.array_split(tets[np.argsort((c - c.mean(axis=0)) @ axis)], 8)
        profile = " ".join(f"{np.median(lambda_C[s]):.3f}/{np.median(lambda_s[s]):.3f}" for s in slices)
        print(f"  {name:15s} λ_C p5 {p5:.3f} median {p50:.3f} p95 {p95:.3f}; past the plateau {100 * past:4.1f} %")
        print(f"  {'':15s} λ_C/λ_s proximal → distal: {profile}")


if __name__ == "__main__":
    main()
