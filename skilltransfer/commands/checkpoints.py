"""`skilltransfer checkpoints`: list, show, remove, trace and verify the registry's checkpoints.

    skilltransfer checkpoints list [--json]
    skilltransfer checkpoints show REF [--json]
    skilltransfer checkpoints rm NAME@vN [--force] | rm NAME --all [--force]
    skilltransfer checkpoints reindex
    skilltransfer checkpoints lineage REF [--json]   parents (every part of a composite), then
                                                     children
    skilltransfer checkpoints verify [REF]

REF is NAME (its latest version), NAME@vN, NAME@latest or a checkpoint folder's path. Every
subcommand takes `--registry PATH` (or `registry=PATH`, as the training commands do); without
it the registry is $SKILLTRANSFER_REGISTRY, else ./checkpoints. Mistakes raise UserError, which
the `skilltransfer` entry point prints as one line (exit 2); `verify` exits 1 on a mismatch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from typing import Any

from skilltransfer import jsontext
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry, parents_of

# The columns of `list`, and the metadata keys of its --json entries.
SUMMARY_KEYS = ("name", "version", "ref", "task", "parent", "env_steps", "created", "path")


def main(argv: list[str]) -> int:
    """Run one `checkpoints` subcommand; the exit status."""
    args = _parser().parse_args(_hydra_style_registry(argv))
    registry = Registry(getattr(args, "registry", None))
    try:
        return args.run(registry, args)
    except BrokenPipeError:
        # Output piped into `head` and cut short: not an error. Point stdout at devnull so
        # that the interpreter's final flush does not complain again.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        return 0


def _parser() -> argparse.ArgumentParser:
    # --registry is accepted before and after the subcommand. SUPPRESS keeps the subcommand's
    # copy from overwriting a value given before it; the parsers share this one action, so its
    # default must stay SUPPRESS (main reads a missing value as None).
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--registry",
        metavar="PATH",
        default=argparse.SUPPRESS,
        help="registry folder (default: $SKILLTRANSFER_REGISTRY, else ./checkpoints)",
    )
    parser = argparse.ArgumentParser(
        prog="skilltransfer checkpoints",
        description="List, show, remove, trace and verify checkpoints in the registry.",
        parents=[common],
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help_: str, run: Any) -> argparse.ArgumentParser:
        sub = commands.add_parser(name, help=help_, description=help_, parents=[common])
        sub.set_defaults(run=run)
        return sub

    ref_help = "NAME, NAME@vN, NAME@latest or a checkpoint folder path"
    sub = command("list", "list every checkpoint", _list)
    sub.add_argument("--json", action="store_true", help="print a JSON array")
    sub = command("show", "show all metadata of one checkpoint", _show)
    sub.add_argument("ref", metavar="REF", help=ref_help)
    sub.add_argument("--json", action="store_true", help="print the metadata as JSON")
    sub = command("rm", "remove a checkpoint (its version number is never reused)", _rm)
    sub.add_argument("ref", metavar="REF", help="NAME@vN or a path; NAME with --all")
    sub.add_argument("--all", action="store_true", help="remove every version of NAME")
    sub.add_argument("--force", action="store_true", help="even if other checkpoints descend")
    command("reindex", "rebuild the index from the checkpoint folders", _reindex)
    sub = command(
        "lineage", "show a checkpoint's parents and the checkpoints trained from it", _lineage
    )
    sub.add_argument("ref", metavar="REF", help=ref_help)
    sub.add_argument("--json", action="store_true", help="print a JSON array, child first")
    sub = command("verify", "re-hash checkpoints' files; exit 1 on any mismatch", _verify)
    sub.add_argument("ref", metavar="REF", nargs="?", help=ref_help + " (default: all)")
    return parser


def _hydra_style_registry(argv: Sequence[str]) -> list[str]:
    """Accept `registry=PATH`, the spelling the training commands use, as `--registry PATH`."""
    out: list[str] = []
    for arg in argv:
        if arg.startswith("registry="):
            out += ["--registry", arg.removeprefix("registry=")]
        else:
            out.append(arg)
    return out


# -------------------------------------------------------------------------------- commands


def _list(registry: Registry, args: argparse.Namespace) -> int:
    checkpoints = _readable(registry)
    if args.json:
        print(jsontext.dumps([_summary(c) for c in checkpoints]))
        return 0
    if not checkpoints:
        print(f"no checkpoints in {registry.root}")
        _note_unindexed(registry)
        return 0
    header = ("NAME", "VERSION", "TASK", "PARENT", "ENV STEPS", "LAST EVAL RETURN", "CREATED (UTC)")
    rows = [
        (
            c.name,
            f"v{c.version}",
            _text(c.metadata.get("task")),
            ", ".join(parents_of(c.metadata)) or "-",
            _text(c.metadata.get("env_steps")),
            _return_text(last_eval_return(c)),
            _when(c.metadata.get("created")),
        )
        for c in checkpoints
    ]
    _print_table(header, rows)
    count = len(checkpoints)
    print(f"\n{count} checkpoint{'s' if count != 1 else ''} in {registry.root}")
    _note_unindexed(registry)
    return 0


def _readable(registry: Registry) -> list[Checkpoint]:
    """The registry's readable checkpoints; each damaged one named on stderr in one line."""
    checkpoints, damaged = registry.survey()
    for _, reason in damaged:
        print(f"skipped {reason}", file=sys.stderr)
    return checkpoints


