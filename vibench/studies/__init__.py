"""The studies of the bench, one module each (entry-point group ``vibench.studies``)."""
