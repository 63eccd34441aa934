"""Rotation protocols for state expansion: the protocol object, its linear-Gaussian prediction,
optimal ramps and switching (CasADi + IPOPT), MPC of the feedback forces (cvxpy + Clarabel) and
Monte Carlo verification on the nonlinear simulator."""
