"""`plannetx-ros recipe`: a whole training recipe (dataset, two rounds with an aggregation, export) end to
end on a tiny budget; a second run skips every step; changed options are refused in one line; the
shipped recipes parse and name their steps."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from plannetx_ros.cli import main
from plannetx_ros.core.learning.recipe import Recipe

ROOT = Path(__file__).resolve().parents[1]
NET = {"model": "plannetx", "width": 16, "depth": 1, "lookahead": [1, 2], "batch_size": 64, "epochs": 1,
       "threads": 1, "lr": 0.001, "seed": 0}


def _recipe(agg_seed: int = 100_000, lr: float = 0.001, stop_after: int = 1) -> dict:
    return {
        "datasets": [{"out": "data/tiny", "train": 200, "val": 40, "test": 40, "shard_size": 100, "seed": 3}],
        "rounds": [
            {"name": "r0", "train": {**NET, "train_data": "data/tiny/train", "val_data": "data/tiny/val",
                                     "out": "runs/r0"}},
            {"name": "r1",
             "aggregate": [{"out": "data/agg", "policy": "plannetx", "checkpoint": "runs/r0/best.pt",
                            "kinds": "braking", "n_per_kind": 1, "seed": agg_seed, "beta": 0, "rng_seed": 1}],
             "train": {**NET, "lr": lr, "epochs": 2, "stop_after": stop_after, "init_from": "runs/r0/best.pt",
                       "train_data": "data/agg,data/tiny/train",
                       "val_data": "data/tiny/val", "test_data": "data/tiny/test", "out": "runs/r1"}},
        ],
        "export": "models/tiny.pt",
    }


def _write(path: Path, recipe: dict) -> str:
    path.write_text(yaml.safe_dump(recipe, sort_keys=False), encoding="utf-8")
    return str(path)


def _states(out: str) -> list[str]:
    return [line.split()[1] for line in out.splitlines() if line.startswith("[")]


def test_recipe_end_to_end_resume_and_refusals(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path / "tiny.yaml", _recipe())

    assert main(["recipe", path, "--dry-run"]) == 0
    assert _states(capsys.readouterr().out) == ["todo"] * 5
    assert not (tmp_path / "data").exists() and not (tmp_path / "runs").exists()   # a dry run writes nothing

    assert main(["recipe", path, "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "all 5 steps done" in out
    man = json.loads((tmp_path / "data/agg/manifest.json").read_text())
    assert man["policy"] == "plannetx:runs/r0/best.pt" and man["aggregate"]["n_per_kind"] == 1
    assert man["aggregate"]["kinds"] == ["braking"] and man["n_samples"] > 10
    r1 = json.loads((tmp_path / "runs/r1/best.json").read_text())
    assert r1["train_config"]["init_from"] == "runs/r0/best.pt" and r1["metrics"]["epoch"] == 1
    assert r1["metrics"]["n_train"] == man["n_samples"] + 200
    assert (tmp_path / "models/tiny.pt").read_bytes() == (tmp_path / "runs/r1/best.pt").read_bytes()
    assert (tmp_path / "models/tiny.json").read_bytes() == (tmp_path / "runs/r1/best.json").read_bytes()

    # resumed: every step's output matches, nothing runs again
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file() and p.name != "tiny.yaml"}
    assert main(["recipe", path]) == 0
    out = capsys.readouterr().out
    assert _states(out) == ["done"] * 5 and "== step" not in out
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps

    # a partial output is resumed: a lost shard is generated again (the same data), the rest is skipped
    shard = tmp_path / "data/tiny/train/shard_00001.npz"
    shard.unlink()
    assert main(["recipe", path, "--dry-run"]) == 0
    assert _states(capsys.readouterr().out) == ["resume"] + ["done"] * 4
    assert main(["recipe", path]) == 0
    out = capsys.readouterr().out
    assert out.count("== step") == 2 and "generated 100 now (1 shards resumed)" in out   # the step and its end
    stamps[shard] = shard.stat().st_mtime_ns
    stamps[shard.parent / "manifest.json"] = (shard.parent / "manifest.json").stat().st_mtime_ns

    # another aggregation seed, another learning rate: refused before anything runs, nothing touched
    for bad, what in ((_recipe(agg_seed=100_001), "existing aggregation has seed=100000, the recipe asks 100001"),
                      (_recipe(lr=0.002), "existing run has lr=0.001, the recipe asks 0.002")):
        assert main(["recipe", _write(tmp_path / "bad.yaml", bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "refused" in err and what in err, err
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps

    # an export over a different file needs --overwrite, and then replaces only that file
    (tmp_path / "models/tiny.pt").write_bytes(b"not this")
    assert main(["recipe", path]) == 2
    assert "models/tiny.pt exists and differs" in capsys.readouterr().err
    assert main(["recipe", path, "--overwrite"]) == 0
    capsys.readouterr()
    assert (tmp_path / "models/tiny.pt").read_bytes() == (tmp_path / "runs/r1/best.pt").read_bytes()

    # the last round resumed past its stop_after: the export, "done" before the round ran, is checked again
    # after it (the retrained best.pt differs from the exported file) and refused without --overwrite
    before = (tmp_path / "models/tiny.pt").read_bytes()
    longer = _write(tmp_path / "longer.yaml", _recipe(stop_after=2))
    assert main(["recipe", longer, "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert "== step 4/5 done" in captured.out and "models/tiny.pt exists and differs" in captured.err
    assert (tmp_path / "models/tiny.pt").read_bytes() == before != (tmp_path / "runs/r1/best.pt").read_bytes()
    assert main(["recipe", longer, "--overwrite"]) == 0
    assert _states(capsys.readouterr().out) == ["done"] * 4 + ["todo"]
    assert (tmp_path / "models/tiny.pt").read_bytes() == (tmp_path / "runs/r1/best.pt").read_bytes()


def test_recipe_bad_input_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cases = [
        ({**_recipe(), "stages": []}, "unknown recipe key(s) ['stages']"),
        ({"rounds": [{"name": "a", "train": {**NET, "out": "runs/a", "epoch": 3}}]}, "unknown TrainConfig field(s)"),
        ({"rounds": [{"name": "a", "train": {**NET, "out": "runs/a", "model": "nope"}}]}, "TrainConfig.model"),
        ({"rounds": [{"name": "a", "aggregate": [{"out": "x", "n_per_kind": 1, "colour": 2}],
                      "train": {**NET, "out": "runs/a"}}]}, "unknown aggregate option 'colour'"),
        ({"rounds": [{"name": "a"}]}, "needs a 'train' section"),
        ({"rounds": [{"name": "a", "train": {**NET, "out": "same"}}, {"name": "b", "train": {**NET, "out": "same"}}]},
         "two steps write the same output"),
    ]
    for recipe, what in cases:
        assert main(["recipe", _write(tmp_path / "r.yaml", recipe), "--dry-run"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and what in err, err
    (tmp_path / "broken.yaml").write_text("rounds: [\n", encoding="utf-8")
    assert main(["recipe", str(tmp_path / "broken.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not valid YAML" in err, err
    assert main(["recipe", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    # a whole recipe given to `train --config` says which command runs it
    assert main(["train", "--config", _write(tmp_path / "r.yaml", _recipe())]) == 2
    assert "plannetx-ros recipe" in capsys.readouterr().err


def test_requires_takes_the_needed_steps_of_another_recipe(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path / "base.yaml", _recipe())
    child = {"requires": "base.yaml",
             "rounds": [{"name": "c1", "train": {**NET, "train_data": "data/agg", "val_data": "data/tiny/val",
                                                 "out": "runs/c1"}}],
             "export": "models/child.pt"}
    steps = Recipe.from_yaml(_write(tmp_path / "child.yaml", child)).steps
    # the dataset, round 0 (its policy drives the aggregation) and the aggregation; not base's round 1 or export
    assert [(s.kind, s.out) for s in steps] == [("dataset", "data/tiny"), ("train", "runs/r0"),
                                                ("aggregate", "data/agg"), ("train", "runs/c1"),
                                                ("export", "models/child.pt")]


@pytest.mark.parametrize("name", ["plannetx", "plannetx_enc", "plannetx_lu", "bc"])
def test_shipped_recipes_parse_and_export_their_model(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    steps = Recipe.from_yaml(f"configs/train/{name}.yaml").steps
    assert steps[-1].kind == "export" and steps[-1].out == f"plannetx_ros/models/{name}.pt"
    trains = [s for s in steps if s.kind == "train"]
    assert trains[-1].options["model"] == name
    last = [s for s in steps if s.kind in ("train", "average")][-1]
    if last.kind == "average":   # the export is an average of the last run and the model it started from
        assert steps[-1].options["from"] == last.out
        assert last.options["checkpoints"] == [trains[-1].options["init_from"], f"{trains[-1].out}/best.pt"]
    else:
        assert steps[-1].options["from"] == f"{trains[-1].out}/best.pt"
    # the first round starts from a checkpoint in the repository; later rounds from the latest model: the
    # previous round's best or the average made after it; an average averages models made before it
    assert Path(trains[0].options["init_from"]).is_file()
    latest, made = None, set()
    for st in steps:
        if st.kind == "train" and st.options["model"] == name:
            if latest is not None:
                assert st.options["init_from"] == latest
            latest = f"{st.out}/best.pt"
            made.add(latest)
        elif st.kind == "average":
            assert set(st.options["checkpoints"]) <= made
            latest = st.out
            made.add(latest)


def _prune_recipe(lr: float = 0.001) -> dict:
    return {"method": "l1_structured",
            "prune": {"train_data": "data/tiny/train", "val_data": "data/tiny/val", "target_removed": 0.5,
                      "steps": 1, "epochs_per_step": 0, "final_epochs": 1, "lr": lr, "batch_size": 64,
                      "seed": 0, "threads": 1, "work_dir": "runs/prune_steps"}}


def test_a_compress_round_prunes_the_previous_round_resumes_and_refuses_other_options(tmp_path, monkeypatch,
                                                                                       capsys):
    """A round may compress (`plannetx-ros compress`) instead of training: the pruned artefact of round 0's
    model is exported; a second run finds it done; another compression recipe is refused in one line."""
    monkeypatch.chdir(tmp_path)
    _write(tmp_path / "prune.yaml", _prune_recipe())
    recipe = _recipe()
    recipe["rounds"] = [recipe["rounds"][0],
                        {"name": "pruned", "compress": {"recipe": "prune.yaml", "checkpoint": "runs/r0/best.pt",
                                                        "out": "runs/pruned.pt"}}]
    recipe["export"] = "models/pruned.pt"
    path = _write(tmp_path / "chain.yaml", recipe)
    steps = Recipe.from_yaml(path).steps
    assert [s.kind for s in steps] == ["dataset", "train", "compress", "export"]
    assert steps[-1].options == {"from": "runs/pruned.pt"}

    assert main(["recipe", path, "--no-progress"]) == 0
    assert "all 4 steps done" in capsys.readouterr().out
    comp = json.loads((tmp_path / "runs/pruned.json").read_text())["compression"]
    assert comp["source_checkpoint"] == "runs/r0/best.pt" and comp["width"] < comp["source_width"]
    assert comp["recipe"]["lr"] == 0.001
    assert (tmp_path / "models/pruned.pt").read_bytes() == (tmp_path / "runs/pruned.pt").read_bytes()

    assert main(["recipe", path, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert _states(out) == ["done"] * 4 and "runs/pruned.pt: l1_structured, 1 stage(s) from runs/r0/best.pt" in out

    # the same source bytes under another path are the same source; other bytes are not
    (tmp_path / "runs/r0_copy.pt").write_bytes((tmp_path / "runs/r0/best.pt").read_bytes())
    recipe["rounds"][1]["compress"]["checkpoint"] = "runs/r0_copy.pt"
    moved = _write(tmp_path / "moved.yaml", recipe)
    assert main(["recipe", moved, "--dry-run"]) == 0
    assert "(made from runs/r0/best.pt, the same bytes)" in capsys.readouterr().out
    (tmp_path / "runs/r0_copy.pt").write_bytes(b"other")
    assert main(["recipe", moved, "--dry-run"]) == 2
    assert "made from runs/r0/best.pt, the recipe asks runs/r0_copy.pt" in capsys.readouterr().err

    # another learning rate in the compression recipe: refused, the artefact untouched
    before = (tmp_path / "runs/pruned.pt").read_bytes()
    _write(tmp_path / "prune.yaml", _prune_recipe(lr=0.002))
    assert main(["recipe", path]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "existing artefact has lr=0.001 in stage 1, prune.yaml asks 0.002" in err, err
    assert (tmp_path / "runs/pruned.pt").read_bytes() == before

    # an artefact whose .pt is gone but whose .json is left is partial, not done
    _write(tmp_path / "prune.yaml", _prune_recipe())
    (tmp_path / "runs/pruned.pt").unlink()
    assert main(["recipe", path, "--dry-run"]) == 2
    assert "runs/pruned.pt is missing but runs/pruned.json exists" in capsys.readouterr().err
    (tmp_path / "runs/pruned.json").unlink()
    # fine-tuning runs of other options are refused before anything runs, not found out at run time
    _write(tmp_path / "prune.yaml", _prune_recipe(lr=0.002))
    assert main(["recipe", path, "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "existing fine-tuning run has lr=0.001, the stage asks 0.002" in err, err
    # a missing artefact whose fine-tuning folder exists is resumed, not started again
    _write(tmp_path / "prune.yaml", _prune_recipe())
    assert main(["recipe", path, "--dry-run", "--overwrite"]) == 0
    assert _states(capsys.readouterr().out) == ["done", "done", "resume", "todo"]
    assert main(["recipe", path, "--overwrite"]) == 0
    out = capsys.readouterr().out
    assert "epoch 1 train" not in out and "all 4 steps done" in out   # the finished fine-tuning is not run again
    assert json.loads((tmp_path / "runs/pruned.json").read_text())["compression"]["width"] == comp["width"]


def test_compress_round_bad_input_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path / "prune.yaml", _prune_recipe())
    train = {**NET, "out": "runs/a"}
    cases = [
        ({"rounds": [{"name": "a", "compress": {"recipe": "nope.yaml", "checkpoint": "x.pt", "out": "y.pt"}}]},
         "recipe nope.yaml does not exist"),
        ({"rounds": [{"name": "a", "train": train,
                      "compress": {"recipe": "prune.yaml", "checkpoint": "x.pt", "out": "y.pt"}}]},
         "has sections ['train', 'compress']; a round does one of"),
        ({"rounds": [{"name": "a", "compress": {"recipe": "prune.yaml", "out": "y.pt"}}]},
         "missing or empty ['checkpoint']"),
        ({"rounds": [{"name": "a", "compress": {"recipe": "prune.yaml", "checkpoint": "x.pt", "out": "y"}}]},
         "ending in .pt"),
        ({"rounds": [{"name": "a", "compress": {"recipe": "typo.yaml", "checkpoint": "x.pt", "out": "y.pt"}}]},
         "recipe typo.yaml: "),
        ({"rounds": [{"name": "a"}]}, "needs a 'train' section (TrainConfig fields), a 'compress' section"),
    ]
    bad = _prune_recipe()
    bad["prune"]["gamma"] = "0.9"   # a string where a number is compared: one line, not a TypeError
    _write(tmp_path / "typo.yaml", bad)
    for recipe, what in cases:
        assert main(["recipe", _write(tmp_path / "r.yaml", recipe), "--dry-run"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and what in err, err


def test_the_shipped_pruned_recipe_chains_its_rounds(monkeypatch):
    """configs/train/plannetx_pruned.yaml: pruning of plannetx's round 13, then DAgger rounds, each
    aggregating with and compressing the previous round's artefact; the last one is exported."""
    monkeypatch.chdir(ROOT)
    steps = Recipe.from_yaml("configs/train/plannetx_pruned.yaml").steps
    comps = [s for s in steps if s.kind == "compress"]
    assert comps[0].options["checkpoint"] == "runs/plannetx_dagger13/best.pt" and len(comps) >= 2
    assert all(s.options["method"] == "l1_structured" for s in comps)
    for prev, nxt in zip(comps, comps[1:]):
        assert nxt.options["checkpoint"] == prev.out
        own = [s for s in steps if s.kind == "aggregate" and s.round == nxt.round]
        assert own and all(s.options["checkpoint"] in (prev.out, "runs/plannetx_dagger13/best.pt") for s in own)
        assert any(s.options["checkpoint"] == prev.out for s in own)
    assert steps[-1].kind == "export" and steps[-1].out == "plannetx_ros/models/plannetx_pruned.pt"
    assert steps[-1].options["from"] == comps[-1].out


def test_an_average_made_before_its_source_was_retrained_is_checked_again(tmp_path, monkeypatch, capsys):
    """An average "done" at planning time whose source an earlier step of the same invocation retrains (the
    last round resumed past its stop_after) is checked again when its turn comes, and refused: it no longer
    averages the bytes it records."""
    monkeypatch.chdir(tmp_path)

    def with_average(stop_after: int) -> dict:
        recipe = _recipe(stop_after=stop_after)
        recipe["rounds"].append({"name": "avg", "average": {"checkpoints": ["runs/r0/best.pt", "runs/r1/best.pt"],
                                                            "weights": [1, 1], "out": "runs/avg.pt"}})
        return recipe

    assert main(["recipe", _write(tmp_path / "a.yaml", with_average(1)), "--no-progress"]) == 0
    capsys.readouterr()
    before = (tmp_path / "runs/avg.pt").read_bytes()
    assert main(["recipe", _write(tmp_path / "b.yaml", with_average(2)), "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert "== step 4/6 done" in captured.out and "has changed since it was averaged" in captured.err
    assert (tmp_path / "runs/avg.pt").read_bytes() == before
