"""Training recipes: one YAML that reproduces a shipped model (datasets, DAgger rounds, export).

A recipe file (``configs/train/<name>.yaml``)::

    datasets:                  # `plannetx-ros dataset` runs, its options without the dashes
      - {out: data/paper, train: 100000, val: 10000, test: 10000, seed: 0, overspeed: true}
    rounds:                    # in order; a round's aggregations use the previous rounds' runs
      - name: round1
        aggregate:             # `plannetx-ros aggregate` runs (options without the dashes)
          - {out: data/dagger/d0_pol, policy: plannetx, checkpoint: ..., n_per_kind: 60, seed: 100000}
        train:                 # one TrainConfig (core/learning/train.py), as in `train --config`
          init_from: configs/train/init/plannetx_paper_1450k.pt
          out: runs/plannetx_dagger
          ...
      - name: pruned           # a round compresses instead of training: `plannetx-ros compress RECIPE CHECKPOINT OUT`
        compress: {recipe: configs/compress/plannetx_pruned.yaml, checkpoint: plannetx_ros/models/plannetx.pt,
                   out: runs/compress/plannetx_pruned_r13.pt}
      - name: average          # or averages the weights of checkpoints of one architecture (core/learning/average.py)
        average: {checkpoints: [runs/r0/best.pt, runs/r1/best.pt], weights: [0.5, 0.5], out: runs/avg.pt}
    export: plannetx_ros/models/plannetx.pt   # the last round's best.pt (or compress / average OUT) + .json go here
    requires: configs/train/plannetx.yaml     # optional: that recipe's steps (not its export) run first

The steps run in that order (datasets, then per round its aggregations and its training, then the
export). Each step's output is checked against the step before anything runs (:func:`step_status`):

- ``done``: the output exists, was made with the step's options and is complete: the step is skipped;
- ``resume``: a partial output of the same options (a dataset with missing shards, a training run
  that stopped early, a compression whose fine-tuning runs exist): the step continues it (the
  commands resume);
- ``todo``: no output yet;
- ``mismatch``: the output exists with other options: the recipe refuses to run (nothing is deleted
  or overwritten; an export over a different file needs ``--overwrite``).

A compress round's "options" are its compression recipe's stage configs and its source checkpoint
path, against the artefact's compression record (the ``recipe`` of each stage along
``source_compression``, and the first stage's ``source_checkpoint``; another path holding the bytes
of the record's ``source_sha256`` is the same source); it is ``resume`` while the
artefact is missing and a stage's ``work_dir`` holds fine-tuning runs of that stage's options
(``compress`` resumes them; runs of other options are a ``mismatch``). Whether such a run started from
the same model is checked by ``compress`` itself (structured_prune: the start weights' hash), as the
pruned start model exists only once the source is pruned.

What "the step's options" means per kind: a dataset split's manifest (split, seed, size, shard size,
sampler options, OcpConfig hash); an aggregation's manifest (``AggregateConfig``, the policy backend
and its checkpoint path); a training run's ``train_config.json`` (``TrainConfig`` without
``time_budget_s`` and ``stop_after``, which say where a run stops, not what it computes); an export's
bytes against the run's ``best.pt``; an average's recorded sources (paths and weights; a source that
exists must still hold the recorded bytes). Two recorded facts cannot be compared and are reported as notes
instead of refusals: a complete dataset made by another version of the sampler source (the
fingerprint guards the resumption of partial data, see ``dataset.sampler_fingerprint``), and an
aggregation made with the default checkpoint (recorded as ``shipped``: which file that was at the time
is not recorded). Paths compare as written (a checkpoint's content is not hashed).
"""
from __future__ import annotations

import dataclasses
import filecmp
import json
import math
from pathlib import Path
from typing import Any, Optional

import yaml

from ..config import OcpConfig
from . import dataset as ds
from .aggregate import AggregateConfig
from .artefact import file_sha256
from .average import normalized_weights
from .checkpoint import read_checkpoint
from .compress_recipe import CompressRecipe
from .train import TrainConfig

