"""Tuning, below the studies: the parameterizations of each law's gains
(:mod:`lfjc.tuning.parameterization`), the IPOPT tuner through the differentiable closed loop
(:mod:`lfjc.tuning.tuner`), the margin line search (:mod:`lfjc.tuning.margin_search`) and the
check of every tuned result against the margin targets (:mod:`lfjc.tuning.check`). The robust
tuner is :mod:`lfjc.studies.robust_tune`; the studies report and compare what these return."""
