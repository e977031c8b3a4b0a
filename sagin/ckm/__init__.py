"""What a UAV knows of its channel (Sec. III-A): the channel knowledge map and the CSI sources.

=================  ==========================================================================
module             contents
=================  ==========================================================================
:mod:`.map`        the CKM: measurement campaign, ordinary Kriging (pykrige), the stored grid
                   (``.npz``, no pickle) and its online query
:mod:`.csi`        CSI sources: :class:`PerfectCSI` (the true channel, counted acquisitions),
                   :class:`CKMCSI` (the map and the ephemerides only, zero acquisitions)
:mod:`.report`     the map's accuracy report (NMSE on held-out points)
``__main__``       ``python -m sagin.ckm {build,report}``
=================  ==========================================================================
"""

from sagin.ckm.csi import CKMCSI, CSISource, PerfectCSI
from sagin.ckm.map import ChannelKnowledgeMap, CKMError, build_map, cache_path, load_or_build

__all__ = [
    "CKMCSI",
    "CKMError",
    "CSISource",
    "ChannelKnowledgeMap",
    "PerfectCSI",
    "build_map",
    "cache_path",
    "load_or_build",
]