STEP_KINDS = ("dataset", "aggregate", "train", "compress", "average", "export")
STATES = ("done", "resume", "todo", "mismatch")
_TOP = ("requires", "datasets", "rounds", "export")
_ROUND = ("name", "aggregate", "train", "compress", "average")
_MAKES = ("train", "compress", "average")   # a round does exactly one of these
_COMPRESS = ("recipe", "checkpoint", "out")
_AVERAGE = ("checkpoints", "weights", "out", "test_data")
# TrainConfig fields that say where a run stops, not what it computes (train.py: resume)
_FREE = ("time_budget_s", "stop_after")


@dataclasses.dataclass(frozen=True)
class Step:
    """One step of a recipe. kind: one of ``STEP_KINDS``; out: the folder or file it writes;
    options: the command's options as written in the recipe (dataset, aggregate), the
    ``TrainConfig`` as a dict (train), ``{recipe, checkpoint, method, stages}`` (compress: the
    compression recipe's path and its stage configs as dicts) or ``{"from": best.pt}`` (export);
    round: its round's name."""

    kind: str
    out: str
    options: dict
    round: str = ""

    def __post_init__(self) -> None:
        if self.kind not in STEP_KINDS:
            raise ValueError(f"Step.kind must be one of {STEP_KINDS}, got {self.kind!r}")
        if not isinstance(self.out, str) or not self.out:
            raise ValueError(f"recipe {self.kind} step: 'out' must be a non-empty path, got {self.out!r}")


@dataclasses.dataclass(frozen=True)
class Recipe:
    """A parsed recipe: its steps in order (see the module docstring for the file format)."""

    path: str
    steps: tuple

    @classmethod
    def from_yaml(cls, path: str | Path, _seen: Optional[set] = None) -> "Recipe":
        """Read and validate a recipe file (and the recipes it ``requires``); ValueError naming the bad
        entry and the valid choices."""
        p = Path(path)
        data = _read_yaml(p)
        if not isinstance(data, dict) or "rounds" not in data:
            raise ValueError(f"{p}: not a recipe (a mapping with 'rounds', optional 'datasets' and 'export'; "
                             "a file with a single 'train:' section is run with `plannetx-ros train --config`)")
        unknown = sorted(set(data) - set(_TOP))
        if unknown:
            raise ValueError(f"{p}: unknown recipe key(s) {unknown}; valid keys: {list(_TOP)}")
        steps: list[Step] = []
        requires = data.get("requires") or []
        if isinstance(requires, str):
            requires = [requires]
        for req in requires:
            # another recipe's datasets, aggregations and runs (not its export) come first
            if Path(req).resolve() == p.resolve() or _seen is not None and Path(req).resolve() in _seen:
                raise ValueError(f"{p}: 'requires' {req} is circular")
            sub = cls.from_yaml(req, _seen=(_seen or set()) | {p.resolve()})
            steps += [st for st in sub.steps if st.kind != "export" and st not in steps]
        n_required = len(steps)
        for i, opts in enumerate(data.get("datasets") or []):
            st = Step("dataset", _out_of(p, f"datasets[{i}]", opts), dict(opts))
            if st not in steps:   # the same dataset as a required recipe's is made once
                steps.append(st)
        rounds = data["rounds"]
        if not isinstance(rounds, list) or not rounds:
            raise ValueError(f"{p}: 'rounds' must be a non-empty list of {{name, aggregate, train | compress}}")
        names: set[str] = set()
        for i, rnd in enumerate(rounds):
            if not isinstance(rnd, dict):
                raise ValueError(f"{p}: rounds[{i}] must be a mapping with keys {list(_ROUND)}")
            bad = sorted(set(rnd) - set(_ROUND))
            if bad:
                raise ValueError(f"{p}: rounds[{i}]: unknown key(s) {bad}; valid keys: {list(_ROUND)}")
            name = str(rnd.get("name") or f"round{i + 1}")
            if name in names:
                raise ValueError(f"{p}: rounds[{i}]: the name {name!r} is used twice")
            names.add(name)
            for j, opts in enumerate(rnd.get("aggregate") or []):
                steps.append(Step("aggregate", _out_of(p, f"rounds[{i}].aggregate[{j}]", opts), dict(opts), name))
            makes = [k for k in _MAKES if k in rnd]
            if len(makes) > 1:
                raise ValueError(f"{p}: rounds[{i}] ({name}) has sections {makes}; a round does one of {list(_MAKES)}")
            if not makes:
                raise ValueError(f"{p}: rounds[{i}] ({name}) needs a 'train' section (TrainConfig fields), "
                                 "a 'compress' section ({recipe, checkpoint, out}) or an 'average' section "
                                 "({checkpoints, weights, out})")
            if "compress" in rnd:
                steps.append(compress_step_of(rnd["compress"], f"{p}: rounds[{i}] ({name}).compress", name))
                continue
            if "average" in rnd:
                steps.append(average_step_of(rnd["average"], f"{p}: rounds[{i}] ({name}).average", name))
                continue
            if not isinstance(rnd.get("train"), dict):
                raise ValueError(f"{p}: rounds[{i}] ({name}).train must be a mapping of TrainConfig fields")
            tcfg = train_config_of(rnd["train"], f"{p}: rounds[{i}] ({name}).train")
            steps.append(Step("train", tcfg.out, dataclasses.asdict(tcfg), name))
        if data.get("export") is not None:
            dst = data["export"]
            if not isinstance(dst, str) or not dst.endswith(".pt"):
                raise ValueError(f"{p}: 'export' must be the destination checkpoint path (…/<name>.pt), got {dst!r}")
            last = next(s for s in reversed(steps) if s.kind in _MAKES)
            src = str(Path(last.out) / "best.pt") if last.kind == "train" else last.out
            steps.append(Step("export", dst, {"from": src}, last.round))
        steps = _needed(steps, n_required)
        outs = [s.out for s in steps]
        dup = sorted({o for o in outs if outs.count(o) > 1})
        if dup:
            raise ValueError(f"{p}: two steps write the same output {dup} with different options")
        return cls(str(p), tuple(steps))


