"""Analysis of the loop as it runs, below the studies: the linear loop model
(:mod:`lfjc.analysis.loop`), its margins (:mod:`lfjc.analysis.margins`) and the same loop
simulated for the time-domain checks (:mod:`lfjc.analysis.timedomain`). The studies
(:mod:`lfjc.studies.margins`, the tuners) report and search over them."""
