"""Time stepping of the nonlinear FD model: kernel, stability bound, result."""