def step_inputs(step: Step) -> list[str]:
    """The paths a step reads (data folders, init and policy checkpoints)."""
    o = step.options
    if step.kind == "train":
        data = ",".join(str(o.get(k) or "") for k in ("train_data", "val_data", "test_data"))
        return [d.strip() for d in data.split(",") if d.strip()] + ([o["init_from"]] if o.get("init_from") else [])
    if step.kind == "aggregate":
        return [str(o["checkpoint"])] if o.get("checkpoint") else []
    if step.kind == "compress":
        return [o["checkpoint"], *compress_recipe_of(step).data_folders()]
    if step.kind == "average":
        return list(o["checkpoints"]) + ([o["test_data"]] if o.get("test_data") else [])
    if step.kind == "export":
        return [o["from"]]
    return []


def _needed(steps: list[Step], n_required: int) -> list[Step]:
    """``steps`` without the required recipes' steps (the first ``n_required``) whose output no later kept
    step reads: a recipe that ``requires`` another takes its data, not its later rounds."""
    def provides(step: Step, path: str) -> bool:
        out, q = Path(step.out), Path(path)
        return q == out or out in q.parents

    keep = [i >= n_required for i in range(len(steps))]
    for i in range(len(steps) - 1, -1, -1):
        if keep[i]:
            for path in step_inputs(steps[i]):
                for j in range(i):
                    if not keep[j] and provides(steps[j], path):
                        keep[j] = True
    return [st for st, k in zip(steps, keep) if k]


def is_recipe(path: str | Path) -> bool:
    """Whether a YAML file is a recipe (top-level ``rounds``) rather than a single ``train`` section."""
    data = _read_yaml(Path(path))
    return isinstance(data, dict) and "rounds" in data


