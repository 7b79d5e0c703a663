"""`skilltransfer compare-transfer --from REF [--from REF2 ...] task=T seeds=N steps=S`.

For each of N seeds: a fine-tune from each REF and a from-scratch run on T, all with the same
config (budget, evaluation schedule, temperature, reward scale, network sizes). A transferred
arm is named after its source plus the transfer options that differ from plain transfer=all
(`cheetah-any@v1+q_recentre`; a folder given by path is `NAME@vN#<weights digest>`). To measure
such a variant against an earlier comparison without rerunning its scratch seeds, run it with
`scratch=false` and combine both with `--runs`; without any --from, only the scratch arm runs
(to start it while the skill to transfer still trains), again combined later. The runs go
through Hydra's launcher as one sweep: joblib on this machine by default (jobs and torch threads
chosen so the cores are not oversubscribed), or SLURM with `hydra/launcher=slurm`. The report
(metrics with bootstrap CIs, curves, markdown and HTML) is written into the run folder.

`skilltransfer compare-transfer --runs DIR [DIR ...]` rebuilds the report from finished runs
without training; it computes the very same numbers, since both paths call `build_report`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
import shlex
import sys
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import TextIO

from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobStatus
from omegaconf import DictConfig, OmegaConf

from skilltransfer.acting import is_composite
from skilltransfer.config import load_config, save_config, task_defaults_overrides
from skilltransfer.errors import UserError
from skilltransfer.provenance import provenance
from skilltransfer.registry import WEIGHTS_FILE, Checkpoint
from skilltransfer.report import build_report, few_seeds_warning, find_runs, group_by_arm
from skilltransfer.report.render import dump_json
from skilltransfer.report.runs import FROZEN_PREFIX, code_state_of
from skilltransfer.safefile import UnsafeFile, decode_text, read_regular, write_atomic
from skilltransfer.schema import SEED_LIMIT
from skilltransfer.workflows import launch
from skilltransfer.workflows.arguments import override_key, override_keys, split_from
from skilltransfer.workflows.finetune import TRANSFER_PARTS, prepare, transfer_variant
from skilltransfer.workflows.run_folder import check_run_folder
from skilltransfer.workflows.run_setup import Initialisation, require_symmetry
from skilltransfer.workflows.skill_agent import departed_settings
from skilltransfer.workflows.train import Trainer, train

# keys of compare-transfer itself, not passed on to the runs
OWN_KEYS = (
    "seeds",
    "jobs",
    "threshold",
    "scratch",
    "report.",
    "hydra.run.",
    "frozen",
    "controls",
    "allow_mixed",
)
# sweep values `arm=<prefix>REF`: a skill evaluated without updates, or fine-tuned as a control
ROLE_PREFIXES = {FROZEN_PREFIX: "frozen", "control:": "control"}
NOT_IN_NAMES = re.compile(r"[^A-Za-z0-9_.-]")  # a variant word in a checkpoint name: '=' dropped


def split_role(arm: str) -> tuple[str, str]:
    """`(role, reference)` of a sweep's arm value: scratch, frozen:REF, control:REF or REF."""
    if arm == "scratch":
        return "scratch", ""
    for prefix, role in ROLE_PREFIXES.items():
        if arm.startswith(prefix):
            return role, arm[len(prefix) :]
    return "transferred", arm


