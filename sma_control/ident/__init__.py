"""Pure numpy/scipy identification: SRIV, YIC, R_T^2, SDP/TVP, bag reading."""

#: the package's modules (``from sma_control.ident import *`` loads them all)
__all__ = ['align', 'auto_design', 'bag_io', 'bag_recovery', 'bag_replay', 'bag_writer', 'data',
           'excitation', 'excite_record', 'excite_start', 'experiment', 'hysteresis_fit',
           'identify_bag', 'model_fits', 'param_file', 'pipeline', 'report', 'rosbag_writer',
           'sdp', 'sriv', 'staircase', 'structure_search']
