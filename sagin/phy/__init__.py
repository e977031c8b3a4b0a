"""The physical world of Sec. II: pure, batched functions, batch dimensions first.

=================  ==========================================================================
module             contents
=================  ==========================================================================
:mod:`.units`      unit conversions (dB, dBm, W, wavelength)
:mod:`.arrays`     array geometries, steering vectors, MA positions and rigid-body shifts
:mod:`.ephemeris`  LEO satellite positions from TLEs (SGP4) in the scenario's ENU frame
:mod:`.scenario`   the static world of one scenario: BSs, Eve, starts, goals, scatterers
:mod:`.channel`    A2G (multipath, static scatterers + fast fading) and A2S channels
:mod:`.link`       combining, RZF/MMSE, SINR, Eve's SINR, secrecy rate: one entry point each
:mod:`.linalg`     batched small Hermitian eigenproblems and solves of the link layer
:mod:`.kernels`    the compiled (numba) fast path of the link layer
:mod:`.reference`  plain per-UAV loops: the oracle of the tests
:mod:`.energy`     propulsion power and energy
=================  ==========================================================================
"""
