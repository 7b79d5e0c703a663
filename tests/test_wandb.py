"""wandb=true: a run's scalars go to Weights & Biases as they go to TensorBoard (`train/<key>`
and `eval/<key>` at step env_steps), checked in W&B's offline mode by reading the run's file."""

import csv
import json
import struct
from pathlib import Path

import pytest

from skilltransfer.cli import main

BLOCK = 32768  # the .wandb file is LevelDB's log format: 32 KiB blocks of framed records


def history(path: Path) -> list[dict]:
    """The `history` records (one per wandb.log step) of an offline run's .wandb file."""
    data, pos, records, pending = path.read_bytes(), 7, [], b""  # 7: W&B's own file header
    while pos + 7 <= len(data):
        if BLOCK - pos % BLOCK < 7:  # a block's tail too short for a header is padding
            pos += BLOCK - pos % BLOCK
            continue
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        pending += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):  # FULL, or the LAST fragment of a record
            records.append(pending)
            pending = b""
    from wandb.proto import wandb_internal_pb2

    rows = []
    for raw in records:
        record = wandb_internal_pb2.Record()
        record.ParseFromString(raw)
        if record.WhichOneof("record_type") == "history":
            items = record.history.item
            rows.append({i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in items})
    return rows


def numbers(path: Path, group: str) -> dict[int, dict[str, float]]:
    """{env_steps: {group/key: value}} of a run folder's CSV, as the loggers are sent it."""
    out = {}
    with path.open() as stream:
        for row in csv.DictReader(stream):
            values = {f"{group}/{k}": float(v) for k, v in row.items() if v and k != "env_steps"}
            out[int(row["env_steps"])] = values
    return out


def test_wandb_offline_run_holds_the_runs_scalars(workdir, monkeypatch, capsys):
    pytest.importorskip("wandb")  # the optional extra
    for variable in ("WANDB_DIR", "WANDB_CACHE_DIR", "WANDB_CONFIG_DIR", "WANDB_DATA_DIR"):
        monkeypatch.setenv(variable, str(workdir / "wandb-home"))
    monkeypatch.setenv("WANDB_MODE", "offline")
    argv = ["pretrain", "task=multigoal", "steps=100", "train.min_replay=40", "eval.episodes=1"]
    argv += ["eval.interval=50", "train.log_interval=50", "agent.hidden=[16,16]", "threads=1"]
    assert main([*argv, "hydra.run.dir=run", "wandb=true", "wandb_project=test"]) == 0
    (run_file,) = (workdir / "wandb-home").glob("wandb/offline-run-*/run-*.wandb")
    logged = {row["_step"]: row for row in history(run_file)}
    expected = numbers(workdir / "run" / "metrics.csv", "train")
    for step, values in numbers(workdir / "run" / "eval.csv", "eval").items():
        expected.setdefault(step, {}).update(values)
    assert sorted(logged) == sorted(expected) == [0, 50, 100]
    for step, values in expected.items():
        assert {k: logged[step][k] for k in values} == pytest.approx(values), step


def test_wandb_missing_is_one_line(workdir, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "wandb", None)  # import now fails
    argv = ["pretrain", "task=multigoal", "steps=10", "hydra.run.dir=run", "wandb=true"]
    assert main(argv) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()  # one line, before any training
    assert err.endswith("wandb=true needs the wandb package: pip install 'skilltransfer[wandb]'")


def test_wandb_that_cannot_start_is_one_line(workdir, monkeypatch, capsys):
    import sys
    import types

    def init(**_):
        raise RuntimeError("api_key not configured (no-tty)\nmore detail")

    monkeypatch.setitem(sys.modules, "wandb", types.SimpleNamespace(init=init))
    argv = ["pretrain", "task=multigoal", "steps=10", "hydra.run.dir=run", "wandb=true"]
    assert main(argv) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "could not start a W&B run (api_key not configured (no-tty))" in err
    assert err.endswith("`wandb login`, or wandb_mode=offline")
