"""benchmarks/value_bias.py: the soft value's bias at a skill's own states, on a tiny skill."""

import importlib.util
import json
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location(
    "value_bias", Path(__file__).resolve().parent.parent / "benchmarks" / "value_bias.py"
)
value_bias = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(value_bias)


def test_gaps_shrink_with_k_and_the_json_records_them(pretrained, capsys):
    for proposal in ("uniform", "policy"):
        out = pretrained / f"{proposal}.json"
        argv = ["base@v1", "--states", "4", "--repeats", "4", "--reference-k", "8192"]
        argv += ["--ks", "2", "2048", "--proposal", proposal, "--json", str(out)]
        assert value_bias.main(argv) == 0
        result = json.loads(out.read_text())
        assert result["proposal"] == proposal and result["states"] == 4
        few, many = result["rows"]
        assert (few["k"], many["k"]) == (2, 2048)
        # more samples: a smaller spread over draws, and a gap within that spread of zero
        assert many["sd"] < 0.5 * few["sd"]
        assert abs(many["gap"]) < few["sd"]
        assert many["shift"] == pytest.approx(many["gap"] * 0.99 / 0.01)
    assert "| 2048 |" in capsys.readouterr().out


def test_unknown_checkpoint_is_one_line(workdir, capsys):
    assert value_bias.main(["nothing@v1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing" in err[0]
