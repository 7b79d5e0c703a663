"""Rollout files under hostile input: files that are not files, decompression bombs, messages
that are valid MCAP and JSON but not what their schema says, damaged files in a folder, a log
relabelled as another task, and a disk that fills while writing.

Each case ends in one clean line (or a clean non-zero `verify`), never a traceback, a hang or
unbounded memory; the cases that could hang or take memory run in a child process with a
timeout and a memory report.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zstandard
from hostile_support import Outside, assert_one_line_error, cli_in_child, run_cli
from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Header
from mcap.writer import CompressionType, IndexType, Writer

from skilltransfer.errors import UserError
from skilltransfer.rollouts import MAX_CHUNK_BYTES, RolloutLogger, format, read_rollouts, writer
from skilltransfer.rollouts.format import MCAP_MAGIC


@pytest.fixture
def outside(tmp_path):
    folder = Outside(tmp_path / "outside")
    yield folder
    assert folder.untouched(), "a file outside was touched"


def short_cheetah(steps: int = 8):
    from dm_control import suite

    from skilltransfer.envs import NormalizedActions

    env = suite.load("cheetah", "run", task_kwargs={"random": 0, "time_limit": steps / 100})
    return NormalizedActions(env)


def log_cheetah(directory: Path, episodes: int = 2, task: str = "cheetah_run") -> list[Path]:
    env = short_cheetah()
    rng = np.random.default_rng(0)
    files = []
    with RolloutLogger(directory, {"task": task, "seed": 0}, env=env) as logger:
        for number in range(episodes):
            logger.begin_episode(number, "eval")
            timestep = env.reset()
            while not timestep.last():
                action = rng.uniform(-1, 1, 6)
                logger.add_step(timestep, action)
                timestep = env.step(action)
            logger.add_step(timestep, None)
            files.append(logger.end_episode())
    return files


@pytest.fixture(scope="module")
def cheetah_file(tmp_path_factory) -> Path:
    return log_cheetah(tmp_path_factory.mktemp("cheetah"), episodes=1)[0]


def messages_of(path: Path) -> tuple[dict[str, str], list[tuple[str, bytes]]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        metadata = dict(next(iter(reader.iter_metadata())).metadata)
        found = [(channel.topic, message.data) for _, channel, message in reader.iter_messages()]
    return metadata, found


def write_mcap(path: Path, metadata: dict[str, str], messages: list[tuple[str, bytes]]) -> Path:
    """An MCAP file as any program might write it: valid MCAP, whatever the messages hold."""
    with open(path, "wb") as stream:
        out = Writer(stream, compression=CompressionType.ZSTD)
        out.start()
        out.add_metadata("skilltransfer.run", metadata)
        channels = {}
        for number, (topic, data) in enumerate(messages):
            if topic not in channels:
                schema = out.register_schema(topic, "jsonschema", b"{}")
                channels[topic] = out.register_channel(topic, "json", schema)
            out.add_message(channels[topic], number, data, number)
        out.finish()
    return path


# ------------------------------------------------------------------- files that are not files


@pytest.mark.parametrize("kind", ["fifo", "folder", "link to /dev/zero", "fifo in a folder"])
def test_what_is_not_a_regular_file_is_refused_without_hanging(tmp_path, outside, kind):
    folder = tmp_path / "logs"
    folder.mkdir()
    target = folder / "rollout_eval_000000.mcap"
    if kind.startswith("fifo"):
        os.mkfifo(target)
    elif kind == "folder":
        target.mkdir()
    else:
        target.symlink_to("/dev/zero")
    named = folder if kind in ("fifo in a folder", "folder") else target
    for command in ("info", "verify"):
        done = cli_in_child("rollouts", command, str(named))
        assert_one_line_error(done.returncode, done.stderr, "not a regular file")


def mcap_with_chunk(path: Path, data: bytes, uncompressed_size: int) -> Path:
    builder = RecordBuilder()
    Header(profile="", library="forged").write(builder)
    Chunk(
        compression="zstd",
        data=data,
        message_start_time=0,
        message_end_time=0,
        uncompressed_crc=0,
        uncompressed_size=uncompressed_size,
    ).write(builder)
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    path.write_bytes(MCAP_MAGIC + builder.end() + MCAP_MAGIC)
    return path


BOMB_CHILD = """
import json, resource, sys
from skilltransfer.rollouts import info
summary = info(sys.argv[1])[0]
peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"notes": summary["notes"], "damaged": summary["damaged"], "peak_mb": peak_mb}))
"""


@pytest.mark.parametrize("claimed", ["honest size", "lying size"])
def test_a_decompression_bomb_is_refused_in_bounded_memory(tmp_path, outside, claimed):
    inflated = 4 * MAX_CHUNK_BYTES  # 256 MiB of zeros in a few kilobytes
    compressor = zstandard.ZstdCompressor(level=3).compressobj()
    zeros = bytes(1 << 20)
    data = b"".join(compressor.compress(zeros) for _ in range(inflated >> 20)) + compressor.flush()
    assert len(data) < 100_000
    size = inflated if claimed == "honest size" else 1000
    bomb = mcap_with_chunk(tmp_path / "bomb.mcap", data, size)
    done = subprocess.run(
        [sys.executable, "-c", BOMB_CHILD, str(bomb)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["damaged"] and "limit" in " ".join(result["notes"])
    # The interpreter, torch and dm_control take a few hundred MB; the bomb must add < 64 MiB.
    baseline = subprocess.run(
        [sys.executable, "-c", BOMB_CHILD, str(log_cheetah(tmp_path / "ok", 1)[0])],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result["peak_mb"] < json.loads(baseline.stdout)["peak_mb"] + 96


# ------------------------------------------------------- messages that do not match their schema


def mutate_step(change):
    def apply(messages):
        index = next(i for i, (t, _) in enumerate(messages) if t == "/rollout/step")
        topic, data = messages[index]
        messages[index] = (topic, change(json.loads(data)))
        return messages

    return apply


def without(key):
    return mutate_step(lambda m: json.dumps({k: v for k, v in m.items() if k != key}).encode())


def replaced(key, value):
    return mutate_step(lambda m: json.dumps({**m, key: value}).encode())


def mutate_summary(change):
    def apply(messages):
        index = next(i for i, (t, _) in enumerate(messages) if t == "/rollout/episode")
        topic, data = messages[index]
        messages[index] = (topic, json.dumps(change(json.loads(data))).encode())
        return messages

    return apply


def mutate_physics(change):
    def apply(messages):
        index = next(i for i, (t, _) in enumerate(messages) if t == "/rollout/physics")
        topic, data = messages[index]
        messages[index] = (topic, json.dumps(change(json.loads(data))).encode())
        return messages

    return apply


MALFORMED = {
    "no episode": without("episode"),
    "no reward": without("reward"),
    "episode as text": replaced("episode", "zero"),
    "episode as list": replaced("episode", [0]),
    "observation as list": replaced("observation", [1, 2]),
    "action of strings": replaced("action", ["left"]),
    "is_first as number": replaced("is_first", 1),
    "a JSON list": mutate_step(lambda m: b"[1, 2, 3]"),
    "not JSON": mutate_step(lambda m: b"{not json"),
    "not UTF-8": mutate_step(lambda m: b"\xff\xfe\xfd"),
    "deeply nested": mutate_step(lambda m: b"[" * 200_000 + b"]" * 200_000),
    "summary length as text": mutate_summary(lambda m: {**m, "length": "long"}),
    "summary without tag": mutate_summary(lambda m: {k: v for k, v in m.items() if k != "tag"}),
    "physics qpos as text": mutate_physics(lambda m: {**m, "qpos": "here"}),
    "physics step negative": mutate_physics(lambda m: {**m, "step": -1}),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_messages_that_do_not_match_their_schema_are_damage(
    tmp_path, cheetah_file, outside, capsys, case
):
    metadata, messages = messages_of(cheetah_file)
    forged = write_mcap(tmp_path / "forged.mcap", metadata, MALFORMED[case](list(messages)))
    code, out, err = run_cli(capsys, "rollouts", "info", str(forged))
    assert code == 0 and "Traceback" not in err
    assert "does not match its schema" in out or "not valid JSON" in out, out
    code, out, err = run_cli(capsys, "rollouts", "verify", str(forged))
    assert code != 0 and "Traceback" not in err
    if code == 2:
        assert_one_line_error(code, err)
    else:
        assert "damaged" in out


# ------------------------------------------------------------------ damage in a folder of files


@pytest.mark.parametrize("damage", ["cut", "flipped byte", "no footer"])
def test_verify_of_a_folder_fails_when_any_file_is_damaged(tmp_path, outside, capsys, damage):
    files = log_cheetah(tmp_path / "logs", episodes=3)
    code, out, _ = run_cli(capsys, "rollouts", "verify", str(tmp_path / "logs"))
    assert code == 0, out
    data = bytearray(files[1].read_bytes())
    if damage == "cut":
        files[1].write_bytes(bytes(data[: len(data) * 2 // 3]))
    elif damage == "flipped byte":
        data[len(data) // 2] ^= 0xFF
        files[1].write_bytes(bytes(data))
    else:
        footer_start = bytes(data).rfind(b"\x02")  # the footer opcode near the end
        files[1].write_bytes(bytes(data[:footer_start]))
    code, out, err = run_cli(capsys, "rollouts", "verify", str(tmp_path / "logs"))
    assert code == 1 and "Traceback" not in err
    assert files[1].name in out and "FAILED: 1 damaged file(s)" in out
    episodes, _, notes = read_rollouts(tmp_path / "logs")
    assert {e.episode for e in episodes if e.complete} >= {0, 2}  # the others still read


# --------------------------------------------------------------------------- another model


def test_replay_refuses_a_log_relabelled_as_another_task(tmp_path, outside, capsys):
    pytest.importorskip("imageio_ffmpeg")
    [relabelled] = log_cheetah(tmp_path / "a", episodes=1, task="walker_walk")
    video = tmp_path / "out.mp4"
    code, _, err = run_cli(capsys, "rollouts", "replay", str(relabelled), "--video", str(video))
    assert_one_line_error(code, err, "another model")
    code, _, err = run_cli(capsys, "rollouts", "verify", str(relabelled))
    assert_one_line_error(code, err, "another model")
    assert not video.exists()


def test_replay_refuses_relabelled_states_even_without_a_model_record(
    tmp_path, outside, capsys, monkeypatch
):
    pytest.importorskip("imageio_ffmpeg")
    monkeypatch.setattr(format, "model_fingerprint", lambda physics: None)  # an older writer
    [relabelled] = log_cheetah(tmp_path / "a", episodes=1, task="walker_walk")
    monkeypatch.undo()
    video = tmp_path / "out.mp4"
    code, _, err = run_cli(capsys, "rollouts", "replay", str(relabelled), "--video", str(video))
    assert_one_line_error(code, err, "do not follow the dynamics", "walker_walk")
    assert not video.exists() and not list(tmp_path.glob(".*partial*"))


def test_a_task_that_is_not_a_name_is_one_line(tmp_path, cheetah_file, outside, capsys):
    metadata, messages = messages_of(cheetah_file)
    metadata["task"] = json.dumps(["cheetah_run"])
    forged = write_mcap(tmp_path / "forged.mcap", metadata, messages)
    code, _, err = run_cli(capsys, "rollouts", "verify", str(forged))
    assert_one_line_error(code, err, "names no task")


# ------------------------------------------------------------------------------ a full disk


def test_a_full_disk_while_logging_is_one_line_and_keeps_finished_files(
    tmp_path, outside, monkeypatch
):
    env = short_cheetah()
    real = writer._RolloutFile.write_episode
    calls = {"n": 0}

    def fills_up(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(writer._RolloutFile, "write_episode", fills_up)
    logger = RolloutLogger(tmp_path / "logs", {"task": "cheetah_run"}, env=env)
    for number in range(2):
        logger.begin_episode(number)
        timestep = env.reset()
        logger.add_step(timestep, np.zeros(6))
        timestep = env.step(np.zeros(6))
        logger.add_step(timestep, None)
        if number == 0:
            logger.end_episode()
        else:
            with pytest.raises(UserError, match="No space left on device"):
                logger.end_episode()
    logger.close()
    assert [p.name for p in (tmp_path / "logs").iterdir()] == ["rollout_eval_000000.mcap"]
    episodes, _, notes = read_rollouts(tmp_path / "logs")
    assert [e.episode for e in episodes] == [0] and not notes


FILE_LIMIT_CHILD = """
import resource, signal, sys
import numpy as np
from dm_control import suite
from skilltransfer.envs import NormalizedActions
from skilltransfer.rollouts import RolloutLogger
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # then writes fail with EFBIG, as on a full disk
env = NormalizedActions(suite.load("cheetah", "run", task_kwargs={"random": 0, "time_limit": 1}))
logger = RolloutLogger(sys.argv[1], {"task": "cheetah_run"}, env=env, episodes_per_file=1)
resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))  # below one episode's file
try:
    for number in range(20):
        logger.begin_episode(number)
        timestep = env.reset()
        while not timestep.last():
            logger.add_step(timestep, np.zeros(6))
            timestep = env.step(np.zeros(6))
        logger.add_step(timestep, None)
        logger.end_episode()
