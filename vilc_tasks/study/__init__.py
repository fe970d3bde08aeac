"""The thesis study on top of the leaderboard (:mod:`vilc_tasks.bench`): its profiles (the demo,
the reference and thesis groups of ch. 9, 10 and 11: :mod:`.profiles`), the thesis's own
figures (:mod:`.figures`) and the tables that print them beside ours (:mod:`.tables`), and
the claims its results are checked against (:mod:`.claims`).

``vilc-bench`` finds the profiles through the ``vilc_tasks.profiles`` entry point ``study``
(:data:`.profiles.CATALOG`); nothing in :mod:`vilc_tasks.bench` imports this package.
"""