def run_job(cfg: DictConfig) -> str:
    """One run of the sweep (called by Hydra's launcher, possibly in another process).

    Its log lines carry the arm and seed, since parallel runs share one terminal; its
    checkpoint is named after both (`<task>-scratch-seed0`, `<task>-from-<source>-seed1`),
    so that versions count repetitions of one (arm, seed), not the order runs finished in.
    """
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    # The arm stays a Python string: stored into the config, OmegaConf would interpolate it.
    arm, digest = str(cfg.arm), None
    if cfg.arm_index is not None:
        arm, digest = sweep_arm(Path(HydraConfig.get().sweep.dir), cfg.arm_index)
    role, ref = split_role(arm)
    label = {"scratch": "scratch", "frozen": f"frozen {ref}"}.get(role, f"from {ref}")
    with prefixed_stderr(f"[{label} seed {cfg.seed}] "):
        if role == "scratch":
            name = cfg.name or f"{cfg.task}-scratch-seed{cfg.seed}"
            return train(cfg, run_dir, name=name, arm="scratch", role=role).ref
        # the sweep's overrides: the command line's agent keys win over the skill's settings
        init = prepare(ref, cfg, overrides=list(HydraConfig.get().overrides.task))
        if digest is not None and init.checkpoint.metadata["files"][WEIGHTS_FILE] != digest:
            raise UserError(
                f"{ref} changed after compare-transfer checked it (its weights' digest differs); "
                "nothing was trained from it"
            )
        source = init.reference
        if role == "frozen":
            save_config(cfg, run_dir)  # a training run's `train` saves it
            return run_frozen(cfg, run_dir, init)
        # an arm fine-tuned another way is another arm: cheetah-any@v1+q_recentre+alpha=1.0
        variant = [*transfer_variant(cfg), *departed_settings(init.checkpoint, cfg)]
        arm = "+".join([arm_label(init.checkpoint, source), *variant])
        tag = "".join("-" + NOT_IN_NAMES.sub("", word) for word in variant)  # -q_recentre-alpha1.0
        name = cfg.name or f"{cfg.task}-from-{init.checkpoint.name}{tag}-seed{cfg.seed}"
        return train(cfg, run_dir, name=name, arm=arm, init=init, parent=source, role=role).ref


ARMS_FILE = "arms.json"  # in the sweep folder: each arm's reference and its weights' digest


def sweep_arm(sweep_dir: Path, index: int) -> tuple[str, str | None]:
    """(arm, weights digest) of the sweep's arm `index`, from the file compare-transfer wrote."""
    try:
        arms = json.loads(decode_text(read_regular(sweep_dir / ARMS_FILE, 1 << 20), ARMS_FILE))
        entry = arms[index]
        return str(entry["arm"]), entry.get("weights_sha256")
    except (OSError, UnsafeFile, ValueError, KeyError, IndexError, TypeError) as error:
        raise UserError(f"{sweep_dir / ARMS_FILE}: no arm {index} ({error})") from None


def run_frozen(cfg: DictConfig, run_dir: Path, init: Initialisation) -> str:
    """The whole skill (whatever `transfer` says a fine-tune copies), evaluated on the task
    with no update; it saves no checkpoint, so the run folder is its only output."""
    if is_composite(init.checkpoint):  # never an arm compare-transfer writes (_frozen_arms)
        raise UserError(f"{init.reference} is a composite: no frozen arm (evaluate --from it)")
    init = dataclasses.replace(init, parts=TRANSFER_PARTS["all"])
    arm = FROZEN_PREFIX + arm_label(init.checkpoint, init.reference)  # the variant never applies
    trainer = Trainer(
        cfg,
        run_dir,
        name="",
        arm=arm,
        init=init,
        resume=False,
        parent=init.reference,
        role="frozen",
    )
    try:
        trainer.run_frozen()
    finally:
        trainer.close()
    return str(run_dir)


def arm_label(checkpoint: Checkpoint, reference: str) -> str:
    """What reports call an arm transferred from `checkpoint`, recorded as `reference`.

    A registry checkpoint is its NAME@vN. A folder given by path is recorded by its absolute
    path (the lineage must stay loadable), which would put one machine's paths into every
    legend and table; it is shown as NAME@vN#<first 8 hex digits of its weights' SHA-256>
    instead, which still tells apart two folders that carry the same name and version.
    """
    if reference == checkpoint.ref:
        return reference
    # the digest is there: `prepare` loaded the checkpoint, which verifies every listed hash
    return f"{checkpoint.ref}#{checkpoint.metadata['files'][WEIGHTS_FILE][:8]}"


