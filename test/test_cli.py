"""Smoke tests of the ``plannetx-ros`` command: ``--help`` of every subcommand and one real run of each
with cheap options (real solves, real datasets and checkpoints, real node processes), and the one-line
errors of bad input (no traceback)."""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from plannetx_ros import cli

CLI = [str(Path(sys.executable).parent / "plannetx-ros")]
ROOT = Path(__file__).resolve().parents[1]

# Commands with a real run in this file ...
REAL_RUN_HERE = {"demo", "demo-nodes", "plan", "planners", "dataset", "train", "evaluate", "bench", "bench-planners",
                 "bench-ros", "launch", "swap", "bag-info", "play", "compress"}
# Any other command needs a real run in another test file, which names it as a quoted argument.


def _strict_json(text: str):
    """json.loads that refuses NaN / Infinity (invalid JSON)."""
    def refuse(token: str):
        raise ValueError(f"invalid JSON constant {token}")
    return json.loads(text, parse_constant=refuse)


def _run(args: list[str], env: dict | None = None, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + args, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


def _one_line_error(proc: subprocess.CompletedProcess, command: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"plannetx-ros {command}: error: "), proc.stderr
    return lines[0]


# ---------------------------------------------------------------------------------------------- help
def test_top_level_help_lists_user_commands_then_the_benchmark_harness():
    text = cli.build_parser().format_help()
    listed, harness = text.split("benchmark harness:")
    for name in ("demo", "plan", "planners", "dataset", "train", "evaluate", "launch", "swap", "bag-info"):
        assert f"    {name} " in listed, name
    assert "  bench " in harness and "mpc|planners|ros|logger" in harness
    for alias in cli.ALIASES:  # old spellings work but are not listed
        assert f" {alias} " not in text, alias


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help_on_every_option(name, capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main([name, "--help"])
    assert ex.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: plannetx-ros {name}"), out[:200]
    module = __import__(cli.COMMANDS[name][0], fromlist=["register"])
    parser = argparse.ArgumentParser()
    module.register(parser)

    def actions(p: argparse.ArgumentParser):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for child in a.choices.values():
                    yield from actions(child)
            elif not isinstance(a, argparse._HelpAction):
                yield a

    missing = [a.option_strings or a.dest for a in actions(parser) if not a.help or a.help == argparse.SUPPRESS]
    assert not missing, f"options without help text: {missing}"


def test_defaults_are_shown_in_option_help(capsys):
    with pytest.raises(SystemExit):
        cli.main(["dataset", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "(default: 2000)" in out  # --shard-size: the formatter appends what the help text leaves out
    assert "(default 1)" in out and "(default: 1)" not in out  # --workers names its default itself


@pytest.mark.parametrize("alias,target", [("bench-planners", "bench planners"), ("bench-ros", "bench ros"),
                                          ("demo-nodes", "demo")])
def test_old_spellings_still_work(alias, target, capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main([alias, "--help"])
    assert ex.value.code == 0 and f"usage: plannetx-ros {alias}" in capsys.readouterr().out
    assert cli.ALIASES[alias].startswith(target)


def test_every_command_has_a_real_run_smoke_test():
    others = [p.read_text(encoding="utf-8") for p in Path(__file__).parent.glob("test_*.py") if p.name != "test_cli.py"]
    missing = [name for name in cli.COMMANDS
               if name not in REAL_RUN_HERE and not any(f'"{name}"' in text for text in others)]
    assert not missing, f"commands without a real-run smoke test (here or in another test file): {missing}"


# ------------------------------------------------------------------------------------ planners, plan
def test_planners_lists_the_registry(capsys):
    assert cli.main(["planners"]) == 0
    out = capsys.readouterr().out
    assert "mpc" in out and "brake" in out


@pytest.mark.parametrize("planner", ["mpc", "plannetx", "brake"])
def test_plan_json_is_strict_json(planner, capsys):
    assert cli.main(["plan", "--x0", "0", "20", "0", "0", "--lead", "40", "15", "0", "--planner", planner,
                     "--json"]) == 0
    data = _strict_json(capsys.readouterr().out)
    assert len(data["states"]) == 31 and len(data["controls"]) == 30
    assert data["status"]["planner"] == planner
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for v in data["status"].values())


def test_missing_config_file_is_one_line():
    line = _one_line_error(_run(["plan", "--x0", "0", "20", "0", "0", "--config", "/nonexistent/ocp.yaml"]), "plan")
    assert "/nonexistent/ocp.yaml" in line


def test_make_planner_unknown_option_is_a_value_error_naming_the_valid_ones():
    from plannetx_ros.core.planners import make_planner

    for name in ("mpc", "mpc_casadi"):
        with pytest.raises(ValueError, match=r"unknown option\(s\) \['foo'\]; valid options: .*'warm_start'"):
            make_planner(name, foo=1)
    with pytest.raises(ValueError, match="valid options"):
        make_planner("plannetx", foo=1)


# -------------------------------------------------------------------------------------------- demo
def test_demo_plain_runs_core_scenarios_in_core_sim(capsys):
    assert cli.main(["demo", "--plain", "--scenarios", "braking_0", "--every", "100"]) == 0
    out = capsys.readouterr().out
    assert "scenario braking_0" in out and "summary braking_0: plans successful" in out
    assert "fallbacks 0, collision no" in out


@pytest.mark.slow
def test_demo_runs_the_three_nodes(tmp_path, ros_env):
    out = tmp_path / "demo"
    proc = _run(["demo", "--scenarios", "braking_0", "--swap-to", "brake", "--out", str(out), "--step-period",
                 "0", "--domain-id", ros_env["ROS_DOMAIN_ID"]], env=ros_env, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "braking_0__mpc_to_brake" in proc.stdout and (out / "summary.json").exists()
    assert len(list((out / "bags").iterdir())) == 2


# --------------------------------------------------------------------- dataset -> train -> evaluate
@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "expert"
    assert cli.main(["dataset", "--out", str(out), "--train", "40", "--val", "20", "--test", "20",
                     "--shard-size", "20", "--seed", "3"]) == 0
    return out


@pytest.mark.slow
def test_train_with_data_prints_each_epoch_once_with_progress(tiny_data, tmp_path):
    run = tmp_path / "run"
    proc = _run(["train", "--data", str(tiny_data), "--model", "plannetx", "--epochs", "2", "--out", str(run)])
    assert proc.returncode == 0, proc.stderr[-2000:]
    epoch_lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "epoch" in ln and "traj_mse" in ln]
    assert len(epoch_lines) == 2, epoch_lines  # one line per epoch, not two
    assert "inst" in proc.stderr  # the tqdm bar inside an epoch
    summary = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert summary["best_epoch"] in (1, 2) and summary["test"]["n"] == 20  # DATA/test used
    assert (run / "best.pt").exists()
    again = _run(["train", "--data", str(tiny_data), "--epochs", "2", "--out", str(run), "--export",
                  str(run / "best.pt")])
    assert "already exists" in _one_line_error(again, "train")


def test_train_data_folder_must_hold_the_splits(tmp_path):
    assert "--data" in _one_line_error(_run(["train", "--data", str(tmp_path)]), "train")


def test_evaluate_shows_a_row_per_entry(tiny_data, tmp_path, capsys):
    ck = ROOT / "plannetx_ros" / "models" / "plannetx.pt"
    out = tmp_path / "eval.json"
    assert cli.main(["evaluate", "--test", str(tiny_data / "test"), "--models", f"plannetx,plannetx={ck}",
                     "--json", str(out)]) == 0
    text = capsys.readouterr().out
    rows = [ln.split()[0] for ln in text.splitlines() if ln.startswith("plannetx")]
    assert rows == ["plannetx", f"plannetx={ck}"]
    results = _strict_json(out.read_text())["results"]
    assert set(results) == {"plannetx", f"plannetx={ck}"}
    assert results["plannetx"]["traj_mse"] == pytest.approx(results[f"plannetx={ck}"]["traj_mse"])
    assert cli.main(["evaluate", "--test", str(tiny_data / "test"), "--models", "plannetx", "--json",
                     str(out)]) == 2  # an existing output is refused


# ------------------------------------------------------------------------------------------- bench
def test_bench_mpc_scan_branching(tmp_path):
    out = tmp_path / "mpc.json"
    assert cli.main(["bench", "mpc", "--instances", "2", "--repeats", "1", "--json", str(out)]) == 0
    assert _strict_json(out.read_text())["summary"]["instances"] == 2
    assert cli.main(["bench", "scan", "--instances", "3"]) == 0
    assert cli.main(["bench", "branching", "--instances", "2", "--seeds", "1"]) == 0


def test_bench_planners_both_spellings(tmp_path):
    for i, argv in enumerate((["bench", "planners"], ["bench-planners"])):
        out = tmp_path / f"planners{i}.json"
        assert cli.main(argv + ["--instances", "2", "--reps", "1", "--planners", "mpc,plannetx",
                                "--json", str(out)]) == 0
        assert set(_strict_json(out.read_text())["results"]) >= {"mpc", "plannetx"}


def test_bench_logger_then_bag_info(tmp_path, ros_env):
    bag = tmp_path / "bag"
    res = tmp_path / "logger.json"
    proc = _run(["bench", "logger", "--rate", "100", "--duration", "1", "--bag", str(bag), "--domain-id",
                 ros_env["ROS_DOMAIN_ID"], "--json", str(res)], env=ros_env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert _strict_json(res.read_text())["lost"] == 0
    info = _run(["bag-info", str(bag), "--json"])
    assert info.returncode == 0, info.stderr
    assert _strict_json(info.stdout)["messages"] == 100
    played = _run(["play", str(bag), "--rate", "10", "--domain-id", ros_env["ROS_DOMAIN_ID"]], env=ros_env)
    assert played.returncode == 0 and "played 50 messages" in played.stdout + played.stderr, played.stderr[-2000:]
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag")
    _one_line_error(_run(["bag-info", str(junk)]), "bag-info")
    _one_line_error(_run(["bag-info", str(tmp_path / "missing")]), "bag-info")


def test_bench_ros_latency_old_and_new_spelling(tmp_path, ros_env):
    for argv in (["bench", "ros"], ["bench-ros", "latency"]):
        out = tmp_path / f"{argv[0]}.json"
        proc = _run(argv + ["--count", "3", "--warmup", "1", "--planners", "brake", "--domain-id",
                            ros_env["ROS_DOMAIN_ID"], "--json", str(out)], env=ros_env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert _strict_json(out.read_text())["brake"]["n"] == 3


def test_compress_fp16_recipe(tmp_path):
    # the shipped recipe's settings with its evaluation data made here (a clean clone has no data/)
    data = tmp_path / "data"
    made = _run(["dataset", "--out", str(data), "--splits", "test", "--test", "16", "--shard-size", "16"], timeout=300)
    assert made.returncode == 0, made.stderr[-2000:]
    shipped = yaml.safe_load((ROOT / "configs" / "compress" / "plannetx_fp16.yaml").read_text())
    shipped["quantize"]["eval_data"] = str(data / "test")
    recipe = tmp_path / "plannetx_fp16.yaml"
    recipe.write_text(yaml.safe_dump(shipped))
    out = tmp_path / "plannetx_fp16.pt"
    proc = _run(["compress", str(recipe), str(ROOT / "plannetx_ros" / "models" / "plannetx.pt"), str(out)],
                timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert out.exists() and out.with_suffix(".json").exists()


def test_compress_staged_recipe_errors_are_one_line(tmp_path):
    src = str(ROOT / "plannetx_ros" / "models" / "plannetx.pt")
    for body, word in (("method: l1_structured\nprune: []\n", "non-empty list of mappings"),
                       ("method: l1_structured\nprune: [1, 2]\n", "non-empty list of mappings"),
                       ("method: l1_structured\nprune:\n  - steps: 0\n", "PruneConfig.steps")):
        recipe = tmp_path / "r.yaml"
        recipe.write_text(body)
        line = _one_line_error(_run(["compress", str(recipe), src, str(tmp_path / "o.pt")]), "compress")
        assert word in line, line


# --------------------------------------------------------------------------------- launch and swap
def test_launch_one_scenario_without_logger(ros_env):
    proc = _run(["launch", "--scenario", "braking", "--no-logger", "--domain-id", ros_env["ROS_DOMAIN_ID"],
                 "--preload", "mpc"], env=ros_env, timeout=180)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "scenario_player=0" in proc.stdout and "planner=0" in proc.stdout


def test_swap_without_a_planner_node_is_one_line(ros_env):
    line = _one_line_error(_run(["swap", "brake", "--domain-id", ros_env["ROS_DOMAIN_ID"], "--timeout", "1"],
                                env=ros_env), "swap")
    assert "no parameter services" in line


def test_nodes_report_parameter_type_and_range_errors_in_one_line(ros_env):
    exe = Path(sys.executable).parent
    for node, arg, word in (("planner", "max_input_age_s:=abc", "expecting type 'DOUBLE'"),
                            ("planner", "max_input_age_s:=-5.0", "out of range"),
                            ("scenario_player", "seed:=1.5", "expecting type 'INTEGER'"),
                            ("scenario_player", "executor:=fast", "executor must be one of single, multi")):
        proc = subprocess.run([str(exe / node), "--ros-args", "-p", arg], capture_output=True, text=True,
                              timeout=60, env=ros_env)
        out = proc.stdout + proc.stderr
        assert proc.returncode == 2, out
        assert "Traceback" not in out and word in out, out
        assert len([ln for ln in out.splitlines() if "invalid configuration" in ln]) == 1, out


def test_cli_helpers_write_strict_json():
    import numpy as np

    from plannetx_ros.commands._jsonio import dumps, jsonable

    assert _strict_json(dumps({"a": float("nan"), "b": np.array([1.0, np.inf]), 3: np.int64(2)})) == \
        {"a": None, "b": [1.0, None], "3": 2}
    assert jsonable((np.float32(0.5), np.bool_(True))) == [0.5, True]


def _tagged_mpc(cfg):
    """An expert factory (module level, so a dataset worker could unpickle it)."""
    from plannetx_ros.core.planners import make_planner

    return make_planner("mpc", cfg, warm_start=False, branching="bisect")   # same optima, other search


def test_dataset_takes_its_expert_from_a_factory():
    import numpy as np

    from plannetx_ros.core.config import OcpConfig
    from plannetx_ros.core.learning import dataset as ds

    cfg = OcpConfig()
    a = ds.solve_instances(cfg, 6, seed=5, expert=_tagged_mpc)
    b = ds.solve_instances(cfg, 6, seed=5)   # default_expert: the same MPC
    np.testing.assert_allclose(a.U, b.U, atol=1e-6)   # the same instances and optima
    with pytest.raises(ValueError, match="unknown option"):
        ds.solve_instances(cfg, 2, seed=5, expert=lambda c: __import__(
            "plannetx_ros.core.planners", fromlist=["make_planner"]).make_planner("mpc", c, bogus=1))
