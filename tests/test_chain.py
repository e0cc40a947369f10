import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import expm

from ptc_env.chain import chain_matrices, zoh


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("h", [1e-4, 1e-2, 0.7])
def test_zoh_matches_matrix_exponential(n, h):
    A, B = chain_matrices(n)
    Phi, Gamma = zoh(n, h)
    np.testing.assert_allclose(Phi, expm(A * h), rtol=1e-13, atol=1e-15)
    gamma_quad = np.array([quad(lambda s, i=i: (expm(A * s) @ B)[i], 0, h, epsabs=1e-15)[0] for i in range(n)])
    np.testing.assert_allclose(Gamma, gamma_quad, rtol=1e-10, atol=1e-15)