class _PrefixedLines(io.TextIOBase):
    """A text stream that starts every line with `prefix` and passes it on to `stream`."""

    def __init__(self, stream: TextIO, prefix: str) -> None:
        self.stream, self.prefix, self.at_line_start = stream, prefix, True

    def write(self, text: str) -> int:
        out = []
        for piece in text.splitlines(keepends=True):
            if self.at_line_start:
                out.append(self.prefix)
            out.append(piece)
            self.at_line_start = piece.endswith("\n")
        self.stream.write("".join(out))
        return len(text)

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return False  # parallel runs' progress bars would overwrite each other: plain lines


@contextlib.contextmanager
def prefixed_stderr(prefix: str) -> Iterator[None]:
    """Within the block, every line written to sys.stderr starts with `prefix`."""
    original = sys.stderr
    sys.stderr = _PrefixedLines(original, prefix)
    try:
        yield
    finally:
        sys.stderr.flush()
        sys.stderr = original


def main(argv: list[str]) -> int:
    if "--runs" in argv:
        return rebuild(argv)
    refs, overrides = split_from(argv)
    cfg, run_dir = load_config("compare-transfer", overrides)
    check_run_folder(run_dir)
    if not refs and not cfg.scratch:
        raise UserError(
            "compare-transfer with scratch=false needs at least one --from REF "
            "(or --runs DIR ... to rebuild a report)"
        )
    require_symmetry(cfg)  # every run's own check, once before the sweep
    if cfg.seeds < 1:
        raise UserError(f"seeds={cfg.seeds}: need at least one seed per arm")
    if cfg.seed + cfg.seeds > SEED_LIMIT:  # each run's seed must pass the run's own check
        raise UserError(
            f"seed={cfg.seed} with seeds={cfg.seeds} gives runs seeds up to "
            f"{cfg.seed + cfg.seeds - 1}; valid: seed + seeds <= {SEED_LIMIT}"
        )
    sources, controls, digests, composites = _check_sources(cfg, refs, overrides)
    _check_clean_code(cfg.allow_mixed)
    arms = [
        *(["scratch"] if cfg.scratch else []),
        *sources,
        *_frozen_arms(cfg, sources, composites),
        *(f"control:{control}" for control in controls),
    ]
    runs = len(arms) * cfg.seeds
    jobs = cfg.jobs or min(os.cpu_count() or 1, runs)
    seeds = [cfg.seed + i for i in range(cfg.seeds)]

    passed = [o for o in overrides if not override_key(o).startswith(OWN_KEYS)]
    sweep = [
        *task_defaults_overrides(cfg.task),
        *passed,
        # Arms by index: a reference is a path that may hold `$`, `{`, quotes or commas, which
        # Hydra would parse or interpolate; the runs read the arms themselves from ARMS_FILE.
        "arm_index=" + ",".join(str(i) for i in range(len(arms))),
        "seed=" + ",".join(map(str, seeds)),
        f"jobs={jobs}",
        f"hydra.sweep.dir={(run_dir / 'runs').resolve()}",
    ]
    if "hydra/launcher" not in override_keys(overrides):
        sweep.append(f"hydra.launcher.n_jobs={jobs}")
    run_dir.mkdir(parents=True, exist_ok=True)
    save_config(cfg, run_dir)
    (run_dir / "runs").mkdir(exist_ok=True)
    write_atomic(run_dir / "runs" / ARMS_FILE, json.dumps(
        [{"arm": arm, "weights_sha256": digests.get(split_role(arm)[1])} for arm in arms], indent=2
    ).encode())  # fmt: skip
    print(f"compare-transfer: {runs} runs ({', '.join(arms)} x seeds {seeds}), {jobs} at a time")
    results = multirun(sweep)
    failed = [r for r in results if r.status != JobStatus.COMPLETED]
    if failed:
        raise UserError(f"{len(failed)} of {len(results)} runs failed: {failed[0]._return_value}")

    command = shlex.join(["skilltransfer", "compare-transfer", *argv])
    reproduce = {"commands": [command], "checkpoints": sources, "sweep": sweep}
    if not cfg.scratch or not sources:
        # no report, but what made these runs is kept for the report that --runs joins them into
        write_atomic(run_dir / "reproduce.json", dump_json(reproduce).encode())
        missing = "no scratch arm (scratch=false)" if sources else "no transferred arm (no --from)"
        print(
            f"runs in {run_dir / 'runs'}; {missing}, so no report: add "
            f"them to a comparison with: skilltransfer compare-transfer --runs "
            f"<other comparison>/runs {run_dir / 'runs'}"
        )
        return 0
    paths = build_report(
        [run_dir / "runs"],
        run_dir,
        threshold=cfg.threshold,
        extra=reproduce,
        reps=cfg.report.reps,
        seed=cfg.report.seed,
        allow_mixed=cfg.allow_mixed,
    )
    print(f"report: {paths['markdown']} (also {paths['html'].name}, {paths['metrics'].name})")
    _warn_few_seeds(paths)
    return 0