def _note_unindexed(registry: Registry) -> None:
    unindexed = registry.unindexed()
    if unindexed:
        print(
            f"note: {len(unindexed)} checkpoint folder(s) not in the index (e.g. "
            f"{unindexed[0]}); `skilltransfer checkpoints reindex` adds them",
            file=sys.stderr,
        )


def _show(registry: Registry, args: argparse.Namespace) -> int:
    checkpoint = registry.resolve(args.ref)
    if args.json:
        print(jsontext.dumps(checkpoint.metadata, ensure_ascii=False))
        return 0
    print(checkpoint.ref)
    for line in _describe(checkpoint.metadata, indent=1):
        print(line)
    return 0


def _rm(registry: Registry, args: argparse.Namespace) -> int:
    if args.all:
        for removed in registry.remove_all(args.ref, force=args.force):
            print(f"removed {removed.ref} ({removed.path})")
        print(f"no versions of {args.ref} left")
        return 0
    if "@v" not in args.ref and "/" not in args.ref and not args.ref.startswith((".", "~")):
        versions = [f"{c.name}@v{c.version}" for c in _readable(registry) if c.name == args.ref]
        shown = ", ".join(versions) or "none"
        raise UserError(
            f"'{args.ref}' names no single version; give NAME@vN ({shown}), or --all to "
            "remove every version"
        )
    removed = registry.remove(args.ref, force=args.force)
    print(f"removed {removed.ref} ({removed.path})")
    remaining = _readable(registry)
    versions = [f"v{c.version}" for c in remaining if c.name == removed.name]
    if versions:
        print(f"{removed.name} has {', '.join(versions)} left")
    else:
        print(f"no versions of {removed.name} left")
    children = [c.ref for c in remaining if removed.ref in parents_of(c.metadata)]
    if children:
        one = len(children) == 1
        print(
            f"note: {', '.join(children)} {'names' if one else 'name'} {removed.ref} as parent; "
            f"{'its' if one else 'their'} lineage now stops there",
            file=sys.stderr,
        )
    return 0


def _reindex(registry: Registry, args: argparse.Namespace) -> int:
    indexed, skipped = registry.reindex()
    for reason in skipped:
        print(f"skipped {reason}", file=sys.stderr)
    print(f"index rebuilt: {len(indexed)} checkpoints, {len(skipped)} folders skipped")
    return 0


def _lineage(registry: Registry, args: argparse.Namespace) -> int:
    root = registry.resolve(args.ref)
    rows = _ancestors(registry, root, depth=1, path=(root.ref,))
    children = _children_by_parent(registry)
    if args.json:
        entries: list[dict[str, Any]] = [
            {**_summary(root), "children": [k.ref for k in children.get(root.ref, [])]}
        ]
        for _, found, problem in rows:
            if isinstance(found, Checkpoint):
                kids = [k.ref for k in children.get(found.ref, [])]
                entries.append({**_summary(found), "children": kids})
            else:
                entries.append({"ref": found, "problem": problem})
        print(jsontext.dumps(entries))
        return 0
    print(f"{root.ref} and the checkpoints it comes from (each line's parents below it):")
    print(f"{root.ref}  ({_lineage_detail(root)})")
    for depth, found, problem in rows:
        if isinstance(found, Checkpoint):
            print(f"{_branch(depth)}{found.ref}  ({_lineage_detail(found)})")
        else:
            print(f"{_branch(depth)}{found}  ({problem})")
    below = _descendants(root, children, seen={root.ref})
    if below:
        print(f"\ntrained from {root.ref} (its children, indented under their parent):")
        print(root.ref)
        for depth, checkpoint in below:
            print(f"{_branch(depth)}{checkpoint.ref}  ({_lineage_detail(checkpoint)})")
    else:
        print(f"\nno checkpoint in the registry was trained from {root.ref}")
    return 0


