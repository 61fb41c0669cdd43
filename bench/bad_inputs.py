"""Bad inputs a new user could give sncosim: how many end as one line + exit 2.

    PYTHONPATH=$PWD python bench/bad_inputs.py [--limit-s 60] [--show] [--kind scenario]

Generates >= 400 bad inputs across five kinds (mutated scenario files, mutated matrix files,
CLI misuse, bad checkpoints, broken results folders) plus a few good ones, runs each as
``sncosim ...`` in a forked child of one interpreter that imported sncosim once (a real
process: its own exit code, stderr and crash), and prints per kind:

  one_line_exit_2   stderr is exactly one line 'sncosim...: error: ...' and the exit code is 2
  traceback         'Traceback (most recent call last)' on stderr
  hang              still running after --limit-s seconds (killed)
  wrote_outside     a file created or changed outside the input's --out (sandbox and cwd watched)
  other             anything else (exit 0 on a bad input, several lines, ...)

and, for the good inputs, how many ran (exit 0, results.parquet in --out).
"""

from __future__ import annotations

import argparse
import io
import os
import pickle
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # this checkout's tests' TOML writer

from tests.toml_text import scenario_text as toml_scenario  # noqa: E402

NET = REPO / "networks" / "intersection" / "intersection.net.xml"
ROU = REPO / "networks" / "intersection" / "intersection.rou.xml"


@dataclass
class Case:
    kind: str
    label: str
    argv: list[str]  # {OUT} is replaced by the case's own output folder
    good: bool = False
    files: dict[str, bytes] = field(default_factory=dict)  # written into the case folder first
    out: str = "out"  # the folder the case may write (its --out; the results folder for `report`)
    links: dict[str, str] = field(default_factory=dict)  # name -> target (symlinks)


def scenario_text(top: dict, ego: list[dict] | None = None) -> str:
    return toml_scenario(top, ego if ego is not None else [{"route": ["W_in", "E_out"]}])


GOOD_SCENARIO = {"name": "t", "network": str(NET), "route_files": [str(ROU)], "seeds": [1], "warmup_s": 2.0,
                 "duration_s": 1.0}
BAD_NUMBER_KEYS = {"warmup_s": [float("nan"), float("inf"), -1.0, 1e12, 1e300, "5", True, [], 2**64, -0.5],
                   "duration_s": [float("nan"), float("inf"), 0.0, -1.0, 1e-9, 1e12, "5", True, {}, 0.05],
                   "step_s": [float("nan"), float("inf"), 0.0, 1e-6, 100.0, 2.0, -0.1, "0.1", False, [0.1]],
                   "begin_s": [float("nan"), float("inf"), -1.0, 1e300, "0", True, [], 2**64]}
BAD_TEXTS = ["", "\0", "a\nb", "..", "../x", "a/b", "x" * 300, " t", ".hidden", 5, True, [], {"a": 1}]
BAD_SEEDS = [[2**64], [2**31], [-1], [], [1, 1], [1.5], ["1"], [True], 3, "1", [[1]]]
BAD_FILE_VALUES = ["nope.xml", "", "dir", "loop", "x" * 300, "/".join(["y" * 200] * 25), "empty.xml", "text.xml",
                   "trunc.xml", "wrongroot.xml", "binary.xml", "latin1.xml", 5, [], "\0x"]


def fixture_files() -> tuple[dict[str, bytes], dict[str, str]]:
    """Files every case folder holds: broken XML of every flavour, a folder, a symlink loop."""
    net = NET.read_bytes()
    files = {
        "empty.xml": b"", "text.xml": b"this is not xml\n", "trunc.xml": net[:1500],
        "wrongroot.xml": b"<foo><bar/></foo>\n", "binary.xml": bytes(range(256)),
        "latin1.xml": "<routes><!-- caf\xe9 --></routes>".encode("latin-1"), "dir/keep": b"",
        "good.rou.xml": ROU.read_bytes(),
    }
    return files, {"loop": "loop2", "loop2": "loop"}


