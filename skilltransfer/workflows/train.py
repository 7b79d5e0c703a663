"""The training loop shared by `pretrain`, `finetune` and compare-transfer's runs.

One env step, then `updates_per_step` SQL updates once `min_replay` transitions are stored.
Evaluations run on a separate environment (seed + 10000) at step 0, every `eval.interval`
steps and at the end. Losses stay on the device during a log interval and are checked for
non-finite values once per interval, before anything is saved, so a diverged run never
overwrites a good checkpoint.

The loop is this module; its collaborators are each their own: `run_setup.set_up` builds the
run, the `Evaluator` evaluates and films it, the `Checkpointer` saves it and the `LogWindow`
(progress.py) logs it.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from omegaconf import DictConfig

from skilltransfer.agent.recentre import bellman_shift, shift_q_
from skilltransfer.augment import PlanarRotation
from skilltransfer.config import save_config
from skilltransfer.envs import task_info
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.rollouts import RolloutLogger
from skilltransfer.schema import TrainCommon
from skilltransfer.workflows.checkpointer import Checkpointer
from skilltransfer.workflows.evaluator import Evaluator
from skilltransfer.workflows.progress import LogWindow, NonFiniteError
from skilltransfer.workflows.run_folder import run_folder_entries, undo_run_folder, write_json
from skilltransfer.workflows.run_setup import (
    RECENTRE_SEED_OFFSET,
    Initialisation,
    preflight,
    set_up,
)
from skilltransfer.workflows.signals import Stopped, StopSignals


def train(
    cfg: DictConfig | TrainCommon,
    run_dir: Path,
    *,
    name: str,
    arm: str = "scratch",
    init: Initialisation | None = None,
    resume: bool = False,
    parent: str | None = None,
    role: str | None = None,
) -> Checkpoint:
    """Train on `cfg.task` for `cfg.steps` env steps; save to the registry as `name`.

    Everything the run needs is checked before anything trains (`preflight`); a run refused
    before its first step leaves its run folder as it found it. The config is saved in the run
    folder. SIGINT or SIGTERM stops the run at the next step or evaluation episode: it saves an
    incomplete checkpoint, says how to resume, and raises KeyboardInterrupt.
    """
    in_place = init.checkpoint.version if init is not None and init.in_place else None
    preflight(cfg, name, in_place)
    registry = Registry(getattr(cfg, "registry", None))
    before = run_folder_entries(run_dir)
    try:
        if in_place is not None:  # the version it continues is this run's from now on
            registry.claim(name, in_place)
        save_config(cfg, run_dir)
        trainer = Trainer(
            cfg, run_dir, name=name, arm=arm, init=init, resume=resume, parent=parent, role=role
        )
    except BaseException:
        if in_place is not None:
            registry.release(name, in_place)
        undo_run_folder(run_dir, before)
        raise
    try:
        checkpoint = trainer.run()
    except NonFiniteError as error:
        raise UserError(str(error)) from None
    finally:
        trainer.close()
    trainer.log.write(f"saved {checkpoint.ref} ({checkpoint.path}); run folder {run_dir}")
    return checkpoint


class Trainer:
    """One training run: the loop over env steps and updates, on the pieces `set_up` built."""

    def __init__(
        self,
        cfg: DictConfig | TrainCommon,
        run_dir: Path,
        *,
        name: str,
        arm: str,
        init: Initialisation | None,
        resume: bool,
        parent: str | None,
        role: str | None = None,
    ) -> None:
        run = set_up(cfg, run_dir, arm=arm, init=init, resume=resume, parent=parent, role=role)
        self.cfg, self.run_dir, self.run_info, self.log = run.cfg, run_dir, run.run_info, run.log
        self.env, self.flatten, self.agent = run.env, run.flatten, run.agent
        self.buffer, self.train_recorder = run.buffer, run.train_recorder
        self.env_steps, self.episodes = run.env_steps, run.episodes
        self.evaluator = Evaluator(run)
        self.checkpointer = Checkpointer(run, name, parent)
        cfg = run.cfg
        # finetune: the first episodes come from the pretrained policy alone, before any update
        self.prefill_episodes = getattr(cfg, "prefill_episodes", 0)
        # finetune: re-centre the transferred Q on those transitions (skilltransfer.agent.recentre)
        # (cleared once done, so the step loop tests one flag)
        self.q_recentre = bool(getattr(cfg, "q_recentre", False)) and init is not None
        # The loop's schedule as plain ints (see docs/performance.md for what a lookup costs).
        self.total_steps = int(cfg.steps)
        self.min_replay, self.updates_per_step = cfg.train.min_replay, cfg.train.updates_per_step
        self.log_interval, self.save_interval = cfg.train.log_interval, cfg.train.save_interval
        self.keep_interval = cfg.train.keep_interval
        self.eval_interval, self.video_interval = cfg.eval.interval, cfg.video.interval
        self.batch_size = cfg.agent.batch_size
        if resume and init is not None:
            self.checkpointer.restore_replay(init.checkpoint)
        self.augment = (
            PlanarRotation(self.flatten.columns(task_info(cfg.task).xy_fields))
            if cfg.train.augment_rotation
            else None
        )
        for row in self.evaluator.history:  # a resumed run's eval.csv holds the whole curve
            self.log.evals.write(row)
        # the current log window: losses stay on the device until the window closes
        self.window = LogWindow(
            self.log, self.agent, self.total_steps, self.updates_per_step, self.evaluator.time_left
        )

    def run(self) -> Checkpoint:
        with StopSignals() as stop:
            self.evaluator.stop = stop
            try:
                self.train_until(stop)
                stop.check()
                self.close_window()
                self.evaluate()
                self.evaluator.final_evaluation(self.env_steps)
            except Stopped:
                # between steps or evaluation episodes: the weights are those of env_steps (an
                # interrupted evaluation is dropped; the resumed run evaluates again)
                self.close_window()  # never save weights that produced a NaN
                checkpoint = self.save(final=False)
                self.log.write(
                    f"{stop.received} at step {self.env_steps}: saved {checkpoint.ref} "
                    f"(incomplete); resume with: skilltransfer pretrain resume={checkpoint.ref}"
                )
                raise KeyboardInterrupt from None
            return self.save(final=True)

    def run_frozen(self) -> None:
        """The loaded policy, never updated, evaluated where a training run would evaluate
        (step 0, every `eval.interval` steps, the end) and then as a final evaluation: the
        same evaluation environment, episode count and episode order as a trained arm's."""
        points = range(0, self.total_steps + self.eval_interval, self.eval_interval)
        with StopSignals() as stop:
            self.evaluator.stop = stop
            try:
                for step in points:
                    self.env_steps = min(step, self.total_steps)
                    self.log.advance(self.env_steps)
                    self.evaluate()
                self.evaluator.final_evaluation(self.env_steps)
            except Stopped:
                self.log.write(
                    f"{stop.received} during the frozen evaluation at step {self.env_steps}: "
                    f"nothing to save (no checkpoint); run folder {self.run_dir}"
                )
                raise KeyboardInterrupt from None
        self.run_info["eval_returns"] = self.evaluator.history
        write_json(self.run_dir / "run.json", self.run_info)
        self.log.write(f"frozen: evaluated at {len(points)} points; run folder {self.run_dir}")

    def train_until(self, stop: StopSignals) -> None:
        """Step until the budget is spent or a stop signal arrives."""
        window = self.window  # one object for the whole run: `close` reopens it in place
        self.log.write(
            f"{self.total_steps - self.env_steps} env steps to go (steps={self.total_steps}); "
            f"the expected wall time follows the first {window.estimate_after} updates"
        )
        if self.env_steps == 0:
            self.evaluate()
        timestep = self.env.reset()
        obs, episode_return = self.flatten(timestep.observation), 0.0
        recorder = self._begin_train_episode()  # the training-episode logger, if recording
        while self.env_steps < self.total_steps and not stop.received:
            action = self.agent.act(obs)
            if recorder is not None:
                recorder.add_step(timestep, action)
            timestep = self.env.step(action)
            next_obs = self.flatten(timestep.observation)
            self.buffer.add(obs, action, timestep.reward, next_obs, timestep.discount)
            obs, episode_return = next_obs, episode_return + float(timestep.reward)
            self.env_steps += 1
            window.steps += 1
            self.maybe_update()
            if timestep.last():
                if recorder is not None:
                    recorder.add_step(timestep, None)
                    recorder.end_episode()
                self.episodes += 1
                window.recent_returns.append(episode_return)
                timestep, episode_return = self.env.reset(), 0.0
                obs = self.flatten(timestep.observation)
                recorder = self._begin_train_episode()
            self.log.advance(self.env_steps)
            self._scheduled_work()

    def maybe_update(self) -> None:
        """`updates_per_step` SQL updates, once the buffer (and any prefill) is ready."""
        if len(self.buffer) < self.min_replay or self.episodes < self.prefill_episodes:
            return
        if self.q_recentre:
            self.recentre_q()
        pending = self.window.pending
        for _ in range(self.updates_per_step):
            batch = self.buffer.sample(self.batch_size)
            if self.augment is not None:
                batch = self.augment(batch, self.buffer.generator)
            pending.append(self.agent.update(batch))

    def recentre_q(self) -> None:
        """Shift the transferred Q networks to the new reward's level, once, before the first
        update (the buffer holds only the pretrained policy's transitions then)."""
        self.q_recentre = False
        generator = torch.Generator().manual_seed(int(self.cfg.seed) + RECENTRE_SEED_OFFSET)
        shift = bellman_shift(self.agent, self.buffer.fields, generator)
        shift_q_(self.agent, shift)
        self.run_info["q_shift"] = shift
        write_json(self.run_dir / "run.json", self.run_info)
        self.log.write(
            f"q_recentre: shifted the transferred Q by {shift:+.4g} "
            f"(mean soft Bellman error on {len(self.buffer)} transitions now 0)"
        )

    def _scheduled_work(self) -> None:
        steps, total = self.env_steps, self.total_steps
        if steps % self.log_interval == 0:
            self.close_window()
        if steps % self.eval_interval == 0 and steps < total:
            self.evaluate()
        if self.video_interval and steps % self.video_interval == 0:
            began = time.perf_counter()
            self.evaluator.record_video(steps)
            self.window.eval_s += time.perf_counter() - began  # not training time either
        keep = bool(self.keep_interval) and steps % self.keep_interval == 0
        if (keep or self.save_interval and steps % self.save_interval == 0) and steps < total:
            self.close_window()  # never save weights that produced a NaN
            self.save(final=False, keep=keep)

    def _begin_train_episode(self) -> RolloutLogger | None:
        """The logger if this training episode is one to log (it has begun), else None."""
        every = self.cfg.rollouts.train_every
        if self.train_recorder is None or every <= 0 or self.episodes % every:
            return None
        if self.env_steps >= self.cfg.steps:  # the budget ends with this reset
            return None
        self.train_recorder.begin_episode(self.episodes, "train")
        return self.train_recorder

    def evaluate(self) -> None:
        # evaluations inside a log window are not training time
        self.window.eval_s += self.evaluator.evaluate(self.env_steps)

    def close_window(self) -> None:
        self.window.close(self.env_steps, self.episodes)

    def save(self, final: bool, keep: bool = False) -> Checkpoint:
        return self.checkpointer.save(self.env_steps, self.episodes, final, keep)

    def close(self) -> None:
        self.checkpointer.release()
        self.log.close()
        self.evaluator.close()  # the video environment, then the evaluation rollouts
        if self.train_recorder is not None:
            self.train_recorder.close()
