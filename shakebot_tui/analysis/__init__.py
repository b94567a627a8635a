"""analysis: what turns single shakes into science.

- outcomes.py    binary outcomes from trials.csv or any CSV (column mapping, response parsing)
- boundary.py    logistic overturning boundary in log (PGV/PGA, PGA) with a curvature term,
                 k-fold cross-validated accuracy
- bootstrap.py   pointwise and simultaneous bootstrap bands, resampled by group (ground motion)
- scores.py      held-out accuracy, log-loss, Brier score: k-fold or leave-one-group-out
- support.py     the PGA range tested near each PGV/PGA (where a boundary is extrapolated)
- fragility.py   P(topple) contours and per-PGV/PGA-line lognormal fragility with intervals
- trial_theory.py the rocking block under a trial's measured motion: outcome, minimum toppling scale
- diagram.py     the response diagram as text (a reusable point -> character-grid mapping)
- adaptive.py    next-motion suggestion along PGV/PGA lines (robust to noise and safe islands)
- adaptive_guide.py where in a bracket to probe, from the fit's belief (never worse than bisection)
- pga_limits.py  the largest cosine pulse a table can play on a PGV/PGA line
- prediction.py  the Housner rocking-block boundary for cosine pulses (drivers.physics.rocking physics)
"""
