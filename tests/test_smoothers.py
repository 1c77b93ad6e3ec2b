"""The shared Gauss-Seidel sweep against a known answer."""

import numpy as np
import scipy.sparse as sp

from workbench.smoothers import gauss_seidel_sweep


def test_gauss_seidel_sweeps_converge_to_the_solution_of_a_poisson_matrix():
    n = 20
    A = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n), format="csr")
    x_true = np.sin(np.linspace(0.0, 3.0, n))
    b = A @ x_true
    x = np.zeros(n)
    gauss_seidel_sweep(A.indptr, A.indices, A.data, x, b, True)
    # one forward sweep from zero is exactly forward substitution with the lower triangle
    np.testing.assert_allclose(x, sp.linalg.spsolve_triangular(sp.tril(A, format="csr"), b), rtol=1e-12)
    for sweep in range(4000):
        gauss_seidel_sweep(A.indptr, A.indices, A.data, x, b, sweep % 2 == 1)
    np.testing.assert_allclose(x, x_true, atol=1e-8)
