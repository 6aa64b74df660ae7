"""Residual learning on the core controller: the residual layer and env, networks, PPO, training runs."""
