"""Expert datasets: the paper's training distribution solved by the ``mpc`` backend, in shards.

Layout of a dataset folder (one split, e.g. ``data/train``)::

    manifest.json          split, seed, shard size, OcpConfig (dict + hash), sampler options
    shard_00000.npz        compressed arrays of ``shard_size`` accepted instances (see SHARD_KEYS)
    ...

Each shard is generated from its own ``numpy.random.SeedSequence(seed, spawn_key=(split_id, i))``,
so a shard's content depends only on (seed, split, index, OcpConfig) and not on the number of
workers or on interruptions: a resumed run skips complete shards and regenerates the missing ones.
Shards are written atomically (temporary file + rename). A folder made for another OcpConfig is
refused (``ValueError``).

Arrays per instance (N = horizon):
  x0 (4,) ego state; P (N+1, 6) per-stage parameters [s_lead, v_lead, a_lead, v_max_1, v_max_2,
  s_change] (s_change = +inf when there is no change); T (N,) stage times k t_d [s];
  X (N+1, 4) expert states; U (N,) expert snap; status fields (success, fallback_used, max_slack,
  objective, iterations, solve_time_s, has_change, has_cutin).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
import zlib
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ..config import OcpConfig
from ..sampling import is_crash_free, sample_problem
from ..types import PlanningProblem

log = logging.getLogger(__name__)

SPLITS = ("train", "val", "test")
P_DIM = 6
SHARD_KEYS = ("x0", "P", "T", "X", "U", "success", "fallback_used", "max_slack", "objective",
              "iterations", "solve_time_s", "has_change", "has_cutin")
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """How to generate one split.

    split: one of ``SPLITS``; n_samples: accepted instances wanted; shard_size: instances per shard;
    seed: base seed; workers: processes (1 = in-process); p_change / p_cutin: the paper's 1/3;
    overspeed: initial speed uniform up to v_max regardless of the current limit (see sampling.py);
    widened: the widened distribution (``sampling._widen``: limits down to 3 m/s, standstill and
    following leads, cut-outs, second cut-ins); slack_keep [m]: keep instances whose optimal plan
    violates the safety distance by at most this (the paper's filter is 1e-3: crash-free only; a
    larger value keeps instances with a small unavoidable violation, labelled by the MPC's
    least-violating plan).
    """

    split: str = "train"
    n_samples: int = 100_000
    shard_size: int = 2_000
    seed: int = 0
    workers: int = 1
    p_change: float = 1.0 / 3.0
    p_cutin: float = 1.0 / 3.0
    overspeed: bool = False
    widened: bool = False
    slack_keep: float = 1e-3

    def __post_init__(self) -> None:
        if not isinstance(self.widened, bool):
            raise ValueError(f"DatasetConfig.widened must be a bool, got {self.widened!r}")
        if not (isinstance(self.slack_keep, (int, float)) and 0.0 <= self.slack_keep <= 100.0):
            raise ValueError(f"DatasetConfig.slack_keep must be in [0, 100] m, got {self.slack_keep!r}")
        if not isinstance(self.overspeed, bool):
            raise ValueError(f"DatasetConfig.overspeed must be a bool, got {self.overspeed!r}")
        if self.split not in SPLITS:
            raise ValueError(f"DatasetConfig.split must be one of {SPLITS}, got {self.split!r}")
        for name in ("n_samples", "shard_size", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"DatasetConfig.{name} must be an int >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"DatasetConfig.seed must be an int >= 0, got {self.seed!r}")
        for name in ("p_change", "p_cutin"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ValueError(f"DatasetConfig.{name} must be in [0, 1], got {v!r}")

    @property
    def n_shards(self) -> int:
        return math.ceil(self.n_samples / self.shard_size)

    def shard_count(self, index: int) -> int:
        """Instances in shard ``index`` (the last one may be smaller)."""
        return min(self.shard_size, self.n_samples - index * self.shard_size)


def problem_params(problem: PlanningProblem, cfg: OcpConfig) -> np.ndarray:
    """The parameter matrix P (N+1, 6) of a problem; no lead = a lead far ahead at v_max.

    Columns: lead rear s [m], lead v [m/s], lead a [m/s^2], v_max_1, v_max_2 [m/s], s_change [m]
    (+inf = no change). Position columns are absolute (same frame as x0).
    """
    n = cfg.horizon
    p = np.empty((n + 1, P_DIM))
    if problem.lead is None:
        t = np.arange(n + 1) * cfg.t_d
        p[:, 0] = problem.x0[0] + NO_LEAD_GAP + cfg.v_max * t
        p[:, 1] = cfg.v_max
        p[:, 2] = 0.0
    else:
        p[:, :3] = problem.lead
    sl = problem.speed_limit
    v1, v2, sc = sl.v_max_1, sl.v_max_2, sl.s_change
    if not sl.has_change:
        v2, sc = v1, math.inf
    p[:, 3], p[:, 4], p[:, 5] = v1, v2, sc
    return p


NO_LEAD_GAP = 150.0  # m: where an absent lead is placed (the largest sampled gap; beyond the safety distance at v_max)


# An expert factory: OcpConfig -> a planner (``plan(problem) -> Plan``) whose plans label the data.
ExpertFactory = Callable[[OcpConfig], Any]


def default_expert(cfg: OcpConfig) -> Any:
    """The paper's expert, the registry's globally optimal MPC without warm start (each instance is
    independent). The planner package is imported only here, when no factory is given."""
    from ..planners import make_planner

    return make_planner("mpc", cfg, warm_start=False)


def _solve_shard(args: tuple) -> dict:
    """Generate shard ``index`` of a split (runs in a worker); returns its arrays and counters."""
    cfg_dict, dcfg_dict, split_id, index, expert = args
    cfg = OcpConfig.from_dict(cfg_dict)
    dcfg = DatasetConfig(**dcfg_dict)
    mpc = (expert or default_expert)(cfg)  # a worker builds its own solver
    rng = np.random.default_rng(np.random.SeedSequence(dcfg.seed, spawn_key=(split_id, index)))
    want = dcfg.shard_count(index)
    n = cfg.horizon
    out: dict[str, list] = {k: [] for k in SHARD_KEYS}
    tried = rejected_crash = rejected_fail = rejected_infeasible = 0
    t0 = time.perf_counter()
    while len(out["x0"]) < want:
        problem, info = sample_problem(rng, cfg, dcfg.p_change, dcfg.p_cutin, overspeed=dcfg.overspeed,
                                       widened=dcfg.widened)
        tried += 1
        plan = mpc.plan(problem)
        st = plan.status
        if st.fallback_used or not np.all(np.isfinite(plan.states)):
            rejected_fail += 1
            continue
        if not is_crash_free(st.max_slack, dcfg.slack_keep):
            rejected_crash += 1  # the paper's filter: a crash is unavoidable
            continue
        if not st.success and st.max_violation > 1e-4:
            rejected_infeasible += 1  # e.g. a start beyond a hard bound (least-violating plan only)
            continue
        out["x0"].append(problem.x0)
        out["P"].append(problem_params(problem, cfg))
        out["X"].append(plan.states)
        out["U"].append(plan.controls)
        out["success"].append(st.success)
        out["fallback_used"].append(st.fallback_used)
        out["max_slack"].append(st.max_slack)
        out["objective"].append(st.objective)
        out["iterations"].append(st.iterations)
        out["solve_time_s"].append(st.solve_time_s)
        out["has_change"].append(info.has_change)
        out["has_cutin"].append(info.has_cutin)
    arrays = {k: np.asarray(v) for k, v in out.items() if k != "T"}
    arrays["T"] = np.arange(n) * cfg.t_d
    arrays["x0"] = arrays["x0"].astype(np.float64)
    return {"index": index, "arrays": arrays, "tried": tried, "rejected_crash": rejected_crash,
            "rejected_fail": rejected_fail, "rejected_infeasible": rejected_infeasible,
            "wall_s": time.perf_counter() - t0}


def sampler_fingerprint() -> str:
    """Hash of the sampler's source: a changed distribution (or draw order) is a different dataset."""
    import hashlib
    import inspect

    from .. import sampling

    return hashlib.sha256(inspect.getsource(sampling).encode()).hexdigest()[:16]


