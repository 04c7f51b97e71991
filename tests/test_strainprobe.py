"""The stiffness-matrix moduli predict the DEM stress response to a small strain step (issue 4, item 2)."""

import numpy as np
import pytest

from beadpack.elastic.moduli import moduli
from beadpack.experiments.strainprobe import probe_stiffness
from beadpack.protocols.gas import compress_gas


@pytest.fixture(scope="module")
def frictional_packing():
    p = compress_gas(250, 2e5, seed=5, mu=0.3)
    assert p.meta["stages"][-1]["converged"]
    return p


def test_matrix_predicts_dem_strain_step(frictional_packing):
    p = frictional_packing
    C = np.asarray(moduli(p).C)
    probe = probe_stiffness(p, directions=(0, 2))
    for d, col in probe["columns"].items():
        err = np.linalg.norm(col - C[:, d]) / np.linalg.norm(C[:, d])
        assert err < 0.01, (d, col, C[:, d])


def test_strain_step_leaves_the_packing_unchanged_and_checks_input(frictional_packing):
    from beadpack.core.errors import ParameterError
    from beadpack.experiments.strainprobe import strain_step_response

    p = frictional_packing
    before = p.copy()
    strain_step_response(p, np.array([1e-7, 0.0, 0.0]))
    np.testing.assert_array_equal(p.pos, before.pos)
    np.testing.assert_array_equal(p.tangential, before.tangential)
    with pytest.raises(ParameterError, match="strain"):
        strain_step_response(p, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ParameterError, match="ramp_steps"):
        strain_step_response(p, np.zeros(3), ramp_steps=0)
    with pytest.raises(ParameterError, match="directions"):
        probe_stiffness(p, directions=(3,))
