"""The ML subcommands: user errors are one line on stderr and exit code 2."""

import argparse

import pytest

from sncosim.ml import cli


def _run(argv):
    parser = argparse.ArgumentParser(prog="sncosim")
    cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_missing_data_folder_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        _run(["train", str(tmp_path / "nope"), "--out", str(tmp_path / "m.pt")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sncosim: error:") and "\n" not in err and "nope" in err and "not found" in err


def test_bad_checkpoint_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    with pytest.raises(SystemExit) as e:
        _run(["eval-open-loop", str(tmp_path), "--checkpoint", str(bad)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sncosim: error:") and "\n" not in err and "bad.pt" in err


def test_missing_scenario_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        _run(["record", str(tmp_path / "x.toml"), "--out", str(tmp_path / "d"), "--hours", "1"])
    assert e.value.code == 2
    assert "x.toml" in capsys.readouterr().err


def test_missing_validation_demonstrations_exit_2_before_any_work(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        _run(["eval-open-loop", str(tmp_path), "--study", str(tmp_path / "s"), "--val-data", str(tmp_path / "nope")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sncosim: error:") and "\n" not in err and "nope" in err
    assert not (tmp_path / "s").exists()
