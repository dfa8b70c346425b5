"""RL agents for the FlexSat envs, as library functions: training (:mod:`.train`, algorithms in
:mod:`.algorithms`, hyperparameters in :mod:`.hyperparams`), evaluation and metrics
(:mod:`.evaluate`, :mod:`.metrics`), trained policies (:mod:`.policies`), the RL benchmark
(:mod:`.benchmark`) and the main job (:mod:`.main_job`).  Their command lines (``flexsat
train|evaluate|benchmark|run``) are in :mod:`flexsat_gym.cli`.

Training needs the ``train`` extra (stable-baselines3, torch, matplotlib), imported where it is
used."""
