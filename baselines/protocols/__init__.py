"""The paper's TBG protocols (and the sampled-data variant, and linear consensus).

Importing this package registers: ``tbg_linear`` (Theorem 1, eq. controller_lin), ``tbg_robust``
(Theorem 2, eq. stc_control), ``tbg_continuous`` (eq. fixed-timeAuxCont with eq. slidsurfFTC),
``tbg_sampled`` (TBG tracking planned on the exact zero-order-hold error dynamics),
``tbg_sampled_robust`` (the same plan with the one-step residual disturbance estimator),
``tbg_sampled_delay`` (that protocol through a communication delay, the neighbours' inputs predicted on
the TBG basis), ``tbg_sampled_sat`` (the sampled plan re-planned inside the actuator bound),
``tbg_sampled_kf`` (the sampled plan on a Kalman-filtered error, for noisy measurements) and
``linear_consensus`` (asymptotic, no prescribed time: the practitioner's baseline).
"""

from __future__ import annotations

from .linear_consensus import LinearConsensus
from .tbg_continuous import TBGContinuous
from .tbg_linear import TBGLinear
from .tbg_robust import TBGRobust
from .tbg_sampled import TBGSampled
from .tbg_sampled_delay import TBGSampledDelay
from .tbg_sampled_kf import TBGSampledKF
from .tbg_sampled_robust import TBGSampledRobust
from .tbg_sampled_sat import TBGSampledSat

__all__ = [
    "TBGLinear",
    "TBGRobust",
    "TBGContinuous",
    "TBGSampled",
    "TBGSampledRobust",
    "TBGSampledDelay",
    "TBGSampledKF",
    "TBGSampledSat",
    "LinearConsensus",
]
