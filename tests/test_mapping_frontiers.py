"""The frontier rule shared by the explorers and the horizon ring."""

import numpy as np

from lerobot_muvla.mapping.frontiers import frontier_cells, frontier_clusters


def test_edge_is_an_opening_only_when_outside_counts_as_unknown():
    free = np.ones((6, 6), bool)
    unknown = np.zeros((6, 6), bool)
    assert not frontier_cells(free, unknown).any()
    edge = frontier_cells(free, unknown, outside_unknown=True)
    assert edge[0].all() and edge[-1].all() and edge[:, 0].all() and edge[:, -1].all()
    assert not edge[1:-1, 1:-1].any()


def test_frontier_is_free_and_four_adjacent_to_unknown():
    free = np.zeros((5, 5), bool)
    free[:, :2] = True
    unknown = np.zeros((5, 5), bool)
    unknown[:, 2:] = True
    unknown[2, 2] = False  # a diagonal neighbour only does not count
    mask = frontier_cells(free, unknown)
    assert mask[:, 1].tolist() == [True, True, False, True, True]
    assert not mask[:, 0].any()


def test_small_clusters_are_dropped():
    mask = np.zeros((10, 10), bool)
    mask[0, :6] = True  # 6 cells
    mask[5:7, 5:7] = True  # 4 cells
    labels, keep, centroids = frontier_clusters(mask, min_cells=5)
    assert not keep[0]  # the background
    kept = [i for i in range(len(keep)) if keep[i]]
    assert len(kept) == 1 and (labels == kept[0]).sum() == 6
    assert tuple(centroids[kept[0]]) == (2.5, 0.0)
