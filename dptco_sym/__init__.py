"""dptco_sym: design and verification workbench for distributed prescribed-time convex
optimisation (DPTCO) of networked Euler-Lagrange robots (Zuo, Li, Zhu, "Small-gain
theorem based distributed prescribed-time convex optimization for networked
Euler-Lagrange systems")."""

__version__ = "0.1.0"
