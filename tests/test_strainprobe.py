"""The stiffness-matrix moduli predict the DEM stress response to a small strain step (issue 4, item 2)."""

import numpy as np
import pytest

from beadpack.elastic.moduli import moduli
from beadpack.experiments.strainprobe import probe_stiffness
from beadpack.protocols.gas import compress_gas


@pytest.fixture(scope="module")
def frictional_packing():
    p, rep = compress_gas(250, 2e5, seed=5, mu=0.3)
    assert rep.converged
    return p


def test_matrix_predicts_dem_strain_step(frictional_packing):
    p = frictional_packing
    C = np.asarray(moduli(p).C)
    probe = probe_stiffness(p, directions=(0, 2))
    for d, col in probe["columns"].items():
        err = np.linalg.norm(col - C[:, d]) / np.linalg.norm(C[:, d])
        assert err < 0.01, (d, col, C[:, d])