def _check_sources(
    cfg: DictConfig, refs: list[str], overrides: list[str]
) -> tuple[list[str], list[str], dict[str, str], list[str]]:
    """Every source and control checked against the task before anything trains: their exact
    references, the digest of the weights checked, which each run checks again when it loads
    them, and the sources that are composites."""
    checked = {ref: prepare(ref, cfg.copy(), overrides) for ref in [*refs, *cfg.controls]}
    digests = {i.reference: i.checkpoint.metadata["files"][WEIGHTS_FILE] for i in checked.values()}
    sources = [checked[ref].reference for ref in refs]
    controls = [checked[ref].reference for ref in cfg.controls]
    both = sorted(set(sources) & set(controls))
    if both:
        raise UserError(f"{both[0]} is both a --from and in controls; give each skill one role")
    composites = [checked[ref].reference for ref in refs if is_composite(checked[ref].checkpoint)]
    return sources, controls, digests, composites


def _frozen_arms(cfg: DictConfig, sources: list[str], composites: list[str]) -> list[str]:
    """frozen:REF for the sources evaluated with no update (`frozen`; by default when the
    scratch arm runs). None for a composite: its fine-tune starts from one part's sampler, not
    from the composite's own policy, which `evaluate --from` measures."""
    frozen = cfg.scratch and bool(sources) if cfg.frozen is None else cfg.frozen
    if not frozen:
        return []
    if cfg.frozen and composites:
        raise UserError(
            f"frozen=true: {composites[0]} is a composite, whose fine-tune starts from one "
            "part's sampler, not from the composite's policy; measure that with skilltransfer "
            f"evaluate --from {composites[0]}, and leave frozen out"
        )
    if composites:
        print(
            f"compare-transfer: no frozen arm for the composite {', '.join(composites)} (its "
            f"own policy, without training: skilltransfer evaluate --from {composites[0]})"
        )
    return [FROZEN_PREFIX + source for source in sources if source not in composites]


def _check_clean_code(allow_mixed: bool) -> None:
    """Refuse, before anything trains, to run a comparison from a modified tree: its report
    would be refused at the end (runs.check_one_revision)."""
    state = code_state_of(provenance())
    if "+modified" in state and not allow_mixed:
        raise UserError(
            f"the skilltransfer checkout is modified ({state}); commit first so that the "
            "report names one revision, or pass allow_mixed=true"
        )


def _warn_few_seeds(paths: dict[str, Path]) -> None:
    warning = few_seeds_warning(json.loads(paths["metrics"].read_text()))
    if warning:
        print(f"warning: {warning}", file=sys.stderr)


def multirun(overrides: list[str]) -> list:
    """The sweep's runs through Hydra's launcher (skilltransfer.workflows.launch)."""
    return launch.multirun("compare_job", run_job, overrides)