def _read_yaml(path: Path) -> Any:
    with open(path, encoding="utf-8") as fh:
        try:
            return yaml.safe_load(fh)
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            at = f" (line {where.line + 1})" if where is not None else ""
            raise ValueError(f"{path}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None


def _out_of(path: Path, where: str, opts: Any) -> str:
    if not isinstance(opts, dict) or not opts.get("out"):
        raise ValueError(f"{path}: {where} must be a mapping of options with 'out', got {opts!r}")
    return str(opts["out"])


def compress_step_of(section: Any, where: str, round_name: str) -> Step:
    """The Step of a round's ``compress`` section (its compression recipe read and validated here)."""
    if not isinstance(section, dict):
        raise ValueError(f"{where} must be a mapping with keys {list(_COMPRESS)}, got {section!r}")
    bad = sorted(set(section) - set(_COMPRESS))
    missing = [k for k in _COMPRESS if not isinstance(section.get(k), str) or not section.get(k)]
    if bad or missing:
        raise ValueError(f"{where}: " + (f"unknown key(s) {bad}; " if bad else "")
                         + (f"missing or empty {missing}; " if missing else "") + f"valid keys: {list(_COMPRESS)}")
    if not section["out"].endswith(".pt"):
        raise ValueError(f"{where}: 'out' must be a checkpoint path ending in .pt, got {section['out']!r}")
    try:
        crec = CompressRecipe.from_yaml(section["recipe"])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    return Step("compress", section["out"], {"recipe": section["recipe"], "checkpoint": section["checkpoint"],
                                             "method": crec.method, "stages": crec.records()}, round_name)


def average_step_of(section: Any, where: str, round_name: str) -> Step:
    """The Step of a round's ``average`` section: ``checkpoints`` (two or more paths), ``weights`` (one
    per checkpoint, scaled to sum 1; ``average.normalized_weights``), ``out`` (a .pt path) and optional
    ``test_data`` (a split folder the average is evaluated on, recorded as a run's test metrics)."""
    if not isinstance(section, dict):
        raise ValueError(f"{where} must be a mapping with keys {list(_AVERAGE)}, got {section!r}")
    bad = sorted(set(section) - set(_AVERAGE))
    if bad:
        raise ValueError(f"{where}: unknown key(s) {bad}; valid keys: {list(_AVERAGE)}")
    ckpts, out = section.get("checkpoints"), section.get("out")
    if not isinstance(ckpts, list) or len(ckpts) < 2 or not all(isinstance(c, str) and c for c in ckpts):
        raise ValueError(f"{where}: 'checkpoints' must be a list of two or more checkpoint paths, got {ckpts!r}")
    if not isinstance(out, str) or not out.endswith(".pt"):
        raise ValueError(f"{where}: 'out' must be a checkpoint path ending in .pt, got {out!r}")
    weights = section.get("weights")
    if not isinstance(weights, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                for x in weights):
        raise ValueError(f"{where}: 'weights' must be a list of numbers, one per checkpoint, got {weights!r}")
    w = normalized_weights(weights, len(ckpts), where)
    test = section.get("test_data", "")
    if not isinstance(test, str):
        raise ValueError(f"{where}: 'test_data' must be a split folder path, got {test!r}")
    return Step("average", out, {"checkpoints": list(ckpts), "weights": w, "test_data": test}, round_name)


def average_status(step: Step) -> Status:
    """The state of an ``average`` step: ``done`` when ``out`` records the same sources (paths and
    weights) and each source that exists still has the recorded bytes; ``mismatch`` otherwise."""
    out = Path(step.out)
    if not out.exists():
        return Status("todo", f"{out}: not averaged yet")
    try:
        metrics = read_checkpoint(out).get("metrics", {})
    except ValueError as exc:
        return Status("mismatch", str(exc))
    rec = metrics.get("average")
    if step.options.get("test_data") and "test" not in metrics:
        return Status("mismatch", f"{out} has no test metrics, the recipe asks them on {step.options['test_data']}")
    if not isinstance(rec, list):
        return Status("mismatch", f"{out} exists and is not an averaged checkpoint")
    have = [(r.get("path"), round(float(r.get("weight", -1)), 9)) for r in rec]
    want = [(c, round(w, 9)) for c, w in zip(step.options["checkpoints"], step.options["weights"])]
    if have != want:
        return Status("mismatch", f"{out}: averaged from {have}, the recipe asks {want}")
    for r in rec:
        if Path(r["path"]).exists() and file_sha256(r["path"]) != r.get("sha256"):
            return Status("mismatch", f"{out}: its source {r['path']} has changed since it was averaged")
    return Status("done", f"{out}: averaged from the same sources and weights")


def train_config_of(section: dict, where: str) -> TrainConfig:
    """The TrainConfig of a recipe's ``train`` section (the one definition: ``TrainConfig``)."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(section) - names)
    if unknown:
        raise ValueError(f"{where}: unknown TrainConfig field(s) {unknown}; valid fields: {sorted(names)}")
    try:
        return TrainConfig(**section)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Status:
    """A step's state (``STATES``) and one line saying why."""

    state: str
    why: str


def dataset_status(split_dir: str | Path, cfg: OcpConfig, dcfg: ds.DatasetConfig) -> Status:
    """The state of one dataset split folder against the DatasetConfig that would make it."""
    out = Path(split_dir)
    mpath = out / "manifest.json"
    if not mpath.exists():
        return Status("todo", f"{out}: not made yet") if not out.exists() or not any(out.iterdir()) else \
            Status("mismatch", f"{out} exists and is not a dataset split (no manifest.json)")
    with open(mpath, encoding="utf-8") as fh:
        have = json.load(fh)
    want = ds._manifest(cfg, dcfg)
    for key in ("format_version", "split", "seed", "shard_size", "p_change", "p_cutin", "overspeed",
                "widened", "slack_keep", "ocp_config_hash"):
        if have.get(key) != want.get(key):
            return Status("mismatch", f"{out}: existing dataset has {key}={have.get(key)!r}, the recipe asks "
                                      f"{want.get(key)!r}")
    # the shards on disk are the data (``dataset.load`` reads them all), whatever size a run was asked
    extra = [q.name for q in out.glob("shard_*.npz") if int(q.stem.split("_")[1]) >= dcfg.n_shards]
    if extra:
        return Status("mismatch", f"{out}: holds {len(extra)} shard(s) beyond the recipe's {dcfg.n_samples} "
                                  f"instances ({dcfg.n_shards} shards), which training would load too")
    complete = all(ds._shard_complete(out, i, dcfg.shard_count(i), cfg) for i in range(dcfg.n_shards))
    note = "" if have.get("sampler") == want["sampler"] else \
        f" (made by sampler source {have.get('sampler')}, this code's is {want['sampler']})"
    if complete and have.get("n_samples") != dcfg.n_samples:
        note += f" (its manifest asks {have.get('n_samples')}: an interrupted larger run)"
    if complete:
        return Status("done", f"{out}: {dcfg.n_samples} instances, complete{note}")
    if note:
        return Status("mismatch", f"{out}: partial dataset of another sampler source{note}; it cannot be resumed")
    return Status("resume", f"{out}: partial, the missing shards will be generated")


def aggregate_status(out_dir: str | Path, cfg: OcpConfig, acfg: AggregateConfig, policy: str,
                     checkpoint: Optional[str]) -> Status:
    """The state of an aggregation folder against the step's AggregateConfig and policy."""
    out = Path(out_dir)
    mpath = out / "manifest.json"
    if not mpath.exists():
        if out.exists():
            return Status("mismatch", f"{out} exists without a manifest.json (an interrupted aggregation "
                                      "writes its manifest last); move it away to collect again")
        return Status("todo", f"{out}: not collected yet")
    with open(mpath, encoding="utf-8") as fh:
        have = json.load(fh)
    want = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(acfg).items()}
    got = have.get("aggregate") or {}
    for key, val in want.items():
        if got.get(key) != val:
            return Status("mismatch", f"{out}: existing aggregation has {key}={got.get(key)!r}, the recipe asks "
                                      f"{val!r}")
    if have.get("ocp_config_hash") != cfg.config_hash():
        return Status("mismatch", f"{out}: made for OcpConfig hash {have.get('ocp_config_hash')}, not "
                                  f"{cfg.config_hash()}")
    backend, _, ckpt = str(have.get("policy", "")).partition(":")
    if backend != policy:
        return Status("mismatch", f"{out}: driven by policy {backend!r}, the recipe asks {policy!r}")
    note = ""
    if policy != "mpc" and ckpt != (checkpoint or "shipped"):
        if ckpt != "shipped":
            return Status("mismatch", f"{out}: driven by checkpoint {ckpt}, the recipe asks {checkpoint or 'shipped'}")
        note = f" (recorded checkpoint 'shipped', the recipe names {checkpoint})"
    return Status("done", f"{out}: {have.get('n_samples')} instances{note}")


