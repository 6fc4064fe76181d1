"""Compressed PlanNetX backends: ``plannetx_pruned``, ``plannetx_int8``, ``plannetx_fp16``, ``plannetx_onnx``.

Each loads its shipped artefact in ``plannetx_ros/models/`` (another by ``checkpoint=PATH``), made
from the shipped ``plannetx`` by a recipe in ``configs/compress/``:

  plannetx_pruned  plannetx_pruned.pt: l1-structured pruning to 90 % of the policy's parameters
                   removed, fine-tuned, physically smaller (``learning.structured_prune``); an
                   ordinary PlanNetX checkpoint of a smaller width, so it runs on the same fused
                   native roll-out as ``plannetx`` (``engine`` = native | numpy | torch)
  plannetx_int8    plannetx_int8.pt: INT8 static quantization of the policy with torch's quantized
                   kernels (``learning.quantize``), the roll-out in float32 torch
  plannetx_fp16    plannetx_fp16.pt: the policy's weights and activations in float16 (torch)
  plannetx_onnx    plannetx.onnx: the whole roll-out graph (``learning.onnx_export``) run by onnxruntime

All of them are :class:`~plannetx_ros.core.planners.learned.LearnedPlanner` s: the same input
checks, canonical problem, constraint check (``constraints.check_plan``, ``success=False`` with the
broken rows named), and the same safe braking plan with ``success=False`` when the network's
output is not finite. An artefact made for another OcpConfig is refused with a ``ValueError``.
``first_control`` is one policy evaluation for the torch formats and the first control of the
roll-out graph for ONNX (onnxruntime runs the graph whole).
"""
from __future__ import annotations

import logging
from importlib import resources
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..config import OcpConfig
from .learned import LearnedPlanner

log = logging.getLogger(__name__)

ARTEFACTS = {"plannetx_pruned": "plannetx_pruned.pt", "plannetx_int8": "plannetx_int8.pt",
             "plannetx_fp16": "plannetx_fp16.pt", "plannetx_onnx": "plannetx.onnx"}
BACKENDS = tuple(ARTEFACTS)


def shipped_artefact(backend: str) -> Path:
    """Path of the artefact shipped for ``backend`` (may not exist)."""
    if backend not in ARTEFACTS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    return Path(str(resources.files("plannetx_ros") / "models" / ARTEFACTS[backend]))


def _artefact_path(backend: str, checkpoint: Optional[str | Path]) -> Path:
    path = Path(checkpoint) if checkpoint is not None else shipped_artefact(backend)
    if not path.exists():
        raise ValueError(f"no artefact for planner {backend!r} at {path}; make one with the recipe in "
                         "configs/compress/ (see README, Compression) and pass checkpoint=PATH")
    return path


class _ArtefactPlanner(LearnedPlanner):
    """A LearnedPlanner whose network is not an ordinary checkpoint (int8, fp16, ONNX): only the
    loading and the raw prediction differ; ``plan`` (checks, status, fallback) is the parent's."""

    def __init__(self, cfg: OcpConfig, backend: str, path: Path, model: Any, meta: dict[str, Any],
                 engine: str) -> None:
        # LearnedPlanner.__init__ loads an ordinary checkpoint; bind the artefact's network instead
        self._bind(cfg, backend, path, model, meta, engine, fast=None)

    def _first(self, x0: np.ndarray, P: np.ndarray) -> float:
        return float(self.predict(x0, P)[1][0])


