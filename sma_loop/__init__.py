"""
sma_loop: closed loops, the controller of ``sma_control`` around a plant.

The third layer of the package.  ``sma_control`` (controller, identification,
ROS plumbing) imports nothing from the other two; ``sma_hw`` (rig, drivers,
simulated wire) imports from ``sma_control`` only its core, identification
and ROS plumbing (``test/test_layers.py``); this package composes both:
lockstep runs of the real nodes over DDS, the ``demo``, and the in-process
engine (its runs as bags: ``run_bag``; the shipped controller files it runs:
``model_files``), ``tune`` (its candidates of either kind: ``tune_candidates``;
its live trials on a running controller:
``live_trial``, ``live_wire``, ``tune_live``, ``tune_live_cli``) and trials of
wires never seen (``wire_trial``, scored per hold by ``holds``).
"""

#: the package's modules (``from sma_loop import *`` loads them all)
__all__ = ['demo', 'engine', 'holds', 'live_trial', 'live_wire', 'lockstep', 'model_files',
           'progress', 'run_bag', 'sweep', 'tune_candidates', 'tune_cli', 'tune_live',
           'tune_live_cli', 'tune_report', 'wire_trial']
