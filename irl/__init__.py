"""hrcdata.irl: tabular MDPs and domains, MMAP-BIRL and baselines, Dec-MDP envs, Dec-AIRL, metrics."""
