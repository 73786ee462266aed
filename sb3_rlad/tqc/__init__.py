from sb3_rlad.tqc.tqc import OfflineTQC, quantile_huber_losses

__all__ = ["OfflineTQC", "quantile_huber_losses"]
