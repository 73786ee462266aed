"""Making the environments that offline datasets come from."""

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec


def make_env(env: str | EnvSpec, **kwargs) -> gym.Env:
    """
    ``gym.make`` that also knows the Gymnasium-Robotics envs (``AdroitHand*``, ...) datasets refer to.

    :param env: Environment id or spec (a Minari dataset's ``env_spec``)
    :param kwargs: Passed to ``gym.make``
    :return: The environment
    """
    env_id = env if isinstance(env, str) else env.id
    if env_id not in gym.registry:
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    return gym.make(env, **kwargs)
