"""How far apart two flights may be when they differ by rounding alone.

Two layers of reproducibility:

1. On one machine, the same run twice is bit-identical (tests/test_reference_traces.py and the
   seeded-noise tests compare with ``assert_array_equal``).
2. Across machines, or between two code paths that differ only by rounding (the law variants on
   the point-mass, a mirrored geometry), the closed loop amplifies the last bit: the iterative
   solver's stopping test and line search turn a change of one ulp into micrometres. A different
   CPU or library build (FMA contraction, SIMD width in numba/LLVM, numpy's kernels) rounds
   differently, so those comparisons need a tolerance.

The tolerance comes from a measured sensitivity. ``python benchmarks/rounding_sensitivity.py``
flies the paper scenario from starts 1 to 16 ulps away (position, airspeed, heading, one at a
time, both directions) and prints the largest distance from the unperturbed trajectory at any
tick. Measured on this project's machines (2026-12-16), over 24 starts on the point-mass and 20
on JSBSim:

    point-mass  9.6e-06 m   (1.4e-05 m for 16 ulps of altitude in an earlier pass)
    JSBSim      4.7e-06 m

The differences seen between two CPUs (9e-06 m against the stored point-mass reference,
1.1e-05 m between the LOS references) sit within that spread, as they should. We allow 70 times
the largest spread measured: 1e-3 m, which still catches any change of behaviour (a changed
default or model moves the paper trajectory by metres; the arrival radius is 10 m).
"""

ROUNDING_SPREAD_M = 1.4e-5  # the largest measured, above
ROUNDING_TOLERANCE_M = 1e-3  # about 70 x ROUNDING_SPREAD_M
