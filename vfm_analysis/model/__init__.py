"""Parameters, continuous physics and the finite-difference scheme."""
