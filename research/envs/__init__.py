"""Body model, kinematics, the batched MuJoCo env, perturbations and commands.

Importing this package registers ``ExoBiped-v0`` with gymnasium, so that
``gymnasium.make("ExoBiped-v0", height_m=1.8)`` works after ``import research.envs`` (or,
without the import, ``gymnasium.make("research.envs:ExoBiped-v0")``).
"""

import gymnasium

if "ExoBiped-v0" not in gymnasium.registry:
    gymnasium.register(id="ExoBiped-v0", entry_point="research.envs.gym_env:ExoBipedGymEnv")
