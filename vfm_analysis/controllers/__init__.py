"""Controllers: the interface (:mod:`.base`), the paper's laws (:mod:`.paper`, :mod:`.laws`), python-control
systems (:mod:`.statespace`) and plain functions (:mod:`.callable`) as controllers."""
