"""hrcdata.irl: tabular MDPs and domains, MMAP-BIRL and baselines, Dec-MDP envs, Dec-AIRL, metrics.

Tabular IRL under occlusion and observer noise:

- ``mdp.TabularMDP`` / ``mdp.load_npz``: the finite MDP (custom ``.npz`` format).
- ``planning``: soft / hard Q, Boltzmann policy, ∂Q/∂θ, values, occupancy.
- ``inference.forward_backward``: exact marginal likelihood and posterior of the hidden steps.
- ``mmap_birl.MMAPBIRL``, ``map_birl.MAPBIRL``, ``hidden_data_em.HiddenDataEM``
  (by CLI name in ``learners.LEARNERS``, each with its config dataclass).
- ``models``: the model folder a fit writes (model.json + policy.csv).
- ``domains.get_domain("forest" | "sorting-single" | "sorting-team" | "custom")``
  (registry ``domains.DOMAINS``), ``demos.synthesize_dataset``.
- ``metrics``: ILE, LBA, the thesis's softmax weight comparison.
- ``experiments``: the thesis's occlusion/noise experiments (Fig. 5.3, 5.6).

Submodules are imported on use, so ``import hrcdata.irl`` stays cheap.
"""