def _ancestors(
    registry: Registry, checkpoint: Checkpoint, depth: int, path: tuple[str, ...]
) -> list[tuple[int, Checkpoint | str, str]]:
    """Parents, grandparents, ... depth first (a composite has one parent per part): rows of
    (depth, checkpoint, "") or, where the line stops, (depth, reference, why). A loop, not
    recursion: a lineage's depth comes from files."""
    rows: list[tuple[int, Checkpoint | str, str]] = []
    stack = [(depth, parent, path) for parent in reversed(parents_of(checkpoint.metadata))]
    while stack:
        level, parent, above = stack.pop()
        try:
            found = registry.resolve(parent)
        except UserError:
            rows.append((level, parent, f"missing: not in the registry at {registry.root}"))
            continue
        if found.ref in above:  # hand-edited metadata can make a cycle
            rows.append((level, parent, "cycle: already listed above"))
            continue
        rows.append((level, found, ""))
        grand = reversed(parents_of(found.metadata))
        stack += [(level + 1, g, (*above, found.ref)) for g in grand]
    return rows


def _lineage_detail(checkpoint: Checkpoint) -> str:
    task = checkpoint.metadata.get("task")
    detail = f"task {task}, " if task else ""
    value = last_eval_return(checkpoint)
    detail += f"last eval return {_return_text(value)}, " if value is not None else ""
    return detail + f"created {_when(checkpoint.metadata.get('created'))}"


def _children_by_parent(registry: Registry) -> dict[str, list[Checkpoint]]:
    """Every registry checkpoint under the reference its metadata names as parent."""
    children: dict[str, list[Checkpoint]] = {}
    for checkpoint in _readable(registry):
        for parent in parents_of(checkpoint.metadata):
            children.setdefault(parent, []).append(checkpoint)
    return children


def _descendants(
    root: Checkpoint, children: dict[str, list[Checkpoint]], seen: set[str]
) -> list[tuple[int, Checkpoint]]:
    """Children, grandchildren, ... of `root`, depth first, each with its depth below it.

    Iterative: the depth is the registry's (a long chain of fine-tunes), not Python's limit.
    """
    out: list[tuple[int, Checkpoint]] = []
    stack = [(1, child) for child in reversed(children.get(root.ref, []))]
    while stack:
        depth, child = stack.pop()
        if child.ref in seen:  # a hand-edited cycle
            continue
        seen.add(child.ref)
        out.append((depth, child))
        stack += [(depth + 1, grandchild) for grandchild in reversed(children.get(child.ref, []))]
    return out


def _verify(registry: Registry, args: argparse.Namespace) -> int:
    results = registry.verify(args.ref)
    if not results:
        print(f"no checkpoints in {registry.root}")
        return 0
    failed = 0
    for checkpoint, problems in results:
        if problems:
            failed += 1
            print(f"FAILED  {checkpoint.ref} ({checkpoint.path}): {'; '.join(problems)}")
        else:
            print(f"ok      {checkpoint.ref}")
    print(f"{len(results)} checked, {failed} failed")
    return 1 if failed else 0


# -------------------------------------------------------------------------------- formatting


def _summary(checkpoint: Checkpoint) -> dict[str, Any]:
    entry = {key: checkpoint.metadata.get(key) for key in SUMMARY_KEYS}
    entry.update(name=checkpoint.name, version=checkpoint.version, ref=checkpoint.ref)
    entry["path"] = str(checkpoint.path)
    entry["last_eval_return"] = last_eval_return(checkpoint)
    return entry


def last_eval_return(checkpoint: Checkpoint) -> float | None:
    """Mean return of the checkpoint's last evaluation during training (None: none recorded)."""
    evals = checkpoint.metadata.get("eval_returns") or []
    value = evals[-1].get("return_mean") if evals and isinstance(evals[-1], dict) else None
    return float(value) if isinstance(value, int | float) else None


def _return_text(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def _print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        cells = (cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        print("  ".join(cells).rstrip())


def _describe(value: Any, indent: int) -> list[str]:
    """Metadata as indented `key: value` lines; nested dicts and lists of dicts are unfolded."""
    pad = "  " * indent
    lines: list[str] = []
    items = value.items() if isinstance(value, dict) else enumerate(value)
    for key, item in items:
        label = f"{key}:" if isinstance(value, dict) else "-"
        if isinstance(item, dict) and set(item) == {"__tensor__"}:
            lines.append(f"{pad}{label} <tensor {item['__tensor__']}>")
        elif (isinstance(item, dict) and item) or (
            isinstance(item, list) and any(isinstance(x, (dict, list)) for x in item)
        ):
            lines.append(f"{pad}{label}")
            lines += _describe(item, indent + 1)
        else:
            lines.append(f"{pad}{label} {_text(item, empty='null')}")
    return lines


def _text(value: Any, empty: str = "-") -> str:
    if value is None:
        return empty
    if isinstance(value, str):
        return value
    return json.dumps(value, ensure_ascii=False)


def _when(created: Any) -> str:
    """'2025-01-31T12:00:00+00:00' -> '2025-01-31 12:00:00' (the column says UTC)."""
    if not isinstance(created, str):
        return "-"
    return created.replace("T", " ").removesuffix("+00:00")


def _branch(depth: int) -> str:
    return "" if depth == 0 else "   " * (depth - 1) + "└─ "
