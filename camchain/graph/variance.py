"""How large the smooth-bend prior's σ really is on *this* tether, from the data: a
variance-component estimate (Förstner 1979, "Ein Verfahren zur Schätzung von Varianz-
und Kovarianzkomponenten", AVN 86; Koch 1999, *Parameter Estimation and Hypothesis
Testing in Linear Models*, §3.6).

For a group of factors with whitened residuals b_i and whitened Jacobians A_i, the
group's redundancy is r = Σ (dim_i − tr(A_i Σ A_iᵀ)) with Σ = (AᵀA)⁻¹ the covariance of
all the variables; E[Σ ‖b_i‖²] = r when the group's σ is right, so
s² = Σ ‖b_i‖² / r estimates the factor by which its variance is wrong. The tether's
physics gives the prior's σ to within a factor of a few (a tether hanging in a vessel
bends more unevenly than one laid along a smooth curve); the pixels of every camera
tell how evenly this one bends, and the prior is rescaled by them.
"""

from __future__ import annotations

import gtsam
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


def variance_factor(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, group: list[int]
) -> tuple[float, float]:
    """(Σ‖b_i‖², redundancy r) of the factors at indices ``group`` of ``graph``
    linearised at ``values`` (every variable of the graph, no other)."""
    if not group:
        return 0.0, 0.0
    # The whitened Jacobian [A | b] as (row, column, value) triplets, 1-based, b the last
    # column (gtsam's sparseJacobian_): sparse throughout, as the graph is.
    rows_i, cols_j, entries = graph.linearize(values).sparseJacobian_()
    rows_i, cols_j = rows_i.astype(np.int64) - 1, cols_j.astype(np.int64) - 1
    rows = np.cumsum([0] + [graph.at(i).dim() for i in range(graph.size())])
    width = int(values.dim())
    in_a = cols_j < width
    a = sp.csr_matrix((entries[in_a], (rows_i[in_a], cols_j[in_a])), shape=(int(rows[-1]), width))
    rhs = np.zeros(int(rows[-1]))
    np.add.at(rhs, rows_i[~in_a], entries[~in_a])
    info = (a.T @ a).tocsc()
    info = info + sp.identity(info.shape[0], format="csc") * (1e-12 * float(info.diagonal().max()))
    picked = np.concatenate([np.arange(rows[i], rows[i + 1]) for i in group])
    a_group = a[picked]
    solved = splu(info).solve(np.ascontiguousarray(a_group.T.toarray()))  # Σ A_gᵀ
    hat = float(a_group.multiply(solved.T).sum())  # tr(A_g Σ A_gᵀ)
    chi2 = float(np.sum(rhs[picked] ** 2))
    return chi2, float(len(picked)) - hat
