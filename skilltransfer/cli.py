"""The `skilltransfer` command: one entry point that dispatches to a subcommand.

Training commands (pretrain, finetune, evaluate, compare-transfer) are Hydra apps: everything
after the subcommand except `--from REF` is a Hydra override. Inspection commands (tasks,
checkpoints, rollouts) use argparse. A `UserError` anywhere prints one line and exits 2.
"""

from __future__ import annotations

import importlib
import os
import sys

from skilltransfer.errors import UserError

# subcommand -> (module, one-line help); each module has `main(argv: list[str]) -> int`.
COMMANDS: dict[str, tuple[str, str]] = {
    "pretrain": ("skilltransfer.workflows.pretrain", "train an SQL policy on a task"),
    "finetune": ("skilltransfer.workflows.finetune", "train on a task starting from a checkpoint"),
    "evaluate": ("skilltransfer.workflows.evaluate", "run a checkpoint's policy and log rollouts"),
    "compare-transfer": (
        "skilltransfer.workflows.compare",
        "transferred vs from-scratch seeds, with a report",
    ),
    "tasks": ("skilltransfer.commands.tasks", "list the task catalog"),
    "checkpoints": ("skilltransfer.commands.checkpoints", "list, show, verify, remove checkpoints"),
    "rollouts": ("skilltransfer.commands.rollouts", "inspect, verify and replay MCAP rollouts"),
}


def usage() -> str:
    lines = ["usage: skilltransfer COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<18} {help_}" for name, (_, help_) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    try:
        if command not in COMMANDS:
            from skilltransfer.errors import suggest

            raise suggest(command, COMMANDS, "command")
        module = importlib.import_module(COMMANDS[command][0])
        return int(module.main(rest) or 0)
    except UserError as error:
        print(f"skilltransfer {command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"skilltransfer {command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `skilltransfer checkpoints list | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as error:  # a full disk, a vanished folder: the machine's problem, one line
        where = f" ({error.filename})" if error.filename else ""
        print(f"skilltransfer {command}: error: {error.strerror or error}{where}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
