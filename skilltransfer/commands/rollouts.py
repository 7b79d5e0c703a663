"""`skilltransfer rollouts`: inspect, verify and replay MCAP rollout files.

    skilltransfer rollouts info FILE_OR_DIR... [--json]
    skilltransfer rollouts verify FILE_OR_DIR [--tolerance X]
    skilltransfer rollouts replay FILE_OR_DIR --video OUT.mp4 [--episode N] [--camera C]

`verify` exits 1 when the largest replay deviation exceeds the tolerance or any file is
damaged (cut off, bad bytes, an incomplete episode). Mistakes in the input
(a missing file, not an MCAP file, an episode not in the file) raise `UserError`, which the
top-level CLI prints as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, TextIO

from skilltransfer import jsontext, rollouts


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="skilltransfer rollouts", description="Inspect, verify and replay MCAP rollouts."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = commands.add_parser("info", help="episodes, returns, lengths, topics, duration")
    info.add_argument("paths", nargs="+", metavar="FILE", help="rollout files or directories")
    info.add_argument("--json", action="store_true", help="print the summaries as JSON")

    verify = commands.add_parser("verify", help="replay logged states and actions exactly")
    verify.add_argument("path", metavar="FILE", help="a rollout file or directory")
    verify.add_argument(
        "--tolerance", type=float, default=1e-6, help="largest allowed deviation (default 1e-6)"
    )

    replay = commands.add_parser("replay", help="re-render logged states to an mp4")
    replay.add_argument("path", metavar="FILE", help="a rollout file or directory")
    replay.add_argument("--video", required=True, metavar="OUT.mp4", help="the video to write")
    replay.add_argument("--episode", type=int, help="only this episode (default: all)")
    replay.add_argument("--camera", default="0", help="camera id or name (default 0)")
    replay.add_argument("--width", type=int, default=320)
    replay.add_argument("--height", type=int, default=240)
    replay.add_argument("--fps", type=float, help="frames per second (default: real time)")
    return parser


def _short(values: list, fmt: str = "{}", limit: int = 8) -> str:
    """A list on one line, elided in the middle when long."""
    shown = [fmt.format(v) for v in values]
    if len(shown) > limit:
        shown = shown[: limit // 2] + ["..."] + shown[-limit // 2 :]
    return ", ".join(shown) if shown else "none"


TAG_WORDS = {"eval": "evaluation", "train": "training"}


def _plural(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _print_info(summary: dict) -> None:
    print(summary["path"])
    episodes, returns = summary["episodes"], summary["returns"]
    tags = sorted({TAG_WORDS.get(tag, tag) for tag in summary["tags"]})
    print(f"  task:       {summary['task'] or 'unknown (not recorded in the file)'}")
    during = f", logged during {' and '.join(tags)}" if tags else ""
    numbers = f" (episode number{'s' if len(episodes) != 1 else ''} {_short(episodes)})"
    print(
        f"  episodes:   {_plural(len(episodes), 'complete episode')}{during}"
        f"{numbers if episodes else ''}"
    )
    if summary["incomplete_episodes"]:
        cut = summary["incomplete_episodes"]
        print(f"  cut off:    {_plural(len(cut), 'episode')} without an end ({_short(cut)})")
    if returns:
        mean = sum(returns) / len(returns)
        print(f"  returns:    {_short(returns, '{:.4g}')} (mean {mean:.4g})")
        print(f"  lengths:    {_short(summary['lengths'])} steps")
    print(f"  time span:  {summary['duration']:.3f} s (steps are stamped at the control rate)")
    messages = ", ".join(f"{count} on {topic}" for topic, count in summary["topics"].items())
    print(f"  messages:   {messages or 'none'}")
    for note in summary["notes"]:
        print(f"  note: {note}")


class FrameProgress:
    """Rendering takes about as long as the episodes did: frames done and time left, as a tqdm
    bar on a terminal, else (a piped log) one plain line per tenth of the frames. It opens at
    the first frame, after every check of the file, so an error stays one line."""

    def __init__(self, stream: TextIO) -> None:
        self.stream, self.tenths = stream, 0
        self.bar: Any = None
        self.interactive = stream.isatty()

    def __call__(self, done: int, total: int) -> None:
        if self.interactive:
            from tqdm import tqdm

            if self.bar is None:
                self.bar = tqdm(total=total, desc="rendering", unit="frame", file=self.stream)
            self.bar.update(done - self.bar.n)
            return
        tenths = done * 10 // max(total, 1)
        if tenths > self.tenths:
            self.tenths = tenths
            print(f"rendering: {done}/{total} frames", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def main(argv: list[str]) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_:  # argparse's --help and usage errors
        return int(exit_.code or 0)

    if args.command == "info":
        summaries = rollouts.info(args.paths)
        if args.json:
            print(jsontext.dumps(summaries))
        else:
            for summary in summaries:
                _print_info(summary)
        return 0

    if args.command == "verify":
        result = rollouts.verify(args.path, tolerance=args.tolerance)
        for note in result["notes"]:
            print(f"note: {note}")
        worst = result["worst"]
        where = f"episode {worst['episode']} step {worst['step']}"
        verdict = "within" if result["ok"] else "EXCEEDS"
        print(
            f"largest deviation {result['max_deviation']:.3g} (at {where}) over "
            f"{result['steps']} steps in {result['episodes']} episode(s): {verdict} tolerance "
            f"{result['tolerance']:g}"
        )
        if result["damaged"]:
            print(f"FAILED: {len(result['damaged'])} damaged file(s)")
        return 0 if result["ok"] else 1

    camera: int | str = int(args.camera) if args.camera.lstrip("-").isdigit() else args.camera
    progress = FrameProgress(sys.stderr)
    try:
        out = rollouts.replay_video(
            args.path,
            args.video,
            episode=args.episode,
            camera=camera,
            width=args.width,
            height=args.height,
            fps=args.fps,
            progress=progress,
        )
    finally:
        progress.close()
    print(f"wrote {out}")
    return 0
