"""How the controllers' functions are compiled: ``@compiled`` is numba's ``njit``, cached, under
numpy's error model.

Under numba's default (Python's) error model every floating-point division first tests its
divisor and raises ZeroDivisionError on zero: a branch per division in the cost, its gradient and
the solver, which also keeps the compiler from vectorising a loop. Under numpy's, a zero divisor
gives inf or NaN, as in numpy: a quotient the solvers already treat as a non-finite cost (status
``nonfinite``, the NMPC's fallback). Every other result is the same to the bit.
"""

from numba import njit

compiled = njit(cache=True, error_model="numpy")
