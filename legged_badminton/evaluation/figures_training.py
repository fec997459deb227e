"""Fig. 7 (validation of the training method): the critic's value against the return (7C), the arm current
against the 8 A fuse (7D), arm joint speeds and leg joint torques against their limits (7E-F).
"""

from __future__ import annotations

import numpy as np

from legged_badminton.evaluation import metrics, plots


# ------------------------------------------------------------------------------------------------ Fig. 7C
def fig7c(values: dict, gamma: dict, samples: int):
    """``values``: {label: run_value output}; the return is summed backward from the end of the rollout (no
    bootstrap), over each env's first episode. ``away_from_end`` leaves out the last 1 / (1 - gamma) steps of the
    rollout, where a truncated return must fall short of a value that was trained with bootstrapped time-outs."""
    out, curves = {}, {}
    for label, v in values.items():
        g = gamma[label]
        ret = metrics.discounted_return_from_end(v["rewards"], v["dones"], g)
        first = metrics.first_episode_mask(v["dones"])
        steps = v["values"].shape[0]
        horizon = int(round(1.0 / (1.0 - g)))
        away = first & (np.arange(steps)[:, None] < steps - horizon)
        ended = v["dones"].any(0)
        out[label] = {"gamma": g, "steps": steps, "envs": int(v["values"].shape[1]),
                      "episodes_ended_in_rollout": int(ended.sum()),
                      "first_episode": metrics.value_return_agreement(v["values"], ret, first),
                      "away_from_end": metrics.value_return_agreement(v["values"], ret, away),
                      "horizon_steps": horizon}
        # sample trajectories: envs with targets, in env order (deterministic)
        pick = [i for i in range(v["values"].shape[1]) if not v["standing"][i]][:samples]
        dt = v["meta"]["dt"]
        curves[label] = [(np.arange(steps) * dt, np.where(first[:, i], v["values"][:, i], np.nan),
                          np.where(first[:, i], ret[:, i], np.nan)) for i in pick]
    return {"policies": out}, lambda path: plots.value_vs_return(path, curves)


# ------------------------------------------------------------------------------------------------ Fig. 7D
def fig7d(runs: dict, limit: float):
    """Arm current |I_total| at every step of every trial's swing window, against the fuse ``limit``."""
    out, samples = {}, {}
    for label, run in runs.items():
        cur = run.series["current"]
        steps = cur[np.isfinite(cur)]
        peak = run.trials["arm_current_max"]
        peak = peak[np.isfinite(peak)]
        out[label] = {"per_step_A": metrics.quantile_summary(steps),
                      "step_violation_rate": metrics.rate_summary(steps > limit),
                      "trial_violation_rate": metrics.rate_summary(peak > limit),
                      "trial_peak_A": {**metrics.mean_summary(peak), **metrics.quantile_summary(peak)},
                      "limit_A": limit}
        samples[label] = steps
    return {"policies": out, "limit_A": limit}, lambda path: plots.distributions(
        path, samples, xlabel="arm current |I_total| [A]", box=True, limit=limit,
        title="Fig. 7D: arm current over the swings")


# ------------------------------------------------------------------------------------------------ Fig. 7E-F
def fig7ef(runs: dict):
    """Per joint, each trial's peak |qdot| / velocity limit (arm, Fig. 7E) and peak |tau| / effort limit (legs,
    Fig. 7F) over the swing window, and the mean over trials against time relative to T. Motor space (the limits
    are the motors'): the arm's EL_FLE column is the belt motor's speed; legs have no belt."""
    out, panels = {}, {}
    for label, run in runs.items():
        m = run.meta
        names = m["joint_names"]
        res = {}
        for key, col, joints in (("arm_joint_velocity", "joint_vel_max", m["arm_joints"]),
                                 ("leg_joint_torque", "joint_torque_max", m["leg_joints"])):
            peaks = run.trials[col][:, joints]
            res[key] = {names[j]: {**metrics.quantile_summary(peaks[:, i]),
                                   "over_limit_rate": metrics.rate_summary(peaks[np.isfinite(peaks[:, i]), i] > 1.0)}
                        for i, j in enumerate(joints)}
        out[label] = res
        panels[label] = {
            "arm": ([names[j] for j in m["arm_joints"]], run.trials["joint_vel_max"][:, m["arm_joints"]],
                    run.per_step["joint_vel"][:, m["arm_joints"]]),
            "legs": ([names[j] for j in m["leg_joints"]], run.trials["joint_torque_max"][:, m["leg_joints"]],
                     run.per_step["joint_torque"][:, m["leg_joints"]]),
            "rel_time": m["rel_time"],
        }
    return {"policies": out}, lambda path: plots.joint_limits(path, panels)
