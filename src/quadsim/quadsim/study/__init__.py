"""The study: what a flight or a bag says, and Monte Carlo over a scenario's uncertainty.

- :mod:`~quadsim.study.loader`: a bag read into arrays (``Flight``); :mod:`~quadsim.study.metrics`:
  its metrics; :mod:`~quadsim.study.tables`: the metrics as text;
- :mod:`~quadsim.study.figures`, :mod:`~quadsim.study.report`: the figures (PNG) and the HTML
  report of one flight or several, from those three alone;
- :mod:`~quadsim.study.analyze`: ``quadsim analyze``, putting the three together;
- :mod:`~quadsim.study.summary`: the summary ``quadsim run`` prints;
- :mod:`~quadsim.study.sweep`: ``quadsim sweep`` (plan, sampling, runs, statistics);
  :mod:`~quadsim.study.sweep_figures` and :mod:`~quadsim.study.sweep_files` (what a sweep
  writes and reads back) import it, and it imports neither.

May import: ``quadsim.sim``, ``quadsim.bags``, numpy, matplotlib; never rclpy or a message
package directly, and not the graph or the live view (``test/test_layers.py``).
"""
