"""The symbolic model: CasADi functions of the field, sympy closed forms, the CasADi-to-numba
translator and its kernel cache."""