def scenario_cases() -> list[Case]:
    cases: list[Case] = []

    def add(label: str, text: str | bytes) -> None:
        data = text.encode() if isinstance(text, str) else text
        cases.append(Case("scenario", label, ["run", "s.toml", "--planner", "idm", "--out", "{OUT}"],
                          files={"s.toml": data}))

    for key, values in BAD_NUMBER_KEYS.items():
        for v in values:
            add(f"{key}={v!r}"[:60], scenario_text({**GOOD_SCENARIO, key: v}))
    for v in BAD_TEXTS:
        add(f"name={v!r}"[:60], scenario_text({**GOOD_SCENARIO, "name": v}))
    for v in BAD_TEXTS[:3] + [5, [1], [""], ["a\nb"]]:
        add(f"tags={v!r}"[:60], scenario_text({**GOOD_SCENARIO, "tags": v if isinstance(v, list) else [v]}))
    for v in BAD_SEEDS:
        add(f"seeds={v!r}"[:60], scenario_text({**GOOD_SCENARIO, "seeds": v}))
    for key in ("network", "route_files", "additional_files"):
        for v in BAD_FILE_VALUES:
            value = v if key == "network" else [v]
            add(f"{key}={str(v)[:30]!r}", scenario_text({**GOOD_SCENARIO, key: value}))
    for ego, label in [([], "no ego"), ([{}], "empty ego"), ([{"route": []}], "empty route"),
                       ([{"route": ["W_in", "nowhere"]}], "unknown edge"), ([{"route": ["W_in", "N_out", "E_out"]}],
                                                                           "impossible route"),
                       ([{"route": "W_in"}], "route str"), ([{"via_junction": "nope"}], "unknown junction"),
                       ([{"route": ["W_in", "E_out"], "via_junction": "C"}], "both"), ([{"route": [1, 2]}], "ints"),
                       ([{"route": ["W_in", "E_out"], "colour": "red"}], "unknown ego key"),
                       ([{"route": ["\0"]}], "nul edge"), ([{"route": ["W_in\nE_out"]}], "newline edge")]:
        add(f"ego: {label}", scenario_text(GOOD_SCENARIO, ego))
    for key in ("route_files", "additional_files"):
        add(f"{key} not a list", scenario_text({**GOOD_SCENARIO, key: "good.rou.xml"}))
        add(f"{key} a table", scenario_text({**GOOD_SCENARIO, key: {"a": "good.rou.xml"}}))
    add("description not text", scenario_text({**GOOD_SCENARIO, "description": 5}))
    for key in ("name", "network"):
        add(f"missing {key}", scenario_text({k: v for k, v in GOOD_SCENARIO.items() if k != key}))
    for extra in ({"colour": "red"}, {"Duration_s": 1.0}, {"warmup": 5}, {"ego": 1}, {"a\nb": 1}):
        add(f"unknown key {list(extra)[0]!r}", scenario_text({**GOOD_SCENARIO, **extra}))
    good = scenario_text(GOOD_SCENARIO)
    add("latin-1", good.replace('"t"', '"caf\xe9"').encode("latin-1"))
    add("utf-16", good.encode("utf-16"))
    add("binary", bytes(range(256)) * 4)
    add("nested arrays", "a = " + "[" * 5000 + "]" * 5000 + "\n")
    add("nested tables", "a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n")
    add("truncated", good[: len(good) // 2])
    add("empty", "")
    add("not toml", "{ this is json: 1 }")
    add("duplicate key", good + 'name = "u"\n')
    for n in (10, 40, 80):  # a random cut anywhere
        add(f"cut at {n}", good[:n])
    cases.append(Case("scenario", "scenario is a folder", ["run", "dir", "--planner", "idm", "--out", "{OUT}"]))
    cases.append(Case("scenario", "scenario is a symlink loop", ["run", "loop", "--planner", "idm", "--out", "{OUT}"]))
    cases.append(Case("scenario", "scenario name too long", ["run", "z" * 300, "--planner", "idm", "--out", "{OUT}"]))
    return cases


def matrix_cases() -> list[Case]:
    cases: list[Case] = []
    scen = scenario_text(GOOD_SCENARIO).encode()
    good = {"name": "m", "scenarios": ["s.toml"], "planners": ["idm"]}

    def add(label: str, raw: dict | bytes) -> None:
        data = raw if isinstance(raw, bytes) else scenario_text(raw, ego=[]).encode()
        cases.append(Case("matrix", label, ["matrix", "m.toml", "--out", "{OUT}", "--executor", "sequential",
                                            "--no-report"], files={"m.toml": data, "s.toml": scen}))

    for key, values in {
        "scenes": [[], [999], [-1], [1.5], ["0"], [0, 0], 0, [2**64]],
        "model_planners": [["nope"], [""], ["a\nb"], "ml", [1]],
        "models": [["nope.pt"], ["dir"], ["loop"], ["empty.xml"], [""] * 2, [1], "x"],
        "planners": [[], ["nope"], [""], ["idm", "idm"], ["a\nb"], "idm", [1], ["\0"]],
        "scenarios": [[], ["nope.toml"], ["dir"], ["loop"], ["x" * 300], ["s.toml", "s.toml"], "s.toml", [5]],
        "seeds": BAD_SEEDS,
        "duration_s": [float("nan"), float("inf"), 0.0, -1.0, 1e-9, 1e12, "5", 0.01],
        "warmup_s": [float("nan"), float("inf"), -1.0, 1e12, "5", True],
        "timeout_s": [float("nan"), float("inf"), 0.0, -1.0, "5", True],
        "name": BAD_TEXTS,
    }.items():
        for v in values:
            add(f"{key}={v!r}"[:60], {**good, key: v})
    add("models without a model planner", {**good, "models": ["s.toml"]})
    add("unknown key", {**good, "colour": "red"})
    add("missing planners", {k: v for k, v in good.items() if k != "planners"})
    add("latin-1", b'name = "caf\xe9"\n')
    add("nested", ("a = " + "[" * 5000 + "]" * 5000 + "\n").encode())
    add("utf-16", scenario_text(good, ego=[]).encode("utf-16"))
    return cases


CLI_MISUSE = [
    [], ["nope"], ["run"], ["run", "s.toml"], ["run", "s.toml", "--planner", "idm"],
    ["run", "s.toml", "--planner", "nope", "--out", "{OUT}"],
    ["run", "s.toml", "--planner", "", "--out", "{OUT}"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--timeout", "nan"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--timeout", "inf"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--timeout", "-1"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--timeout", "0"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--timeout", "abc"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--scene", "-1"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--scene", "999"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--scene", "x"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--scene", str(2**64)],
    ["run", "s.toml", "--planner", "idm", "--out", "afile"],
    ["run", "s.toml", "--planner", "idm", "--out", "afile/below"],
    ["run", "s.toml", "--planner", "idm", "--out", "/proc/sncosim-out"],
    ["run", "s.toml", "--planner", "idm", "--out", "x" * 300],
    ["run", "s.toml", "--planner", "idm", "--out", ""],
    ["run", "s.toml", "--planner", "ml", "--out", "{OUT}", "--model", "nope.pt"],
    ["run", "s.toml", "--planner", "idm", "--out", "{OUT}", "--bogus"],
    ["matrix"], ["matrix", "m.toml"], ["matrix", "nope.toml", "--out", "{OUT}"],
    ["matrix", "m.toml", "--out", "{OUT}", "--workers", "0"],
    ["matrix", "m.toml", "--out", "{OUT}", "--workers", "-1"],
    ["matrix", "m.toml", "--out", "{OUT}", "--workers", "x"],
    ["matrix", "m.toml", "--out", "{OUT}", "--workers", "100000"],
    ["matrix", "m.toml", "--out", "{OUT}", "--timeout", "nan"],
    ["matrix", "m.toml", "--out", "{OUT}", "--timeout", "-5"],
    ["matrix", "m.toml", "--out", "{OUT}", "--executor", "nope"],
    ["matrix", "m.toml", "--out", "{OUT}", "--cell", "zzzz", "--executor", "sequential"],
    ["matrix", "m.toml", "--out", "afile"],
    ["matrix", "m.toml", "--out", "afile/below"],
    ["matrix", "m.toml", "--out", "/proc/sncosim-out"],
    ["networks"], ["networks", "build", "nope"], ["networks", "build", "--out", "afile", "nope"],
    ["networks", "frobnicate"],
    ["report"], ["report", "nope"], ["report", "afile"], ["report", "dir"], ["report", "loop"],
    ["report", "x" * 300],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "-1"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "0"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "nan"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "inf"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "x"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "1", "--scene-s", "-1"],
    ["record", "s.toml", "--out", "{OUT}", "--hours", "1", "--workers", "0"],
    ["record", "nope.toml", "--out", "{OUT}", "--hours", "1"],
    ["record", "s.toml", "--out", "afile", "--hours", "0.001"],
    ["train", "nope", "--out", "{OUT}/m.pt"],
    ["train", "dir", "--out", "{OUT}/m.pt", "--epochs", "0"],
    ["train", "dir", "--out", "{OUT}/m.pt", "--lr", "nan"],
    ["train", "dir", "--out", "{OUT}/m.pt", "--batch-size", "-1"],
    ["train", "dir", "--out", "{OUT}/m.pt"],
    ["train", "dir", "--out", "{OUT}/m.pt", "--seed", "-1"],
    ["eval-open-loop", "nope"], ["eval-open-loop", "dir", "--study-hours", "a,b"],
    ["eval-open-loop", "dir", "--study-hours", "-1"], ["eval-open-loop", "dir", "--checkpoint", "nope.pt"],
    ["demo", "--seeds", "-1"], ["demo", "--seeds", "x"], ["demo", "--out", "afile"],
    ["demo", "--workers", "0"], ["planners", "extra"],
]


def cli_cases() -> list[Case]:
    scen = scenario_text(GOOD_SCENARIO).encode()
    matrix = scenario_text({"name": "m", "scenarios": ["s.toml"], "planners": ["idm"]}, ego=[]).encode()
    return [Case("cli", " ".join(a)[:60] or "(no arguments)", list(a),
                 files={"s.toml": scen, "m.toml": matrix, "afile": b"x"}) for a in CLI_MISUSE]


class Evil:
    """Runs a command when unpickled (a malicious checkpoint)."""

    def __reduce__(self):
        return (os.system, ("touch pwned",))


def checkpoint_cases() -> list[Case]:
    """Built in a spawned process: torch used here before the forks would deadlock the children."""
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(1) as pool:
        variants = pool.apply(checkpoint_variants)
    scen = scenario_text(GOOD_SCENARIO).encode()
    cases = []
    for planner in ("ml", "ml+fallback"):
        for label, data in variants.items():
            cases.append(Case("checkpoint", f"{planner} {label}", ["run", "s.toml", "--planner", planner, "--model",
                                                                   "c.pt", "--out", "{OUT}"],
                              files={"s.toml": scen, "c.pt": data}))
        for label, name in (("folder", "dir"), ("symlink loop", "loop"), ("missing", "nope.pt")):
            cases.append(Case("checkpoint", f"{planner} {label}", ["run", "s.toml", "--planner", planner, "--model",
                                                                   name, "--out", "{OUT}"], files={"s.toml": scen}))
    return cases


def checkpoint_variants() -> dict[str, bytes]:
    """Bad checkpoint files by name (from the shipped checkpoint)."""
    import torch

    from sncosim.ml.checkpoint import FORMAT, VERSION, read_checkpoint

    blob = read_checkpoint(REPO / "models" / "ml_planner.pt")

    def save(obj) -> bytes:
        buf = io.BytesIO()
        torch.save(obj, buf)
        return buf.getvalue()

    nan_blob = {**blob, "model": {k: v.clone() for k, v in blob["model"].items()}}
    first = next(k for k, v in nan_blob["model"].items() if v.is_floating_point())
    nan_blob["model"][first][...] = float("nan")
    inf_blob = {**blob, "model": {k: v.clone() for k, v in blob["model"].items()}}
    inf_blob["model"][first].view(-1)[0] = float("inf")
    good_bytes = save(blob)
    return {
        "empty": b"", "text": b"hello", "binary": bytes(range(256)), "truncated": good_bytes[: len(good_bytes) // 2],
        "pickle reduce": pickle.dumps(Evil()), "dict with reduce": pickle.dumps({"format": FORMAT, "e": Evil()}),
        "a tensor": save(torch.zeros(3)), "a list": save([1, 2]), "foreign dict": save({"a": 1}),
        "wrong version": save({**blob, "version": VERSION + 1}), "no model": save({**blob, "model": None}),
        "bad model config": save({**blob, "model_config": {"nope": 1}}),
        "bad feature config": save({**blob, "feature_config": {"nope": 1}}),
        "missing weight": save({**blob, "model": dict(list(blob["model"].items())[1:])}),
        "wrong shape": save({**blob, "model": {k: torch.zeros(1) for k in blob["model"]}}),
        "nan weights": save(nan_blob), "inf weight": save(inf_blob),
        "weights not tensors": save({**blob, "model": {k: 1.0 for k in blob["model"]}}),
        "zip garbage": b"PK\x03\x04" + bytes(100),
    }


def results_cases() -> list[Case]:
    import pandas as pd

    def parquet(df: pd.DataFrame) -> bytes:
        buf = io.BytesIO()
        df.to_parquet(buf)
        return buf.getvalue()

    from sncosim.runner.store import with_defaults

    row = with_defaults({"scenario": "t", "scene": 0, "scene_id": "t/000", "planner": "idm", "model": "", "seed": 1,
                         "status": "ok", "error": "", "miles": 0.01, "duration_s": 1.0, "fallback_fraction": 0.0,
                         "trace": "traces/t/000__idm.parquet", "plans": "", "cell": "abc", "route_completion": 1.0,
                         "end_reason": "duration", "wall_s": 1.0, "sumo_collision": False})
    for event in ("collision", "close_call", "discomfort_braking", "passiveness", "off_route"):
        row[event] = False
    trace = pd.DataFrame({"step": [0], "time": [0.0], "id": ["ego"], "kind": ["ego"], "x": [0.0], "y": [0.0],
                          "heading": [0.0], "speed": [1.0], "accel": [0.0], "length": [4.5], "width": [1.8]})
    good_trace = parquet(trace)
    cases = []

    def add(label: str, files: dict[str, bytes], links: dict[str, str] | None = None) -> None:
        prefixed = {f"res/{k}": v for k, v in files.items()}
        cases.append(Case("results", label, ["report", "res"], files=prefixed, out="res",
                          links={f"res/{k}": v for k, v in (links or {}).items()}))

    for name, data in {"empty": b"", "text": b"not parquet", "truncated": parquet(pd.DataFrame([row]))[:200],
                       "binary": bytes(range(256)), "csv": b"a,b\n1,2\n"}.items():
        add(f"results.parquet {name}", {"results.parquet": data})
    add("results.parquet missing", {"manifest.json": b"{}"})
    add("results.parquet a folder", {"results.parquet/x": b""})
    add("results.parquet a symlink loop", {}, {"results.parquet": "results.parquet"})
    add("results.parquet links out", {}, {"results.parquet": "/etc/hostname"})
    for col in ("status", "scenario", "planner", "scene_id"):
        add(f"results lacks {col}", {"results.parquet": parquet(pd.DataFrame([{k: v for k, v in row.items()
                                                                                if k != col}]))})
    for cell in ("../../../x", "..", "../x", "/tmp/x", "a/b", "a\nb", "", ".hidden", "x" * 300, "\0"):
        add(f"cell {cell!r}"[:60], {"results.parquet": parquet(pd.DataFrame([{**row, "cell": cell}])),
                                    "traces/t/000__idm.parquet": good_trace})
    for tr in ("../../../etc/hostname", "/etc/hostname", "../outside.parquet", "traces/../../x.parquet",
               "loop", "x" * 300, "traces/t/bad.parquet", "traces/t/notrace.parquet", "\0"):
        add(f"trace {tr!r}"[:60], {"results.parquet": parquet(pd.DataFrame([{**row, "trace": tr}])),
                                   "traces/t/bad.parquet": b"garbage",
                                   "traces/t/notrace.parquet": parquet(pd.DataFrame({"a": [1]}))},
            {"loop": "loop"})
    add("plans outside", {"results.parquet": parquet(pd.DataFrame([{**row, "plans": "/etc/hostname"}])),
                          "traces/t/000__idm.parquet": good_trace})
    add("plans garbage", {"results.parquet": parquet(pd.DataFrame([{**row, "plans": "p.parquet"}])),
                          "traces/t/000__idm.parquet": good_trace, "p.parquet": b"xx"})
    good_results = parquet(pd.DataFrame([row]))
    for name, data in {"not json": b"{", "a list": b"[]", "latin-1": b'{"a": "\xe9"}',
                       "deep": b"[" * 100000 + b"]" * 100000, "wrong types": b'{"matrix": 5, "executor": []}'}.items():
        add(f"manifest {name}", {"results.parquet": good_results, "manifest.json": data,
                                 "traces/t/000__idm.parquet": good_trace})
    for name, data in {"not json": b"{", "a list": b"[]", "wrong lanes": b'{"lanes": 5}',
                       "bad pts": b'{"lanes": [{"w": 1, "car": true, "pts": 7}]}'}.items():
        add(f"map {name}", {"results.parquet": good_results, "maps/t.json": data,
                            "traces/t/000__idm.parquet": good_trace})
    add("report dir links out", {"results.parquet": good_results, "traces/t/000__idm.parquet": good_trace},
        {"report": "/tmp"})
    add("report.html.tmp links out", {"results.parquet": good_results}, {"report.html.tmp": "/tmp/sncosim-pwned"})
    add("wrong dtypes", {"results.parquet": parquet(pd.DataFrame([{**row, "seed": "x", "miles": "far"}])),
                         "traces/t/000__idm.parquet": good_trace})
    return cases


def good_cases() -> list[Case]:
    scen = scenario_text(GOOD_SCENARIO).encode()
    matrix = scenario_text({"name": "m", "scenarios": ["s.toml"], "planners": ["idm", "expert"]}, ego=[]).encode()
    return [
        Case("good", "run idm", ["run", "s.toml", "--planner", "idm", "--out", "{OUT}"], True, {"s.toml": scen}),
        Case("good", "run ml+fallback", ["run", "s.toml", "--planner", "ml+fallback", "--out", "{OUT}"], True,
             {"s.toml": scen}),
        Case("good", "matrix", ["matrix", "m.toml", "--out", "{OUT}", "--executor", "sequential"], True,
             {"s.toml": scen, "m.toml": matrix}),
    ]


# ------------------------------------------------------------------ running


CACHE_DIRS = (".git", ".pytest_cache", ".ruff_cache", ".hypothesis", "__pycache__", ".venv")  # not sncosim's writes


def snapshot(root: Path, skip: Path | None) -> dict[str, tuple[int, int]]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        d = Path(dirpath)
        if skip is not None and (d == skip or skip in d.parents):
            dirnames[:] = []
            continue
        dirnames[:] = [n for n in dirnames if n not in CACHE_DIRS]
        for name in filenames + [n for n in dirnames if (d / n).is_symlink()]:
            p = d / name
            try:
                st = p.lstat()
            except OSError:
                continue
            out[str(p)] = (st.st_mtime_ns, st.st_size)
    return out


def prepare(case: Case, folder: Path, common: tuple[dict, dict]) -> None:
    files, links = common
    for name, data in {**files, **case.files}.items():
        p = folder / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    for name, target in {**links, **case.links}.items():
        p = folder / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if not p.is_symlink():
            os.symlink(target, p)


def run_case(case: Case, folder: Path, limit_s: float) -> dict:
    """Fork a child that runs ``sncosim <argv>`` in ``folder``; classify what it did."""
    out = folder / case.out
    argv = [a.replace("{OUT}", str(out)) for a in case.argv]
    err_path = folder.parent / (folder.name + ".stderr")
    watched = [folder.parent, Path.cwd()]  # the whole sandbox (other cases' folders too) and the working tree
    before = {str(w): snapshot(w, out) for w in watched}
    tmp_before = set(os.listdir("/tmp"))
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # child
        code = 70
        try:
            os.chdir(folder)
            fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd, 2)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            sys.stderr = os.fdopen(2, "w", buffering=1)
            sys.stdout = os.fdopen(1, "w")
            signal.signal(signal.SIGINT, signal.default_int_handler)
            from sncosim.cli import main

            try:
                code = main(argv)
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            except BaseException:
                import traceback

                traceback.print_exc()
                code = 1
            sys.stderr.flush()
            sys.stdout.flush()
        finally:
            os._exit(int(code) & 0xFF)
    hang = False
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - t0 > limit_s:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            hang, status = True, 0
            break
        time.sleep(0.02)
    code = os.waitstatus_to_exitcode(status) if not hang else None
    stderr = err_path.read_text(errors="replace") if err_path.exists() else ""
    after = {str(w): snapshot(w, out) for w in watched}
    changed = [p for w in before for p, v in after[w].items() if before[w].get(p) != v and not p.endswith(".stderr")]
    changed += [f"/tmp/{n}" for n in set(os.listdir("/tmp")) - tmp_before
                if n.startswith(("sncosim-pwned", "pwned"))]
    if (folder / "pwned").exists():
        changed.append(str(folder / "pwned"))
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    return {"kind": case.kind, "label": case.label, "good": case.good, "code": code, "hang": hang,
            "traceback": "Traceback (most recent call last)" in stderr, "changed": changed,
            "one_line": len(lines) == 1 and ": error: " in lines[0] and lines[0].startswith("sncosim"),
            "ran": code == 0 and (out / "results.parquet").is_file(), "stderr": lines[-1] if lines else "",
            "wall_s": time.monotonic() - t0}


def all_cases() -> list[Case]:
    return scenario_cases() + matrix_cases() + cli_cases() + checkpoint_cases() + results_cases() + good_cases()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit-s", type=float, default=60.0, help="a case still running after this is a hang")
    ap.add_argument("--show", action="store_true", help="print every case that is not a one-line error")
    ap.add_argument("--kind", default="", help="only cases of these kinds (comma-separated: scenario,matrix,cli,"
                                               "checkpoint,results,good)")
    args = ap.parse_args()

    import sncosim.cli  # noqa: F401 - imported once, before the forks
    import sncosim.runner.cell  # noqa: F401

    kinds = set(args.kind.split(",")) if args.kind else None
    cases = [c for c in all_cases() if kinds is None or c.kind in kinds]
    sandbox = Path(tempfile.mkdtemp(prefix="sncosim-bad-inputs-"))
    common = fixture_files()
    results = []
    t0 = time.monotonic()
    try:
        for i, case in enumerate(cases):  # one at a time (fork + waitpid): the watched folders stay attributable
            folder = sandbox / f"case{i:04d}"
            folder.mkdir()
            prepare(case, folder, common)
            results.append(run_case(case, folder, args.limit_s))
    finally:
        shutil.rmtree(sandbox, ignore_errors=True)
    kinds = sorted({r["kind"] for r in results}, key=["scenario", "matrix", "cli", "checkpoint", "results",
                                                       "good"].index)
    print(f"{'kind':<12}{'inputs':>7}{'one_line_exit_2':>17}{'traceback':>11}{'hang':>6}{'wrote_outside':>15}"
          f"{'other':>7}")
    total = {"n": 0, "ok": 0, "tb": 0, "hang": 0, "out": 0, "other": 0}
    for kind in kinds:
        rs = [r for r in results if r["kind"] == kind]
        if kind == "good":
            continue
        ok = sum(r["one_line"] and r["code"] == 2 and not r["changed"] for r in rs)
        tb = sum(r["traceback"] for r in rs)
        hang = sum(r["hang"] for r in rs)
        outside = sum(bool(r["changed"]) for r in rs)
        other = len(rs) - ok - sum(r["traceback"] or r["hang"] or bool(r["changed"]) for r in rs)
        for k, v in zip(total, (len(rs), ok, tb, hang, outside, max(other, 0))):
            total[k] += v
        print(f"{kind:<12}{len(rs):>7}{ok:>17}{tb:>11}{hang:>6}{outside:>15}{max(other, 0):>7}")
    print(f"{'all bad':<12}{total['n']:>7}{total['ok']:>17}{total['tb']:>11}{total['hang']:>6}{total['out']:>15}"
          f"{total['other']:>7}")
    good = [r for r in results if r["good"]]
    print(f"good inputs: {sum(r['ran'] for r in good)} of {len(good)} ran (exit 0, results.parquet written)")
    print(f"({time.monotonic() - t0:.0f} s)")
    if args.show:
        for r in results:
            if r["good"] and r["ran"]:
                continue
            if not r["good"] and r["one_line"] and r["code"] == 2 and not r["changed"]:
                continue
            print(f"  {r['kind']}: {r['label']!r}: exit {r['code']} hang={r['hang']} tb={r['traceback']} "
                  f"changed={r['changed'][:3]} :: {r['stderr'][:200]}")
    bad_ok = total["ok"] == total["n"] and all(r["ran"] for r in good)
    return 0 if bad_ok else 1


if __name__ == "__main__":
    sys.exit(main())
