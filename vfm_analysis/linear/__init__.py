"""Linearised FD and truncated-modal models, eigenvalues, frequency responses, convergence."""
