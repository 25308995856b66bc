"""Grouping items that are joined pairwise (faces into boxes, fragments into faces)."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def component_roots(n: int, pairs) -> np.ndarray:
    """For each of ``n`` items, the smallest item index of its connected component: ``(n,)`` int.

    ``pairs`` ``(m, 2)`` are the joined items. The smallest index is a stable representative, so an
    item that joins nothing is its own root.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    roots = np.full(labels.max() + 1 if n else 0, n, dtype=np.int64)
    np.minimum.at(roots, labels, np.arange(n))
    return roots[labels]
