"""Demonstrations: the trial structure, its durable file format, datasets, synthetic surgeons and
the importers/exporters (pure numpy/h5py; the recorder LeafSystem is :mod:`iras_drake.systems.recorder`).

- :mod:`~iras_drake.data.trial` -- :class:`Trial`, :class:`TrialMeta`, :class:`Event`, ``TOOLS``.
- :mod:`~iras_drake.data.format` -- one HDF5 file per trial (schema version, SWMR appends flushed
  every 1 s, validation on load naming the field), :class:`TrialWriter`, ``save_trial``/``load_trial``.
- :mod:`~iras_drake.data.dataset` -- a folder of trials with ``index.json``.
- :mod:`~iras_drake.data.synthetic` -- synthetic surgeons and the thesis' cohorts (``iras synth``).
- :mod:`~iras_drake.data.csv_io` -- CSV both ways; :mod:`~iras_drake.data.jigsaws` -- JIGSAWS import
  and export (``iras import`` / ``iras export``).
"""
