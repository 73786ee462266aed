Can I use?
----------

Offline only: the algorithm learns from an :class:`~sb3_rlad.OfflineReplayBuffer` and
never steps an environment during ``learn()``; the environment gives the spaces and serves for evaluation.

- Recurrent policies: no
- Multi processing: not needed (there are no rollouts); ``python -m sb3_rlad.benchmark`` runs several trainings
  at a time
- GPU: yes (``device=``; the dataset tensor lives on the model's device)

============= ====== ==============================
Space         Action Observation
============= ====== ==============================
Discrete      no     no
Box           yes    yes
MultiDiscrete no     no
MultiBinary   no     no
Dict          no     yes (of Box spaces, flattened)
============= ====== ==============================