def _manifest(cfg: OcpConfig, dcfg: DatasetConfig) -> dict:
    return {"format_version": FORMAT_VERSION, "split": dcfg.split, "seed": dcfg.seed,
            "n_samples": dcfg.n_samples, "shard_size": dcfg.shard_size, "p_change": dcfg.p_change,
            "p_cutin": dcfg.p_cutin, "overspeed": dcfg.overspeed, "sampler": sampler_fingerprint(),
            **({"widened": True, "slack_keep": dcfg.slack_keep} if dcfg.widened or dcfg.slack_keep != 1e-3 else {}),
            "ocp_config": cfg.to_dict(), "ocp_config_hash": cfg.config_hash()}


def _check_manifest(path: Path, want: dict) -> None:
    with open(path, encoding="utf-8") as fh:
        have = json.load(fh)
    if have.get("ocp_config_hash") != want["ocp_config_hash"]:
        raise ValueError(f"{path.parent}: dataset was made for OcpConfig hash {have.get('ocp_config_hash')}, "
                         f"not {want['ocp_config_hash']}; use another output folder (shards of different "
                         "OcpConfigs are never mixed)")
    for key in ("widened", "slack_keep"):
        if have.get(key) != want.get(key):
            raise ValueError(f"{path.parent}: existing dataset has {key}={have.get(key)!r}, requested "
                             f"{want.get(key)!r}; use another output folder or the same options to resume")
    for key in ("split", "seed", "shard_size", "p_change", "p_cutin", "overspeed", "sampler"):
        if key in ("overspeed", "sampler") and key not in have:
            raise ValueError(f"{path.parent}: existing dataset predates the sampler fingerprint; its shards "
                             "cannot be resumed safely with this code; use another output folder")
        if have.get(key) != want[key]:
            raise ValueError(f"{path.parent}: existing dataset has {key}={have.get(key)!r}, requested "
                             f"{want[key]!r}; use another output folder or the same options to resume")