class TorchCompressedPlanner(_ArtefactPlanner):
    """``plannetx_int8`` / ``plannetx_fp16``: the torch model with its compressed policy, under
    ``torch.inference_mode`` (and the artefact's quantized engine for int8)."""

    def __init__(self, cfg: OcpConfig, backend: str, checkpoint: Optional[str | Path] = None) -> None:
        from ..learning.quantize import load_compressed

        mode = {"plannetx_int8": "int8", "plannetx_fp16": "fp16"}[backend]
        path = _artefact_path(backend, checkpoint)
        model, meta = load_compressed(path, cfg)
        if meta["compression"]["mode"] != mode:
            raise ValueError(f"{path} is a {meta['compression']['mode']} artefact, not {mode} (planner {backend!r})")
        super().__init__(cfg, backend, path, model, meta, engine="torch")
        self.mode = mode
        self._qengine = meta["compression"]["recipe"]["engine"] if mode == "int8" else None

    def _run(self, fn):
        torch = self._torch
        if self._qengine is None:
            with torch.inference_mode():
                return fn()
        from ..learning.quantize import quantized_engine

        with torch.inference_mode(), quantized_engine(self._qengine):
            return fn()

    def predict(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw prediction X (N+1, 4), U (N,) float64 for x0 (4,) and P (N+1, 6) (may be non-finite)."""
        torch = self._torch

        def run():
            return self.model(torch.as_tensor(x0[None], dtype=torch.float32),
                              torch.as_tensor(P[None], dtype=torch.float32))

        X, U = self._run(run)
        X, U = X[0].double().numpy(), U[0].double().numpy()
        X[0] = x0
        return X, U

    def _first(self, x0: np.ndarray, P: np.ndarray) -> float:
        torch = self._torch
        m = self.model

        def run():  # the first stage of models.PlanNetX.forward
            x = torch.as_tensor(x0[None], dtype=torch.float32)
            Pt = torch.as_tensor(P[None], dtype=torch.float32)
            f = m.stage_features(x, Pt[:, 0], 0)
            if m.lookahead:
                f = torch.cat([f, m.lookahead_features(x, Pt, 0)], dim=1)
            u = m.policy(f)[:, 0] * m.u_scale
            if m.project:
                a_t, b_d = m.dyn(x.dtype)
                u = m.project_control(u, x @ a_t, b_d, first=True, x=x)
            return float(u[0])

        return self._run(run)


class OnnxPlanner(_ArtefactPlanner):
    """``plannetx_onnx``: the exported roll-out graph in an onnxruntime session (one intra-op thread)."""

    def __init__(self, cfg: OcpConfig, checkpoint: Optional[str | Path] = None, threads: int = 1) -> None:
        from ..learning.fast import FirstStageFloor
        from ..learning.onnx_export import check_onnx_config, ort_session

        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"plannetx_onnx planner: threads must be an int >= 1, got {threads!r}")
        path = _artefact_path("plannetx_onnx", checkpoint)
        meta = check_onnx_config(path, cfg)
        if meta["what"] != "rollout":
            raise ValueError(f"{path} holds the {meta['what']!r} graph; the plannetx_onnx planner needs an "
                             "export with --what rollout")
        if meta["horizon"] != cfg.horizon:
            raise ValueError(f"{path} rolls out {meta['horizon']} stages, the OcpConfig has horizon {cfg.horizon}")
        session = ort_session(path, threads)
        super().__init__(cfg, "plannetx_onnx", path, session, meta, engine="onnxruntime")
        self._dtype = np.float32 if meta["dtype"] == "float32" else np.float64
        # the first stage's stop bound, an input of graphs with the box projection (onnx_export)
        inputs = {i.name for i in session.get_inputs()}
        self._floor = (FirstStageFloor(cfg.t_d, cfg.a_min, cfg.a_max, cfg.j_min, cfg.j_max) if "u0_min" in inputs
                       else None)

    def predict(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw prediction X (N+1, 4), U (N,) float64 for x0 (4,) and P (N+1, 6) (may be non-finite)."""
        feed = {"x0": np.asarray(x0, self._dtype)[None], "P": np.asarray(P, self._dtype)[None]}
        if self._floor is not None:
            feed["u0_min"] = np.array([self._floor(x0)], dtype=self._dtype)
        X, U = self.model.run(None, feed)
        X = np.array(X[0], dtype=np.float64)
        U = np.array(U[0], dtype=np.float64)
        X[0] = x0
        return X, U


def _check_options(backend: str, kwargs: dict[str, Any], allowed: set[str]) -> None:
    bad = sorted(set(kwargs) - allowed)
    if bad:
        raise ValueError(f"{backend} planner: unknown option(s) {bad}; valid options: {sorted(allowed)}")


def make_plannetx_pruned(cfg: OcpConfig, **kwargs: Any) -> LearnedPlanner:
    """Factory of ``plannetx_pruned`` (options: checkpoint, engine)."""
    from ..learning.checkpoint import read_checkpoint
    from ..learning.structured_prune import METHOD

    _check_options("plannetx_pruned", kwargs, {"checkpoint", "engine"})
    path = _artefact_path("plannetx_pruned", kwargs.pop("checkpoint", None))
    if read_checkpoint(path).get("compression", {}).get("method") != METHOD:
        raise ValueError(f"{path} is not an l1-structured pruned checkpoint (no compression record); "
                         "make one with `plannetx-ros compress configs/compress/plannetx_pruned.yaml ...`")
    planner = LearnedPlanner(cfg, "plannetx", checkpoint=path, **kwargs)
    planner.name = "plannetx_pruned"
    return planner


def make_plannetx_int8(cfg: OcpConfig, **kwargs: Any) -> TorchCompressedPlanner:
    """Factory of ``plannetx_int8`` (option: checkpoint)."""
    _check_options("plannetx_int8", kwargs, {"checkpoint"})
    return TorchCompressedPlanner(cfg, "plannetx_int8", **kwargs)


def make_plannetx_fp16(cfg: OcpConfig, **kwargs: Any) -> TorchCompressedPlanner:
    """Factory of ``plannetx_fp16`` (option: checkpoint)."""
    _check_options("plannetx_fp16", kwargs, {"checkpoint"})
    return TorchCompressedPlanner(cfg, "plannetx_fp16", **kwargs)


def make_plannetx_onnx(cfg: OcpConfig, **kwargs: Any) -> OnnxPlanner:
    """Factory of ``plannetx_onnx`` (options: checkpoint, threads)."""
    _check_options("plannetx_onnx", kwargs, {"checkpoint", "threads"})
    return OnnxPlanner(cfg, **kwargs)
