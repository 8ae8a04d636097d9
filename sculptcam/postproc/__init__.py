"""postproc stage."""
