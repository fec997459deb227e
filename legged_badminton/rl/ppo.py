"""rsl-rl PPO with the paper's per-iteration entropy-coefficient decay (0.0016 x 0.99993^it).

rsl-rl 5.5.1 has no entropy schedule; this subclass adds one argument and changes nothing else.
Selected by ``class_name: "legged_badminton.rl.ppo:PPO"``.
"""

from __future__ import annotations

from rsl_rl.algorithms import PPO as _PPO


class PPO(_PPO):
    def __init__(self, *args, entropy_coef_decay: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.entropy_coef_decay = entropy_coef_decay

    def update(self) -> dict:
        loss = super().update()
        self.entropy_coef *= self.entropy_coef_decay
        loss["entropy_coef"] = self.entropy_coef
        return loss

    def save(self) -> dict:
        d = super().save()
        d["entropy_coef"] = self.entropy_coef
        return d

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True):
        out = super().load(loaded_dict, load_cfg, strict)
        if "entropy_coef" in loaded_dict:
            self.entropy_coef = loaded_dict["entropy_coef"]
        return out
