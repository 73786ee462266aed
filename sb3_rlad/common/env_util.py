"""Making the environments that offline datasets come from."""

import dataclasses
import inspect
import warnings
from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, load_env_creator

# The value types an env spec read from a dataset file may hold in its kwargs
LITERAL_TYPES = (str, int, float, bool, type(None))
# The longest episode an env spec may ask for (max_episode_steps), and the time limit of an env made here that has
# none: Pendulum never ends its episodes itself, so a stored limit of 1e12 steps, or none, would make every
# evaluation run for ever
MAX_EPISODE_STEPS = 1_000_000


class UnsafeEnvSpecError(ValueError):
    """A dataset's stored env spec would run code that the installed registration does not."""


def make_env(env: str | EnvSpec, *, trust_spec: bool = False, **kwargs: Any) -> gym.Env:
    """
    ``gym.make`` that also knows the Gymnasium-Robotics envs (``AdroitHand*``, ...) datasets refer to.

    A spec (what a Minari dataset stores) names the code that builds its env (``entry_point``, wrappers), so by
    default it is only used through the registered env of the same id: its entry point and wrappers must be the
    registered ones and its ``kwargs`` literal arguments of that env (see :func:`registered_spec`). Its time limit
    may be at most :data:`MAX_EPISODE_STEPS`, trusted or not, and an env without one ends its episodes there
    (:class:`StepBudget`), so that no episode runs for ever.

    :param env: Environment id or spec (a Minari dataset's ``env_spec``)
    :param trust_spec: Build a spec exactly as it says, whatever code it names (only for files you trust)
    :param kwargs: Passed to ``gym.make``
    :return: The environment
    :raise UnsafeEnvSpecError: For a spec that would run other code than the registered env's (untrusted), or
        whose ``max_episode_steps`` is not a whole number in [1, :data:`MAX_EPISODE_STEPS`]
    """
    env_id = env if isinstance(env, str) else env.id
    if ":" not in env_id and env_id not in gym.registry:
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    if isinstance(env, EnvSpec) and not trust_spec:
        env = registered_spec(env)
    elif isinstance(env, EnvSpec):
        check_time_limit(env)
    made = gym.make(env, **kwargs)
    if made.spec is not None and made.spec.max_episode_steps is not None:
        return made
    return StepBudget(made, MAX_EPISODE_STEPS)


def check_time_limit(spec: EnvSpec) -> None:
    """
    :param spec: A spec read from a file
    :raise UnsafeEnvSpecError: When its ``max_episode_steps`` is neither None nor a whole number in
        [1, :data:`MAX_EPISODE_STEPS`]
    """
    steps = spec.max_episode_steps
    if steps is not None and not (isinstance(steps, int) and not isinstance(steps, bool) and 1 <= steps <= MAX_EPISODE_STEPS):
        raise UnsafeEnvSpecError(
            f"The env spec of {spec.id} has max_episode_steps {steps!r}, not a whole number of steps in "
            f"[1, {MAX_EPISODE_STEPS:,}] (MAX_EPISODE_STEPS of sb3_rlad.common.env_util)"
        )


class StepBudget(gym.Wrapper):
    """
    The time limit of an env that has none: an episode that reaches it is truncated there, with a warning.

    :param env: The env
    :param max_episode_steps: Steps after which an episode is truncated
    """

    def __init__(self, env: gym.Env, max_episode_steps: int):
        super().__init__(env)
        self.max_episode_steps = max_episode_steps
        self._elapsed_steps = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._elapsed_steps = 0
        return super().reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = super().step(action)
        self._elapsed_steps += 1
        if self._elapsed_steps >= self.max_episode_steps and not (terminated or truncated):
            warnings.warn(
                f"An episode of {self.spec.id if self.spec else self.env} reached {self.max_episode_steps:,} steps "
                "without ending: truncated there (the env has no time limit; MAX_EPISODE_STEPS of sb3_rlad.common.env_util)"
            )
            truncated = True
        return observation, reward, terminated, truncated, info


def registered_spec(spec: EnvSpec) -> EnvSpec:
    """
    The registered spec of ``spec.id`` with ``spec``'s kwargs and time limit, refusing anything that would make
    ``gym.make`` run other code than the registered env's.

    :param spec: A spec read from a file
    :return: A spec that builds the registered env
    :raise UnsafeEnvSpecError: When the id is not registered (or names a module to import), the entry point or
        wrappers differ from the registered ones, a kwarg is not a literal argument of the registered env, or the
        time limit is beyond :data:`MAX_EPISODE_STEPS` (:func:`check_time_limit`)
    """
    advice = "make_env(..., trust_spec=True), or --trust-files on the command line, builds it as stored"
    if ":" in spec.id or spec.id not in gym.registry:
        raise UnsafeEnvSpecError(
            f"The env spec names {spec.id!r}, which is not a registered Gymnasium env; only a file you trust may "
            f"name the code that builds its env ({advice})"
        )
    registered = gym.registry[spec.id]
    if spec.entry_point != registered.entry_point or spec.additional_wrappers != registered.additional_wrappers:
        raise UnsafeEnvSpecError(
            f"The env spec of {spec.id} names entry point {spec.entry_point!r} and wrappers "
            f"{[w.entry_point for w in spec.additional_wrappers]}, but the registered {spec.id} is "
            f"{registered.entry_point!r} with {[w.entry_point for w in registered.additional_wrappers]}: building "
            f"it would run code named by the file ({advice})"
        )
    _check_kwargs(spec, registered)
    check_time_limit(spec)
    return dataclasses.replace(
        registered, kwargs={**registered.kwargs, **spec.kwargs}, max_episode_steps=spec.max_episode_steps
    )


def _check_kwargs(spec: EnvSpec, registered: EnvSpec) -> None:
    accepted = _accepted_kwargs(registered)
    for key, value in spec.kwargs.items():
        if accepted is not None and key not in accepted:
            raise UnsafeEnvSpecError(
                f"The env spec of {spec.id} passes {key!r}, which the registered env ({registered.entry_point}) does "
                f"not take; it takes {sorted(accepted)}"
            )
        if not _is_literal(value):
            raise UnsafeEnvSpecError(
                f"The env spec of {spec.id} passes {key}={value!r}, not a literal (numbers, strings, lists, dicts)"
            )


def _accepted_kwargs(spec: EnvSpec) -> set[str] | None:
    """:return: The keyword arguments the env's constructor chain names, None for a creator that is no class"""
    assert isinstance(spec.entry_point, str) or callable(spec.entry_point)
    creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    if not inspect.isclass(creator):
        return None
    return {
        name
        for cls in creator.__mro__
        if "__init__" in vars(cls)
        for name, parameter in inspect.signature(cls.__init__).parameters.items()
        if name != "self" and parameter.kind in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY)
    }


def _is_literal(value: Any) -> bool:
    if isinstance(value, LITERAL_TYPES):
        return True
    if isinstance(value, list | tuple):
        return all(_is_literal(item) for item in value)
    if isinstance(value, dict):
        return all(isinstance(key, str) and _is_literal(item) for key, item in value.items())
    return False
