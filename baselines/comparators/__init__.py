"""Reconstructions of the literature protocols the paper compares against (reference notes, section 5).

Every class here is a *reconstruction of its family* (``reconstruction = True``, ``citation``), not the
original authors' protocol; each exposes all its gains as constructor arguments.

* ``prescribed_time_tvg`` / ``prescribed_time_tvg_distributed`` (:mod:`.wang_song`): Wang & Song,
  Automatica 87 (2018) family, time-varying gains ~ 1/(t_f - t)^k.
* ``specified_time_mp`` (:mod:`.zhao`): Zhao, Liu, Wen, Ren, Chen, IEEE TAC 2019 family, leaderless
  sampled motion planning with the controllability Gramian.
* ``fixed_time`` (:mod:`.zuo`): Zuo, Tian, Defoort, Ding, IEEE TAC 63(2) 2018 family, bi-limit
  homogeneous feedback with settling bounded independently of x(0).
"""

from .wang_song import PrescribedTimeTVG, PrescribedTimeTVGDistributed, tvg_gains
from .zhao import DISCRETIZATIONS, SpecifiedTimeMP, gramian, sample_times
from .zuo import FixedTime, homogeneous_exponents, sig

__all__ = [
    "DISCRETIZATIONS",
    "FixedTime",
    "PrescribedTimeTVG",
    "PrescribedTimeTVGDistributed",
    "SpecifiedTimeMP",
    "gramian",
    "homogeneous_exponents",
    "sample_times",
    "sig",
    "tvg_gains",
]