def generate(out_dir: str | Path, cfg: OcpConfig, dcfg: DatasetConfig,
             progress: Optional[Callable[[dict], None]] = None, expert: Optional[ExpertFactory] = None,
             ray_address: Optional[str] = None) -> dict:
    """Generate (or resume) one split into ``out_dir``; returns statistics.

    ``expert``: the factory of the planner that labels the instances (picklable, e.g. a module-level
    function, for ``workers > 1``); default :func:`default_expert`. ``ray_address``: solve the shards
    as Ray tasks, on a local instance with ``dcfg.workers`` CPUs ('local') or on the cluster at that
    address; a shard depends only on (seed, split, index, OcpConfig), so the data are the same.

    ``progress`` is called after every shard with a dict (done, total, samples, tried, rate ...).
    Raises ValueError if ``out_dir`` holds a dataset of another OcpConfig or other options.
    Returns {samples, generated, tried, rejection_rate, samples_per_s, wall_s, shards}.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    man = _manifest(cfg, dcfg)
    mpath = out / "manifest.json"
    if mpath.exists():
        _check_manifest(mpath, man)
    tmp = mpath.with_suffix(".json.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(man, fh, indent=1, default=str)
    os.replace(tmp, mpath)

    todo = [i for i in range(dcfg.n_shards) if not _shard_complete(out, i, dcfg.shard_count(i), cfg)]
    skipped = dcfg.n_shards - len(todo)
    if skipped:
        log.info("%s: %d of %d shards already complete, resuming", out, skipped, dcfg.n_shards)
    split_id = SPLITS.index(dcfg.split)
    jobs = [(cfg.to_dict(), dataclasses.asdict(dcfg), split_id, i, expert) for i in todo]
    stats = {"generated": 0, "tried": 0, "rejected_crash": 0, "rejected_fail": 0, "rejected_infeasible": 0}
    t0 = time.perf_counter()

    def _store(res: dict) -> None:
        arrays = dict(res["arrays"])
        arrays["ocp_config_hash"] = np.array(cfg.config_hash())
        arrays["tried"] = np.array(res["tried"])
        arrays["rejected_crash"] = np.array(res["rejected_crash"])
        arrays["rejected_fail"] = np.array(res["rejected_fail"])
        arrays["rejected_infeasible"] = np.array(res["rejected_infeasible"])
        path = out / f"shard_{res['index']:05d}.npz"
        tmp_path = out / f".shard_{res['index']:05d}.tmp.npz"
        np.savez_compressed(tmp_path, **arrays)
        os.replace(tmp_path, path)
        for key in stats:
            stats[key] += res["tried"] if key == "tried" else (
                len(arrays["x0"]) if key == "generated" else res[key])
        if progress is not None:
            wall = time.perf_counter() - t0
            progress({"done": skipped + stats_done[0] + 1, "total": dcfg.n_shards,
                      "samples": stats["generated"], "tried": stats["tried"],
                      "samples_per_s": stats["generated"] / max(wall, 1e-9),
                      "rejection_rate": 1.0 - stats["generated"] / max(stats["tried"], 1), "wall_s": wall})
        stats_done[0] += 1

    stats_done = [0]
    if ray_address is not None:
        for res in _ray_shards(jobs, dcfg.workers, ray_address):
            _store(res)
    elif dcfg.workers == 1 or len(jobs) <= 1:
        for job in jobs:
            _store(_solve_shard(job))
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(dcfg.workers) as pool:
            for res in pool.imap_unordered(_solve_shard, jobs):
                _store(res)
    wall = time.perf_counter() - t0
    return {"samples": dcfg.n_samples, "generated": stats["generated"], "tried": stats["tried"],
            "rejected_crash": stats["rejected_crash"], "rejected_fail": stats["rejected_fail"],
            "rejected_infeasible": stats["rejected_infeasible"],
            "rejection_rate": 1.0 - stats["generated"] / max(stats["tried"], 1),
            "samples_per_s": stats["generated"] / max(wall, 1e-9), "wall_s": wall,
            "shards": dcfg.n_shards, "skipped_shards": skipped}


def _ray_shards(jobs: list, workers: int, address: str):
    """Yield the results of ``_solve_shard`` over ``jobs`` computed as Ray tasks, as they finish."""
    from ..parallel import ray_session

    with ray_session(address, workers) as ray:
        task = ray.remote(num_cpus=1)(_solve_shard)
        pending = [task.remote(job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])


def _shard_complete(out: Path, index: int, count: int, cfg: OcpConfig) -> bool:
    path = out / f"shard_{index:05d}.npz"
    if not path.exists():
        return False
    try:
        with np.load(path) as z:
            if str(z["ocp_config_hash"]) != cfg.config_hash():
                raise ValueError(f"{path}: shard made for OcpConfig hash {z['ocp_config_hash']}, "
                                 f"not {cfg.config_hash()}; refusing to mix")
            return int(z["x0"].shape[0]) == count
    except (OSError, KeyError, zlib.error, EOFError) as exc:
        log.warning("%s unreadable (%s): regenerating", path, exc)
        return False


@dataclasses.dataclass(frozen=True)
class ExpertData:
    """A loaded split: arrays stacked over instances (M = number of instances).

    x0 (M, 4), P (M, N+1, 6), T (N,), X (M, N+1, 4), U (M, N), max_slack (M,), identity: a
    string naming the data (folder, config hash, seed, size, content checksum).
    """

    x0: np.ndarray
    P: np.ndarray
    T: np.ndarray
    X: np.ndarray
    U: np.ndarray
    max_slack: np.ndarray
    ocp_config_hash: str
    identity: dict

    def __len__(self) -> int:
        return int(self.x0.shape[0])

    def select(self, keep: np.ndarray, why: str) -> "ExpertData":
        """The instances where the boolean mask ``keep`` (M,) is True; ``why`` names the selection in
        the identity (with the number dropped), so a run on selected data says so."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (len(self),):
            raise ValueError(f"ExpertData.select: mask of shape {keep.shape}, expected ({len(self)},)")
        return dataclasses.replace(self, x0=self.x0[keep], P=self.P[keep], X=self.X[keep], U=self.U[keep],
                                   max_slack=self.max_slack[keep],
                                   identity={**self.identity, "n": int(keep.sum()),
                                             "dropped": {**self.identity.get("dropped", {}),
                                                         why: int((~keep).sum())}})

    def subset(self, n: int) -> "ExpertData":
        """The first n instances."""
        return dataclasses.replace(self, x0=self.x0[:n], P=self.P[:n], X=self.X[:n], U=self.U[:n],
                                   max_slack=self.max_slack[:n], identity={**self.identity, "n": min(n, len(self))})


