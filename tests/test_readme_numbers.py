"""benchmarks/readme_numbers.py: README's demo block written from a demo folder's outputs."""

import importlib.util
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location(
    "readme_numbers", REPO / "benchmarks" / "readme_numbers.py"
)
numbers = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(numbers)


def fake_demo(root: Path) -> Path:
    (root / "evaluate").mkdir(parents=True)
    (root / "compare").mkdir()
    goals = {"(5.0, 0.0)": 30, "(-5.0, 0.0)": 20, "(0.0, 5.0)": 25, "(0.0, -5.0)": 24}
    (root / "evaluate" / "summary.json").write_text(
        json.dumps({"goal_counts": goals, "at_goal": 99, "returns": [0.0] * 100})
    )
    final = {"mean": -100.0, "sd": 5.0}
    arms = {
        "scratch": {"role": "scratch", "seeds": [0, 1, 2], "final": final},
        "demo@v1": {
            "role": "transferred",
            "seeds": [0, 1, 2],
            "final": {"mean": -50.0, "sd": 4.0},
            "transfer_ratio": {"value": 0.31, "ci": [0.2, 0.4]},
        },
        "frozen:demo@v1": {"role": "frozen", "seeds": [0, 1, 2], "final": final},
    }
    comparison = {"a": "demo@v1", "b": "scratch", "metric": "final", "difference": 50.0,
                  "p_holm": 0.25}  # fmt: skip
    (root / "compare" / "metrics.json").write_text(
        json.dumps({"arms": arms, "eval_env_steps": [0, 5000], "comparisons": [comparison]})
    )
    (root / "demo.log").write_text("...\nmake demo took 3 min 12 s (wall clock)\n")
    return root


def test_the_block_is_written_from_the_demo_outputs(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{numbers.BEGIN}\nold text\n{numbers.END}\n\nrest\n")
    demo = fake_demo(tmp_path / "demo")
    argv = ["readme_numbers.py", "--demo", str(demo), "--readme", str(readme)]
    monkeypatch.setattr(sys, "argv", argv)
    assert numbers.main() == 0
    raw = readme.read_text()
    assert "old text" not in raw and raw.endswith("\n\nrest\n")
    assert all(len(line) <= 100 for line in raw.splitlines())
    text = " ".join(raw.split())  # the block is wrapped
    assert "make demo` in 3 min 12 s" in text and "99 of 100 stochastic episodes" in text
    assert "30 / 20 / 25 / 24" in text and "5,000 steps at 3 seeds" in text
    assert "transferred -50.0 +- 4.0" in text and "frozen -100.0 +- 5.0" in text
    assert "0.31 [0.20, 0.40]" in text and "p = 0.250" in text
