"""l1-structured pruning of hidden units (the paper's compression step, here without retraining).

Layers are ``[(W (out, in), b (out,)), ...]`` float64 arrays as :func:`linear_layers` returns them.
"""
from __future__ import annotations

import numpy as np
import torch


def linear_layers(seq: torch.nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (W, b) of every Linear of ``seq`` as float64 copies."""
    return [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
            for m in seq if isinstance(m, torch.nn.Linear)]


def prune_hidden(layers: list[tuple[np.ndarray, np.ndarray]], keep: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """l1-structured pruning: keep the fraction ``keep`` of each hidden layer's units with the largest
    l1 norm of outgoing weights (removing a unit deletes a row of W_i and a column of W_{i+1})."""
    if not 0 < keep <= 1:
        raise ValueError(f"keep must be in (0, 1], got {keep}")
    out = [(w.copy(), b.copy()) for w, b in layers]
    for i in range(len(out) - 1):
        w_next = out[i + 1][0]
        score = np.abs(w_next).sum(axis=0)
        n_keep = max(1, int(round(keep * score.size)))
        idx = np.sort(np.argsort(-score)[:n_keep])
        out[i] = (out[i][0][idx], out[i][1][idx])
        out[i + 1] = (w_next[:, idx], out[i + 1][1])
    return out