def load(path: str | Path, cfg: Optional[OcpConfig] = None, limit: Optional[int] = None) -> ExpertData:
    """Load a split folder (all complete shards, in index order), or several: ``"a,b"`` concatenates
    the folders in that order (e.g. sampled data and closed-loop aggregation data); ``limit`` then
    applies to the total.

    Raises ValueError if a folder has no shards, the shards disagree on the OcpConfig, or ``cfg``
    is given and has another hash.
    """
    if isinstance(path, str) and "," in path:
        datas = [load(p.strip(), cfg) for p in path.split(",") if p.strip()]
        if len({d.ocp_config_hash for d in datas}) > 1:
            raise ValueError(f"{path}: the folders were made for different OcpConfigs")
        cat = {k: np.concatenate([getattr(d, k) for d in datas])[:limit] for k in ("x0", "P", "X", "U", "max_slack")}
        identity = {"parts": [d.identity for d in datas], "n": int(cat["x0"].shape[0]),
                    "ocp_config_hash": datas[0].ocp_config_hash}
        return ExpertData(T=datas[0].T, ocp_config_hash=datas[0].ocp_config_hash, identity=identity, **cat)
    folder = Path(path)
    mpath = folder / "manifest.json"
    if not mpath.exists():
        raise ValueError(f"{folder}: not a dataset folder (no manifest.json)")
    with open(mpath, encoding="utf-8") as fh:
        man = json.load(fh)
    chash = man["ocp_config_hash"]
    if cfg is not None and cfg.config_hash() != chash:
        raise ValueError(f"{folder}: dataset made for OcpConfig hash {chash}, not {cfg.config_hash()}")
    shards = sorted(folder.glob("shard_*.npz"))
    if not shards:
        raise ValueError(f"{folder}: no shards")
    parts: dict[str, list] = {k: [] for k in ("x0", "P", "X", "U", "max_slack")}
    T = None
    total = 0
    crc = 0
    for sp in shards:
        with np.load(sp) as z:
            if str(z["ocp_config_hash"]) != chash:
                raise ValueError(f"{sp}: shard of OcpConfig hash {z['ocp_config_hash']} in a {chash} dataset")
            for k in parts:
                parts[k].append(np.asarray(z[k]))
            T = np.asarray(z["T"])
            crc = zlib.crc32(np.ascontiguousarray(z["U"]).tobytes(), crc)
            total += z["x0"].shape[0]
        if limit is not None and total >= limit:
            break
    assert T is not None  # shards is non-empty, so the loop read at least one
    arr = {k: np.concatenate(v)[:limit] for k, v in parts.items()}
    identity = {"path": str(folder.resolve()), "split": man.get("split"), "seed": man.get("seed"),
                "ocp_config_hash": chash, "n": int(arr["x0"].shape[0]), "crc32_U": f"{crc:08x}"}
    return ExpertData(x0=arr["x0"], P=arr["P"], T=T, X=arr["X"], U=arr["U"], max_slack=arr["max_slack"],
                      ocp_config_hash=chash, identity=identity)


def solve_instances(cfg: OcpConfig, n: int, seed: int, expert: Optional[ExpertFactory] = None) -> ExpertData:
    """Solve ``n`` fresh accepted instances in memory (tests, quick checks); same filter and ``expert``
    as ``generate``."""
    dcfg = DatasetConfig(split="test", n_samples=n, shard_size=n, seed=seed)
    res = _solve_shard((cfg.to_dict(), dataclasses.asdict(dcfg), SPLITS.index("test"), 0, expert))
    a = res["arrays"]
    return ExpertData(x0=a["x0"], P=a["P"], T=a["T"], X=a["X"], U=a["U"], max_slack=a["max_slack"],
                      ocp_config_hash=cfg.config_hash(),
                      identity={"path": "<memory>", "seed": seed, "n": n, "ocp_config_hash": cfg.config_hash()})
