"""What a UAV knows of its channel (Sec. III-A): the channel knowledge map and the CSI sources.

=================  ==========================================================================
module             contents
=================  ==========================================================================
:mod:`.features`   the path features the map stores, and the paths they give back
:mod:`.kriging`    the measurement campaign and ordinary Kriging (pykrige) onto the grid
:mod:`.map`        the CKM: the stored grid (``.npz``, no pickle), its online query, its cache
:mod:`.csi`        CSI sources: :class:`PerfectCSI` (the true channel, counted acquisitions),
                   :class:`CKMCSI` (the map and the ephemerides only, zero acquisitions)
:mod:`.report`     the map's accuracy report (NMSE on held-out points)
``__main__``       ``python -m sagin.ckm {build,report}``
=================  ==========================================================================
"""

from sagin.ckm.csi import CKMCSI, CSISource, PerfectCSI
from sagin.ckm.kriging import CKMError
from sagin.ckm.map import ChannelKnowledgeMap, build_map, cache_path, load_or_build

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
