"""The training commands' own options (`--from REF`), apart from their key=value overrides.

Light on purpose: the CLI checks them before importing torch or dm_control, so a mistyped
option fails at once.
"""

from __future__ import annotations

from skilltransfer.errors import UserError


def split_from(argv: list[str]) -> tuple[list[str], list[str]]:
    """Pull `--from REF` (repeatable, also `--from=REF`) out of the arguments."""
    refs, rest, i = [], [], 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--from":
            if i + 1 >= len(argv):
                raise UserError("--from needs a checkpoint reference (NAME, NAME@vN or a path)")
            refs.append(argv[i + 1])
            i += 2
            continue
        if arg.startswith("--from="):
            refs.append(arg.split("=", 1)[1])
        elif arg.startswith("--"):
            raise UserError(f"unknown option '{arg}'; options: --from REF, then key=value")
        else:
            rest.append(arg)
        i += 1
    return refs, rest