except Exception as error:
    print(type(error).__name__, error)
"""


def test_a_real_write_error_while_logging_is_one_line(tmp_path, outside):
    done = subprocess.run(
        [sys.executable, "-c", FILE_LIMIT_CHILD, str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.stdout.startswith("UserError") and "File too large" in done.stdout, done
    assert len(done.stdout.strip().splitlines()) == 1
    assert list((tmp_path / "logs").iterdir()) == []  # no half-written file is left


# ------------------------------------------------------- second round (issue 27): totals, mixes


MANY_CHUNKS_CHILD = """
import json, resource, sys, time
from skilltransfer.rollouts import info
start = time.perf_counter()
summary = info(sys.argv[1])[0]
print(json.dumps({"notes": summary["notes"], "damaged": summary["damaged"],
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "seconds": time.perf_counter() - start}))
"""


def test_many_small_chunks_cannot_add_up_to_a_bomb(tmp_path, cheetah_file, outside):
    """Each chunk is under the per-chunk limit; together they inflate far beyond the file."""
    metadata, messages = messages_of(cheetah_file)
    step = next(data for topic, data in messages if topic == "/rollout/step")
    bomb = tmp_path / "many.mcap"
    with open(bomb, "wb") as stream:
        out = Writer(  # no message index: the file holds little but its compressed chunks
            stream, compression=CompressionType.ZSTD, chunk_size=8 << 20, index_types=IndexType.NONE
        )
        out.start()
        out.add_metadata("skilltransfer.run", metadata)
        schema = out.register_schema("/rollout/step", "jsonschema", b"{}")
        channel = out.register_channel("/rollout/step", "json", schema)
        for number in range((96 << 20) // len(step)):  # 96 MiB of valid step messages
            out.add_message(channel, number, step, number)
        out.finish()
    assert bomb.stat().st_size < 1 << 20
    done = subprocess.run(
        [sys.executable, "-c", MANY_CHUNKS_CHILD, str(bomb)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["damaged"] and "inflate beyond the limit" in " ".join(result["notes"])
    baseline = subprocess.run(
        [sys.executable, "-c", MANY_CHUNKS_CHILD, str(cheetah_file)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    # the budget (20x the file + 8 MiB of JSON) decodes to a few hundred MB of Python objects
    assert (
        result["seconds"] < 20 and result["peak_mb"] < json.loads(baseline.stdout)["peak_mb"] + 400
    )


def test_a_folder_of_two_tasks_is_refused_naming_them(tmp_path, outside, capsys):
    pytest.importorskip("imageio_ffmpeg")
    files = log_cheetah(tmp_path / "logs", episodes=2)
    metadata, messages = messages_of(files[1])
    metadata["task"] = json.dumps("walker_walk")
    files[1].unlink()
    write_mcap(tmp_path / "logs" / "rollout_eval_000001.mcap", metadata, messages)
    video = tmp_path / "out.mp4"
    for command in (["verify"], ["replay", "--video", str(video)]):
        code, _, err = run_cli(capsys, "rollouts", command[0], str(tmp_path / "logs"), *command[1:])
        assert_one_line_error(code, err, "more than one task", "'walker_walk'", "'cheetah_run'")
    assert not video.exists()


def test_non_finite_physics_states_are_damage_in_one_line(tmp_path, cheetah_file, outside, capsys):
    pytest.importorskip("imageio_ffmpeg")
    metadata, messages = messages_of(cheetah_file)
    diverged = mutate_physics(lambda m: {**m, "qvel": [None] * len(m["qvel"])})(list(messages))
    forged = write_mcap(tmp_path / "diverged.mcap", metadata, diverged)
    code, _, err = run_cli(capsys, "rollouts", "verify", str(forged))
    assert_one_line_error(code, err, "non-finite physics states", "episode 0")
    video = tmp_path / "out.mp4"
    code, _, err = run_cli(capsys, "rollouts", "replay", str(forged), "--video", str(video))
    assert_one_line_error(code, err, "non-finite physics states")
    assert not video.exists()


def test_json_output_is_strict_json_with_null_for_nan(tmp_path, cheetah_file, outside, capsys):
    metadata, messages = messages_of(cheetah_file)
    forged = write_mcap(
        tmp_path / "nan.mcap",
        metadata,
        mutate_summary(lambda m: {**m, "return": None})(list(messages)),  # the writer's NaN
    )
    code, out, _ = run_cli(capsys, "rollouts", "info", str(forged), "--json")

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    assert code == 0
    [summary] = json.loads(out, parse_constant=refuse)
    assert summary["returns"] == [None]
