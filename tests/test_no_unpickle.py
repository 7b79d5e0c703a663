"""Nothing is ever unpickled: no code path can, and a pickle swapped into a checkpoint is refused.

Unpickling runs arbitrary code, and checkpoints are shared between people; so the package may
not contain a way to unpickle at all. The static scan parses the source (comments and
docstrings that merely mention pickle are fine) and the behavioural tests plant a pickle that
would leave a marker file behind if it were ever loaded.
"""

from __future__ import annotations

import ast
import hashlib
import json
import pickle  # only to *write* hostile files; the scan below covers the package, not tests
import shutil
import struct
from pathlib import Path

import pytest
import torch
from safetensors import safe_open

from skilltransfer.errors import UserError
from skilltransfer.registry import Registry

REPO = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ("skilltransfer", "tasks", "conf", "benchmarks")

# Modules whose only purpose, or whose load path, is unpickling.
PICKLING_MODULES = {"pickle", "_pickle", "cPickle", "cloudpickle", "dill", "shelve", "joblib"}
# Calls that unpickle whatever module they come from (pandas.read_pickle, Series.from_pickle...).
PICKLING_CALLS = {"read_pickle", "from_pickle", "loads_pickle"}


def _dotted(node: ast.AST) -> str:
    """'torch.load' for `torch.load`, 'np.load' for `np.load`; '' for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return ""


def _keyword_is(call: ast.Call, name: str, value: object) -> bool:
    return any(
        k.arg == name and isinstance(k.value, ast.Constant) and k.value.value is value
        for k in call.keywords
    )


def unpickling_uses(source: str, filename: str = "<source>") -> list[str]:
    """Every place in `source` that can unpickle, as 'file:line: what'."""
    found = []
    tree = ast.parse(source, filename)
    torch_load_names = {"torch.load", "torch.serialization.load"}
    for node in ast.walk(tree):
        where = f"{filename}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PICKLING_MODULES:
                    found.append(f"{where}: import {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if module.split(".")[0] in PICKLING_MODULES:
                found.append(f"{where}: from {module} import ...")
            for alias in node.names:
                if module in ("torch", "torch.serialization") and alias.name == "load":
                    torch_load_names.add(alias.asname or alias.name)  # `from torch import load`
        elif isinstance(node, ast.Call):
            name = _dotted(node.func)
            last = name.rsplit(".", 1)[-1]
            if name in torch_load_names and not _keyword_is(node, "weights_only", True):
                found.append(f"{where}: {name}(...) without weights_only=True")
            elif last == "load" and name.split(".")[0] in ("np", "numpy"):
                allow = [k for k in node.keywords if k.arg == "allow_pickle"]
                if allow and not _keyword_is(node, "allow_pickle", False):
                    found.append(f"{where}: {name}(..., allow_pickle=...)")
            elif last in PICKLING_CALLS:
                found.append(f"{where}: {name}(...)")
            elif name in ("__import__", "importlib.import_module") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and str(arg.value) in PICKLING_MODULES:
                    found.append(f"{where}: {name}({arg.value!r})")
    return found


def test_the_scan_catches_every_form_it_claims_to():
    bad = """
import pickle
import cloudpickle as cp
from dill import loads
from torch import load
import numpy as np, torch
torch.load("x.pt")
torch.load("x.pt", weights_only=False)
load("x.pt")
np.load("x.npy", allow_pickle=True)
pandas.read_pickle("x")
importlib.import_module("shelve")
"""
    assert len(unpickling_uses(bad)) == 9
    fine = '''
"""We never use pickle; torch.load is banned."""
import numpy as np, torch
torch.load("x.pt", weights_only=True)
np.load("x.npy")
np.load("x.npy", allow_pickle=False)
'''
    assert unpickling_uses(fine) == []


def test_no_code_path_unpickles():
    files = [p for d in SOURCE_DIRS if (REPO / d).is_dir() for p in (REPO / d).rglob("*.py")]
    assert any(p.name == "store.py" and p.parent.name == "registry" for p in files)  # sees it
    found = []
    for path in files:
        found += unpickling_uses(path.read_text(), str(path.relative_to(REPO)))
    # Config can name callables too (Hydra `_target_`), so YAML may not mention them either.
    for path in (REPO / "conf").rglob("*.yaml") if (REPO / "conf").is_dir() else ():
        text = path.read_text()
        if "pickle" in text or "torch.load" in text:
            found.append(f"{path.relative_to(REPO)}: mentions pickle / torch.load")
    assert found == [], "unpickling code found:\n" + "\n".join(found)


# ------------------------------------------------------------------------------ behaviour


class LeavesAMark:
    """Unpickling this creates a file: proof that someone unpickled it."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.fixture
