"""ReBRAC's policy: SB3's TD3 policy, whose critics normalize each hidden layer (LayerNorm after the activation)."""

from sb3_rlad.common.policies import LayerNormTD3Policy


class ReBRACPolicy(LayerNormTD3Policy):
    """
    SB3's ``TD3Policy`` with ReBRAC's critic (:class:`~sb3_rlad.common.policies.LayerNormCritic`).

    :param critic_layer_norm: LayerNorm in the critics' hidden layers (False: SB3's ``ContinuousCritic``)
    :param args: ``TD3Policy``'s positional arguments
    :param kwargs: ``TD3Policy``'s keyword arguments
    """
