"""Pure numpy/scipy identification: SRIV, YIC, R_T^2, SDP/TVP, bag reading."""