def saved(tmp_path: Path):
    registry = Registry(tmp_path / "registry")
    checkpoint = registry.save("skill", {"q/w": torch.arange(6.0).reshape(2, 3)}, {"task": "t"})
    return registry, checkpoint


def test_weights_on_disk_are_safetensors(saved):
    registry, checkpoint = saved
    data = (checkpoint.path / "weights.safetensors").read_bytes()
    assert data[:1] != b"\x80" and data[:2] != b"PK"  # neither a raw pickle nor torch's zip
    (header_size,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + header_size])
    assert header["q/w"]["dtype"] == "F32" and header["q/w"]["shape"] == [2, 3]
    with safe_open(checkpoint.path / "weights.safetensors", framework="pt") as file:
        assert torch.equal(file.get_tensor("q/w"), torch.arange(6.0).reshape(2, 3))
    assert sorted(p.name for p in checkpoint.path.iterdir()) == [
        "metadata.json",
        "weights.safetensors",
    ]


def test_loading_never_calls_an_unpickler(saved, monkeypatch):
    registry, _ = saved

    def refuse(*args, **kwargs):
        raise AssertionError("something tried to unpickle")

    for module, attr in [(torch, "load"), (pickle, "load"), (pickle, "loads")]:
        monkeypatch.setattr(module, attr, refuse)
    monkeypatch.setattr(pickle, "Unpickler", refuse)
    tensors, _ = registry.load("skill")
    assert torch.equal(tensors["q/w"], torch.arange(6.0).reshape(2, 3))


def test_a_pickle_swapped_in_for_the_weights_is_refused(saved, tmp_path):
    registry, checkpoint = saved
    marker = tmp_path / "unpickled"
    weights = checkpoint.path / "weights.safetensors"
    weights.write_bytes(pickle.dumps({"q/w": LeavesAMark(marker)}))
    with pytest.raises(UserError, match=r"skill@v1.*weights.safetensors has \d+ bytes, expected"):
        registry.load("skill")
    # torch's own pickle-in-a-zip format too.
    torch.save({"q/w": LeavesAMark(marker)}, weights)
    with pytest.raises(UserError, match="weights.safetensors"):
        registry.load("skill")
    assert not marker.exists()


def test_a_pickle_with_forged_hashes_is_still_never_unpickled(saved, tmp_path):
    # Someone hands over a folder whose metadata.json vouches for a pickle: the hash checks
    # pass, and safetensors, which cannot run code, is what refuses it.
    registry, checkpoint = saved
    marker = tmp_path / "unpickled"
    forged = tmp_path / "forged"
    shutil.copytree(checkpoint.path, forged)
    payload = pickle.dumps({"q/w": LeavesAMark(marker)})
    (forged / "weights.safetensors").write_bytes(payload)
    metadata = json.loads((forged / "metadata.json").read_text())
    metadata["files"]["weights.safetensors"] = hashlib.sha256(payload).hexdigest()
    metadata["file_bytes"]["weights.safetensors"] = len(payload)
    (forged / "metadata.json").write_text(json.dumps(metadata))
    with pytest.raises(UserError, match="not a valid safetensors file"):
        registry.load(str(forged))
    assert not marker.exists()
