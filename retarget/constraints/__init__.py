"""Joint constraints for the DMIK solver's rectification step (see :mod:`retarget.constraints.compiled`)."""
