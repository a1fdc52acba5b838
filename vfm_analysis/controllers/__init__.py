"""Control laws: the paper's three cases and the prescribed-performance tools."""