def _completed(tcfg: TrainConfig, records: list[dict]) -> bool:
    if not records:
        return False
    last = records[-1]
    target = min(tcfg.stop_after or tcfg.epochs, tcfg.epochs)
    return last["epoch"] >= target or bool(tcfg.time_budget_s and last["wall_s"] >= tcfg.time_budget_s)


def train_status(tcfg: TrainConfig) -> Status:
    """The state of a training run folder against the step's TrainConfig."""
    out = Path(tcfg.out)
    cpath = out / "train_config.json"
    if not cpath.exists():
        if out.exists() and any(out.iterdir()):
            return Status("mismatch", f"{out} exists and is not a training run (no train_config.json)")
        return Status("todo", f"{out}: not trained yet")
    with open(cpath, encoding="utf-8") as fh:
        stored = {**dataclasses.asdict(TrainConfig()), **json.load(fh)}
    mine = {k: v for k, v in dataclasses.asdict(tcfg).items() if k not in _FREE}
    key = _differs({k: stored.get(k) for k in mine}, mine)
    if key is not None:
        return Status("mismatch", f"{out}: existing run has {key}={stored.get(key)!r}, the recipe asks {mine[key]!r}")
    records = []
    mpath = out / "metrics.jsonl"
    if mpath.exists():
        records = [json.loads(line) for line in open(mpath, encoding="utf-8") if line.strip()]
    if _completed(tcfg, records) and (out / "best.pt").exists():
        return Status("done", f"{out}: {records[-1]['epoch']} epoch(s), best at epoch {records[-1]['best_epoch']}")
    return Status("resume", f"{out}: {len(records)} epoch(s) so far, resumed from last.pt" if records else
                  f"{out}: started, resumed")


