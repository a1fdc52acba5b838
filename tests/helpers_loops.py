"""Stand-ins shared by the tests of the critical-damping searches."""


class StandInTruth:
    """A stand-in truth: only its Kelvin-Voigt eta matters to the planted loops."""

    model = "fd"

    def __init__(self, eta=0.0):
        self.eta = eta

    def damped(self, eta=None, zeta=None):
        return StandInTruth(self.eta if eta is None else eta)
