"""RL agents for the FlexSat envs: training (:mod:`.train`), evaluation and metrics
(:mod:`.evaluate`, :mod:`.metrics`), the benchmark (:mod:`.benchmark`) and the main job's report
(:mod:`.report`); command line in :mod:`.cli` (``flexsat train|evaluate|benchmark|run``).

Needs the ``train`` extra (stable-baselines3, torch, matplotlib); imported lazily."""
