"""rsl-rl's Logger without a host read per env step, and without an empty ``git/`` directory.

rsl-rl's ``Logger.process_env_step`` finds finished episodes with ``nonzero()`` and copies their returns to the host
every step: two GPU syncs per step, which stall the CPU that queues the next step's kernels. Here the returns and
lengths of finished episodes are summed on the device and read once per iteration, in ``log``. ``Train/
mean_reward`` and ``Train/mean_episode_length`` are then the means over the episodes that ended during the
iteration (rsl-rl: over the last 100 episodes); an iteration in which none ended repeats the previous value.
"""

from __future__ import annotations

from pathlib import Path

import torch
from rsl_rl.utils.logger import Logger

from legged_badminton.utils.runs import in_git_repo


def _own_checkout(path: str) -> bool:
    parts = Path(path).resolve().parts
    return "site-packages" not in parts and "dist-packages" not in parts and in_git_repo(path)


class RunLogger(Logger):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # rsl-rl logs its own repository; installed from a wheel it has none (rsl-rl then leaves git/ empty) or sits in
        # an unrelated one (a pyenv checkout holding site-packages); its version is in run.yaml instead
        self.git_status_repos = [p for p in self.git_status_repos if _own_checkout(p)]
        self._finished = torch.zeros(3, device=self.device)  # sum of returns, sum of lengths, episodes

    def set_log_dir(self, log_dir: str | None) -> None:
        """The run directory is made after env and algorithm are built (nothing is left behind if they fail)."""
        self.log_dir = log_dir

    def process_env_step(self, rewards, dones, extras, intrinsic_rewards=None) -> None:
        if self.writer is None:
            return
        if intrinsic_rewards is not None:  # RND bookkeeping: rsl-rl's own (host reads), not used by this project
            super().process_env_step(rewards, dones, extras, intrinsic_rewards)
            return
        if "episode" in extras:
            self.ep_extras.append(extras["episode"])
        elif "log" in extras:
            self.ep_extras.append(extras["log"])
        self.cur_reward_sum += rewards
        self.cur_episode_length += 1
        done = (dones > 0).float()
        self._finished += torch.stack(
            ((self.cur_reward_sum * done).sum(), (self.cur_episode_length * done).sum(), done.sum()))
        keep = 1.0 - done
        self.cur_reward_sum *= keep
        self.cur_episode_length *= keep

    def log(self, *args, **kwargs) -> None:
        if self.writer is not None:
            reward_sum, length_sum, count = self._finished.tolist()  # the iteration's one read
            self._finished.zero_()
            if count > 0:
                self.rewbuffer.clear()
                self.lenbuffer.clear()
                self.rewbuffer.append(reward_sum / count)
                self.lenbuffer.append(length_sum / count)
        super().log(*args, **kwargs)

    def _store_code_state(self) -> list[str]:
        # repositories added later (add_git_repo_to_log) are filtered too: rsl-rl makes git/ before looking at them
        self.git_status_repos = [p for p in self.git_status_repos if _own_checkout(p)]
        return super()._store_code_state() if self.git_status_repos else []