def rebuild(argv: list[str]) -> int:
    """`--runs DIR [DIR ...] [threshold=X] [out=OUT | hydra.run.dir=OUT] [allow_mixed=true]`:
    the report, no training.

    The original report stays as it is; the rebuilt one records its commands and this one.
    """
    dirs, i = [], argv.index("--runs") + 1
    options = argv[: i - 1]
    while i < len(argv) and "=" not in argv[i] and not argv[i].startswith("--"):
        dirs.append(Path(argv[i]))
        i += 1
    options += argv[i:]
    if not dirs:
        raise UserError("--runs needs at least one run folder")
    values = OmegaConf.from_dotlist([o for o in options if "=" in o])
    unknown = set(values) - {"threshold", "hydra", "out", "allow_mixed"}
    if unknown or any("=" not in o for o in options):
        raise UserError(
            f"with --runs only threshold=X, out=DIR and allow_mixed=true apply; got {options}"
        )
    allow_mixed = values.get("allow_mixed", False)
    if not isinstance(allow_mixed, bool):
        raise UserError(f"allow_mixed={allow_mixed}: use true or false")
    _check_compare_runs(dirs)
    # The compare folder that holds runs/: its report is never rewritten; the new one goes to
    # out=DIR / hydra.run.dir=DIR, or to a fresh folder beside it.
    home = dirs[0].parent if dirs[0].name == "runs" else dirs[0]
    chosen = values.get("out") or OmegaConf.select(values, "hydra.run.dir")
    if chosen:
        out = Path(str(chosen))
        check_run_folder(out)
    else:
        stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d_%H-%M-%S")
        out = home / f"rebuilt_{stamp}"
        for suffix in range(2, 1000):
            if not out.exists():
                break
            out = home / f"rebuilt_{stamp}_{suffix}"
    extra = _joined_reproduce(dirs)
    extra["commands"].append(shlex.join(["skilltransfer", "compare-transfer", *argv]))
    paths = build_report(
        dirs, out, threshold=values.get("threshold"), extra=extra, allow_mixed=allow_mixed
    )
    print(f"report: {paths['markdown']}")
    _warn_few_seeds(paths)
    return 0


def _check_compare_runs(dirs: list[Path]) -> None:
    """Refuse, before anything is written, folders that hold no compare-transfer sweep: runs
    that a compare job did not write (their config has no `arm`), or no transferred arm."""
    runs = find_runs(dirs)
    foreign = [run for run in runs if "arm" not in run.config]
    if foreign:
        raise UserError(
            f"{foreign[0].path} is not a compare-transfer run (no arm in its config: a "
            "pretrain or finetune run?); --runs takes a compare-transfer folder or its runs/"
        )
    arms = group_by_arm(runs)
    if len(arms) < 2:
        raise UserError(
            f"only the {', '.join(arms)} arm under {', '.join(map(str, dirs))}; a transfer "
            "report needs scratch and at least one transferred arm"
        )


def _joined_reproduce(dirs: list[Path]) -> dict:
    """What the compare folders holding `dirs` recorded, joined: every folder's commands and
    checkpoint references in order (each once), one folder's other settings as they are,
    several folders' under `sweeps`. Their `rebuild` lines are dropped: this report's is its own
    (`--runs` with every folder)."""
    homes = list(dict.fromkeys(d.parent if d.name == "runs" else d for d in dirs))
    recorded = [_reproduce(home) for home in homes]
    joined: dict = {"commands": [], "checkpoints": []}
    for entry in recorded:
        joined["commands"] += [c for c in entry.pop("commands", []) if c not in joined["commands"]]
        found = entry.pop("checkpoints", [])  # compare-transfer writes a list of references
        found = [c for c in found if isinstance(c, str)] if isinstance(found, list) else []
        joined["checkpoints"] += [c for c in found if c not in joined["checkpoints"]]
        entry.pop("rebuild", None)
    if not joined["checkpoints"]:
        del joined["checkpoints"]
    if len(recorded) == 1:
        return {**recorded[0], **joined}
    return {**joined, "sweeps": [entry for entry in recorded if entry]}


def _reproduce(folder: Path) -> dict:
    """What the original report recorded (commands, checkpoints, sweep), if it is readable."""
    path = folder / "reproduce.json"
    try:
        if not path.is_file() or path.stat().st_size > 1 << 24:  # a report's, not a huge file
            return {}
        recorded = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):
        return {}
    if not isinstance(recorded, dict):
        return {}
    commands = recorded.get("commands")
    if not isinstance(commands, list) or not all(isinstance(c, str) for c in commands):
        recorded.pop("commands", None)
    return recorded
