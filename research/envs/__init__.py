"""Body model, kinematics, the batched MuJoCo env, perturbations and commands.

``ExoBiped-v0`` is registered with gymnasium by ``research.envs.gym_env``: after
``import research.envs.gym_env``, ``gymnasium.make("ExoBiped-v0", height_m=1.8)`` works; without
the import, ``gymnasium.make("research.envs.gym_env:ExoBiped-v0")`` does. (Importing this
package imports no gymnasium, torch or MuJoCo, so that the command line answers at once.)
"""
