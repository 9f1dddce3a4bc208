"""Index arguments read the same way everywhere: integer indices or a boolean mask, floats refused
with a message naming the argument (issue 39, row 3)."""
import numpy as np
import pytest
import torch

import dragd3d
import dragd3d.torch as dt
from conftest import grid


def boundary_mask(V):
    """The grid's outer ring as a boolean vertex mask."""
    return (V[:, 0] <= 1e-9) | (V[:, 0] >= 1 - 1e-9) | (V[:, 1] <= 1e-9) | (V[:, 1] >= 0.8 - 1e-9)


def test_poisson_fixed_boolean_mask_is_the_masked_vertices():
    V, F = grid()
    mask = boundary_mask(V)
    by_mask = dt.PoissonSolver(V, F, boundary="hard", fixed=mask)
    by_index = dt.PoissonSolver(V, F, boundary="hard", fixed=np.flatnonzero(mask))
    by_tensor = dt.PoissonSolver(V, F, boundary="hard", fixed=torch.from_numpy(mask))
    J = by_index.rest_jacobians() * 1.2
    X = by_mask.solve(J)
    assert torch.equal(X, by_index.solve(J)) and torch.equal(X, by_tensor.solve(J))
    # The fixed half stays where it was (the mask was read as indices 0 and 1 before).
    assert torch.equal(X[torch.from_numpy(mask)], torch.from_numpy(V[mask]))


def test_float_indices_are_refused_everywhere():
    V, F = grid()
    with pytest.raises(dragd3d.InvalidInput, match=r"fixed: expected integer vertex indices or a boolean mask .*float64"):
        dt.PoissonSolver(V, F, boundary="hard", fixed=np.array([0.0, 1.7]))
    with pytest.raises(dragd3d.InvalidInput, match=r"handles: expected integer vertex indices .*float64"):
        dragd3d.Edit(V, F, handles=np.array([3.0]), targets=V[[3]], prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"region: expected integer face indices .*float32"):
        dragd3d.Edit(V, F, handles=[3], targets=V[[3]], region=np.arange(10, dtype=np.float32), prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"rigid: expected integer face indices"):
        dragd3d.arap(V=V, F=F, handles=[3], targets=V[[3]], rigid=[0.5])


def test_masks_and_indices_give_the_same_edit():
    V, F = grid()
    region = np.zeros(len(F), dtype=bool)
    region[:24] = True
    handle = np.zeros(len(V), dtype=bool)
    handle[8] = True
    T = V[[8]] + [0, 0, 0.1]
    a = dragd3d.Edit(V, F, handles=handle, targets=T, region=region, prior="none", iterations=5, boundary="hard")
    b = dragd3d.Edit(V, F, handles=[8], targets=T, region=np.flatnonzero(region), prior="none", iterations=5,
                     boundary="hard")
    a.run()
    b.run()
    assert np.array_equal(a.vertices, b.vertices)


def test_out_of_range_and_wrong_length_masks_name_the_argument():
    V, F = grid()
    with pytest.raises(dragd3d.InvalidInput, match=r"fixed\[1\] = 30 is out of range \(the mesh has 30 vertices\)"):
        dt.PoissonSolver(V, F, boundary="hard", fixed=[0, 30])
    with pytest.raises(dragd3d.InvalidInput, match=r"fixed: a boolean vertex mask must have shape \(30,\), got \(29,\)"):
        dt.PoissonSolver(V, F, boundary="hard", fixed=np.ones(29, dtype=bool))
    with pytest.raises(dragd3d.InvalidInput, match=r"boundary=\"hard\" needs fixed="):
        dt.PoissonSolver(V, F, boundary="hard")
