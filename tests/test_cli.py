"""The command line for the closed-loop stage: simulate, scenarios, scenario random."""

from pathlib import Path

import numpy as np

from uavcert.cli import main
from uavcert.forests import random_forest
from uavcert.scenario import load_scenario


def test_simulate_prints_counts_and_writes_the_figure(tmp_path, capsys):
    assert main(["simulate", "corridor", "--n", "100", "--seed", "3", "--out", str(tmp_path), "--trajectories", "6",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "safe fraction of the domain" in out and "95% interval" in out
    png = tmp_path / "simulate.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The counts printed add up to --n.
    line = next(x for x in out.splitlines() if x.strip().startswith("exited"))
    nums = [int(w.strip(",")) for w in line.replace("(", " ").split() if w.strip(",").isdigit()]
    assert nums[0] + nums[1] + nums[3] == 100


def test_scenarios_lists_builtins(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    from uavcert.scenario import builtin_names

    assert [x.split()[0] for x in lines] == list(builtin_names())
    assert len({x.index(" obstacles") for x in lines}) == 1  # one column, however long the names


def test_scenario_random_writes_a_loadable_reproducible_file(tmp_path, capsys):
    f = tmp_path / "r.toml"
    assert main(["scenario", "random", "--obstacles", "4", "--seed", "9", "--out", str(f)]) == 0
    loaded = load_scenario(f)
    assert loaded == random_forest(4, seed=9)
    assert len(loaded.obstacles) == 4
    assert np.all([3 <= len(o.vertices) <= 8 for o in loaded.obstacles])


def test_bad_usage_and_bad_file_exit_2(tmp_path, capsys):
    import pytest

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "corridor", "--n", "-5"])
    assert exc.value.code == 2
    # A usage error is one line that names the command and the option, not the usage block.
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["uavcert simulate: error: argument --n: must be >= 1, got -5 (see 'uavcert simulate --help')"]
    for argv, prog in ((["simulate", "corridor", "--zzz"], "uavcert simulate"),
                       (["scenario", "random", "--obstacles", "2", "--seed", "1", "--zzz"], "uavcert scenario random")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert capsys.readouterr().err.strip().splitlines() == [
            f"{prog}: error: unrecognized arguments: --zzz (see '{prog} --help')"]
    bad = tmp_path / "cw.toml"
    text = (load_scenario("forest3").to_dict())
    from uavcert.scenario import dump_scenario_toml

    s = dump_scenario_toml(load_scenario("forest3")).replace(
        "[[3.0, 3.0], [5.0, 3.0], [5.0, 5.0], [3.0, 5.0]]", "[[3.0, 3.0], [3.0, 5.0], [5.0, 5.0], [5.0, 3.0]]"
    )
    assert text["name"] == "forest3"
    bad.write_text(s)
    assert main(["simulate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "cw.toml: obstacles[0].vertices: polygon is clockwise" in err
    assert "Traceback" not in err


def _usage_error(capsys, argv):
    import pytest

    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


def test_counts_and_numbers_are_bounded_at_argument_time(capsys):
    cases = [
        (["simulate", "corridor", "--n", "10000001"], "argument --n: must be <= 10000000, got 10000001"),
        (["simulate", "corridor", "--n", "9" * 5000], "argument --n: must be <= 10000000, got a 5000-character"),
        (["simulate", "corridor", "--trajectories", "10001"], "argument --trajectories: must be <= 10000"),
        (["simulate", "corridor", "--seed", str(2**32)], "argument --seed: must be <= 4294967295"),
        (["simulate", "corridor", "--dt", "1e-9"], "argument --dt: must be in [1e-05, 1] s"),
        (["simulate", "corridor", "--dt", "nan"], "argument --dt: must be a positive number"),
        (["scenario", "random", "--obstacles", "1001", "--seed", "1"], "argument --obstacles: must be <= 1000"),
        (["verify", "corridor", "--degree", "22"], "argument --degree: must be <= 20"),
        (["verify", "corridor", "--degree", "3"], "argument --degree: must be even, got 3"),
        (["verify", "corridor", "--degree", "0"], "argument --degree: must be >= 2, got 0"),
        (["check", "c.json", "--workers", "0"], "argument --workers: must be >= 1, got 0"),
        (["verify", "corridor", "--q-degree", "21"], "argument --q-degree: must be <= 20"),
        (["verify", "corridor", "--alternate", "101"], "argument --alternate: must be <= 100"),
        (["verify", "corridor", "--workers", "1025"], "argument --workers: must be <= 1024"),
        (["verify", "corridor", "--samples", "10000001"], "argument --samples: must be <= 10000000"),
        (["verify", "corridor", "--collar", "nan"], "argument --collar: must be a number in [0, 1e+06] m"),
        (["verify", "corridor", "--collar", "-1"], "argument --collar: must be a number in [0, 1e+06] m"),
        (["verify", "corridor", "--psi-slices", ",".join(["0"] * 101)], "at most 100 headings, got 101"),
        (["verify", "corridor", "--solver", "gurobi"], "argument --solver: invalid choice: 'gurobi'"),
    ]
    for argv, fragment in cases:
        err = _usage_error(capsys, argv)
        assert fragment in err and err.startswith(f"uavcert {argv[0]}"), (argv, err)


def test_simulate_out_is_made_before_the_run(tmp_path, capsys):
    out = tmp_path / "a" / "b"
    assert main(["simulate", "corridor", "--n", "3", "--out", str(out), "--trajectories", "0", "--no-progress"]) == 0
    assert (out / "simulate.png").is_file()
    (tmp_path / "c" / "simulate.png").mkdir(parents=True)
    assert main(["simulate", "corridor", "--n", "3", "--out", str(tmp_path / "c"), "--no-progress"]) == 2
    assert "simulate.png in it is a folder" in capsys.readouterr().err


def test_campaign_and_tune_check_their_out_before_any_task(tmp_path, capsys):
    """A file where the campaign folder should go (or a file as the tuned scenario's folder): exit 2 at once."""
    example = Path(__file__).resolve().parents[1] / "examples" / "campaign-small.toml"
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(["campaign", str(example), "--out", str(blocker), "--workers", "1", "--no-progress"]) == 2
    assert main(["tune", str(example), "--out", str(blocker / "x.toml"), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "exists and is not a folder" in err and "is not a folder" in err and "Traceback" not in err
    assert blocker.read_text() == "x" and not (tmp_path / "results.csv").exists()
