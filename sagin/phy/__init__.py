"""The physical world of Sec. II: pure, batched functions, batch dimensions first.

========================  ========================================================================
module                    contents
========================  ========================================================================
:mod:`.units`             unit conversions (dB, dBm, W, wavelength)
:mod:`.arrays`            array geometries, steering vectors, MA positions and rigid-body shifts
:mod:`.ephemeris`         LEO satellite positions from TLEs (SGP4) in the scenario's ENU frame
:mod:`.scenario`          the static world of one scenario: BSs, Eve, starts, goals, scatterers
:mod:`.pathloss`          large scale: elevation, LoS probability, A2G and A2S path loss
:mod:`.multipath`         the paper's geometric multipath: direct and single-bounce paths
:mod:`.fading`            fast fading: per-path Rician factors, one slot's factors
:mod:`.channel_models`    the propagation model behind one interface, registered by name
:mod:`.lowrank`           channels in path form (sums of rank-one path terms)
:mod:`.channel`           the scenario's A2G (paths + fast fading) and A2S channels
:mod:`.link`              the link layer per BS and per slot: one entry point each
:mod:`.beamforming`       dominant singular vectors, RZF/MMSE precoding, combining, SINR
:mod:`.secrecy`           Eve's SINR, rates and secrecy rates
:mod:`.linalg`            batched small Hermitian eigenproblems and solves of the link layer
:mod:`.kernels`           the compiled (numba) fast path of the link layer (a package)
:mod:`.reference`         plain per-UAV loops: the oracle of the tests
:mod:`.energy`            propulsion power and energy
========================  ========================================================================
"""
