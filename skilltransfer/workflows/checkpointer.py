"""A run's saves: its agent's state into the registry as NAME@vN (the version it claimed, so no
other run writes it), the replay buffer beside the run when asked, and a resume's buffer read
back from there. A kept save (`train.keep_interval`) stays as it is: the run goes on in a new
version that records it as `resumed_from`, so a long run leaves its milestones behind.
"""

from __future__ import annotations

from pathlib import Path

from skilltransfer.acting import COMPOSITE_Q
from skilltransfer.registry import Checkpoint
from skilltransfer.registry.commits import VersionGone
from skilltransfer.registry.folder import KEPT
from skilltransfer.replay_buffer import REPLAY_FILE
from skilltransfer.safefile import UnsafeFile
from skilltransfer.workflows.run_folder import write_json
from skilltransfer.workflows.run_setup import RunSetup


class Checkpointer:
    """Saves the run as `name`; `version` is the one it writes (None until its first save,
    unless it continues a version in place)."""

    def __init__(self, run: RunSetup, name: str, parent: str | None) -> None:
        self.cfg, self.run_dir, self.log = run.cfg, run.run_dir, run.log
        self.agent, self.buffer, self.registry = run.agent, run.buffer, run.registry
        self.name, self.parent = name, parent
        self.version, self.resumed_from = run.version, run.resumed_from
        self.family, self.specs, self.config_dict = run.family, run.specs, run.config_dict
        self.run_info = run.run_info
        self.composite_q = run.composite_q
        self.eval_history = run.eval_history  # the evaluator's rows, appended as they come

    def save(self, env_steps: int, episodes: int, final: bool, keep: bool = False) -> Checkpoint:
        tensors, extra = self.agent.state()
        metadata = {
            "task": self.cfg.task,
            "family": self.family,
            **self.specs,
            "config": self.config_dict,
            "seed": int(self.cfg.seed),
            "env_steps": env_steps,
            "updates": self.agent.updates,
            "episodes": episodes,
            "eval_returns": self.eval_history,
            "parent": self.parent,
            "complete": final,
            "agent_extra": extra,
            "run_dir": str(self.run_dir.resolve()),
        }
        if self.resumed_from is not None:
            metadata["resumed_from"] = self.resumed_from
        if self.composite_q is not None:  # its Q is a composite's rule over parts' networks
            metadata[COMPOSITE_Q] = self.composite_q
        if keep and not final:
            metadata[KEPT] = True
        try:
            checkpoint = self.registry.save(self.name, tensors, metadata, version=self.version)
        except VersionGone as gone:  # removed under this run: keep its work in a new version
            checkpoint = self.registry.save(self.name, tensors, metadata)
            self.log.write(f"{gone} while this run wrote it; saved as {checkpoint.ref} instead")
        if checkpoint.version != self.version:  # a version this run created is its own
            self.registry.claim(self.name, checkpoint.version)
        self.version = checkpoint.version
        if self.cfg.train.save_replay:
            identity = replay_identity(self.name, self.cfg.task, int(self.cfg.seed), env_steps)
            self.buffer.save(self.run_dir / REPLAY_FILE, identity)
        if final:
            self.run_info.update(checkpoint=checkpoint.ref, eval_returns=self.eval_history)
            write_json(self.run_dir / "run.json", self.run_info)
        elif keep:
            self.release()  # never written again: the next save starts a new version
            self.version, self.resumed_from = None, checkpoint.ref
            self.log.write(f"kept {checkpoint.ref} at step {env_steps}; going on as a new version")
        else:
            self.log.write(f"saved {checkpoint.ref} at step {env_steps}")
        return checkpoint

    def restore_replay(self, checkpoint: Checkpoint) -> None:
        """Refill the buffer from the replay file beside the checkpoint's run, if it matches;
        else say why, and training refills `train.min_replay` transitions first."""
        meta = checkpoint.metadata
        steps = int(meta["env_steps"])
        identity = replay_identity(checkpoint.name, meta["task"], int(meta["seed"]), steps)
        try:
            if not isinstance(meta.get("run_dir"), str) or not meta["run_dir"]:
                raise UnsafeFile("the checkpoint names no run folder")
            path = Path(meta["run_dir"]) / REPLAY_FILE
            kept = self.buffer.restore(path, identity, max_rows=steps)
        except UnsafeFile as error:
            min_replay = self.cfg.train.min_replay
            self.log.write(f"replay buffer not restored ({error}): refilling {min_replay}")
            return
        self.log.write(f"replay buffer restored: {kept} transitions from {path}")

    def release(self) -> None:
        """Give up the claim on the version this run wrote, so that a resume may continue it."""
        if self.version is not None:
            self.registry.release(self.name, self.version)


def replay_identity(name: str, task: str, seed: int, env_steps: int) -> dict[str, str]:
    """What a saved replay buffer records of its run, and a resume checks."""
    return {"name": name, "task": task, "seed": str(seed), "env_steps": str(env_steps)}
