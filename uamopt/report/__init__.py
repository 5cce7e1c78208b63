"""Reports: the only place that writes result files or imports matplotlib.

* :mod:`uamopt.report.simulate`: ``uamopt simulate`` (trajectories, events, metrics, figures);
* :mod:`uamopt.report.channel`: ``uamopt channel`` (Fig. 9 a-c, straight flight);
* :mod:`uamopt.report.delay`: ``uamopt delay-bounds`` (Fig. 8, claims);
* :mod:`uamopt.report.per_slot`: ``uamopt slots`` (slots, summary, performance profile);
* :mod:`uamopt.report.reproduce`: ``uamopt reproduce`` (Sec. V figures, report, claims).

Figures are drawn with whatever matplotlib backend the caller chose; the ``uamopt``
command defaults it to ``Agg`` (unless ``MPLBACKEND`` is set), as CI does.
"""
