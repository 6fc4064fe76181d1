"""Weight averaging of checkpoints of one architecture (a recipe's ``average`` round).

Why: a fine-tuning round moves the policy towards the states its own data cover and away from what
earlier rounds had learnt (a DAgger round on the current policy's states alone regressed on
``stop_and_go`` while it gained on real traffic). Interpolating the weights of a fine-tuned model and
the model it started from keeps much of both (Wortsman et al., "Robust fine-tuning of zero-shot
models", CVPR 2022: WiSE-FT; "Model soups", ICML 2022); both start from one model, so the
interpolation stays in one basin of the loss. The average is computed by
``torch.optim.swa_utils.AveragedModel`` with a weighted running mean; buffers (the normalisation
and look-ahead scales) must be equal in every source, as must the model class, its arguments and
the OcpConfig.

The result is an ordinary checkpoint (``checkpoint.make_payload``) whose ``train_config`` is empty and
whose ``metrics["average"]`` records each source's path, SHA-256 and weight: it describes itself.
With a test split it also records ``metrics["test"]`` (``evaluate.evaluate_model``), as a training
run's ``best.pt`` does, and ``dataset["test"]``, that split's identity.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Sequence

import torch
from torch.optim.swa_utils import AveragedModel

from ..config import OcpConfig
from .artefact import file_sha256
from .checkpoint import load_checkpoint, make_payload, save_checkpoint

log = logging.getLogger(__name__)


def normalized_weights(weights: Sequence[float], n: int, where: str = "average") -> list[float]:
    """``weights`` (one per source, finite, >= 0, not all 0) scaled to sum 1; ValueError naming them."""
    w = [float(x) for x in weights]
    if len(w) != n:
        raise ValueError(f"{where}: 'weights' needs one weight per checkpoint ({n}), got {len(w)}")
    if any(not math.isfinite(x) or x < 0 for x in w) or sum(w) <= 0:
        raise ValueError(f"{where}: 'weights' must be finite, >= 0 and not all 0, got {list(weights)}")
    total = sum(w)
    return [x / total for x in w]


def average_checkpoints(sources: Sequence[str], weights: Sequence[float], out: str | Path,
                        test_data: str = "") -> dict[str, Any]:
    """Write to ``out`` the checkpoint whose parameters are the weighted mean of ``sources``' (two or
    more checkpoints of one model class, arguments and OcpConfig; ``weights`` one per source, scaled to
    sum 1); ``test_data``: a split folder to evaluate the average on ("" = none). Returns the payload's
    metrics. ValueError naming the source that does not match."""
    if len(sources) < 2:
        raise ValueError(f"average: needs two or more checkpoints, got {len(sources)}")
    w = normalized_weights(weights, len(sources))
    models, payloads = zip(*(load_checkpoint(p) for p in sources))
    first = payloads[0]
    for p, pay, model in zip(sources[1:], payloads[1:], models[1:]):
        for key in ("backend", "model_class", "model_args", "ocp_config_hash"):
            if pay[key] != first[key]:
                raise ValueError(f"average: {p} has {key}={pay[key]!r}, {sources[0]} has {first[key]!r}: "
                                 "only checkpoints of one architecture and OcpConfig can be averaged")
        for (name, b0), (_, b) in zip(models[0].named_buffers(), model.named_buffers()):
            if not torch.equal(b0, b):
                raise ValueError(f"average: buffer {name!r} of {p} differs from {sources[0]}'s")
    # AveragedModel's avg_fn gets the running average, the new parameter and how many came before; the
    # running weighted mean needs the cumulative weight of those
    cumulative = [sum(w[:i + 1]) for i in range(len(w))]

    def weighted(avg: torch.Tensor, new: torch.Tensor, n_before: torch.Tensor) -> torch.Tensor:
        i = int(n_before)
        return avg + (new - avg) * (w[i] / cumulative[i])

    averaged = AveragedModel(models[0], avg_fn=weighted, use_buffers=False)
    for model in models:   # the first update copies its parameters (n_averaged is 0), the later ones average
        averaged.update_parameters(model)
    # what the average records of its sources (what the recipe's average_status compares)
    metrics: dict[str, Any] = {"average": [{"path": str(p), "sha256": file_sha256(p), "weight": wi}
                                           for p, wi in zip(sources, w)]}
    cfg = OcpConfig.from_dict(first["ocp_config"])
    dataset: dict[str, Any] = {"sources": [p.get("dataset") or {} for p in payloads]}
    if test_data:
        from . import dataset as ds
        from .evaluate import evaluate_model

        data = ds.load(test_data, cfg)
        averaged.module.eval()
        metrics["test"] = evaluate_model(averaged.module, data)
        dataset["test"] = data.identity
    payload = make_payload(averaged.module, first["backend"], cfg, dataset=dataset, metrics=metrics)
    save_checkpoint(out, payload)
    log.info("averaged %s with weights %s into %s", ", ".join(map(str, sources)),
             ", ".join(f"{x:.3g}" for x in w), out)
    return metrics
