"""The paper's evaluation suite: every figure of Ma et al. 2025 that simulation can measure, with its baselines.

    python -m legged_badminton.evaluation --task anymal_badminton --suite paper --load_run R --out DIR
    python -m legged_badminton.evaluate   --task anymal_badminton --suite paper ...      (the same, dispatched)

Modules: ``protocol`` (counts, timing, nominal flight, scenario env configs), ``policies`` (names, checkpoints),
``rollout`` (rounds of one-swing trials, value rollouts), ``metrics`` and ``regions`` (pure functions),
``figures`` (one function per figure: metrics dict + plot), ``plots`` (matplotlib), ``training_curves``
(Fig. 7A-B from TensorBoard events), ``suite`` (what runs for which figure), ``cli``. Results: docs/results.md.
"""
