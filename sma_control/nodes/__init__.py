"""
ROS 2 nodes and command-line tools of sma_control (thin layers over the cores).

Their least-squares and filter problems are small (identify's are a few
hundred columns wide): OpenBLAS's thread pool only contends with itself on
them (identify's hysteresis fit ran 3-6 times slower with two threads on a
shared two-core machine), so unless the environment says otherwise the
executables run BLAS on one thread.  This package is imported before any
node module, so before numpy.
"""
import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

#: the package's modules (``from sma_control.nodes import *`` loads them all)
__all__ = ['controller_node', 'excite_node', 'identify_cli', 'play_node', 'record_node',
           'reference_node', 'reindex_cli', 'view_channels', 'view_node']
