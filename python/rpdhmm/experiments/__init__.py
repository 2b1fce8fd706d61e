"""The paper's experiment and the comparisons, apart from the library.

Nothing in :mod:`rpdhmm` imports this package; it uses the library like any
other user would.

- :mod:`.demonstrator` -- the embedded stand-in for the paper's subject: the
  seven verbs of Table I drawn in random scenes, TA-L and RA-5.
- :mod:`.demonstrator3d` -- its 3-D counterpart: the seven verbs and pour on
  a table (mm), with orientations.
- :mod:`.paper` -- the paper's experiment (Sec. V-VI): Table II, the
  references, D against L (Fig. 9), recognition.
- :mod:`.figures` -- the paper's Fig. 7-9 (Fig. 5 and 6 are the library's
  :mod:`rpdhmm.plotting`).
- :mod:`.report` -- the demo report (``rpdhmm demo``): the experiment, its
  figures and the arm, in Markdown and HTML.
- :mod:`.baselines` -- the peers given the true frame: TP-GMM, DMP, the mean,
  the Cartesian DMP (3-D poses).
- :mod:`.external` -- the external demonstration data sets made into scenes.
- :mod:`.robottasks` -- the clfd RoboTasks tasks made into 3-D scenes, with
  their orientations.
- :mod:`.harness` -- leave-one-out on them and on the demonstrator; the
  baseline table and the 3-D pose table.

``python -m rpdhmm.experiments paper`` prints the experiment's tables and
``python -m rpdhmm.experiments baselines`` the comparison with the peers.
"""