def _differs(have: dict, want: dict) -> Optional[str]:
    """The first field where two config dicts differ (floats compared with ``math.isclose``), or None."""
    for key in sorted(set(have) | set(want)):
        a, b = have.get(key), want.get(key)
        if isinstance(a, list):
            a = tuple(a)
        if isinstance(b, list):
            b = tuple(b)
        if a != b and not (isinstance(a, float) and isinstance(b, (int, float)) and math.isclose(a, b)):
            return key
    return None


def compress_recipe_of(step: Step) -> CompressRecipe:
    """The compression recipe of a compress step, from the stage configs the step recorded when the
    recipe was read (the file is read once, by :func:`compress_step_of`)."""
    o = step.options
    return CompressRecipe.from_records(o["recipe"], o["method"], o["stages"])


def _stale_runs(stage: Any) -> Optional[str]:
    """A fine-tuning run under a pruning stage's ``work_dir`` made with other options than the stage's,
    as one line, or None (the structural fields, which the pruning fixes at run time, are taken from
    the run; where a run stops is not compared, as in :func:`train_status`)."""
    work = getattr(stage, "work_dir", "")
    if not work or not Path(work).is_dir():
        return None
    for cpath in sorted(Path(work).glob("*/train_config.json")):
        try:
            with open(cpath, encoding="utf-8") as fh:
                have = json.load(fh)
            want = dataclasses.asdict(stage.train_config(
                width=have["width"], depth=have["depth"], lookahead=tuple(have["lookahead"]),
                project=have["project"], epochs=have["epochs"], out=have["out"]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return f"{cpath.parent} is not a fine-tuning run of this stage ({exc})"
        for free in _FREE:
            want.pop(free, None)
        key = _differs({k: have.get(k) for k in want}, want)
        if key is not None:
            return f"{cpath.parent}: existing fine-tuning run has {key}={have.get(key)!r}, the stage asks {want[key]!r}"
    return None


def compress_status(crec: CompressRecipe, checkpoint: str, out: str | Path) -> Status:
    """The state of a compressed artefact against a compress round (module docstring)."""
    o = Path(out)
    side = o.with_suffix(".json")
    if not o.exists():
        if side.exists():
            return Status("mismatch", f"{o} is missing but {side} exists (a partial artefact); move the .json "
                                      "away to compress again")
        stale = next((why for s in crec.stages if (why := _stale_runs(s))), None)
        if stale:
            return Status("mismatch", stale)
        dirs = [Path(w) for s in crec.stages if (w := getattr(s, "work_dir", ""))]
        runs = [str(d) for d in dirs if d.is_dir() and any(d.iterdir())]
        if runs:
            return Status("resume", f"{o}: not written yet; `compress` resumes the fine-tuning runs in "
                                    f"{', '.join(runs)}")
        return Status("todo", f"{o}: not compressed yet")
    try:
        with open(side, encoding="utf-8") as fh:
            rec = json.load(fh)["compression"]
    except (OSError, ValueError, KeyError, TypeError):
        rec = None
    if not isinstance(rec, dict):
        return Status("mismatch", f"{o} exists and is not an artefact of `plannetx-ros compress` (no compression "
                                  f"record in {side})")
    kind = type(crec.stages[0])
    for i in range(len(crec.stages) - 1, -1, -1):
        if not isinstance(rec, dict):
            return Status("mismatch", f"{o}: its record has fewer stages than the {len(crec.stages)} of {crec.path}")
        try:
            have = dataclasses.asdict(kind.from_dict(rec.get("recipe") or {}))
        except (ValueError, TypeError) as exc:
            return Status("mismatch", f"{o}: its stage {i + 1} was made with another kind of recipe ({exc})")
        want = dataclasses.asdict(crec.stages[i])
        key = _differs(have, want)
        if key is not None:
            return Status("mismatch", f"{o}: existing artefact has {key}={have.get(key)!r} in stage {i + 1}, "
                                      f"{crec.path} asks {want.get(key)!r}")
        if i > 0:
            rec = rec.get("source_compression")
    made = str(rec.get("source_checkpoint"))
    if made != checkpoint:
        # the same bytes under another path are the same source (a model whose shipped path now
        # holds a newer one, named by its run folder); the record's source_sha256 says which bytes
        sha = rec.get("source_sha256")
        if not (sha and Path(checkpoint).exists() and file_sha256(checkpoint) == sha):
            return Status("mismatch", f"{o}: made from {made}, the recipe asks {checkpoint}")
        return Status("done", f"{o}: {crec.method}, {len(crec.stages)} stage(s) from {checkpoint} (made from "
                              f"{made}, the same bytes)")
    if not Path(checkpoint).exists():
        return Status("done", f"{o}: {crec.method}, {len(crec.stages)} stage(s) from {checkpoint} (which is not "
                              "on disk now)")
    return Status("done", f"{o}: {crec.method}, {len(crec.stages)} stage(s) from {checkpoint}")


def export_status(src: str | Path, dst: str | Path) -> Status:
    """The state of an export (``src`` best.pt copied with its JSON to ``dst``)."""
    s, d = Path(src), Path(dst)
    if not d.exists():
        return Status("todo", f"{d}: not exported yet")
    if not s.exists():
        return Status("mismatch", f"{d} exists and {s} is not made yet; the export would replace it "
                                  "(pass --overwrite)")
    same = filecmp.cmp(s, d, shallow=False) and d.with_suffix(".json").exists() and \
        filecmp.cmp(s.with_suffix(".json"), d.with_suffix(".json"), shallow=False)
    if same:
        return Status("done", f"{d}: the same bytes as {s}")
    return Status("mismatch", f"{d} exists and differs from {s} (pass --overwrite to replace it)")
