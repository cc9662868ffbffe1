"""The paper's reproduction: Fig. 6-8, Table 3 re-tuned, claims, report.

Import from the modules: :mod:`.run` (``reproduce``), :mod:`.claims` (``judge_claims``),
:mod:`.paper_data` (the paper's numbers). The package imports none of them, so that a
reader of the paper's numbers alone (the dashboard) loads no solver, python-control or
matplotlib.
"""
